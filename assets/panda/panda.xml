<!-- Franka Emika Panda holding a spoon. Derived from the kitchen_franka/franka_assets model of the
     gymnasium-robotics package (chain.xml, assets.xml, actuator.xml); what was changed and why:
     README.md. Licence: LICENSE. -->
<mujoco model="panda">
  <compiler angle="radian" meshdir="assets" inertiafromgeom="auto" inertiagrouprange="3 5" autolimits="true"/>
  <option timestep="0.002" integrator="Euler"/>

  <asset>
    <mesh name="link0_col" file="collision/link0.stl"/>
    <mesh name="link1_col" file="collision/link1.stl"/>
    <mesh name="link2_col" file="collision/link2.stl"/>
    <mesh name="link3_col" file="collision/link3.stl"/>
    <mesh name="link4_col" file="collision/link4.stl"/>
    <mesh name="link5_col" file="collision/link5.stl"/>
    <mesh name="link6_col" file="collision/link6.stl"/>
    <mesh name="link7_col" file="collision/link7.stl"/>
    <mesh name="hand_col" file="collision/hand.stl"/>
    <mesh name="finger_col" file="collision/finger.stl" scale="1.75 1.0 1.75"/>
    <mesh name="link0_viz" file="visual/link0.stl"/>
    <mesh name="link1_viz" file="visual/link1.stl"/>
    <mesh name="link2_viz" file="visual/link2.stl"/>
    <mesh name="link3_viz" file="visual/link3.stl"/>
    <mesh name="link4_viz" file="visual/link4.stl"/>
    <mesh name="link5_viz" file="visual/link5.stl"/>
    <mesh name="link6_viz" file="visual/link6.stl"/>
    <mesh name="link7_viz" file="visual/link7.stl"/>
    <mesh name="hand_viz" file="visual/hand.stl"/>
  </asset>

  <default>
    <default class="panda">
      <joint pos="0 0 0" axis="0 0 1"/>
      <position forcelimited="true" ctrllimited="true"/>
      <default class="panda_viz">
        <geom contype="0" conaffinity="0" group="1" type="mesh" rgba=".95 .99 .92 1" mass="0"/>
      </default>
      <default class="panda_col">
        <geom contype="0" conaffinity="0" group="3" type="mesh" rgba=".5 .6 .7 1"/>
      </default>
      <default class="panda_arm">
        <joint damping="1" armature="0.1"/>
      </default>
      <default class="panda_finger">
        <joint damping="100" armature="5"/>
        <geom contype="0" conaffinity="0" group="3" rgba="0.5 0.6 0.7 .4"/>
      </default>
      <default class="spoon">
        <geom contype="0" conaffinity="0" group="1" rgba="0.85 0.85 0.9 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <geom name="link0_viz" class="panda_viz" mesh="link0_viz"/>
      <geom name="link0_col" class="panda_col" mesh="link0_col" mass="2.91242"/>
      <body name="link1" pos="0 0 0.333">
        <joint name="joint1" range="-2.8973 2.8973" class="panda_arm"/>
        <geom name="link1_viz" class="panda_viz" mesh="link1_viz"/>
        <geom name="link1_col" class="panda_col" mesh="link1_col" mass="2.7063"/>
        <body name="link2" quat="0.707107 -0.707107 0 0">
          <joint name="joint2" range="-1.7628 1.7628" class="panda_arm"/>
          <geom name="link2_viz" class="panda_viz" mesh="link2_viz"/>
          <geom name="link2_col" class="panda_col" mesh="link2_col" mass="2.73046"/>
          <body name="link3" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <joint name="joint3" range="-2.8973 2.8973" class="panda_arm"/>
            <geom name="link3_viz" class="panda_viz" mesh="link3_viz"/>
            <geom name="link3_col" class="panda_col" mesh="link3_col" mass="2.04104"/>
            <body name="link4" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <joint name="joint4" range="-3.0718 -0.4" class="panda_arm"/>
              <geom name="link4_viz" class="panda_viz" mesh="link4_viz"/>
              <geom name="link4_col" class="panda_col" mesh="link4_col" mass="2.08129"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0">
                <joint name="joint5" range="-2.8973 2.8973" class="panda_arm"/>
                <geom name="link5_viz" class="panda_viz" mesh="link5_viz"/>
                <geom name="link5_col" class="panda_col" mesh="link5_col" mass="3.00049"/>
                <body name="link6" euler="1.57 0 1.57">
                  <joint name="joint6" range="-1.6573 2.1127" class="panda_arm"/>
                  <geom name="link6_viz" class="panda_viz" mesh="link6_viz"/>
                  <geom name="link6_col" class="panda_col" mesh="link6_col" mass="1.3235"/>
                  <body name="link7" pos="0.088 0 0" euler="1.57 0 0.7854">
                    <joint name="joint7" range="-2.8973 2.8973" class="panda_arm"/>
                    <geom name="link7_viz" class="panda_viz" mesh="link7_viz"/>
                    <geom name="link7_col" class="panda_col" mesh="link7_col" mass="0.2"/>
                    <geom name="hand_viz" pos="0 0 0.107" quat="0.92388 0 0 -0.382683" class="panda_viz" mesh="hand_viz"/>
                    <geom name="hand_col" pos="0 0 0.107" quat="0.92388 0 0 -0.382683" class="panda_col" mesh="hand_col" mass="0.81909"/>
                    <geom name="spoon_handle" class="spoon" type="capsule" fromto="0 0 0.18 0 0 0.29" size="0.006"/>
                    <geom name="spoon_bowl" class="spoon" type="ellipsoid" pos="0 0 0.30" size="0.018 0.012 0.022"/>
                    <site name="grasp" pos="0 0 0.21" size="0.01" euler="0 0 -0.785398"/>
                    <site name="ee" pos="0 0 0.31" size="0.008" rgba="1 0.2 0.2 1"/>
                    <body name="left_finger" pos="0 0 0.1654" quat="0.92388 0 0 -0.382683" childclass="panda_finger">
                      <inertial pos="-1.57863e-05 0.0118731 0.0434103" quat="0.705868 0.0310348 -0.0314925 0.706962" mass="0.0927059" diaginertia="6.57134e-05 6.09611e-05 1.09932e-05"/>
                      <joint name="finger_joint1" axis="0 1 0" type="slide" range="0 0.04"/>
                      <geom name="left_finger_viz" class="panda_viz" mesh="finger_col"/>
                    </body>
                    <body name="right_finger" pos="0 0 0.1654" quat="0.92388 0 0 -0.382683" childclass="panda_finger">
                      <inertial pos="1.57863e-05 -0.0118731 0.0434103" quat="0.705868 -0.0310348 0.0314925 0.706962" mass="0.0927059" diaginertia="6.57134e-05 6.09611e-05 1.09932e-05"/>
                      <joint name="finger_joint2" axis="0 -1 0" type="slide" range="0 0.04"/>
                      <geom name="right_finger_viz" class="panda_viz" quat="0 0 0 1" mesh="finger_col"/>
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

  <actuator>
    <position name="actuator1" joint="joint1" class="panda" kp="870" forcerange="-87 87" ctrlrange="-2.9671 2.9671"/>
    <position name="actuator2" joint="joint2" class="panda" kp="870" forcerange="-87 87" ctrlrange="-1.8326 1.8326"/>
    <position name="actuator3" joint="joint3" class="panda" kp="870" forcerange="-87 87" ctrlrange="-2.9671 2.9671"/>
    <position name="actuator4" joint="joint4" class="panda" kp="870" forcerange="-87 87" ctrlrange="-3.1416 0.0"/>
    <position name="actuator5" joint="joint5" class="panda" kp="120" forcerange="-12 12" ctrlrange="-2.9671 2.9671"/>
    <position name="actuator6" joint="joint6" class="panda" kp="120" forcerange="-12 12" ctrlrange="-3.7525 2.1817"/>
    <position name="actuator7" joint="joint7" class="panda" kp="120" forcerange="-12 12" ctrlrange="-2.9671 2.9671"/>
    <position name="finger_actuator1" joint="finger_joint1" class="panda" kp="500" forcerange="-70 70" ctrlrange="0 0.04"/>
    <position name="finger_actuator2" joint="finger_joint2" class="panda" kp="500" forcerange="-70 70" ctrlrange="0 0.04"/>
  </actuator>
</mujoco>
