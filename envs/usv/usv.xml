<!--
  USV duel: two boats on a 100 m x 100 m patch of water, a guard target at its centre.

  Each boat is a planar body (slide x, slide y, hinge yaw) of 800 kg with a 4 m hull. MuJoCo's
  inertia-based fluid model (density and viscosity of water) gives the drag of the body's
  equivalent inertia box, here 8.0 m x 1.6 m x 0.5 m (length, beam, draft): the box model has
  no keel and no hull lift, and a box twice the hull's length stands in for them, giving the
  yaw and sway resistance of a real hull (turning circle radius ~7 m instead of ~1.5 m).
  Frontal area 1.6 x 0.5 m sets the forward drag. The planar root needs no buoyancy.
  Contacts are disabled: the env detects capture and collision by distance.

  The thrust acts at the stern site. Its two actuators are the surge (along the hull) and sway
  (across the hull) components of the rudder-turned thrust, in newtons; the env sets them from
  the throttle and rudder angle. Geoms are visual only (the <inertial> elements set the mass).
-->
<mujoco model="usv_duel">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" density="1000" viscosity="0.0009" gravity="0 0 0" integrator="Euler">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="640"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
  </visual>

  <asset>
    <!-- water with a faint grid (20 m squares) -->
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.08 0.25 0.5" rgb2="0.08 0.25 0.5" mark="edge" markrgb="0.14 0.33 0.6"/>
    <material name="water" texture="grid" texuniform="true" texrepeat="0.1 0.1"
              specular="0" shininess="0" reflectance="0"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="border">
      <geom type="box" rgba="0.95 0.95 0.95 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="water" type="plane" pos="50 50 0" size="50 50 0.1" material="water"/>
    <geom name="border_south" class="border" pos="50 0 0.05" size="50.3 0.3 0.05"/>
    <geom name="border_north" class="border" pos="50 100 0.05" size="50.3 0.3 0.05"/>
    <geom name="border_west" class="border" pos="0 50 0.05" size="0.3 50.3 0.05"/>
    <geom name="border_east" class="border" pos="100 50 0.05" size="0.3 50.3 0.05"/>
    <site name="target" type="cylinder" pos="50 50 0.02" size="5 0.02" rgba="0.2 0.85 0.3 1"/>
    <site name="target_centre" type="cylinder" pos="50 50 0.05" size="0.8 0.03" rgba="1 1 1 1"/>
    <camera name="top" pos="50 50 126" xyaxes="1 0 0 0 1 0" fovy="45"/>

    <body name="attacker" pos="0 0 0.25">
      <joint name="attacker_x" type="slide" axis="1 0 0"/>
      <joint name="attacker_y" type="slide" axis="0 1 0"/>
      <joint name="attacker_yaw" type="hinge" axis="0 0 1"/>
      <!-- equivalent box 8.0 x 1.6 x 0.5 m, 800 kg: I_i = m/12 (b_j^2 + b_k^2) -->
      <inertial pos="0 0 0" mass="800" diaginertia="187.333333 4283.333333 4437.333333"/>
      <geom name="attacker_hull" type="box" size="2 0.8 0.25" rgba="0.9 0.12 0.1 1"/>
      <geom name="attacker_bow" type="box" pos="1.3 0 0.3" size="0.45 0.45 0.08" rgba="1 1 1 1"/>
      <site name="attacker_centre" pos="0 0 0"/>
      <site name="attacker_stern" pos="-2 0 0"/>
    </body>

    <body name="defender" pos="0 0 0.25">
      <joint name="defender_x" type="slide" axis="1 0 0"/>
      <joint name="defender_y" type="slide" axis="0 1 0"/>
      <joint name="defender_yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="800" diaginertia="187.333333 4283.333333 4437.333333"/>
      <geom name="defender_hull" type="box" size="2 0.8 0.25" rgba="1 0.8 0.05 1"/>
      <geom name="defender_bow" type="box" pos="1.3 0 0.3" size="0.45 0.45 0.08" rgba="0.1 0.1 0.1 1"/>
      <site name="defender_centre" pos="0 0 0"/>
      <site name="defender_stern" pos="-2 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <general name="attacker_surge" site="attacker_stern" gear="1 0 0 0 0 0"/>
    <general name="attacker_sway" site="attacker_stern" gear="0 1 0 0 0 0"/>
    <general name="defender_surge" site="defender_stern" gear="1 0 0 0 0 0"/>
    <general name="defender_sway" site="defender_stern" gear="0 1 0 0 0 0"/>
  </actuator>

  <sensor>
    <velocimeter name="attacker_velocity" site="attacker_centre"/>
    <gyro name="attacker_gyro" site="attacker_centre"/>
    <velocimeter name="defender_velocity" site="defender_centre"/>
    <gyro name="defender_gyro" site="defender_centre"/>
  </sensor>
</mujoco>
