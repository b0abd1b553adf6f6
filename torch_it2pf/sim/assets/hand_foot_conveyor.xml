<!--
  Hand-foot task "conveyor" (torch-it2pf): the 12 x 16 x 14 cm, 0.8 kg block rides a conveyor
  belt (a slab on a slide joint along x, driven at constant speed by a velocity actuator) towards
  the arms; the plates catch it while it moves, lift it off the belt and put it in the red target
  area. The block's start position and the belt speed are randomised per episode.
-->
<mujoco model="hand_foot_conveyor">
  <include file="hand_foot_common.xml"/>
  <worldbody>
    <geom class="visual" type="box" size="0.42 0.055 0.015" pos="0.93 0 0.015"
          rgba="0.25 0.25 0.27 1"/>
    <body name="belt" pos="0.93 0 0.035">
      <joint name="belt" type="slide" axis="1 0 0" range="-0.7 0.05" damping="5"/>
      <geom name="belt" type="box" size="0.42 0.04 0.005" mass="3" rgba="0.12 0.12 0.12 1"
            friction="1.0 0.01 0.001"/>
      <geom class="visual" type="box" size="0.006 0.0402 0.0052" pos="-0.3 0 0" rgba="0.9 0.9 0.9 1"/>
      <geom class="visual" type="box" size="0.006 0.0402 0.0052" pos="-0.1 0 0" rgba="0.9 0.9 0.9 1"/>
      <geom class="visual" type="box" size="0.006 0.0402 0.0052" pos="0.1 0 0" rgba="0.9 0.9 0.9 1"/>
      <geom class="visual" type="box" size="0.006 0.0402 0.0052" pos="0.3 0 0" rgba="0.9 0.9 0.9 1"/>
    </body>
    <body name="target_area" pos="0.42 0.22 0">
      <geom name="target_area" class="visual" type="box" size="0.11 0.09 0.0005" pos="0 0 0.0005"
            material="red_area"/>
    </body>
    <body name="object" pos="0.95 0 0.11">
      <freejoint name="object"/>
      <geom name="object" class="object" type="box" size="0.08 0.06 0.07" mass="0.8"
            rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.03 0.0605 0.02" pos="0 0 0.03"
            rgba="0.9 0.75 0.1 1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="belt" joint="belt" kv="400" ctrlrange="-0.2 0.2"/>
  </actuator>
</mujoco>
