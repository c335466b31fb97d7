<mujoco model="jaco2 j2n6s300">
  <!-- Kinova Jaco2 6-DOF curved wrist (j2n6s300) with the 3-finger hand, built from Kinova's
       DH parameters; joint angles in Kinova's classic convention. Derivation: README.md. -->
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <!-- Kinova's joint speed limits [rad/s]: 36 deg/s for joints 1-3, 48 deg/s for joints 4-6. -->
    <numeric name="jaco2_velocity_limits" data="0.628319 0.628319 0.628319 0.837758 0.837758 0.837758"/>
    <!-- Home pose [rad], Kinova classic convention (see README, "Home pose"). -->
    <numeric name="jaco2_home" data="4.799655 2.923426 1.003564 4.188790 1.439897 1.308997"/>
  </custom>

  <default>
    <default class="jaco2">
      <joint type="hinge" damping="0.5" armature="0.1" frictionloss="0.1"/>
      <geom contype="1" conaffinity="1" condim="3" group="2" material="jaco2_carbon"/>
      <site group="4" size="0.008" rgba="1 0.2 0.2 0.6"/>
      <default class="large">
        <joint armature="0.5" damping="1"/>
        <position kp="100" dampratio="1" forcerange="-30.5 30.5"/>
      </default>
      <default class="small">
        <position kp="20" dampratio="1" forcerange="-6.8 6.8"/>
      </default>
      <default class="link">
        <geom type="capsule"/>
      </default>
      <!-- actuator rings: visual only (the link capsules carry the collisions) -->
      <default class="ring_large">
        <geom type="cylinder" size="0.045 0.011" material="jaco2_ring" contype="0" conaffinity="0" group="1"/>
      </default>
      <default class="ring_small">
        <geom type="cylinder" size="0.036 0.009" material="jaco2_ring" contype="0" conaffinity="0" group="1"/>
      </default>
      <default class="finger">
        <joint range="0 1.51" damping="0.05" armature="0.001" frictionloss="0.01"/>
        <geom type="capsule" size="0.009" material="jaco2_ring" condim="4"/>
        <position kp="2" dampratio="1" ctrlrange="0 1.51" forcerange="-2 2"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="jaco2_carbon" rgba="0.12 0.12 0.14 1"/>
    <material name="jaco2_ring" rgba="0.7 0.7 0.72 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="jaco2">
      <inertial pos="0 0 0.1255" mass="0.46784" diaginertia="0.00106433 0.00106433 0.000374272"/>
      <geom name="base" class="link" type="cylinder" size="0.04 0.078375" pos="0 0 0.078375"/>
      <site name="base_top" pos="0 0 0.15675"/>
      <body name="shoulder" pos="0 0 0" quat="1 0 0 0">
        <inertial pos="0 -0.002 0.21725" quat="0 0 1 0" mass="0.7477" diaginertia="0.00170101 0.00170101 0.00059816"/>
        <joint name="joint_1" class="large" pos="0 0 0.15675" axis="0 0 -1"/>
        <geom name="ring_1" class="ring_large" pos="0 0 0.15675"/>
        <geom name="link_1" class="link" size="0.04" fromto="0 0 0.15675 0 0.0016 0.2755"/>
        <site name="shoulder_yaw" pos="0 0 0.15675"/>
        <body name="arm" pos="0 0 0.2755" quat="0.5 0.5 0.5 -0.5">
          <inertial pos="0.2065 0 -0.0116" quat="0.707107 0 0 0.707107" mass="0.99" diaginertia="0.0135959 0.000792 0.0135959"/>
          <joint name="joint_2" class="large" pos="0 0 -0.0016" axis="0 0 1" range="0.820305 5.462881" limited="true"/>
          <geom name="ring_2" class="ring_large" pos="0 0 -0.0016"/>
          <geom name="link_2" class="link" size="0.035" fromto="0 0 -0.0016 0.41 0 -0.0016"/>
          <site name="shoulder" pos="0 0 -0.0016"/>
          <body name="forearm" pos="0.41 0 0" quat="0 0.707107 -0.707107 0">
            <inertial pos="0 0.081 -0.007" quat="1 0 0 0" mass="0.6763" diaginertia="0.00240649 0.000304335 0.00240649"/>
            <joint name="joint_3" class="large" pos="0 0 0.0016" axis="0 0 1" range="0.331613 5.951573" limited="true"/>
            <geom name="ring_3" class="ring_large" pos="0 0 0.0016"/>
            <geom name="link_3" class="link" size="0.03" fromto="0 0 0.0016 0 0.2073 -0.0098"/>
            <site name="elbow" pos="0 0 0.0016"/>
            <body name="wrist_1" pos="0 0 -0.0098" quat="0.707107 0.707107 0 0">
              <inertial pos="0 0.037 -0.2715" quat="0 0 0 1" mass="0.1785" diaginertia="9.37121e-05 9.37121e-05 8.0325e-05"/>
              <joint name="joint_4" class="small" pos="0 0 -0.2073" axis="0 0 1"/>
              <geom name="ring_4" class="ring_small" pos="0 0 -0.2073"/>
              <geom name="link_4" class="link" size="0.028" fromto="0 0 -0.2073 0 0.03705 -0.271472"/>
              <site name="wrist_1" pos="0 0 -0.2073"/>
              <body name="wrist_2" pos="0 0 -0.250082" quat="0 0 0.5 -0.866025">
                <inertial pos="-1.67421e-05 0.0370077 -0.106948" quat="0 0 0 1" mass="0.1785" diaginertia="9.37121e-05 9.37121e-05 8.0325e-05"/>
                <joint name="joint_5" class="small" pos="0 0 -0.0427817" axis="0 0 1"/>
                <geom name="ring_5" class="ring_small" pos="0 0 -0.0427817"/>
                <geom name="link_5" class="link" size="0.028" fromto="0 0 -0.0427817 0 0.03705 -0.106954"/>
                <site name="wrist_2" pos="0 0 -0.0427817"/>
                <body name="hand" pos="0 0 -0.0855633" quat="0.612372 0.353553 -0.353553 0.612372">
                  <inertial pos="-0.00399084 -3.80595e-05 -0.102432" quat="0.707107 -1.15168e-07 -3.53919e-07 -0.707107" mass="0.727" diaginertia="0.000442257 0.000442257 0.0005816"/>
                  <joint name="joint_6" class="small" pos="0 0 -0.0427817" axis="0 0 1"/>
                  <geom name="ring_6" class="ring_small" pos="0 0 -0.0427817"/>
                  <site name="wrist_3" pos="0 0 -0.0427817"/>
                  <geom name="palm" class="link" type="cylinder" size="0.04 0.04" pos="0 0 -0.0877817"/>
                  <site name="end_effector" pos="0 0 -0.202782" quat="0 1 0 0"/>
                  <body name="finger_1" pos="0.0312982 -0.0028281 -0.157408" quat="0.614599 -0.721088 0.172117 0.269585">
                    <inertial pos="0.022 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                    <joint name="finger_1" class="finger"/>
                    <geom name="finger_1_proximal" class="finger" fromto="0 0 0 0.044 -0.003 0"/>
                    <body name="finger_tip_1" pos="0.044 -0.003 0">
                      <inertial pos="0.02 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                      <geom name="finger_1_distal" class="finger" size="0.008" fromto="0 0 0 0.04 -0.005 0"/>
                    </body>
                  </body>
                  <body name="finger_2" pos="-0.0270318 0.0222219 -0.157558" quat="-0.16279 -0.286366 -0.646525 0.688114">
                    <inertial pos="0.022 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                    <joint name="finger_2" class="finger"/>
                    <geom name="finger_2_proximal" class="finger" fromto="0 0 0 0.044 -0.003 0"/>
                    <body name="finger_tip_2" pos="0.044 -0.003 0">
                      <inertial pos="0.02 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                      <geom name="finger_2_distal" class="finger" size="0.008" fromto="0 0 0 0.04 -0.005 0"/>
                    </body>
                  </body>
                  <body name="finger_3" pos="-0.0270318 -0.0222981 -0.157558" quat="0.286366 0.162789 0.688113 -0.646525">
                    <inertial pos="0.022 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                    <joint name="finger_3" class="finger"/>
                    <geom name="finger_3_proximal" class="finger" fromto="0 0 0 0.044 -0.003 0"/>
                    <body name="finger_tip_3" pos="0.044 -0.003 0">
                      <inertial pos="0.02 0 0" mass="0.01" diaginertia="8e-08 2.12332e-06 2.12332e-06"/>
                      <geom name="finger_3_distal" class="finger" size="0.008" fromto="0 0 0 0.04 -0.005 0"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- the wrist links and the hand overlap around the joint-5 and joint-6 rings by construction -->
    <!-- the base is welded to the world, so MuJoCo does not filter it against its child -->
    <exclude body1="base" body2="shoulder"/>
    <exclude body1="wrist_1" body2="hand"/>
    <exclude body1="forearm" body2="wrist_2"/>
  </contact>

  <actuator>
    <position name="joint_1" joint="joint_1" class="large" ctrlrange="-6.283185 6.283185"/>
    <position name="joint_2" joint="joint_2" class="large" ctrlrange="0.820305 5.462881"/>
    <position name="joint_3" joint="joint_3" class="large" ctrlrange="0.331613 5.951573"/>
    <position name="joint_4" joint="joint_4" class="small" ctrlrange="-6.283185 6.283185"/>
    <position name="joint_5" joint="joint_5" class="small" ctrlrange="-6.283185 6.283185"/>
    <position name="joint_6" joint="joint_6" class="small" ctrlrange="-6.283185 6.283185"/>
    <position name="finger_1" joint="finger_1" class="finger"/>
    <position name="finger_2" joint="finger_2" class="finger"/>
    <position name="finger_3" joint="finger_3" class="finger"/>
  </actuator>
</mujoco>
