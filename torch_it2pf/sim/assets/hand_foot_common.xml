<!--
  Shared part of the hand-foot scenes (torch-it2pf): a table (its top is the plane z = 0), two
  Panda-like arms with contact plates mounted side by side on its back edge, facing +x, and two
  mocap target handles. Left arm (+y, prefix "left_") follows the operator's hand: the follower,
  assisted limb. Right arm (-y, prefix "right_") follows the foot: the leader limb.
  Included by hand_foot_{ball,block,conveyor}.xml.
-->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic"/>
  <size memory="20M"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <model name="panda" file="panda.xml"/>
    <texture name="wood" type="2d" builtin="checker" rgb1="0.62 0.50 0.36" rgb2="0.58 0.46 0.33"
             width="256" height="256"/>
    <material name="table" texture="wood" texrepeat="8 8"/>
    <material name="red_area" rgba="0.85 0.12 0.12 0.8"/>
    <material name="handle" rgba="1 0.6 0 0.35"/>
  </asset>
  <default>
    <default class="object">
      <geom friction="1.0 0.01 0.001" condim="6" solref="0.005 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="0"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.4 0 2.0" dir="0 0 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <geom name="table" type="plane" size="0.9 0.9 0.01" pos="0.35 0 0" material="table"/>
    <geom class="visual" type="box" size="0.9 0.9 0.37" pos="0.35 0 -0.375" rgba="0.4 0.3 0.2 1"/>
    <camera name="overview" pos="1.55 -1.0 1.1" xyaxes="0.656 0.755 0 -0.408 0.355 0.841"
            fovy="45"/>
    <camera name="operator" pos="-0.55 0 1.05" xyaxes="0 -1 0 0.671 0 0.742" fovy="50"/>
    <camera name="side" pos="0.5 -1.3 0.5" xyaxes="1 0 0 0 0.3 0.95" fovy="50"/>
    <camera name="top" pos="0.45 0 1.6" xyaxes="0 1 0 -1 0 0" fovy="50"/>
    <frame pos="0 0.42 0">
      <attach model="panda" body="link0" prefix="left_"/>
    </frame>
    <frame pos="0 -0.42 0">
      <attach model="panda" body="link0" prefix="right_"/>
    </frame>
    <body name="leader_handle" mocap="true" pos="0.5 -0.1 0.3">
      <geom class="visual" type="sphere" size="0.015" material="handle" group="4"/>
    </body>
    <body name="follower_handle" mocap="true" pos="0.5 0.1 0.3">
      <geom class="visual" type="sphere" size="0.015" material="handle" group="4"/>
    </body>
  </worldbody>
</mujoco>
