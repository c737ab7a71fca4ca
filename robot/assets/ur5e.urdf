<?xml version="1.0"?>
<!--
  Universal Robots UR5e with a generic parallel gripper, for trex.

  Kinematics: written by hand from the published UR5e DH parameters
    d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 (metres),
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0],
  in the frame conventions of ROS-Industrial / Universal_Robots ur_description:
    - base_link is rotated 180 deg about z from the DH base frame (the UR controller's "base"
      frame, also given below as the link `base`); base_link_inertia is the DH base frame.
    - each joint origin is Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i) of the DH table, so every
      *_link frame after a joint is the DH frame of that joint, and wrist_3_link is DH frame 6.
    - flange: x out of the flange (ROS-Industrial convention); tool0: z out of the flange,
      coincident with wrist_3_link.
  Limits: +-2 pi on every joint except the elbow (+-pi); 180 deg/s on every joint; effort as in
  ur_description (150 N m for the base, shoulder and elbow, 28 N m for the wrists).

  Collision geometry: one or two primitives per link, sized from the UR5e's outline (joint
  housings about 0.13 m across at the base, shoulder and elbow, 0.09 m at the wrists; tubes
  0.10 m and 0.09 m across). Cylinders coaxial with a joint axis are put on whichever link is
  convenient: rotating about their own axis does not move them.

  Gripper: a generic parallel-jaw gripper on tool0 (not a specific product). Body 0.10 m long,
  fingers 0.05 m long (flange to fingertip 0.15 m), stroke 0.085 m. The finger joints are
  prismatic with 0 = fully open; a kinematic chain from base_link to tcp does not pass through
  them. tcp sits on the gripper axis at the middle of the 30 mm finger pads, 15 mm in from the
  fingertips: z is the approach direction (out of the gripper), y the finger-closing direction.

  No inertial data: this file is for kinematics and collision only.
-->
<robot name="ur5e_parallel_gripper">

  <!-- ===================== arm ===================== -->

  <link name="base_link"/>

  <link name="base_link_inertia">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.076" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.076" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/>
    <child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>

  <!-- The UR controller's base frame (the DH base), as in ur_description. -->
  <link name="base"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>

  <!-- z: shoulder pan axis (vertical). -->
  <link name="shoulder_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>

  <!-- z: shoulder lift axis; x points from the elbow to the shoulder (a2 < 0). The tube runs
       0.138 m along the axis, on the same side as the wrist (d4 > 0). -->
  <link name="upper_arm_link">
    <visual>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </visual>
    <visual>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.425"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.425"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>

  <!-- z: elbow axis. The elbow housing spans both tubes (upper arm at z 0.138, forearm at
       z 0.007); the forearm tube runs to the wrist 1 axis at x = a3. -->
  <link name="forearm_link">
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.24"/></geometry>
    </visual>
    <visual>
      <origin xyz="-0.1961 0 0.007" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.3922"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.24"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.1961 0 0.007" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.3922"/></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
  </joint>

  <!-- z: wrist 1 axis; the origin is where the wrist 2 axis crosses it. The housing reaches
       back to the forearm tube (z -0.126) and past the wrist 2 axis by its radius. -->
  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 0 -0.0425" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.185"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0425" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.185"/></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>

  <!-- z: wrist 2 axis; the wrist 1 axis crosses it at z = -d5, the wrist 3 axis at the origin. -->
  <link name="wrist_2_link">
    <visual>
      <origin xyz="0 0 -0.003" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.003" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>

  <!-- z: wrist 3 axis, origin on the flange face (d6 out from the wrist 2 axis). -->
  <link name="wrist_3_link">
    <visual>
      <origin xyz="0 0 -0.026" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.052"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.026" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.052"/></geometry>
    </collision>
  </link>
  <!-- rpy (-pi/2, 0, 0) is the same rotation as ur_description's (pi/2, pi, pi). -->
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>

  <link name="flange"/>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
  </joint>

  <link name="tool0"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>

  <!-- ===================== gripper ===================== -->

  <!-- Frame = tool0. A coupling disc, then the body box; the fingers open along y. -->
  <link name="gripper_base_link">
    <visual>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.0575" rpy="0 0 0"/>
      <geometry><box size="0.07 0.125 0.085"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.0575" rpy="0 0 0"/>
      <geometry><box size="0.07 0.125 0.085"/></geometry>
    </collision>
  </link>
  <joint name="tool0-gripper_base" type="fixed">
    <parent link="tool0"/>
    <child link="gripper_base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Finger frames sit at the finger centres; at 0 the inner faces are 0.0425 m off the axis
       (0.085 m open), positive travel closes. -->
  <link name="gripper_left_finger">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.05"/></geometry>
    </collision>
  </link>
  <joint name="gripper_left_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_left_finger"/>
    <origin xyz="0 0.0485 0.125" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.0425" effort="100" velocity="0.1"/>
  </joint>

  <link name="gripper_right_finger">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.012 0.05"/></geometry>
    </collision>
  </link>
  <joint name="gripper_right_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_right_finger"/>
    <origin xyz="0 -0.0485 0.125" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0425" effort="100" velocity="0.1"/>
    <mimic joint="gripper_left_finger_joint" multiplier="1" offset="0"/>
  </joint>

  <!-- Tool centre point: between the finger pads, 0.135 m out from tool0. -->
  <link name="tcp"/>
  <joint name="gripper_base-tcp" type="fixed">
    <parent link="gripper_base_link"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.135" rpy="0 0 0"/>
  </joint>

</robot>
