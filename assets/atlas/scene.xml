<!--
  The Atlas scene for mjxwalk: the robot, a floor, a light, a camera that tracks the pelvis, and the
  `stand` keyframe.

  Simulation options are chosen for MJX speed at acceptable accuracy; benchmarks/RESULTS.md records
  the measurements behind them.
  - timestep 5 ms: the servos and the foot contacts stay stable with implicitfast (see atlas.xml).
  - Newton solver, few iterations: Newton converges in a handful of iterations on this model, and
    every MJX iteration costs the same whether it is needed or not.
  - pyramidal friction cones (MJX's cheaper cone), condim 3.
-->
<mujoco model="atlas_v5_scene">
  <include file="atlas.xml"/>

  <option timestep="0.005" integrator="implicitfast" solver="Newton" iterations="3" ls_iterations="4"
          cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-15" offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.20 0.30 0.40" rgb2="0.12 0.18 0.25"
             width="512" height="512" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0"
             width="512" height="3072"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true" castshadow="true"/>
    <!-- conaffinity 3 touches both the feet (contype 1) and the fall geometry (contype 2). -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="3"
          condim="3" friction="1 0.005 0.0001"/>
    <camera name="track" mode="trackcom" pos="3.0 -3.0 1.4" xyaxes="0.707 0.707 0 -0.2 0.2 0.96"/>
  </worldbody>
  <!-- stand: knees bent 0.4 rad, feet flat (hpy + kny + aky = 0), arms down. The hip pitch was solved
       so that the whole-body centre of mass lies over the middle of the support polygon (0.041 m in
       front of the ankle axes, half-way between the feet). qpos is in MuJoCo's tree order (back, neck,
       arms, legs); ctrl is in actuator order, which is the DRC joint order. -->
  <keyframe>
    <key name="stand"
         qpos="0 0 0.926 1 0 0 0  0 0 0 0  0 -1.3 0 0.3 0 0 0  0 1.3 0 -0.3 0 0 0  0 0 -0.163 0.4 -0.237 0  0 0 -0.163 0.4 -0.237 0"
         ctrl="0 0 0 0  0 0 -0.163 0.4 -0.237 0  0 0 -0.163 0.4 -0.237 0  0 -1.3 0 0.3 0 0 0  0 1.3 0 -0.3 0 0 0"/>
  </keyframe>
</mujoco>
