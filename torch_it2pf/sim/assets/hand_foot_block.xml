<!--
  Hand-foot task "block" (torch-it2pf): a rigid 12 x 16 x 14 cm, 0.8 kg block starts in the right
  red area; the two plates squeeze it (along y, its 12 cm side), carry it to the left red area,
  put it down, pick it up again and bring it back to the right area. The block's start pose is
  randomised per episode by the environment.
-->
<mujoco model="hand_foot_block">
  <include file="hand_foot_common.xml"/>
  <worldbody>
    <geom name="area_right" class="visual" type="box" size="0.11 0.09 0.0005"
          pos="0.5 -0.15 0.0005" material="red_area"/>
    <geom name="area_left" class="visual" type="box" size="0.11 0.09 0.0005"
          pos="0.5 0.15 0.0005" material="red_area"/>
    <body name="object" pos="0.5 -0.15 0.07">
      <freejoint name="object"/>
      <geom name="object" class="object" type="box" size="0.08 0.06 0.07" mass="0.8"
            rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.03 0.0605 0.02" pos="0 0 0.03"
            rgba="0.9 0.75 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
