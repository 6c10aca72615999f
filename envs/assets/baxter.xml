<!--
  Baxter for the APF reaching task. Written for apfjax from the Rethink URDF numbers;
  primitive geoms only (no meshes). The torso and pedestal obstacles are fitted to
  the Rethink collision meshes (copies in tests/data/meshes/).

  Frames
    base          the URDF torso frame, lifted 0.9242 m so that the floor is z = 0.
    origin        site at the right S0 joint frame for q = 0 (yaw -45 deg from the torso):
                  every task position is expressed in this frame.
    tip           site at the right_hand flange, 0.11355 m past W2.

  Collision groups (contype / conaffinity bits)
    right arm     contype 1; the env adds bit 2 for collision="full".
    torso, pedestal                    conaffinity 1  (the authors' set)
    head, left arm, floor              conaffinity 2  (added by the "full" set)
    goal marker                        0 / 0: never collides.
  All obstacle geoms are capsules, spheres or a plane: in MJX a box goes through the
  convex path, which on the 2-core CPU made kinematics + collision 2.7x slower when the
  torso slabs and pedestal foot were boxes.
-->
<mujoco model="baxter_reach">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>
  <option timestep="0.05" iterations="2" ls_iterations="4" integrator="implicitfast">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" armature="0.01" damping="0.7"/>
    <geom contype="0" conaffinity="0" rgba="0.6 0.1 0.1 1" density="0"/>
    <default class="arm">
      <geom type="capsule" size="0.06" contype="1" conaffinity="0" rgba="0.75 0.15 0.15 1"/>
    </default>
    <default class="obstacle">
      <geom type="capsule" contype="0" conaffinity="1" rgba="0.25 0.25 0.28 1"/>
    </default>
    <default class="extra">
      <geom type="capsule" contype="0" conaffinity="2" rgba="0.45 0.45 0.5 1"/>
    </default>
    <position kp="1000" kv="130"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="4 4" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="1 -1 3" dir="-0.3 0.3 -1" directional="true"/>
    <geom name="floor" class="extra" type="plane" size="3 3 0.1" material="grid" rgba="1 1 1 1"/>

    <body name="base" pos="0 0 0.9242">
      <!-- Torso and pedestal: capsules and spheres fitted to the cross-sections of the
           Rethink collision meshes (base_link_collision, pedestal_link_collision), torso
           frame. The mesh test (tests/test_mesh_collision.py) checks the fit. -->
      <!-- pedestal column (round, r 0.16 about the torso's z axis, z below -0.06) and the
           round torso base on top of it (r 0.1525, z -0.06..0.04), as one column -->
      <geom name="torso_column" class="obstacle" size="0.16" fromto="0 0 -0.60 0 0 0.04"/>
      <!-- shoulder block in front of the spine: x -0.01..0.137, z 0.055..0.193, out to
           |y| = 0.335 where each arm mount ends it in a half circle (r 0.07 about
           x 0.064, |y| 0.265). Two capsules cannot match its square section: the low one's
           height, radius and length give the best collision verdict of those measured. -->
      <geom name="torso_shoulder_low" class="obstacle" size="0.07" fromto="0.065 -0.275 0.09 0.065 0.275 0.09"/>
      <geom name="torso_shoulder_high" class="obstacle" size="0.07" fromto="0.065 -0.255 0.135 0.065 0.255 0.135"/>
      <!-- the tube (r 0.014) that runs round the front of the block's top plate, 1.5 cm
           in front of the block: its straight front part, the part the arm meets -->
      <geom name="torso_bar_front" class="obstacle" size="0.014" fromto="0.184 -0.07 0.186 0.184 0.07 0.186"/>
      <!-- back slab: x -0.21..-0.03, |y| <= 0.16, z 0.04..0.54 -->
      <geom name="torso_back_right" class="obstacle" size="0.095" fromto="-0.115 -0.07 0.135 -0.115 -0.07 0.44"/>
      <geom name="torso_back_left" class="obstacle" size="0.095" fromto="-0.115 0.07 0.135 -0.115 0.07 0.44"/>
      <!-- chest ridge in front of the slab: x -0.02..0.12, |y| <= 0.04..0.07, z 0.2..0.54 -->
      <geom name="torso_ridge" class="obstacle" size="0.06" fromto="0.05 0 0.26 0.05 0 0.48"/>
      <!-- neck plate (x -0.20..0.12, |y| <= 0.04, z 0.535..0.58) on the torso's flat top
           (z 0.535), and the post that leans forward from it to the head (z 0.58..0.72,
           11 cm deep, 8 cm wide): least-depth fits to the mesh around them -->
      <geom name="torso_neck" class="obstacle" size="0.05" fromto="-0.172 0 0.534 0.077 0 0.534"/>
      <geom name="torso_post" class="obstacle" size="0.05" fromto="-0.141 0 0.584 -0.053 0 0.718"/>
      <!-- head: an upright cylinder on the post, r 0.08 about (0.06, 0), z 0.714..0.875.
           The core capsule has its radius and stops 3/4 of it short of each flat face
           (its ends then stay within 2 cm of the faces and the rims). Two thin capsules
           (r 0.015) trace the top rim on the right, from 135 to 45 degrees right of the
           front, where the raised arm passes it; they stand 4 mm proud of its faces. -->
      <geom name="torso_head" class="obstacle" size="0.08" fromto="0.06 0 0.774 0.06 0 0.815"/>
      <geom name="torso_head_rim_back" class="obstacle" size="0.015" fromto="0.0109 -0.0491 0.8644 0.06 -0.0694 0.8644"/>
      <geom name="torso_head_rim_front" class="obstacle" size="0.015" fromto="0.06 -0.0694 0.8644 0.1091 -0.0491 0.8644"/>
      <!-- pedestal plate (z -0.75..-0.66): the centre under the column, arms to the four feet -->
      <geom name="pedestal_plate_a" class="obstacle" size="0.045" fromto="-0.42 -0.34 -0.705 0.34 0.34 -0.705"/>
      <geom name="pedestal_plate_b" class="obstacle" size="0.045" fromto="-0.42 0.34 -0.705 0.34 -0.34 -0.705"/>
      <!-- pedestal legs at the corners, z -0.924..-0.75 -->
      <geom name="pedestal_foot_back_right" class="obstacle" type="sphere" size="0.09" pos="-0.41 -0.30 -0.835"/>
      <geom name="pedestal_foot_back_left" class="obstacle" type="sphere" size="0.09" pos="-0.41 0.30 -0.835"/>
      <geom name="pedestal_foot_front_right" class="obstacle" type="sphere" size="0.09" pos="0.33 -0.31 -0.835"/>
      <geom name="pedestal_foot_front_left" class="obstacle" type="sphere" size="0.09" pos="0.33 0.31 -0.835"/>

      <!-- head collision spheres r=0.22 at (-0.07, -/+0.04, 0) in a frame at (0.11, 0, 0.75) -->
      <geom name="head" class="extra" size="0.22" fromto="0.04 -0.04 0.75 0.04 0.04 0.75"/>

      <!-- ================= right arm =================
           Each collision capsule lies on its URDF collision cylinder (same axis and
           radius r). Where the link's cylinder ends, the capsule's segment stops 3/4 r
           short of the flat end, so its rounded end reaches r/4 past the end on the axis
           and falls r/4 short at the rim: the least largest gap either way. Where a
           coaxial cylinder of the same radius continues the link (upper elbow, upper
           forearm) the segment runs to the end. The wrist's end at the hand stops only
           r/4 short: the thinner hand leaves the wrist's rim exposed, and at 3/4 r the
           wrist misses 2% of the contacts the cylinders make at the task's poses. -->
      <body name="right_arm_mount" pos="0.024645 -0.219645 0.118588" euler="0 0 -0.7854">
        <site name="origin" pos="0.055695 0 0.011038" size="0.02" rgba="0 0 1 0.5"/>
        <body name="right_upper_shoulder" pos="0.055695 0 0.011038" gravcomp="1">
          <inertial pos="0.01783 0.00086 0.19127" mass="5.70044" diaginertia="0.047 0.038 0.036"/>
          <joint name="right_s0" range="-1.70167993878 1.70167993878"/>
          <geom name="r_upper_shoulder" class="arm" fromto="0 0 0 0 0 0.2722"/>
          <body name="right_lower_shoulder" pos="0.069 0 0.27035" euler="-1.57079632679 0 0" gravcomp="1">
            <inertial pos="0.06845 0.00269 -0.00529" mass="3.22698" diaginertia="0.027 0.028 0.012"/>
            <joint name="right_s1" range="-2.147 1.047"/>
            <geom name="r_lower_shoulder" class="arm" fromto="0 0 -0.06 0 0 0.06"/>
            <body name="right_upper_elbow" pos="0.102 0 0" euler="1.57079632679 0 1.57079632679" gravcomp="1">
              <inertial pos="-0.00276 0.00132 0.18086" mass="4.31272" diaginertia="0.027 0.024 0.012"/>
              <joint name="right_e0" range="-3.05417993878 3.05417993878"/>
              <geom name="r_upper_elbow" class="arm" fromto="0 0 -0.062 0 0 0"/>
              <!-- right_upper_elbow_visual: coaxial with e0, 0.107 along lower_shoulder x -->
              <geom name="r_upper_elbow_long" class="arm" fromto="0 0 0.005 0 0 0.233"/>
              <body name="right_lower_elbow" pos="0.069 0 0.26242" euler="-1.57079632679 -1.57079632679 0" gravcomp="1">
                <inertial pos="0.02611 0.00159 -0.01117" mass="2.07206" diaginertia="0.007 0.013 0.010"/>
                <joint name="right_e1" range="-0.05 2.618"/>
                <geom name="r_lower_elbow" class="arm" fromto="0 0 -0.005 0 0 0.005"/>
                <body name="right_upper_forearm" pos="0.10359 0 0" euler="1.57079632679 0 1.57079632679" gravcomp="1">
                  <inertial pos="-0.00168 0.0046 0.13952" mass="2.24665" diaginertia="0.017 0.016 0.004"/>
                  <joint name="right_w0" range="-3.059 3.059"/>
                  <geom name="r_upper_forearm" class="arm" fromto="0 0 -0.043 0 0 0"/>
                  <!-- right_upper_forearm_visual: coaxial with w0, 0.088 along lower_elbow x -->
                  <geom name="r_upper_forearm_long" class="arm" fromto="0 0 -0.01559 0 0 0.21141"/>
                  <body name="right_lower_forearm" pos="0.01 0 0.2707" euler="-1.57079632679 -1.57079632679 0" gravcomp="1">
                    <inertial pos="0.06041 0.00697 0.006" mass="1.60979" diaginertia="0.003 0.005 0.004"/>
                    <joint name="right_w1" range="-1.57079632679 2.094"/>
                    <geom name="r_lower_forearm" class="arm" fromto="0 0 -0.005 0 0 0.005"/>
                    <body name="right_wrist" pos="0.115975 0 0" euler="1.57079632679 0 1.57079632679" gravcomp="1">
                      <inertial pos="0.00198 0.00125 0.01855" mass="0.35093" diaginertia="0.0003 0.0003 0.0004"/>
                      <joint name="right_w2" range="-3.059 3.059"/>
                      <geom name="r_wrist" class="arm" fromto="0 0 -0.0375 0 0 0.0675"/>
                      <body name="right_hand" pos="0 0 0.11355" gravcomp="1">
                        <inertial pos="0.01093 0.00042 -0.01532" mass="0.19125" diaginertia="0.0002 0.0002 0.0003"/>
                        <geom name="r_hand" class="arm" size="0.04" fromto="0 0 -0.0464 0 0 -0.03"/>
                        <site name="tip" pos="0 0 0" size="0.015" rgba="0 1 0 1"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= left arm (static, q = 0) ================= -->
      <body name="left_arm_mount" pos="0.024645 0.219645 0.118588" euler="0 0 0.7854">
        <body name="left_upper_shoulder" pos="0.055695 0 0.011038">
          <geom name="l_upper_shoulder" class="extra" size="0.06" fromto="0 0 0 0 0 0.2722"/>
          <body name="left_lower_shoulder" pos="0.069 0 0.27035" euler="-1.57079632679 0 0">
            <geom name="l_lower_shoulder" class="extra" size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
            <body name="left_upper_elbow" pos="0.102 0 0" euler="1.57079632679 0 1.57079632679">
              <geom name="l_upper_elbow" class="extra" size="0.06" fromto="0 0 -0.107 0 0 0.278"/>
              <body name="left_lower_elbow" pos="0.069 0 0.26242" euler="-1.57079632679 -1.57079632679 0">
                <geom name="l_lower_elbow" class="extra" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
                <body name="left_upper_forearm" pos="0.10359 0 0" euler="1.57079632679 0 1.57079632679">
                  <geom name="l_upper_forearm" class="extra" size="0.06" fromto="0 0 -0.088 0 0 0.25641"/>
                  <body name="left_lower_forearm" pos="0.01 0 0.2707" euler="-1.57079632679 -1.57079632679 0">
                    <geom name="l_lower_forearm" class="extra" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
                    <body name="left_wrist" pos="0.115975 0 0" euler="1.57079632679 0 1.57079632679">
                      <geom name="l_wrist" class="extra" size="0.06" fromto="0 0 -0.0825 0 0 0.1136"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- goal marker: a 0.1 m cube that is only drawn; its pose is set through mocap_pos -->
    <body name="goal" mocap="true" pos="0 0 0">
      <geom name="goal" type="box" size="0.05 0.05 0.05" rgba="0.5 0.5 0.5 0.4" contype="0" conaffinity="0" group="2"/>
    </body>
  </worldbody>

  <contact>
    <exclude body1="base" body2="right_upper_shoulder"/>
    <exclude body1="base" body2="right_lower_shoulder"/>
  </contact>

  <actuator>
    <!-- used only by step_mode="dynamic"; position servos on all seven joints, tracking a
         setpoint that walks to the target at 1.5 rad/s (the env's joint_speed_limit).
         kp 1000, kv 130 on S0..E1 keep S0 and S1 critically damped or more
         (kv >= 2 sqrt(kp I), I = 3.9 and 3.1 kg m^2 with the arm stretched out at q = 0).
         No forcerange: at the 0.05 s timestep the implicit integrator applies
         kp (ctrl - q) - kv qdot_next, but forcerange clamps kp (ctrl - q) - kv qdot, the force
         at the start of the step; and C MuJoCo drops a clamped actuator's damping from the
         implicit step where MJX keeps it, so the two would integrate different equations.
         The applied servo torques stay below the authors' joint force limits (S0, S1 100;
         E0, E1 50; wrist 15 N m) on random actions: see the README. -->
    <position name="a_s0" joint="right_s0" ctrlrange="-1.70167993878 1.70167993878"/>
    <position name="a_s1" joint="right_s1" ctrlrange="-2.147 1.047"/>
    <position name="a_e0" joint="right_e0" ctrlrange="-3.05417993878 3.05417993878"/>
    <position name="a_e1" joint="right_e1" ctrlrange="-0.05 2.618"/>
    <position name="a_w0" joint="right_w0" ctrlrange="-3.059 3.059" kp="60" kv="8"/>
    <position name="a_w1" joint="right_w1" ctrlrange="-1.57079632679 2.094" kp="60" kv="8"/>
    <position name="a_w2" joint="right_w2" ctrlrange="-3.059 3.059" kp="60" kv="8"/>
  </actuator>
</mujoco>
