<!--
  crowdzoo differential-drive robot.

  A small service robot of the Pioneer 3-DX / Clearpath Jackal class:

    chassis     upright cylinder, radius = RobotConfig.radius (0.25 m here; crowdzoo.mujoco.scene.build_scene
                overwrites it from the config so that robot radius + pedestrian radius = d_c = 0.5 m),
                height 0.30 m (0.04 m to 0.34 m above the floor), 18 kg.
    wheels      two driven wheels, radius r = 0.08 m, track width b = 0.40 m (wheel centre to wheel centre),
                1 kg each, on hinge joints about the robot's y axis with 0.005 kg m^2 motor armature (rotor
                inertia reflected through the gearbox). Each wheel collides through a sphere of radius r: one
                rolling contact point per wheel, so turning in place does not scrub a flat tyre.
    casters     two frictionless spheres (condim 1, radius 0.03 m, 0.1 kg), front and back, fixed to the chassis.
    actuators   velocity servos on the wheel joints: torque = kv (omega_target - omega), kv = 3 N m s/rad,
                clipped to forcerange = +-2 N m; targets clipped to ctrlrange = +-25 rad/s (about 240 rpm).
                v_max + omega_max b / 2 = 1 + 3.14 * 0.2 = 1.63 m/s needs 20.4 rad/s on the outer wheel.

  Acceleration limits that follow (torque-limited, both wheels saturated):
    forward  a_max ~ 2 tau_max / (r (m + 2 I_wheel / r^2)) ~ 2.2 m/s^2   -> 0 to 1 m/s within 2 % after 0.5 s
    yaw      alpha_max ~ 2 (tau_max / r) (b / 2) / I_zz,eff ~ 13.3 rad/s^2 -> 0 to 3.14 rad/s within 2 % after 0.3 s
  crowdzoo.mujoco.constants holds the same figures; tests/test_mujoco_sim.py measures them.

  Frame: the body "robot" has its origin on the wheel axle midway between the wheels (the unicycle's reference
  point), x forward, y to the left, z up; at rest the origin is at height r above the floor.

  Collision bits (see crowdzoo.mujoco.constants): wheels/casters contype 2 conaffinity 1 (touch the floor only);
  chassis contype 4 conaffinity 8 (touches pedestrians only).
-->
<mujoco model="crowdzoo_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <geom contype="0" conaffinity="0" group="2" rgba="0.85 0.45 0.1 1"/>
      <default class="rolling">
        <!-- wheels and casters: touch the floor only -->
        <!-- stiff contact (solref 0.01 s = 2 physics steps, solimp 0.99-0.999): a rubber tyre on a hard floor
             sinks about 0.01 mm, so the rolling radius is r within 0.01 % (MuJoCo's default softness sinks it
             0.1 %, and the robot then drives 0.1 % short and turns up to 0.7 % short) -->
        <geom contype="2" conaffinity="1" group="3" condim="3" friction="1.0 0.005 0.0001" priority="1" solref="0.01 1"
              solimp="0.99 0.999 0.0001" rgba="0.2 0.2 0.2 0.4"/>
      </default>
      <default class="caster">
        <!-- frictionless point contact; priority 1 so its condim 1 / zero friction win over the floor's
             (MuJoCo otherwise takes the larger condim and friction of the two geoms) -->
        <geom type="sphere" size="0.03" contype="2" conaffinity="1" condim="1" friction="0 0 0" priority="1" mass="0.1"
              solref="0.01 1" solimp="0.99 0.999 0.0001"
              group="2" rgba="0.6 0.6 0.6 1"/>
      </default>
      <default class="wheel_visual">
        <geom type="cylinder" size="0.08 0.02" zaxis="0 1 0" mass="1" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="robot" pos="0 0 0.08" childclass="robot">
      <freejoint name="robot_root"/>
      <!-- footprint: the only robot geom that pedestrians touch; radius set from RobotConfig.radius -->
      <geom name="robot_chassis" type="cylinder" size="0.25 0.15" pos="0 0 0.11" mass="18"
            contype="4" conaffinity="8" condim="3" friction="0.5 0.005 0.0001"/>
      <!-- heading marker (visual only) -->
      <geom name="robot_heading_marker" type="box" size="0.08 0.03 0.005" pos="0.12 0 0.265" mass="0"
            rgba="1 1 1 1"/>
      <geom name="front_caster" class="caster" pos="0.18 0 -0.05"/>
      <geom name="rear_caster" class="caster" pos="-0.18 0 -0.05"/>
      <!-- follows the robot's centre of mass with a fixed world orientation, looking at it from behind/above -->
      <camera name="track" mode="trackcom" pos="0 -3.5 3.0" xyaxes="1 0 0 0 0.651 0.759" fovy="60"/>

      <body name="left_wheel" pos="0 0.2 0">
        <joint name="left_wheel" type="hinge" axis="0 1 0" armature="0.005" damping="0"/>
        <geom name="left_wheel_visual" class="wheel_visual"/>
        <geom name="left_wheel_tire" class="rolling" type="sphere" size="0.08" mass="0"/>
      </body>
      <body name="right_wheel" pos="0 -0.2 0">
        <joint name="right_wheel" type="hinge" axis="0 1 0" armature="0.005" damping="0"/>
        <geom name="right_wheel_visual" class="wheel_visual"/>
        <geom name="right_wheel_tire" class="rolling" type="sphere" size="0.08" mass="0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- velocity servos: torque = kv (ctrl - qvel), |torque| <= 2 N m, |ctrl| <= 25 rad/s -->
    <velocity name="left_wheel_speed" joint="left_wheel" kv="3" ctrlrange="-25 25" forcerange="-2 2"/>
    <velocity name="right_wheel_speed" joint="right_wheel" kv="3" ctrlrange="-25 25" forcerange="-2 2"/>
  </actuator>
</mujoco>
