<!--
  Boston Dynamics Atlas v5 ("Atlas Unplugged", DRC Finals 2015) for MuJoCo / MJX, written for mjxwalk.

  Kinematics, joint limits, effort limits, masses and inertias are the figures of DRCSim's
  atlas_v5_simple_shapes.urdf (osrf/drcsim, Apache-2.0) and of the MultiSense-SL v4 head that DRCSim
  attaches to it. The numbers were transcribed by hand; no file of that project is copied here.

  Conventions
  - Every body frame is world-aligned at q = 0 and sits on its parent joint's anchor. The reference
    rotates the left arm by pi about z (and by pi about y at the wrist); here those rotations are
    folded into the numbers, so every axis below is the joint's world axis at q = 0. Left-arm centres
    of mass are the reference's, expressed in world-aligned axes.
  - Both wrist_wry2 axes are +y. The reference's l_arm_wry2 comes out as world -y, a known sign bug
    (BDI's raw file and Drake give +y, and mirror symmetry demands it).
  - The two 0.1 kg situational-awareness camera links are kept as jointless bodies; fusestatic merges
    them into utorso at compile time, exactly as MuJoCo's URDF import does.

  What was simplified from the reference, and why
  - Collision: the reference has 98 boxes and cylinders, overlapping at q = 0. MJX evaluates every
    candidate geom pair on every step, so its cost grows with the contact count. Here only the floor
    collides with the robot (no self-collision: no pair needed it so far, and Gazebo ran the DRC
    model without it). A fall is caught by one capsule per thigh and shin, a capsule across the
    pelvis, one box for the torso, a sphere for the head and a sphere per hand: enough for a fall to
    look like a fall. Arms have no collision geometry.
  - Feet: the reference's two boxes per foot (sole 0.227 x 0.133887 x 0.05 and toe plate
    0.1 x 0.08 x 0.02, bottoms flush) are kept only as visual geoms. The foot touches the floor
    through six spheres of radius 5 mm, one under each corner of the footprint (the sole's four and
    the toe plate's two front ones; its back corners lie inside the sole), each centred on the
    corner's x, y and 5 mm above the box bottom, so the sphere's lowest point is the box corner: the
    sole's bottom and the footprint are where the boxes put them (mjxwalk/atlas.py's
    FOOT_CORNERS lists the same six points, in the same order). Why not the boxes: MJX's plane-box
    collision (mujoco/mjx/_src/collision_convex.py, plane_convex) keeps only the box corners within
    1 mm of the deepest one, so a 0.227 m sole tilted by more than about 0.3 degrees stands on one or
    two corners. In MJX the boxed feet hopped by up to 1.5 cm at the stand keyframe under constant
    targets and rocked and spun in single support; plane-sphere contact has no such cut-off, so
    every loaded corner carries its share (docs/step-generator.md has the numbers).
  - Foot contact: solref 0.01 2 (time constant 10 ms, the least MuJoCo allows at the 5 ms step,
    damping ratio 2; the default is 0.02 1), given priority over the floor's. MuJoCo's stiffness
    goes as 1 / (time constant * damping ratio)^2, so this is the default stiffness with twice
    its damping: an overdamped contact. With the default, in MJX the loaded stance foot bounced
    and rocked on its corners and the robot slid and spun over it in single support (feet yawing
    up to 17 degrees per footstep); 0.01 1 (four times stiffer) made the feet chatter at the stand
    keyframe (5 mm hop) and 0.015 1 was no better. docs/step-generator.md has the numbers.
  - Foot geoms have contype 1, the other collision geoms contype 2, and the floor's conaffinity
    chooses which of them it touches (mjxwalk.atlas can switch to feet-only contacts).
  - Visual geometry (group 2, contype = conaffinity = 0) is a rough sketch of the robot's shape, not
    the BDI meshes. mjxwalk.atlas strips it before building the MJX model, so it costs MJX nothing.
  - Actuation: the robot is hydraulic with its own joint-level controllers. Here every joint has one
    MuJoCo position servo whose force is clipped to the reference's effort limit. kp / kv are ours
    (the DRCSim gains assumed a 1 kHz loop); see the actuator section.
  - Reference joint damping (0.1 N m s/rad) is kept. A small armature is added (not in the reference)
    so that the light wrist links stay stable at a 5 ms time step.
