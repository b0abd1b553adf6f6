<!--
  Laparoscopic tool on a remote centre of motion (torch-it2pf), da Vinci PSM-like.

  Root body "rcm" sits at the trocar port (the remote centre); its local -z is the neutral shaft
  direction. Chain: outer yaw (hinge about local x) -> outer pitch (hinge about local y) ->
  insertion (slide along the shaft, -z) -> roll (hinge about the shaft) -> EndoWrist-like
  wrist pitch (x) and wrist yaw (y), 8 mm apart -> two jaw fingers. Both yaw and pitch axes pass
  through the port, so the shaft always goes through it; the wrist lets the jaws keep their
  orientation while the shaft swings about the port.
  The fingers open symmetrically in the roll frame's x-z plane and pinch along its x axis:
  jaw_a (+x side) and jaw_b (-x side) each open by a positive angle, the jaw opening angle is
  theta = jaw_a + jaw_b (negative commands squeeze a grasped object). Each 20 mm finger is bent
  inwards by 0.1 rad about its hinge, so at theta = 0.2 the inner faces are parallel to the shaft
  and 3 mm apart: a 3 mm wall is then held face to face (several contact points), not on one
  edge. Site "ee" lies on the roll axis halfway along the jaws. Only the jaws collide. gravcomp
  cancels the tool's weight.
-->
<mujoco model="rcm_tool">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="tool">
      <joint armature="0.02" damping="0.2"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.75 0.76 0.8 1"/>
      <position kp="60" kv="4"/>
      <default class="jaw">
        <joint armature="0.0005" damping="0.002" range="-0.25 0.9"/>
        <geom type="box" size="0.0012 0.003 0.010" contype="1" conaffinity="1" group="2"
              rgba="0.35 0.35 0.38 1" friction="1.5 0.02 0.002" condim="6" solref="0.004 1"
              solimp="0.95 0.99 0.0005"/>
        <position kp="0.6" kv="0.01" ctrlrange="-0.25 0.9"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="rcm" childclass="tool">
      <geom type="cylinder" size="0.012 0.006" rgba="0.2 0.2 0.22 1"/>
      <body name="yaw" gravcomp="1">
        <inertial pos="0 0 0" mass="0.3" diaginertia="0.002 0.002 0.002"/>
        <joint name="yaw" axis="1 0 0" range="-1.2 1.2"/>
        <geom type="capsule" fromto="0 -0.02 0.06 0 0.02 0.06" size="0.01"/>
        <body name="pitch" gravcomp="1">
          <inertial pos="0 0 0" mass="0.2" diaginertia="0.001 0.001 0.001"/>
          <joint name="pitch" axis="0 1 0" range="-1.0 1.0"/>
          <geom type="capsule" fromto="-0.02 0 0.09 0.02 0 0.09" size="0.01"/>
          <body name="shaft" gravcomp="1">
            <inertial pos="0 0 0" mass="0.2" diaginertia="0.002 0.002 0.0001"/>
            <joint name="insertion" type="slide" axis="0 0 -1" range="0 0.3" armature="0.2"
                   damping="2"/>
            <geom type="capsule" fromto="0 0 0.16 0 0 -0.11" size="0.0042"/>
            <body name="roll" pos="0 0 -0.12" gravcomp="1">
              <inertial pos="0 0 0" mass="0.02" diaginertia="2e-6 2e-6 1e-6"/>
              <joint name="roll" axis="0 0 1" range="-3.1416 3.1416" armature="0.002"
                     damping="0.01"/>
              <geom type="cylinder" fromto="0 0 0.01 0 0 -0.002" size="0.0045"/>
              <body name="wrist_pitch" pos="0 0 -0.004" gravcomp="1">
                <inertial pos="0 0 0" mass="0.005" diaginertia="5e-7 5e-7 5e-7"/>
                <joint name="wrist_pitch" axis="1 0 0" range="-1.2 1.2" armature="0.002"
                       damping="0.01"/>
                <geom type="capsule" fromto="-0.003 0 0 0.003 0 0" size="0.0035"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.006" size="0.003"/>
                <body name="wrist_yaw" pos="0 0 -0.008" gravcomp="1">
                  <inertial pos="0 0 0" mass="0.005" diaginertia="5e-7 5e-7 5e-7"/>
                  <joint name="wrist_yaw" axis="0 1 0" range="-1.2 1.2" armature="0.002"
                         damping="0.01"/>
                  <geom type="capsule" fromto="0 -0.0032 0 0 0.0032 0" size="0.003"/>
                  <site name="ee" pos="0 0 -0.010" size="0.002" rgba="1 0.8 0 1" group="3"/>
                  <body name="jaw_a" gravcomp="1">
                    <inertial pos="0.0012 0 -0.010" mass="0.003" diaginertia="1e-7 1e-7 1e-8"/>
                    <joint name="jaw_a" class="jaw" axis="0 -1 0"/>
                    <geom class="jaw" name="jaw_a" pos="0.001689 0 -0.010219" euler="0 0.1 0"/>
                  </body>
                  <body name="jaw_b" gravcomp="1">
                    <inertial pos="-0.0012 0 -0.010" mass="0.003" diaginertia="1e-7 1e-7 1e-8"/>
                    <joint name="jaw_b" class="jaw" axis="0 1 0"/>
                    <geom class="jaw" name="jaw_b" pos="-0.001689 0 -0.010219" euler="0 -0.1 0"/>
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
    <position class="tool" name="yaw" joint="yaw" ctrlrange="-1.2 1.2"/>
    <position class="tool" name="pitch" joint="pitch" ctrlrange="-1.0 1.0"/>
    <position class="tool" name="insertion" joint="insertion" ctrlrange="0 0.3" kp="3000"
              kv="150"/>
    <position class="tool" name="roll" joint="roll" ctrlrange="-3.1416 3.1416" kp="2"
              kv="0.05"/>
    <position class="tool" name="wrist_pitch" joint="wrist_pitch" ctrlrange="-1.2 1.2" kp="2"
              kv="0.05"/>
    <position class="tool" name="wrist_yaw" joint="wrist_yaw" ctrlrange="-1.2 1.2" kp="2"
              kv="0.05"/>
    <position class="jaw" name="jaw_a" joint="jaw_a"/>
    <position class="jaw" name="jaw_b" joint="jaw_b"/>
  </actuator>
</mujoco>
