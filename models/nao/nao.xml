<!--
  SoftBank Robotics (Aldebaran) NAO H25, V5/V6 kinematics: 25 DOF, floating torso.

  Numbers: link frames, masses, centres of mass and inertias from the vendor-generated
  description that ships in qibullet (robot_data/nao.urdf, "NaoH25V50"); joint limits from the
  NAOqi joint tables; maximum speeds and motor/reduction types from the NAOqi motor tables;
  FSR positions from the NAOqi FSR page. README.md says where each number came from and how
  the derived ones (damping, gains, armature, sole box, collision primitives) were obtained.

  Frames: every body frame sits on its joint and is aligned with the torso frame at the zero
  pose (x forward, y left, z up), as in the vendor's documentation.
-->
<mujoco model="nao">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <custom>
    <!-- Vendor maximum joint speeds [rad/s] (motor no-load speed / reduction ratio). -->
    <numeric name="vmax_HeadYaw" data="8.26797"/>
    <numeric name="vmax_HeadPitch" data="7.19407"/>
    <numeric name="vmax_LShoulderPitch" data="8.26797"/>
    <numeric name="vmax_LShoulderRoll" data="7.19407"/>
    <numeric name="vmax_LElbowYaw" data="8.26797"/>
    <numeric name="vmax_LElbowRoll" data="7.19407"/>
    <numeric name="vmax_LWristYaw" data="24.6229"/>
    <numeric name="vmax_LHand" data="8.33"/>
    <numeric name="vmax_LHipYawPitch" data="4.16174"/>
    <numeric name="vmax_LHipRoll" data="4.16174"/>
    <numeric name="vmax_LHipPitch" data="6.40239"/>
    <numeric name="vmax_LKneePitch" data="6.40239"/>
    <numeric name="vmax_LAnklePitch" data="6.40239"/>
    <numeric name="vmax_LAnkleRoll" data="4.16174"/>
    <numeric name="vmax_RHipYawPitch" data="4.16174"/>
    <numeric name="vmax_RHipRoll" data="4.16174"/>
    <numeric name="vmax_RHipPitch" data="6.40239"/>
    <numeric name="vmax_RKneePitch" data="6.40239"/>
    <numeric name="vmax_RAnklePitch" data="6.40239"/>
    <numeric name="vmax_RAnkleRoll" data="4.16174"/>
    <numeric name="vmax_RShoulderPitch" data="8.26797"/>
    <numeric name="vmax_RShoulderRoll" data="7.19407"/>
    <numeric name="vmax_RElbowYaw" data="8.26797"/>
    <numeric name="vmax_RElbowRoll" data="7.19407"/>
    <numeric name="vmax_RWristYaw" data="24.6229"/>
    <numeric name="vmax_RHand" data="8.33"/>
  </custom>

  <default>
    <default class="nao">
      <geom contype="0" conaffinity="0" group="1" density="0" friction="1 0.005 0.0001"/>
      <site group="4" rgba="1 0.5 0 0.6" size="0.004"/>
      <!-- Motor classes. kp = force limit / 0.05 rad; damping = force limit / vendor max speed;
           armature = rotor inertia x reduction ratio^2 (estimate). See README "Actuators". -->
      <default class="leg_a">  <!-- leg motor, reduction 201.3: HipYawPitch, HipRoll, AnkleRoll -->
        <joint damping="0.8045" armature="0.0044"/>
        <position kp="66.96" forcerange="-3.348 3.348"/>
      </default>
      <default class="leg_b">  <!-- leg motor, reduction 130.85: HipPitch, KneePitch, AnklePitch -->
        <joint damping="0.4722" armature="0.0019"/>
        <position kp="60.46" forcerange="-3.023 3.023"/>
      </default>
      <default class="arm_a">  <!-- arm motor, reduction 150.27: ShoulderPitch -->
        <joint damping="0.1607" armature="0.0008"/>
        <position kp="26.58" forcerange="-1.329 1.329"/>
      </default>
      <default class="arm_a_yaw">  <!-- arm motor, reduction 150.27: HeadYaw, ElbowYaw -->
        <joint damping="0.1871" armature="0.0008"/>
        <position kp="30.94" forcerange="-1.547 1.547"/>
      </default>
      <default class="arm_b_roll">  <!-- arm motor, reduction 173.22: ShoulderRoll -->
        <joint damping="0.2479" armature="0.00105"/>
        <position kp="35.67" forcerange="-1.7835 1.7835"/>
      </default>
      <default class="arm_b">  <!-- arm motor, reduction 173.22: HeadPitch, ElbowRoll -->
        <joint damping="0.2130" armature="0.00105"/>
        <position kp="30.64" forcerange="-1.532 1.532"/>
      </default>
      <default class="wrist">  <!-- arm motor, reduction 50.61: WristYaw -->
        <joint damping="0.01655" armature="0.00009"/>
        <position kp="8.15" forcerange="-0.4075 0.4075"/>
      </default>
      <default class="hand">  <!-- hand motor, reduction 36.24: Hand (0 closed .. 1 open) -->
        <joint damping="0.03505" armature="0.00005"/>
        <position kp="5.84" forcerange="-0.292 0.292"/>
      </default>
      <!-- Collision groups (bits): 1 floor, 2 trunk, 4 arms, 8 legs. Arms hit trunk and legs;
           legs hit each other; trunk-vs-legs and arm-vs-arm are off (they overlap at the hips
           or cannot meet). -->
      <default class="trunk">
        <geom contype="2" conaffinity="5" rgba="0.9 0.9 0.92 1"/>
      </default>
      <default class="arm">
        <geom contype="4" conaffinity="11" rgba="0.9 0.9 0.92 1"/>
      </default>
      <default class="leg">
        <geom contype="8" conaffinity="13" rgba="0.9 0.9 0.92 1"/>
      </default>
      <default class="sole">
        <geom type="box" contype="8" conaffinity="13" rgba="0.3 0.3 0.35 1"/>
      </default>
      <!-- FSR sites: box volumes around each FSR, one sole corner each, so a touch sensor on the
           site reads the normal force MuJoCo puts on that corner of the sole box. -->
      <default class="fsr">
        <site type="box" size="0.045 0.03 0.012" group="4" rgba="0.2 0.8 0.2 0.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="torso" pos="0 0 0.333" childclass="nao">
      <freejoint name="root"/>
      <inertial pos="-0.00413 0 0.04342" mass="1.04956"
                fullinertia="0.00308361 0.0028835 0.0015924 1.43116e-05 -3.30211e-05 -2.70793e-05"/>
      <geom name="torso" class="trunk" type="box" pos="0 0 0.035" size="0.05 0.055 0.08"/>
      <geom name="pelvis" class="trunk" type="box" pos="0 0 -0.06" size="0.04 0.045 0.02"/>
      <site name="torso" pos="0 0 0"/>
      <site name="imu" pos="-0.008 0.00606 0.027"/>

      <body name="Neck" pos="0 0 0.1265">
        <joint name="HeadYaw" class="arm_a_yaw" axis="0 0 1" range="-2.085668 2.085668"/>
        <inertial pos="-1e-05 0 -0.02742" mass="0.07842"
                  fullinertia="1.60324e-05 1.70394e-05 5.53372e-06 1.57e-09 3.16276e-09 -5.295e-08"/>
        <site name="neck" pos="0 0 0"/>
        <body name="Head">
          <joint name="HeadPitch" class="arm_b" axis="0 1 0" range="-0.671952 0.514872"/>
          <inertial pos="-0.00112 0 0.05258" mass="0.60533"
                    fullinertia="0.000957766 0.000816836 0.000984976 8.78814e-06 5.33702e-06 -2.99579e-05"/>
          <geom name="head" class="trunk" type="sphere" pos="0 0 0.05" size="0.065"/>
          <site name="head" pos="0 0 0.0526"/>
          <site name="gaze" pos="0.05871 0 0.06364"/>
        </body>
      </body>

      <!-- Left arm -->
      <body name="LShoulder" pos="0 0.098 0.1">
        <joint name="LShoulderPitch" class="arm_a" axis="0 1 0" range="-2.085668 2.085668"/>
        <inertial pos="-0.00165 -0.02663 0.00014" mass="0.09304"
                  fullinertia="1.83025e-05 1.39005e-05 2.01862e-05 2.06011e-06 1.88776e-09 -3.66592e-07"/>
        <site name="l_shoulder" pos="0 0 0"/>
        <body name="LBicep">
          <joint name="LShoulderRoll" class="arm_b_roll" axis="0 0 1" range="-0.314159 1.326450"/>
          <inertial pos="0.02455 0.00563 0.0033" mass="0.15777"
                    fullinertia="8.7181e-05 0.000274712 0.000241812 -2.53381e-05 -1.4213e-05 4.71439e-07"/>
          <geom name="l_bicep" class="arm" type="capsule" fromto="0.015 0 0 0.09 0.012 0" size="0.024"/>
          <body name="LElbow" pos="0.105 0.015 0">
            <joint name="LElbowYaw" class="arm_a_yaw" axis="1 0 0" range="-2.085668 2.085668"/>
            <inertial pos="-0.02744 0 -0.00014" mass="0.06483"
                      fullinertia="5.59588e-06 2.66179e-05 2.76294e-05 4.21e-09 2.92241e-07 -1.84e-09"/>
            <site name="l_elbow" pos="0 0 0"/>
            <body name="LForeArm">
              <joint name="LElbowRoll" class="arm_b" axis="0 0 1" range="-1.544616 -0.034907"/>
              <inertial pos="0.02556 0.00281 0.00076" mass="0.07761"
                        fullinertia="2.46746e-05 3.83837e-05 3.59708e-05 3.23152e-06 1.58221e-06 1.39194e-07"/>
              <geom name="l_forearm" class="arm" type="capsule" fromto="0.01 0 0 0.05 0 0" size="0.022"/>
              <body name="LWrist" pos="0.05595 0 0">
                <joint name="LWristYaw" class="wrist" axis="1 0 0" range="-1.823869 1.823869"/>
                <inertial pos="0.03434 -0.00088 0.00308" mass="0.18533"
                          fullinertia="6.86477e-05 0.000135756 0.000133228 1.15465e-07 -2.87254e-06 2.67539e-06"/>
                <geom name="l_hand" class="arm" type="capsule" fromto="0.015 0 0 0.07 0 -0.008" size="0.02"/>
                <site name="l_wrist" pos="0 0 0"/>
                <body name="LGripper" pos="0.05775 0 -0.01231">
                  <joint name="LHand" class="hand" axis="1 0 0" range="0 1"/>
                  <inertial pos="0 0 0" mass="2e-06" diaginertia="1.1e-09 1.1e-09 1.1e-09"/>
                  <site name="l_hand" pos="0 0 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Right arm -->
      <body name="RShoulder" pos="0 -0.098 0.1">
        <joint name="RShoulderPitch" class="arm_a" axis="0 1 0" range="-2.085668 2.085668"/>
        <inertial pos="-0.00165 0.02663 0.00014" mass="0.09304"
                  fullinertia="1.83025e-05 1.39005e-05 2.01862e-05 -2.06011e-06 1.88776e-09 3.66592e-07"/>
        <site name="r_shoulder" pos="0 0 0"/>
        <body name="RBicep">
          <joint name="RShoulderRoll" class="arm_b_roll" axis="0 0 1" range="-1.326450 0.314159"/>
          <inertial pos="0.02455 -0.00563 0.0033" mass="0.15777"
                    fullinertia="0.000103401 0.00027077 0.000254529 5.48849e-05 -1.32643e-05 9.16707e-06"/>
          <geom name="r_bicep" class="arm" type="capsule" fromto="0.015 0 0 0.09 -0.012 0" size="0.024"/>
          <body name="RElbow" pos="0.105 -0.015 0">
            <joint name="RElbowYaw" class="arm_a_yaw" axis="1 0 0" range="-2.085668 2.085668"/>
            <inertial pos="-0.02744 0 -0.00014" mass="0.06483"
                      fullinertia="5.59588e-06 2.66179e-05 2.76294e-05 4.21e-09 2.92241e-07 -1.84e-09"/>
            <site name="r_elbow" pos="0 0 0"/>
            <body name="RForeArm">
              <joint name="RElbowRoll" class="arm_b" axis="0 0 1" range="0.034907 1.544616"/>
              <inertial pos="0.02556 -0.00281 0.00076" mass="0.07761"
                        fullinertia="2.47331e-05 3.84719e-05 3.59319e-05 -3.2418e-06 9.06451e-07 -1.38804e-07"/>
              <geom name="r_forearm" class="arm" type="capsule" fromto="0.01 0 0 0.05 0 0" size="0.022"/>
              <body name="RWrist" pos="0.05595 0 0">
                <joint name="RWristYaw" class="wrist" axis="1 0 0" range="-1.823869 1.823869"/>
                <inertial pos="0.03434 0.00088 0.00308" mass="0.18533"
                          fullinertia="6.86477e-05 0.000135756 0.000133228 1.13165e-05 -2.87254e-06 3.68003e-06"/>
                <geom name="r_hand" class="arm" type="capsule" fromto="0.015 0 0 0.07 0 -0.008" size="0.02"/>
                <site name="r_wrist" pos="0 0 0"/>
                <body name="RGripper" pos="0.05775 0 -0.01231">
                  <joint name="RHand" class="hand" axis="1 0 0" range="0 1"/>
                  <inertial pos="0 0 0" mass="2e-06" diaginertia="1.1e-09 1.1e-09 1.1e-09"/>
                  <site name="r_hand" pos="0 0 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Left leg -->
      <body name="LPelvis" pos="0 0.05 -0.085">
        <joint name="LHipYawPitch" class="leg_a" axis="0 0.707107 -0.707107" range="-1.145285 0.740718"/>
        <inertial pos="-0.00781 -0.01114 0.02661" mass="0.06981"
                  fullinertia="2.3407e-05 4.76355e-05 4.97021e-05 1.07922e-06 -1.76003e-06 2.76058e-06"/>
        <site name="l_hip" pos="0 0 0"/>
        <body name="LHip">
          <joint name="LHipRoll" class="leg_a" axis="1 0 0" range="-0.379435 0.790460"/>
          <inertial pos="-0.01549 0.00029 -0.00515" mass="0.14053"
                    fullinertia="2.38445e-05 6.08246e-05 5.43691e-05 -6.53605e-07 7.12893e-06 -2.14072e-07"/>
          <body name="LThigh">
            <joint name="LHipPitch" class="leg_b" axis="0 1 0" range="-1.535890 0.483980"/>
            <inertial pos="0.00138 0.00221 -0.05373" mass="0.38968"
                      fullinertia="0.000509844 0.000465358 0.000301098 2.11296e-06 5.64129e-05 -7.91029e-06"/>
            <geom name="l_thigh" class="leg" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.032"/>
            <body name="LTibia" pos="0 0 -0.1">
              <joint name="LKneePitch" class="leg_b" axis="0 1 0" range="-0.092328 2.112547"/>
              <inertial pos="0.00453 0.00225 -0.04936" mass="0.30142"
                        fullinertia="0.000446171 0.000388084 0.000185516 3.70584e-06 -3.09008e-05 6.01953e-06"/>
              <geom name="l_tibia" class="leg" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.03"/>
              <site name="l_knee" pos="0 0 0"/>
              <body name="LAnklePitch" pos="0 0 -0.1029">
                <joint name="LAnklePitch" class="leg_b" axis="0 1 0" range="-1.189442 0.922581"/>
                <inertial pos="0.00045 0.00029 0.00685" mass="0.13416"
                          fullinertia="3.22034e-05 6.7943e-05 5.48269e-05 -8.83212e-09 4.27549e-06 2.84849e-07"/>
                <site name="l_ankle" pos="0 0 0"/>
                <body name="LFoot">
                  <joint name="LAnkleRoll" class="leg_a" axis="1 0 0" range="-0.397761 0.768992"/>
                  <inertial pos="0.02542 0.0033 -0.03239" mass="0.17184"
                            fullinertia="8.72911e-05 0.000353024 0.000412846 8.71925e-06 -2.10563e-06 3.73459e-07"/>
                  <!-- sole: 160 x 88 mm, bottom face on the vendor sole plane 45.11 mm below the ankle -->
                  <geom name="l_sole" class="sole" pos="0.025 0.0035 -0.03261" size="0.08 0.044 0.0125"/>
                  <site name="l_foot" pos="0 0 -0.04511"/>
                  <site name="LFsrFL" class="fsr" pos="0.07025 0.0299 -0.04511"/>
                  <site name="LFsrFR" class="fsr" pos="0.07025 -0.0231 -0.04511"/>
                  <site name="LFsrRL" class="fsr" pos="-0.03025 0.0299 -0.04511"/>
                  <site name="LFsrRR" class="fsr" pos="-0.02965 -0.0191 -0.04511"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Right leg -->
      <body name="RPelvis" pos="0 -0.05 -0.085">
        <joint name="RHipYawPitch" class="leg_a" axis="0 0.707107 0.707107" range="-1.145285 0.740718"/>
        <inertial pos="-0.00781 0.01114 0.02661" mass="0.06981"
                  fullinertia="3.18766e-05 5.18361e-05 5.39657e-05 -1.07152e-06 -1.77295e-06 -7.00664e-06"/>
        <site name="r_hip" pos="0 0 0"/>
        <body name="RHip">
          <joint name="RHipRoll" class="leg_a" axis="1 0 0" range="-0.790460 0.379435"/>
          <inertial pos="-0.01549 -0.00029 -0.00515" mass="0.14053"
                    fullinertia="2.38475e-05 6.0824e-05 5.43727e-05 6.12085e-07 7.10235e-06 2.12392e-07"/>
          <body name="RThigh">
            <joint name="RHipPitch" class="leg_b" axis="0 1 0" range="-1.535890 0.483980"/>
            <inertial pos="0.00138 -0.00221 -0.05373" mass="0.38968"
                      fullinertia="0.000510607 0.0004665 0.000301333 -2.02799e-06 5.69893e-05 7.09563e-06"/>
            <geom name="r_thigh" class="leg" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.032"/>
            <body name="RTibia" pos="0 0 -0.1">
              <joint name="RKneePitch" class="leg_b" axis="0 1 0" range="-0.102974 2.120051"/>
              <inertial pos="0.00453 -0.00225 -0.04936" mass="0.30142"
                        fullinertia="0.000446921 0.000387711 0.000183741 -3.96872e-06 -3.94009e-05 -5.00034e-06"/>
              <geom name="r_tibia" class="leg" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.03"/>
              <site name="r_knee" pos="0 0 0"/>
              <body name="RAnklePitch" pos="0 0 -0.1029">
                <joint name="RAnklePitch" class="leg_b" axis="0 1 0" range="-1.186300 0.932006"/>
                <inertial pos="0.00045 -0.00029 0.00685" mass="0.13416"
                          fullinertia="3.22017e-05 6.79885e-05 5.48747e-05 4.68321e-08 4.28821e-06 -2.71089e-07"/>
                <site name="r_ankle" pos="0 0 0"/>
                <body name="RFoot">
                  <joint name="RAnkleRoll" class="leg_a" axis="1 0 0" range="-0.768992 0.397935"/>
                  <inertial pos="0.02542 -0.0033 -0.03239" mass="0.17184"
                            fullinertia="8.71513e-05 0.000352156 0.000412125 -8.53992e-06 -2.35184e-06 -4.81708e-07"/>
                  <geom name="r_sole" class="sole" pos="0.025 -0.0035 -0.03261" size="0.08 0.044 0.0125"/>
                  <site name="r_foot" pos="0 0 -0.04511"/>
                  <site name="RFsrFL" class="fsr" pos="0.07025 0.0231 -0.04511"/>
                  <site name="RFsrFR" class="fsr" pos="0.07025 -0.0299 -0.04511"/>
                  <site name="RFsrRL" class="fsr" pos="-0.03025 0.0191 -0.04511"/>
                  <site name="RFsrRR" class="fsr" pos="-0.02965 -0.0299 -0.04511"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- Grandparent pairs that touch only through the ankle joint housing. -->
    <exclude body1="LTibia" body2="LFoot"/>
    <exclude body1="RTibia" body2="RFoot"/>
  </contact>

  <equality>
    <!-- One motor drives both HipYawPitch joints on the real robot: RHipYawPitch = LHipYawPitch. -->
    <joint name="HipYawPitch_coupling" joint1="RHipYawPitch" joint2="LHipYawPitch" polycoef="0 1 0 0 0"
           solref="0.004 1" solimp="0.99 0.999 0.001"/>
  </equality>

  <actuator>
    <!-- Position servos in NAOqi "Body" order; RHipYawPitch has none (driven by the coupling). -->
    <position name="HeadYaw" class="arm_a_yaw" joint="HeadYaw" inheritrange="1"/>
    <position name="HeadPitch" class="arm_b" joint="HeadPitch" inheritrange="1"/>
    <position name="LShoulderPitch" class="arm_a" joint="LShoulderPitch" inheritrange="1"/>
    <position name="LShoulderRoll" class="arm_b_roll" joint="LShoulderRoll" inheritrange="1"/>
    <position name="LElbowYaw" class="arm_a_yaw" joint="LElbowYaw" inheritrange="1"/>
    <position name="LElbowRoll" class="arm_b" joint="LElbowRoll" inheritrange="1"/>
    <position name="LWristYaw" class="wrist" joint="LWristYaw" inheritrange="1"/>
    <position name="LHand" class="hand" joint="LHand" inheritrange="1"/>
    <position name="LHipYawPitch" class="leg_a" joint="LHipYawPitch" inheritrange="1"/>
    <position name="LHipRoll" class="leg_a" joint="LHipRoll" inheritrange="1"/>
    <position name="LHipPitch" class="leg_b" joint="LHipPitch" inheritrange="1"/>
    <position name="LKneePitch" class="leg_b" joint="LKneePitch" inheritrange="1"/>
    <position name="LAnklePitch" class="leg_b" joint="LAnklePitch" inheritrange="1"/>
    <position name="LAnkleRoll" class="leg_a" joint="LAnkleRoll" inheritrange="1"/>
    <position name="RHipRoll" class="leg_a" joint="RHipRoll" inheritrange="1"/>
    <position name="RHipPitch" class="leg_b" joint="RHipPitch" inheritrange="1"/>
    <position name="RKneePitch" class="leg_b" joint="RKneePitch" inheritrange="1"/>
    <position name="RAnklePitch" class="leg_b" joint="RAnklePitch" inheritrange="1"/>
    <position name="RAnkleRoll" class="leg_a" joint="RAnkleRoll" inheritrange="1"/>
    <position name="RShoulderPitch" class="arm_a" joint="RShoulderPitch" inheritrange="1"/>
    <position name="RShoulderRoll" class="arm_b_roll" joint="RShoulderRoll" inheritrange="1"/>
    <position name="RElbowYaw" class="arm_a_yaw" joint="RElbowYaw" inheritrange="1"/>
    <position name="RElbowRoll" class="arm_b" joint="RElbowRoll" inheritrange="1"/>
    <position name="RWristYaw" class="wrist" joint="RWristYaw" inheritrange="1"/>
    <position name="RHand" class="hand" joint="RHand" inheritrange="1"/>
  </actuator>

  <sensor>
    <framequat name="torso_quat" objtype="site" objname="imu"/>
    <gyro name="torso_gyro" site="imu"/>
    <accelerometer name="torso_accel" site="imu"/>
    <touch name="LFsrFL" site="LFsrFL"/>
    <touch name="LFsrFR" site="LFsrFR"/>
    <touch name="LFsrRL" site="LFsrRL"/>
    <touch name="LFsrRR" site="LFsrRR"/>
    <touch name="RFsrFL" site="RFsrFL"/>
    <touch name="RFsrFR" site="RFsrFR"/>
    <touch name="RFsrRL" site="RFsrRL"/>
    <touch name="RFsrRR" site="RFsrRR"/>
  </sensor>
</mujoco>
