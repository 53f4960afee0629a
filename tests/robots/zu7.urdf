<?xml version="1.0"?>
<!-- JAKA Zu 7 chain written from config/robots/jaka-zu7.toml's D-H table by planning/kinematics/dh.py
     dh_to_urdf (metres). Test fixture: the wrist joints 4-5 declare 2 pi rad/s (above the servo
     cap) and joint 6 velocity 0, i.e. none (its robot TOML, zu7-urdf.toml, supplies it). -->
<robot name="zu7-urdf">
  <link name="base_link"/>
  <link name="link1"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071800001" upper="6.2831853071800001" velocity="3.1400000000000001" effort="100"/>
  </joint>
  <link name="link2"/>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.12015" rpy="1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.4835298641950001" upper="4.6251225177849999" velocity="3.1400000000000001" effort="100"/>
  </joint>
  <link name="link3"/>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.36 0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909899999" upper="3.0543261909899999" velocity="3.1400000000000001" effort="100"/>
  </joint>
  <link name="link4"/>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.3035 0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.4835298641950001" upper="4.6251225177849999" velocity="6.2831853071795862" effort="100"/>
  </joint>
  <link name="link5"/>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.11501" rpy="1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071800001" upper="6.2831853071800001" velocity="6.2831853071795862" effort="100"/>
  </joint>
  <link name="link6"/>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.1135" rpy="1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071800001" upper="6.2831853071800001" velocity="0" effort="100"/>
  </joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <parent link="link6"/><child link="flange"/>
    <origin xyz="0 0 0.107" rpy="0 -0 0"/>
  </joint>
</robot>
