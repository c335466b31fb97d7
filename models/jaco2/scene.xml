<mujoco model="jaco2 scene">
  <!-- The Jaco2 on a table (base frame {B} = world, table top at z = 0), a mocap target marker
       and a camera. Includes jaco2.xml. -->
  <include file="jaco2.xml"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <statistic center="0 0 0.45" extent="1.1"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-25" offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="floor" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="floor" texture="floor" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="table" rgba="0.55 0.42 0.3 1"/>
    <material name="target" rgba="0.1 0.8 0.2 0.6"/>
  </asset>

  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.75" material="floor"/>
    <body name="table">
      <!-- 1.8 m x 1.8 m top, 4 cm thick; its upper face is the plane z = 0 the base stands on -->
      <geom name="table_top" type="box" size="0.9 0.9 0.02" pos="0 0 -0.02" material="table"/>
      <geom name="table_leg" type="box" size="0.05 0.05 0.355" pos="0 0 -0.395" material="table"/>
    </body>
    <body name="target" mocap="true" pos="0.38 0.45 0.75">
      <geom name="target" type="sphere" size="0.01" contype="0" conaffinity="0" material="target"/>
      <site name="target" size="0.005" rgba="0 1 0 1"/>
    </body>
    <camera name="front" pos="1.6 1.6 1.1" xyaxes="-0.707 0.707 0 -0.27 -0.27 0.92" fovy="45"/>
    <camera name="side" pos="2.0 0 0.5" xyaxes="0 1 0 0 0 1" fovy="45"/>
  </worldbody>

  <contact>
    <exclude body1="table" body2="base"/>
  </contact>
</mujoco>
