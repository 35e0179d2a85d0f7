<?xml version="1.0"?>
<!-- 6-DoF arm from the published UR5e standard DH parameters (Universal Robots):
     d1=0.1625 a2=-0.425 a3=-0.3922 d4=0.1333 d5=0.0997 d6=0.0996, alpha=(pi/2,0,0,pi/2,-pi/2,0).
     Joint i origin = Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i) (DH link i-1 then the joint offset),
     axis z, so FK equals the DH product exactly. Position limits +-2pi, 180 deg/s.
     Collision geometry (for the collision_free examples): cylinders along the DH links
     (upper arm r 0.055 m, forearm r 0.045 m, wrists r 0.04 m), a cylinder base and shoulder,
     and a 0.06 x 0.06 x 0.12 m box tool on tool0. -->
<robot name="arm6_collision">
  <link name="base_link">
    <collision><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.06"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.065" length="0.15"/></geometry></collision>
  </link>
  <link name="upper_arm_link">
    <collision><origin xyz="-0.2125 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.055" length="0.425"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <collision><origin xyz="-0.1961 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.045" length="0.3922"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <collision><origin xyz="0 -0.05 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry></collision>
    <collision><origin xyz="0 0 -0.0667" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.1333"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <collision><origin xyz="0 0.035 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.04" length="0.07"/></geometry></collision>
  </link>
  <link name="wrist_3_link"/>
  <link name="tool0">
    <collision><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.12"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 -0 0.16250000000000001" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 -0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.42499999999999999 -0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.39219999999999999 -0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 -0.099699999999999997 6.1048642937495555e-18" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0.099599999999999994 6.0987410597538183e-18" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1416"/>
  </joint>
  <joint name="flange_tool0" type="fixed"><parent link="wrist_3_link"/><child link="tool0"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <gazebo reference="tool0"><material>Gazebo/Grey</material></gazebo>
</robot>
