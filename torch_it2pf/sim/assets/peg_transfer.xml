<!--
  Shared-telesurgery peg transfer (torch-it2pf), FLS-style. A pegboard (its top is the plane
  z = 0) with three pegs on each side, a square-ring block (four 3 mm walls around a 34 mm hole, 40 mm outside, 15 mm high) on a
  start peg of the left side, and two RCM laparoscopic tools (rcm_tool.xml) entering through
  ports on either side. Left tool (prefix "left_") = main operator = leader; right tool
  (prefix "right_") = assistant = follower. The main tool grasps the ring's +x wall, lifts it off
  the peg and brings it to the handover point; the assistant grasps the -x wall, the main tool
  lets go, the assistant puts the ring over the target peg (drawn red) and releases it. Start and
  target pegs are drawn per episode by the environment.
-->
<mujoco model="peg_transfer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" noslip_iterations="3"/>
  <size memory="10M"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <model name="tool" file="rcm_tool.xml"/>
    <material name="board" rgba="0.22 0.24 0.26 1"/>
    <material name="peg" rgba="0.85 0.85 0.8 1"/>
    <material name="handle" rgba="1 0.6 0 0.35"/>
  </asset>
  <default>
    <default class="peg">
      <geom type="cylinder" size="0.0035 0.0175" material="peg" friction="0.3 0.005 0.0001"/>
    </default>
    <default class="ring">
      <geom type="box" mass="0.0025" rgba="0.95 0.5 0.1 1" friction="1.2 0.01 0.001" condim="6"
            solref="0.004 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="0"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.5 0 1.2" dir="0 0 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <geom name="board" type="plane" size="0.3 0.3 0.01" pos="0.5 0 0" material="board"/>
    <geom class="visual" type="box" size="0.3 0.3 0.01" pos="0.5 0 -0.0101"
          rgba="0.12 0.12 0.13 1"/>
    <geom name="peg_l0" class="peg" pos="0.46 0.06 0.0175"/>
    <geom name="peg_l1" class="peg" pos="0.54 0.06 0.0175"/>
    <geom name="peg_l2" class="peg" pos="0.50 0.11 0.0175"/>
    <geom name="peg_r0" class="peg" pos="0.46 -0.06 0.0175"/>
    <geom name="peg_r1" class="peg" pos="0.54 -0.06 0.0175"/>
    <geom name="peg_r2" class="peg" pos="0.50 -0.11 0.0175"/>
    <camera name="overview" pos="0.74 -0.2 0.2" xyaxes="0.640 0.768 0 -0.359 0.299 0.884"
            fovy="45"/>
    <camera name="laparoscope" pos="0.5 0 0.42" xyaxes="0 1 0 -1 0 0" fovy="45"/>
    <camera name="side" pos="0.5 -0.55 0.2" xyaxes="1 0 0 0 0.35 0.94" fovy="45"/>
    <body name="object" pos="0.46 0.06 0.0075">
      <freejoint name="object"/>
      <geom class="ring" name="wall_px" pos="0.0185 0 0" size="0.0015 0.020 0.0075"/>
      <geom class="ring" name="wall_nx" pos="-0.0185 0 0" size="0.0015 0.020 0.0075"/>
      <geom class="ring" name="wall_py" pos="0 0.0185 0" size="0.017 0.0015 0.0075"/>
      <geom class="ring" name="wall_ny" pos="0 -0.0185 0" size="0.017 0.0015 0.0075"/>
    </body>
    <frame pos="0.5 0.25 0.26" euler="-0.7 0 0">
      <attach model="tool" body="rcm" prefix="left_"/>
    </frame>
    <frame pos="0.5 -0.25 0.26" euler="0.7 0 0">
      <attach model="tool" body="rcm" prefix="right_"/>
    </frame>
    <body name="leader_handle" mocap="true" pos="0.5 0.06 0.08">
      <geom class="visual" type="sphere" size="0.006" material="handle" group="4"/>
    </body>
    <body name="follower_handle" mocap="true" pos="0.5 -0.06 0.08">
      <geom class="visual" type="sphere" size="0.006" material="handle" group="4"/>
    </body>
  </worldbody>
</mujoco>
