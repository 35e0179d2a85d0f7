<?xml version="1.0"?>
<!-- The planar 2R arm of planar_2r.urdf (two 0.5 m links about z) with collision geometry:
     each link a 0.5 x 0.06 x 0.06 m box along its x, the base a cylinder of radius 0.06 m.
     Joint limits +-pi, 2 rad/s. -->
<robot name="planar_2r_collision">
  <link name="base_link">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.1"/></geometry></collision>
  </link>
  <link name="link1">
    <collision><origin xyz="0.25 0 0" rpy="0 0 0"/><geometry><box size="0.5 0.06 0.06"/></geometry></collision>
  </link>
  <link name="link2">
    <collision><origin xyz="0.25 0 0" rpy="0 0 0"/><geometry><box size="0.5 0.06 0.06"/></geometry></collision>
  </link>
  <link name="tool"/>
  <joint name="alpha" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="10" velocity="2.0"/>
  </joint>
  <joint name="beta" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="10" velocity="2.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/><child link="tool"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
</robot>
