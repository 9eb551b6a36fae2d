<?xml version="1.0"?>
<robot name="heave_hil_crane">
  <link name="platform">
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0" />
      <geometry>
        <box size="1.8 1.2 0.06" />
      </geometry>
      <material name="platform_color">
        <color rgba="0.47 0.51 0.55 1" />
      </material>
    </visual>
  </link>
  <link name="crane_base" />
  <link name="link1">
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0" />
      <geometry>
        <box size="1 0.08 0.08" />
      </geometry>
      <material name="link1_color">
        <color rgba="0.95 0.6 0.1 1" />
      </material>
    </visual>
  </link>
  <link name="link2">
    <visual>
      <origin xyz="0.3 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.6 0.07 0.07" />
      </geometry>
      <material name="link2_color">
        <color rgba="0.95 0.6 0.1 1" />
      </material>
    </visual>
  </link>
  <link name="telescope">
    <visual>
      <origin xyz="0.35 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.5 0.05 0.05" />
      </geometry>
      <material name="telescope_color">
        <color rgba="0.95 0.6 0.1 1" />
      </material>
    </visual>
  </link>
  <link name="pendulum">
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.5 0.01 0.01" />
      </geometry>
      <material name="pendulum_color">
        <color rgba="0.47 0.51 0.55 1" />
      </material>
    </visual>
  </link>
  <link name="payload">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.06" />
      </geometry>
      <material name="payload_color">
        <color rgba="0.2 0.5 0.9 1" />
      </material>
    </visual>
  </link>
  <joint name="base" type="fixed">
    <parent link="platform" />
    <child link="crane_base" />
    <origin xyz="0.0 0.0 0.25" rpy="0 0 0" />
  </joint>
  <joint name="q1" type="revolute">
    <parent link="crane_base" />
    <child link="link1" />
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
    <axis xyz="0 -1 0" />
    <limit lower="0.3490658503988659" upper="1.9198621771937625" effort="1e6" velocity="10" />
  </joint>
  <joint name="q2" type="revolute">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="1.0 0.0 0.0" rpy="0 0 0" />
    <axis xyz="0 1 0" />
    <limit lower="0.0" upper="2.0943951023931953" effort="1e6" velocity="10" />
  </joint>
  <joint name="q3" type="prismatic">
    <parent link="link2" />
    <child link="telescope" />
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0.0" upper="0.5" effort="1e6" velocity="10" />
  </joint>
  <joint name="payload_swing" type="revolute">
    <parent link="telescope" />
    <child link="pendulum" />
    <origin xyz="0.6 0.0 0.0" rpy="0 0 0" />
    <axis xyz="0 -1 0" />
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="1e6" velocity="10" />
  </joint>
  <joint name="payload_fixed" type="fixed">
    <parent link="pendulum" />
    <child link="payload" />
    <origin xyz="0.5 0.0 0.0" rpy="0 0 0" />
  </joint>
</robot>
