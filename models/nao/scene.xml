<mujoco model="nao scene">
  <include file="nao.xml"/>

  <statistic center="0 0 0.25" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <light pos="1 -1 2" dir="-0.4 0.4 -1" diffuse="0.4 0.4 0.4"/>
    <!-- Floor: contype 1 (bit "floor"), conaffinity 14 so trunk, arms and legs all land on it. -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="1" conaffinity="14"/>
    <!-- Follows the robot's centre of mass from the front-left, 1.2 m away. -->
    <camera name="track" mode="trackcom" pos="0.9 0.75 0.55" xyaxes="-0.64 0.768 0 -0.191 -0.159 0.969"/>
    <!-- Fixed side view, for videos of falls that leave the tracking frame. -->
    <camera name="side" pos="0 -1.3 0.35" xyaxes="1 0 0 0 0.077 0.997"/>
  </worldbody>

  <keyframe>
    <!-- Standing: knees bent 0.7 rad, HipPitch = AnklePitch = -0.35 rad so the soles stay flat;
         torso height puts both soles on the floor (z = 0). qpos is in body-tree order
         (head, left arm, right arm, left leg, right leg); ctrl is in actuator order. -->
    <key name="stand"
         qpos="0 0 0.320709 1 0 0 0
               0 0
               1.45 0.15 -1.2 -0.5 0 0.25
               1.45 -0.15 1.2 0.5 0 0.25
               0 0 -0.35 0.7 -0.35 0
               0 0 -0.35 0.7 -0.35 0"
         ctrl="0 0
               1.45 0.15 -1.2 -0.5 0 0.25
               0 0 -0.35 0.7 -0.35 0
               0 -0.35 0.7 -0.35 0
               1.45 -0.15 1.2 0.5 0 0.25"/>
  </keyframe>
</mujoco>
