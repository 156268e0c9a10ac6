<!--
  crowdzoo MuJoCo scene: floor, light, sky, top-down camera and the robot (robot.xml).

  Pedestrians are not in this file: crowdzoo.mujoco.scene.build_scene adds one kinematic (mocap) cylinder per
  pedestrian for the crowd size of the episode, plus one robot-pedestrian contact sensor each, and sets the
  physics time step.

  Integrator: implicitfast, so the stiff wheel velocity servos (kv = 3 N m s/rad on a light wheel) are
  integrated implicitly and stay stable at the 5 ms default step.
  Floor: contype 1 conaffinity 2 (touches the robot's wheels and casters only).
-->
<mujoco model="crowdzoo_scene">
  <include file="robot.xml"/>

  <option timestep="0.005" integrator="implicitfast"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.15 0.25" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.72 0.72 0.7" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2" condim="3"
          friction="1.0 0.005 0.0001"/>
    <!-- orthographic map view straight down at the origin: fovy is the visible height in metres;
         build_scene sets it from the requested view size -->
    <camera name="top" pos="0 0 20" xyaxes="1 0 0 0 1 0" projection="orthographic" fovy="20"/>
  </worldbody>
</mujoco>
