<!--
  Panda-like 7-DoF arm with a flat contact plate (torch-it2pf).

  Kinematics: the published Franka Emika Panda modified (Craig) DH table
    joint  a_{i-1}   d_i     alpha_{i-1}
      1    0         0.333   0
      2    0         0       -pi/2
      3    0         0.316   +pi/2
      4    0.0825    0       +pi/2
      5   -0.0825    0.384   -pi/2
      6    0         0       +pi/2
      7    0.088     0       +pi/2
    flange d = 0.107.
  Each body frame i is TransX(a) RotX(alpha) TransZ(d) relative to body i-1, so body pos is
  (a, -d sin(alpha), d cos(alpha)) and quat is RotX(alpha); every hinge turns about its local z.
  Joint limits are the published Panda limits. Geometry is capsules only, visual (no collisions);
  the 12 x 12 x 1 cm contact plate is the only colliding geom. Site "ee" is the centre of the
  plate's contact face, its z axis the outward plate normal.
  Masses are the published Panda link masses; gravcomp cancels the arm's own weight.
-->
<mujoco model="panda_plate">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="1"/>
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.92 0.92 0.95 1"/>
      <position kp="4000" kv="100"/>
      <default class="panda_wrist">
        <position kp="1500" kv="25"/>
      </default>
      <default class="plate">
        <geom type="box" contype="1" conaffinity="1" group="2" rgba="0.25 0.45 0.85 1"
              friction="1.5 0.02 0.002" condim="6" solref="0.01 1" solimp="0.95 0.99 0.001"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <geom type="cylinder" size="0.075 0.07" pos="0 0 0.07" rgba="0.3 0.3 0.32 1"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial pos="0 -0.04 -0.13" mass="4.97" diaginertia="0.70 0.70 0.009"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom fromto="0 0 -0.19 0 0 -0.04" size="0.065"/>
        <body name="link2" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
          <inertial pos="0 -0.07 0.03" mass="0.646" diaginertia="0.008 0.028 0.026"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom fromto="0 0 -0.07 0 0 0.07" size="0.065"/>
          <geom fromto="0 0 0 0 -0.17 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
            <inertial pos="0.044 0.025 -0.038" mass="3.228" diaginertia="0.037 0.036 0.011"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom fromto="0 0 -0.15 0 0 0" size="0.06"/>
            <geom fromto="0 0 0 0.0825 0 0" size="0.06"/>
            <body name="link4" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
              <inertial pos="-0.039 0.047 0.024" mass="3.587" diaginertia="0.026 0.027 0.017"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
              <geom fromto="0 0 0 -0.0825 0.15 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0"
                    gravcomp="1">
                <inertial pos="0 0.04 -0.11" mass="1.226" diaginertia="0.036 0.035 0.003"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom fromto="0 0 -0.23 0 0 -0.04" size="0.05"/>
                <body name="link6" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                  <inertial pos="0.051 0.009 0.011" mass="1.666" diaginertia="0.002 0.004 0.005"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom fromto="0 0 -0.05 0 0 0.05" size="0.05"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0"
                        gravcomp="1">
                    <inertial pos="0 0 0.08" mass="0.935" diaginertia="0.013 0.010 0.006"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom fromto="0 0 -0.04 0 0 0.095" size="0.045"/>
                    <geom class="plate" name="plate" size="0.06 0.06 0.005" pos="0 0 0.112"/>
                    <site name="ee" pos="0 0 0.117" size="0.008" rgba="1 0.8 0 1" group="3"/>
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
    <position class="panda" name="act1" joint="joint1" ctrlrange="-2.8973 2.8973"
              forcerange="-87 87"/>
    <position class="panda" name="act2" joint="joint2" ctrlrange="-1.7628 1.7628"
              forcerange="-87 87"/>
    <position class="panda" name="act3" joint="joint3" ctrlrange="-2.8973 2.8973"
              forcerange="-87 87"/>
    <position class="panda" name="act4" joint="joint4" ctrlrange="-3.0718 -0.0698"
              forcerange="-87 87"/>
    <position class="panda_wrist" name="act5" joint="joint5" ctrlrange="-2.8973 2.8973"
              forcerange="-12 12"/>
    <position class="panda_wrist" name="act6" joint="joint6" ctrlrange="-0.0175 3.7525"
              forcerange="-12 12"/>
    <position class="panda_wrist" name="act7" joint="joint7" ctrlrange="-2.8973 2.8973"
              forcerange="-12 12"/>
  </actuator>
</mujoco>
