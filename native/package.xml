<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aastar_native</name>
  <version>0.1.0</version>
  <description>
    The compiled search and collision checks of aastar_ros (Adaptive AA* over a lattice, Pinocchio + Coal
    state and motion checks, the workspace guide) as Python extension modules.
  </description>
  <maintainer email="maintainer@aastar-ros.org">aastar_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <build_depend>pinocchio</build_depend>
  <build_depend>coal</build_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>coal</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