-->
<mujoco model="atlas_v5">
  <compiler angle="radian" autolimits="true" fusestatic="true"/>

  <default>
    <default class="atlas">
      <joint type="hinge" damping="0.1" armature="0.01" limited="true"/>
      <position ctrllimited="true" inheritrange="1"/>
      <site group="4" size="0.01" rgba="1 0.2 0.2 1"/>
      <default class="collision">
        <geom group="3" contype="2" conaffinity="0" condim="3" friction="0.9 0.005 0.0001"
              rgba="0.8 0.4 0.1 0.4"/>
        <default class="foot">
          <!-- priority 1: the foot's friction and contact softness rule over the floor's. -->
          <geom type="sphere" size="0.005" contype="1" priority="1" friction="1.5 0.005 0.0001"
                solref="0.01 2" rgba="0.9 0.2 0.2 0.5"/>
        </default>
      </default>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.72 0.74 0.78 1"/>
        <default class="visual_dark">
          <geom rgba="0.2 0.2 0.22 1"/>
        </default>
        <default class="visual_accent">
          <geom rgba="0.85 0.45 0.1 1"/>
        </default>
      </default>
      <!-- Servo gain groups. kv is the servo's own damping; MuJoCo's implicitfast integrator treats it
           implicitly, which is what keeps these stiff servos stable at dt = 5 ms. -->
      <default class="servo_leg_pitch"><position kp="10000" kv="200"/></default>
      <default class="servo_leg_roll"><position kp="5000" kv="100"/></default>
      <default class="servo_hip_yaw"><position kp="1000" kv="20"/></default>
      <default class="servo_back"><position kp="5000" kv="100"/></default>
      <default class="servo_shoulder"><position kp="500" kv="10"/></default>
      <default class="servo_elbow"><position kp="300" kv="6"/></default>
      <default class="servo_wrist"><position kp="50" kv="1"/></default>
      <default class="servo_neck"><position kp="50" kv="1"/></default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" childclass="atlas" pos="0 0 0.9361">
      <freejoint name="root"/>
      <inertial pos="0.0111 0 0.0271" mass="9.509" fullinertia="0.1244 0.0958 0.1167 0.0008 -0.0007 -0.0005"/>
      <site name="pelvis" pos="0 0 0"/>
      <geom name="pelvis_col" class="collision" type="capsule" size="0.12" fromto="0 -0.09 0.03 0 0.09 0.03"/>
      <geom class="visual" type="box" size="0.08 0.13 0.07" pos="0.0 0 0.03"/>
      <geom class="visual_dark" type="cylinder" size="0.1 0.03" pos="0.02 0 0.01" euler="1.5708 0 0"/>

      <body name="ltorso" pos="-0.0125 0 0">
        <joint name="back_bkz" axis="0 0 1" range="-0.663225 0.663225" actuatorfrcrange="-106 106"/>
        <inertial pos="-0.0112984 -3.15366e-06 0.0746835" mass="2.27"
                  fullinertia="0.0039092 0.00341694 0.00174492 -5.04491e-08 -0.000342157 4.87119e-07"/>
        <geom class="visual_dark" type="cylinder" size="0.05 0.06" pos="0 0 0.09"/>

        <body name="mtorso" pos="0 0 0.162">
          <joint name="back_bky" axis="0 1 0" range="-0.219388 0.538783" actuatorfrcrange="-445 445"/>
          <inertial pos="-0.00816266 -0.0131245 0.0305974" mass="0.799"
                    fullinertia="0.000454181 0.000483282 0.000444215 -6.10764e-05 3.94009e-05 5.27463e-05"/>

          <body name="utorso" pos="0 0 0.05">
            <joint name="back_bkx" axis="1 0 0" range="-0.523599 0.523599" actuatorfrcrange="-300 300"/>
            <inertial pos="-0.0622 0.0023 0.3157" mass="84.409"
                      fullinertia="1.577 1.602 0.565 -0.032 0.102 0.047"/>
            <site name="utorso" pos="0 0 0.3"/>
            <geom name="utorso_col" class="collision" type="box" size="0.22 0.19 0.33" pos="-0.05 0 0.35"/>
            <geom class="visual" type="box" size="0.2 0.175 0.25" pos="-0.102 0 0.25"/>
            <geom class="visual" type="box" size="0.253 0.171 0.06" pos="-0.035 0 0.6265"/>
            <geom class="visual_accent" type="box" size="0.1 0.115 0.05" pos="0.2 0 0.285" euler="0 1.7 0"/>
            <geom class="visual_dark" type="capsule" size="0.01" fromto="0.208 -0.125 0.69 0.208 0.125 0.69"/>
            <body name="r_situational_awareness_camera" pos="0.155 -0.121 0.785">
              <inertial pos="0 0 0" mass="0.1" diaginertia="1e-05 1e-05 1e-05"/>
            </body>
            <body name="l_situational_awareness_camera" pos="0.155 0.121 0.785">
              <inertial pos="0 0 0" mass="0.1" diaginertia="1e-05 1e-05 1e-05"/>
            </body>

            <body name="head" pos="0.2546 0 0.6215">
              <joint name="neck_ry" axis="0 1 0" range="-0.602139 1.14319" actuatorfrcrange="-25 25"/>
              <inertial pos="-0.075493 3.3383e-05 0.02774" mass="1.41984"
                        fullinertia="0.0039688 0.0041178 0.0035243 -1.5797e-06 -0.00089293 -6.8415e-07"/>
              <site name="head" pos="-0.05 0 0.03"/>
              <geom name="head_col" class="collision" type="sphere" size="0.09" pos="-0.06 0 0.04"/>
              <geom class="visual_dark" type="box" size="0.0656 0.06 0.0296" pos="-0.0503 0 -0.00195"/>
              <geom class="visual_dark" type="box" size="0.0234 0.06 0.0592" pos="-0.093 0 0.0868"/>
            </body>

            <body name="l_clav" pos="0.1406 0.2256 0.4776">
              <joint name="l_arm_shz" axis="0 0 1" range="-1.5708 0.785398" actuatorfrcrange="-87 87"/>
              <inertial pos="0 0 -0.084" mass="4.466" fullinertia="0.011 0.009 0.004 0 0 -0.004"/>
              <geom class="visual" type="capsule" size="0.06" fromto="0 0.015 -0.02 0 0.11 -0.245"/>
              <body name="l_scap" pos="0 0.11 -0.245">
                <joint name="l_arm_shx" axis="1 0 0" range="-1.5708 1.5708" actuatorfrcrange="-99 99"/>
                <inertial pos="0 0 0" mass="3.899" diaginertia="0.00319 0.00583 0.00583"/>
                <geom class="visual_dark" type="capsule" size="0.06" fromto="0 0 0 0 0.15 -0.014"/>
                <body name="l_uarm" pos="0 0.187 -0.016">
                  <joint name="l_arm_ely" axis="0 1 0" range="0 3.14159" actuatorfrcrange="-63 63"/>
                  <inertial pos="0 -0.065 0" mass="4.386" diaginertia="0.00656 0.00358 0.00656"/>
                  <geom class="visual" type="capsule" size="0.06" fromto="0 0 0 0 0.119 0.0092"/>
                  <body name="l_larm" pos="0 0.119 0.0092">
                    <joint name="l_arm_elx" axis="1 0 0" range="0 2.35619" actuatorfrcrange="-112 112"/>
                    <inertial pos="0 0 0" mass="3.248" diaginertia="0.00265 0.00446 0.00446"/>
                    <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0 0 0.2 -0.006"/>
                    <body name="l_ufarm" pos="0 0.29955 -0.00921">
                      <joint name="l_arm_wry" axis="0 1 0" range="-3.011 3.011" actuatorfrcrange="-25 25"/>
                      <inertial pos="0.00015 -0.08296 -0.00037" mass="2.4798" diaginertia="0.012731 0.002857 0.011948"/>
                      <geom class="visual" type="capsule" size="0.045" fromto="0 -0.1 0 0 0 0"/>
                      <body name="l_lfarm" pos="0 0 0">
                        <joint name="l_arm_wrx" axis="1 0 0" range="-1.7628 1.7628" actuatorfrcrange="-25 25"/>
                        <inertial pos="0.00017 0.02515 -0.00163" mass="0.648" diaginertia="0.000764 0.000429 0.000825"/>
                        <body name="l_hand" pos="0 0 0">
                          <joint name="l_arm_wry2" axis="0 1 0" range="-2.9671 2.9671" actuatorfrcrange="-25 25"/>
                          <inertial pos="-0.00016 0.08159 2e-05" mass="0.5839" diaginertia="0.000388 0.000477 0.000379"/>
                          <site name="l_hand" pos="0 0.11454 0"/>
                          <geom name="l_hand_col" class="collision" type="sphere" size="0.06" pos="0 0.1 0"/>
                          <geom class="visual_accent" type="sphere" size="0.055" pos="0 0.1 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <body name="r_clav" pos="0.1406 -0.2256 0.4776">
              <joint name="r_arm_shz" axis="0 0 1" range="-0.785398 1.5708" actuatorfrcrange="-87 87"/>
              <inertial pos="0 0 -0.084" mass="4.466" fullinertia="0.011 0.009 0.004 0 0 0.004"/>
              <geom class="visual" type="capsule" size="0.06" fromto="0 -0.015 -0.02 0 -0.11 -0.245"/>
              <body name="r_scap" pos="0 -0.11 -0.245">
                <joint name="r_arm_shx" axis="1 0 0" range="-1.5708 1.5708" actuatorfrcrange="-99 99"/>
                <inertial pos="0 0 0" mass="3.899" diaginertia="0.00319 0.00583 0.00583"/>
                <geom class="visual_dark" type="capsule" size="0.06" fromto="0 0 0 0 -0.15 -0.014"/>
                <body name="r_uarm" pos="0 -0.187 -0.016">
                  <joint name="r_arm_ely" axis="0 1 0" range="0 3.14159" actuatorfrcrange="-63 63"/>
                  <inertial pos="0 0.065 0" mass="4.386" diaginertia="0.00656 0.00358 0.00656"/>
                  <geom class="visual" type="capsule" size="0.06" fromto="0 0 0 0 -0.119 0.0092"/>
                  <body name="r_larm" pos="0 -0.119 0.0092">
                    <joint name="r_arm_elx" axis="1 0 0" range="-2.35619 0" actuatorfrcrange="-112 112"/>
                    <inertial pos="0 0 0" mass="3.248" diaginertia="0.00265 0.00446 0.00446"/>
                    <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0 0 -0.2 -0.006"/>
                    <body name="r_ufarm" pos="0 -0.29955 -0.00921">
                      <joint name="r_arm_wry" axis="0 1 0" range="-3.011 3.011" actuatorfrcrange="-25 25"/>
                      <inertial pos="0.00015 0.08296 0.00037" mass="2.4798" diaginertia="0.012731 0.002857 0.011948"/>
                      <geom class="visual" type="capsule" size="0.045" fromto="0 0.1 0 0 0 0"/>
                      <body name="r_lfarm" pos="0 0 0">
                        <joint name="r_arm_wrx" axis="1 0 0" range="-1.7628 1.7628" actuatorfrcrange="-25 25"/>
                        <inertial pos="0.00017 -0.02515 0.00163" mass="0.648" diaginertia="0.000764 0.000429 0.000825"/>
                        <body name="r_hand" pos="0 0 0">
                          <joint name="r_arm_wry2" axis="0 1 0" range="-2.9671 2.9671" actuatorfrcrange="-25 25"/>
                          <inertial pos="0.00016 -0.08159 2e-05" mass="0.5839" diaginertia="0.000388 0.000477 0.000379"/>
                          <site name="r_hand" pos="0 -0.11454 0"/>
                          <geom name="r_hand_col" class="collision" type="sphere" size="0.06" pos="0 -0.1 0"/>
                          <geom class="visual_accent" type="sphere" size="0.055" pos="0 -0.1 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="l_uglut" pos="0 0.089 0">
        <joint name="l_leg_hpz" axis="0 0 1" range="-0.174358 0.786794" actuatorfrcrange="-275 275"/>
        <inertial pos="0.00529262 -0.00344732 0.00313046" mass="1.959"
                  fullinertia="0.00074276 0.000688179 0.00041242 -3.79607e-08 -2.79549e-05 -3.2735e-08"/>
        <body name="l_lglut" pos="0 0 0">
          <joint name="l_leg_hpx" axis="1 0 0" range="-0.523599 0.523599" actuatorfrcrange="-530 530"/>
          <inertial pos="0.0133341 0.0170484 -0.0312052" mass="0.898"
                    fullinertia="0.000691326 0.00126856 0.00106487 -2.24344e-05 2.50508e-06 0.000137862"/>
          <geom class="visual_dark" type="box" size="0.06 0.035 0.05" pos="0.015 0.02 -0.02"/>
          <body name="l_uleg" pos="0.05 0.0225 -0.066">
            <joint name="l_leg_hpy" axis="0 1 0" range="-1.61234 0.65764" actuatorfrcrange="-840 840"/>
            <inertial pos="0 0 -0.21" mass="8.204" diaginertia="0.09 0.09 0.02"/>
            <geom name="l_thigh_col" class="collision" type="capsule" size="0.08" fromto="-0.015 0 -0.06 -0.04 0 -0.29"/>
            <geom class="visual" type="capsule" size="0.075" fromto="-0.015 0 -0.04 -0.045 0 -0.33"/>
            <body name="l_lleg" pos="-0.05 0 -0.374">
              <joint name="l_leg_kny" axis="0 1 0" range="0 2.35637" actuatorfrcrange="-890 890"/>
              <inertial pos="0.001 0 -0.187" mass="4.515" fullinertia="0.077 0.076 0.01 0 -0.003 0"/>
              <geom name="l_shin_col" class="collision" type="capsule" size="0.065" fromto="0.005 0 -0.06 0.035 0 -0.3"/>
              <geom class="visual" type="capsule" size="0.06" fromto="0.005 0 -0.02 0.035 0 -0.34"/>
              <body name="l_talus" pos="0 0 -0.422">
                <joint name="l_leg_aky" axis="0 1 0" range="-1 0.7" actuatorfrcrange="-740 740"/>
                <inertial pos="0 0 0" mass="0.125" diaginertia="1.01674e-05 8.42775e-06 1.30101e-05"/>
                <body name="l_foot" pos="0 0 0">
                  <joint name="l_leg_akx" axis="1 0 0" range="-0.8 0.8" actuatorfrcrange="-360 360"/>
                  <inertial pos="0.027 0 -0.067" mass="2.41" diaginertia="0.002 0.007 0.008"/>
                  <site name="l_sole" pos="0.041 0 -0.0741"/>
                  <geom name="l_foot_heel_right" class="foot" pos="-0.0905 -0.0669435 -0.069119"/>
                  <geom name="l_foot_sole_right" class="foot" pos="0.1365 -0.0669435 -0.069119"/>
                  <geom name="l_foot_toe_right" class="foot" pos="0.1725 -0.04 -0.0691"/>
                  <geom name="l_foot_toe_left" class="foot" pos="0.1725 0.04 -0.0691"/>
                  <geom name="l_foot_sole_left" class="foot" pos="0.1365 0.0669435 -0.069119"/>
                  <geom name="l_foot_heel_left" class="foot" pos="-0.0905 0.0669435 -0.069119"/>
                  <geom class="visual_dark" type="box" size="0.1135 0.0669435 0.025" pos="0.023 0 -0.049119"/>
                  <geom class="visual_dark" type="box" size="0.05 0.04 0.01" pos="0.1225 0 -0.0641"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="r_uglut" pos="0 -0.089 0">
        <joint name="r_leg_hpz" axis="0 0 1" range="-0.786794 0.174358" actuatorfrcrange="-275 275"/>
        <inertial pos="0.00529262 0.00344732 0.00313046" mass="1.959"
                  fullinertia="0.00074276 0.000688179 0.00041242 3.79607e-08 -2.79549e-05 3.2735e-08"/>
        <body name="r_lglut" pos="0 0 0">
          <joint name="r_leg_hpx" axis="1 0 0" range="-0.523599 0.523599" actuatorfrcrange="-530 530"/>
          <inertial pos="0.0133341 -0.0170484 -0.0312052" mass="0.898"
                    fullinertia="0.000691326 0.00126856 0.00106487 2.24344e-05 2.50508e-06 -0.000137862"/>
          <geom class="visual_dark" type="box" size="0.06 0.035 0.05" pos="0.015 -0.02 -0.02"/>
          <body name="r_uleg" pos="0.05 -0.0225 -0.066">
            <joint name="r_leg_hpy" axis="0 1 0" range="-1.61234 0.65764" actuatorfrcrange="-840 840"/>
            <inertial pos="0 0 -0.21" mass="8.204" diaginertia="0.09 0.09 0.02"/>
            <geom name="r_thigh_col" class="collision" type="capsule" size="0.08" fromto="-0.015 0 -0.06 -0.04 0 -0.29"/>
            <geom class="visual" type="capsule" size="0.075" fromto="-0.015 0 -0.04 -0.045 0 -0.33"/>
            <body name="r_lleg" pos="-0.05 0 -0.374">
              <joint name="r_leg_kny" axis="0 1 0" range="0 2.35637" actuatorfrcrange="-890 890"/>
              <inertial pos="0.001 0 -0.187" mass="4.515" fullinertia="0.077 0.076 0.01 0 -0.003 0"/>
              <geom name="r_shin_col" class="collision" type="capsule" size="0.065" fromto="0.005 0 -0.06 0.035 0 -0.3"/>
              <geom class="visual" type="capsule" size="0.06" fromto="0.005 0 -0.02 0.035 0 -0.34"/>
              <body name="r_talus" pos="0 0 -0.422">
                <joint name="r_leg_aky" axis="0 1 0" range="-1 0.7" actuatorfrcrange="-740 740"/>
                <inertial pos="0 0 0" mass="0.125" diaginertia="1.01674e-05 8.42775e-06 1.30101e-05"/>
                <body name="r_foot" pos="0 0 0">
                  <joint name="r_leg_akx" axis="1 0 0" range="-0.8 0.8" actuatorfrcrange="-360 360"/>
                  <inertial pos="0.027 0 -0.067" mass="2.41" diaginertia="0.002 0.007 0.008"/>
                  <site name="r_sole" pos="0.041 0 -0.0741"/>
                  <geom name="r_foot_heel_right" class="foot" pos="-0.0905 -0.0669435 -0.069119"/>
                  <geom name="r_foot_sole_right" class="foot" pos="0.1365 -0.0669435 -0.069119"/>
                  <geom name="r_foot_toe_right" class="foot" pos="0.1725 -0.04 -0.0691"/>
                  <geom name="r_foot_toe_left" class="foot" pos="0.1725 0.04 -0.0691"/>
                  <geom name="r_foot_sole_left" class="foot" pos="0.1365 0.0669435 -0.069119"/>
                  <geom name="r_foot_heel_left" class="foot" pos="-0.0905 0.0669435 -0.069119"/>
                  <geom class="visual_dark" type="box" size="0.1135 0.0669435 0.025" pos="0.023 0 -0.049119"/>
                  <geom class="visual_dark" type="box" size="0.05 0.04 0.01" pos="0.1225 0 -0.0641"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- One position servo per joint, in the DRC joint order (atlas_msgs/AtlasState, v5). The force
       limit is each joint's actuatorfrcrange: the reference's effort limit. -->
  <actuator>
    <position name="back_bkz" joint="back_bkz" class="servo_back"/>
    <position name="back_bky" joint="back_bky" class="servo_back"/>
    <position name="back_bkx" joint="back_bkx" class="servo_back"/>
    <position name="neck_ry" joint="neck_ry" class="servo_neck"/>
    <position name="l_leg_hpz" joint="l_leg_hpz" class="servo_hip_yaw"/>
    <position name="l_leg_hpx" joint="l_leg_hpx" class="servo_leg_roll"/>
    <position name="l_leg_hpy" joint="l_leg_hpy" class="servo_leg_pitch"/>
    <position name="l_leg_kny" joint="l_leg_kny" class="servo_leg_pitch"/>
    <position name="l_leg_aky" joint="l_leg_aky" class="servo_leg_pitch"/>
    <position name="l_leg_akx" joint="l_leg_akx" class="servo_leg_roll"/>
    <position name="r_leg_hpz" joint="r_leg_hpz" class="servo_hip_yaw"/>
    <position name="r_leg_hpx" joint="r_leg_hpx" class="servo_leg_roll"/>
    <position name="r_leg_hpy" joint="r_leg_hpy" class="servo_leg_pitch"/>
    <position name="r_leg_kny" joint="r_leg_kny" class="servo_leg_pitch"/>
    <position name="r_leg_aky" joint="r_leg_aky" class="servo_leg_pitch"/>
    <position name="r_leg_akx" joint="r_leg_akx" class="servo_leg_roll"/>
    <position name="l_arm_shz" joint="l_arm_shz" class="servo_shoulder"/>
    <position name="l_arm_shx" joint="l_arm_shx" class="servo_shoulder"/>
    <position name="l_arm_ely" joint="l_arm_ely" class="servo_elbow"/>
    <position name="l_arm_elx" joint="l_arm_elx" class="servo_elbow"/>
    <position name="l_arm_wry" joint="l_arm_wry" class="servo_wrist"/>
    <position name="l_arm_wrx" joint="l_arm_wrx" class="servo_wrist"/>
    <position name="l_arm_wry2" joint="l_arm_wry2" class="servo_wrist"/>
    <position name="r_arm_shz" joint="r_arm_shz" class="servo_shoulder"/>
    <position name="r_arm_shx" joint="r_arm_shx" class="servo_shoulder"/>
    <position name="r_arm_ely" joint="r_arm_ely" class="servo_elbow"/>
    <position name="r_arm_elx" joint="r_arm_elx" class="servo_elbow"/>
    <position name="r_arm_wry" joint="r_arm_wry" class="servo_wrist"/>
    <position name="r_arm_wrx" joint="r_arm_wrx" class="servo_wrist"/>
    <position name="r_arm_wry2" joint="r_arm_wry2" class="servo_wrist"/>
  </actuator>
</mujoco>
