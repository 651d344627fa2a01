<!-- Barrett WAM 7-DoF with a spoon tool, primitive geoms. Provenance of every figure: README.md. -->
<mujoco model="wam7">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler"/>

  <default>
    <default class="wam">
      <joint axis="0 0 1" limited="true"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.75 0.75 0.78 1"/>
      <motor ctrllimited="true"/>
      <default class="housing">
        <geom rgba="0.25 0.25 0.28 1"/>
      </default>
      <default class="tool">
        <geom rgba="0.85 0.85 0.9 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="wam">
      <geom name="base_pedestal" class="housing" type="cylinder" pos="0 0 0.1" size="0.12 0.1"/>
      <geom name="base_column" class="housing" type="cylinder" pos="0 0 0.26" size="0.08 0.06"/>
      <body name="link1" pos="0 0 0.346">
        <inertial pos="-0.00443 -0.00066 -0.12189" mass="10.7677"
                  fullinertia="0.13488 0.090463 0.11328 -1.25e-4 2.13e-3 -6.86e-4"/>
        <joint name="j1" range="-2.6 2.6" damping="2.0" armature="0.205"/>
        <geom name="link1_shoulder" class="housing" type="cylinder" pos="0 0 -0.06" size="0.1 0.06"/>
        <body name="link2" quat="0.70710678 -0.70710678 0 0">
          <inertial pos="-0.00237 -0.01542 0.03106" mass="3.8749"
                    fullinertia="0.021410 0.015589 0.013779 -2.46e-5 2.72e-4 1.82e-3"/>
          <joint name="j2" range="-1.985 1.985" damping="2.0" armature="0.0944"/>
          <geom name="link2_pitch" type="capsule" fromto="0 0 -0.08 0 0 0.08" size="0.07"/>
          <body name="link3" quat="0.70710678 0.70710678 0 0">
            <inertial pos="0.00674 0.00003 0.34249" mass="1.8023"
                      fullinertia="0.059111 0.059270 0.0032455 7.4e-6 2.50e-3 1.77e-5"/>
            <joint name="j3" range="-2.8 2.8" damping="2.0" armature="0.074"/>
            <geom name="link3_upper_arm" type="capsule" fromto="0 0 0.1 0 0 0.5" size="0.045"/>
            <body name="link4" pos="0.045 0 0.55" quat="0.70710678 -0.70710678 0 0">
              <inertial pos="-0.03947 -0.11928 0.00007" mass="2.17266"
                        fullinertia="0.010675 0.0028204 0.010587 1.36e-3 4.5e-5 1.10e-4"/>
              <joint name="j4" range="-0.9 3.14159265" damping="1.5" armature="0.030"/>
              <geom name="link4_elbow" class="housing" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.05"/>
              <geom name="link4_forearm" type="capsule" fromto="-0.045 -0.05 0 -0.045 -0.25 0" size="0.04"/>
              <body name="link5" pos="-0.045 0 0" quat="0.70710678 0.70710678 0 0">
                <inertial pos="0.00005 0.00148 0.27114" mass="0.35656"
                          fullinertia="3.711e-4 3.821e-4 1.943e-4 0 0 1.61e-5"/>
                <joint name="j5" range="-4.55 1.25" damping="1.1" armature="1.32e-3"/>
                <body name="link6" pos="0 0 0.3" quat="0.70710678 -0.70710678 0 0">
                  <inertial pos="-0.00006 -0.02419 -0.01686" mass="0.40916"
                            fullinertia="5.489e-4 4.513e-4 2.385e-4 0 0 4.43e-5"/>
                  <joint name="j6" range="-1.5707 1.5707" damping="1.1" armature="1.32e-3"/>
                  <geom name="link6_wrist" class="housing" type="capsule" fromto="0 0 -0.04 0 0 0.04" size="0.04"/>
                  <body name="link7" quat="0.70710678 0.70710678 0 0">
                    <inertial pos="0.00015 -0.00335 0.06083" mass="0.07548"
                              fullinertia="3.91e-5 7.61e-5 3.88e-5 0 -1.9e-7 0"/>
                    <joint name="j7" range="-3.0 3.0" damping="1.1" armature="3.0e-4"/>
                    <geom name="link7_palm" class="housing" type="cylinder" pos="0 0 0.045" size="0.035 0.015"/>
                    <geom name="spoon_handle" class="tool" type="capsule" fromto="0 0 0.06 0 0 0.16" size="0.006"/>
                    <geom name="spoon_bowl" class="tool" type="ellipsoid" pos="0 0 0.17" size="0.018 0.012 0.022"/>
                    <site name="flange" pos="0 0 0.06" size="0.01"/>
                    <site name="ee" pos="0 0 0.18" size="0.008" rgba="1 0.2 0.2 1"/>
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
    <motor name="j1_motor" class="wam" joint="j1" ctrlrange="-60 60"/>
    <motor name="j2_motor" class="wam" joint="j2" ctrlrange="-60 60"/>
    <motor name="j3_motor" class="wam" joint="j3" ctrlrange="-45 45"/>
    <motor name="j4_motor" class="wam" joint="j4" ctrlrange="-30 30"/>
    <motor name="j5_motor" class="wam" joint="j5" ctrlrange="-6 6"/>
    <motor name="j6_motor" class="wam" joint="j6" ctrlrange="-6 6"/>
    <motor name="j7_motor" class="wam" joint="j7" ctrlrange="-6 6"/>
  </actuator>
</mujoco>
