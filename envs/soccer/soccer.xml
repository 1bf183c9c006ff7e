<!--
  2v2 soccer on a walled pitch (a MuJoCo rebuild of Unity ML-Agents "Soccer").

  Pitch 32 x 20 (x in [-16, 16], y in [-10, 10]); a goal 6 wide and 2 deep behind
  each end line. Blue defends the goal at -x, red the goal at +x. Everything moves
  in the plane: players have slide x, slide y and hinge z; the ball has slide x,
  slide y and hinge z. Nothing touches the floor (it is only drawn), so gravity
  plays no part.

  Geom groups: 0 = walls and goals, 1 = players, 2 = ball (all seen by the rays);
  3 = decoration (floor, lines, the players' noses), never seen by the rays.
  The Euler integrator treats joint damping implicitly, so the damped slides are stable.
  Names are the constants at the top of env.py.
-->
<mujoco model="soccer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="Euler" gravity="0 0 0"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.6 0.6 0.6" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="grass" type="2d" builtin="checker" rgb1="0.25 0.55 0.25"
             rgb2="0.22 0.5 0.22" width="64" height="64"/>
    <material name="grass" texture="grass" texrepeat="8 5"/>
  </asset>

  <default>
    <default class="wall">
      <geom type="box" group="0" rgba="0.75 0.75 0.72 1" friction="0.3 0.005 0.0001"/>
    </default>
    <default class="goal">
      <geom type="box" group="0" friction="0.3 0.005 0.0001"/>
    </default>
    <default class="deco">
      <geom contype="0" conaffinity="0" group="3" mass="0"/>
    </default>
    <default class="player">
      <joint damping="5" armature="0.05"/>
      <geom type="box" size="0.5 0.5 0.5" mass="1" group="1" friction="0.3 0.005 0.0001"/>
      <site size="0.05"/>
    </default>
  </default>

  <worldbody>
    <camera name="top" pos="0 0 27" xyaxes="1 0 0 0 1 0" fovy="45"/>

    <geom name="floor" class="deco" type="plane" size="20 12 0.1" material="grass"/>
    <geom name="centre_line" class="deco" type="box" size="0.05 10 0.001" pos="0 0 0.001"
          rgba="1 1 1 1"/>
    <geom name="centre_circle" class="deco" type="cylinder" size="3 0.0005" pos="0 0 0.0005"
          rgba="0.35 0.65 0.35 1"/>

    <!-- side walls and the end walls either side of each goal mouth; the end walls stop
         where the goal's side boxes begin (|y| = 3.5), so no two boxes share a face: on
         a shared face a ray's hit (wall or goal) would be decided by rounding, differently
         at the two ends (tests/envs/test_soccer_mirror.py) -->
    <geom name="wall_north" class="wall" size="16.5 0.25 0.75" pos="0 10.25 0.75"/>
    <geom name="wall_south" class="wall" size="16.5 0.25 0.75" pos="0 -10.25 0.75"/>
    <geom name="wall_west_n" class="wall" size="0.25 3.25 0.75" pos="-16.25 6.75 0.75"/>
    <geom name="wall_west_s" class="wall" size="0.25 3.25 0.75" pos="-16.25 -6.75 0.75"/>
    <geom name="wall_east_n" class="wall" size="0.25 3.25 0.75" pos="16.25 6.75 0.75"/>
    <geom name="wall_east_s" class="wall" size="0.25 3.25 0.75" pos="16.25 -6.75 0.75"/>

    <!-- blue goal (-x): a box behind the line and a see-through mouth the rays hit -->
    <geom name="blue_goal_back" class="goal" size="0.25 3.5 0.75" pos="-18.25 0 0.75"
          rgba="0.2 0.35 0.9 1"/>
    <geom name="blue_goal_side_n" class="goal" size="1 0.25 0.75" pos="-17 3.25 0.75"
          rgba="0.2 0.35 0.9 1"/>
    <geom name="blue_goal_side_s" class="goal" size="1 0.25 0.75" pos="-17 -3.25 0.75"
          rgba="0.2 0.35 0.9 1"/>
    <geom name="blue_goal_mouth" class="goal" size="0.05 3 0.75" pos="-16.3 0 0.75"
          contype="0" conaffinity="0" rgba="0.3 0.45 1 0.35"/>

    <!-- red goal (+x) -->
    <geom name="red_goal_back" class="goal" size="0.25 3.5 0.75" pos="18.25 0 0.75"
          rgba="0.9 0.2 0.2 1"/>
    <geom name="red_goal_side_n" class="goal" size="1 0.25 0.75" pos="17 3.25 0.75"
          rgba="0.9 0.2 0.2 1"/>
    <geom name="red_goal_side_s" class="goal" size="1 0.25 0.75" pos="17 -3.25 0.75"
          rgba="0.9 0.2 0.2 1"/>
    <geom name="red_goal_mouth" class="goal" size="0.05 3 0.75" pos="16.3 0 0.75"
          contype="0" conaffinity="0" rgba="1 0.3 0.3 0.35"/>

    <body name="ball" pos="0 0 0.35">
      <joint name="ball_x" type="slide" axis="1 0 0" damping="0.1"/>
      <joint name="ball_y" type="slide" axis="0 1 0" damping="0.1"/>
      <joint name="ball_rot" type="hinge" axis="0 0 1" damping="0.01"/>
      <!-- dampratio 0.2: a bouncy contact, so a touch kicks the ball off (about 1.5x the
           player speed); solmix makes the ball's contact parameters win -->
      <geom name="ball" type="sphere" size="0.35" mass="0.2" group="2" rgba="1 1 1 1"
            solref="0.05 0.2" solmix="1000" friction="0.3 0.005 0.0001"/>
    </body>

    <body name="blue_goalie" pos="0 0 0.5" childclass="player">
      <joint name="blue_goalie_x" type="slide" axis="1 0 0"/>
      <joint name="blue_goalie_y" type="slide" axis="0 1 0"/>
      <!-- goalies do not turn: a spring holds them facing the pitch -->
      <joint name="blue_goalie_yaw" type="hinge" axis="0 0 1" stiffness="20" springref="0"
             damping="2"/>
      <geom name="blue_goalie" rgba="0.15 0.25 0.75 1"/>
      <geom name="blue_goalie_nose" class="deco" type="box" size="0.12 0.25 0.05"
            pos="0.4 0 0.52" rgba="1 1 0.3 1"/>
      <site name="blue_goalie"/>
    </body>
    <body name="blue_striker" pos="0 0 0.5" childclass="player">
      <joint name="blue_striker_x" type="slide" axis="1 0 0"/>
      <joint name="blue_striker_y" type="slide" axis="0 1 0"/>
      <joint name="blue_striker_yaw" type="hinge" axis="0 0 1" damping="1"/>
      <geom name="blue_striker" rgba="0.3 0.5 1 1"/>
      <geom name="blue_striker_nose" class="deco" type="box" size="0.12 0.25 0.05"
            pos="0.4 0 0.52" rgba="1 1 1 1"/>
      <site name="blue_striker"/>
    </body>
    <body name="red_goalie" pos="0 0 0.5" childclass="player">
      <joint name="red_goalie_x" type="slide" axis="1 0 0"/>
      <joint name="red_goalie_y" type="slide" axis="0 1 0"/>
      <joint name="red_goalie_yaw" type="hinge" axis="0 0 1" stiffness="20"
             springref="3.141592653589793" damping="2"/>
      <geom name="red_goalie" rgba="0.75 0.12 0.12 1"/>
      <geom name="red_goalie_nose" class="deco" type="box" size="0.12 0.25 0.05"
            pos="0.4 0 0.52" rgba="1 1 0.3 1"/>
      <site name="red_goalie"/>
    </body>
    <body name="red_striker" pos="0 0 0.5" childclass="player">
      <joint name="red_striker_x" type="slide" axis="1 0 0"/>
      <joint name="red_striker_y" type="slide" axis="0 1 0"/>
      <joint name="red_striker_yaw" type="hinge" axis="0 0 1" damping="1"/>
      <geom name="red_striker" rgba="1 0.4 0.35 1"/>
      <geom name="red_striker_nose" class="deco" type="box" size="0.12 0.25 0.05"
            pos="0.4 0 0.52" rgba="1 1 1 1"/>
      <site name="red_striker"/>
    </body>
  </worldbody>

  <!-- Moves push the body in its own frame: each motor acts along an axis of the
       player's site (forward = site x, left = site y, turn = about site z). -->
  <actuator>
    <motor name="blue_goalie_forward" site="blue_goalie" gear="20 0 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="blue_goalie_left" site="blue_goalie" gear="0 20 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="blue_striker_forward" site="blue_striker" gear="20 0 0 0 0 0"
           ctrlrange="-1 1"/>
    <motor name="blue_striker_left" site="blue_striker" gear="0 20 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="blue_striker_turn" site="blue_striker" gear="0 0 0 0 0 2" ctrlrange="-1 1"/>
    <motor name="red_goalie_forward" site="red_goalie" gear="20 0 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="red_goalie_left" site="red_goalie" gear="0 20 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="red_striker_forward" site="red_striker" gear="20 0 0 0 0 0"
           ctrlrange="-1 1"/>
    <motor name="red_striker_left" site="red_striker" gear="0 20 0 0 0 0" ctrlrange="-1 1"/>
    <motor name="red_striker_turn" site="red_striker" gear="0 0 0 0 0 2" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
