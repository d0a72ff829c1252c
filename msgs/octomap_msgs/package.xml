<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>octomap_msgs</name>
  <version>2.0.0</version>
  <description>Interface definitions of OctoMap octrees: the types of octomap_msgs 2.0.0 of OctoMap/octomap_msgs (branch ros2),
    with the same fields, constants and type hashes, for a set-up without a ROS installation.
    Generates nothing where another installation provides octomap_msgs; see docs/setup.md of aastar_ros.</description>
  <maintainer email="maintainer@aastar-ros.org">aastar_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
