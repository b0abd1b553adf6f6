<!--
  Hand-foot task "ball" (torch-it2pf): a soft ball (radius 6 cm, 0.15 kg; soft contact through
  solref/solimp, solmix makes its softness dominate) rests in a cradle on a pedestal; the plates
  squeeze it, lift it and drop it into the basin. Pedestal and basin positions are randomised per
  episode by the environment.
-->
<mujoco model="hand_foot_ball">
  <include file="hand_foot_common.xml"/>
  <worldbody>
    <body name="pedestal" pos="0.52 -0.12 0">
      <geom name="pedestal" type="box" size="0.03 0.03 0.06" pos="0 0 0.06" rgba="0.2 0.2 0.22 1"/>
      <geom type="box" size="0.03 0.004 0.005" pos="0 0.026 0.125" rgba="0.2 0.2 0.22 1"/>
      <geom type="box" size="0.03 0.004 0.005" pos="0 -0.026 0.125" rgba="0.2 0.2 0.22 1"/>
      <geom type="box" size="0.004 0.03 0.005" pos="0.026 0 0.125" rgba="0.2 0.2 0.22 1"/>
      <geom type="box" size="0.004 0.03 0.005" pos="-0.026 0 0.125" rgba="0.2 0.2 0.22 1"/>
    </body>
    <body name="basin" pos="0.45 0.16 0">
      <geom name="basin_area" class="visual" type="box" size="0.14 0.14 0.0005" pos="0 0 0.0005"
            material="red_area"/>
      <geom name="basin_floor" type="box" size="0.12 0.12 0.004" pos="0 0 0.004"
            rgba="0.3 0.5 0.75 1"/>
      <geom type="box" size="0.12 0.005 0.03" pos="0 0.115 0.03" rgba="0.3 0.5 0.75 1"/>
      <geom type="box" size="0.12 0.005 0.03" pos="0 -0.115 0.03" rgba="0.3 0.5 0.75 1"/>
      <geom type="box" size="0.005 0.11 0.03" pos="0.115 0 0.03" rgba="0.3 0.5 0.75 1"/>
      <geom type="box" size="0.005 0.11 0.03" pos="-0.115 0 0.03" rgba="0.3 0.5 0.75 1"/>
    </body>
    <body name="object" pos="0.52 -0.12 0.182">
      <freejoint name="object"/>
      <geom name="object" type="sphere" size="0.06" mass="0.15" rgba="0.9 0.3 0.2 1"
            friction="1.2 0.02 0.005" condim="6" solref="0.015 0.9" solimp="0.6 0.95 0.02"
            solmix="100"/>
    </body>
  </worldbody>
</mujoco>
