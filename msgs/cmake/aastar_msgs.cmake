# Shared CMake helpers of the message packages under msgs/ (included by each package's CMakeLists.txt).

# aastar_msgs_provided_elsewhere(<result>)
# Set <result> to the prefix of another installation whose ament index lists this
# project (e.g. /opt/ros/jazzy, or an underlay workspace), or to "" if there is none.
# Our own install prefix (a previous build of this package) does not count.
function(aastar_msgs_provided_elsewhere result)
  set(_found "")
  get_filename_component(_own "${CMAKE_INSTALL_PREFIX}" REALPATH)
  string(REPLACE ":" ";" _prefixes "$ENV{AMENT_PREFIX_PATH}")
  foreach(_prefix IN LISTS _prefixes)
    if(_prefix STREQUAL "")
      continue()
    endif()
    get_filename_component(_real "${_prefix}" REALPATH)
    if(_real STREQUAL _own)
      continue()
    endif()
    if(EXISTS "${_prefix}/share/ament_index/resource_index/packages/${PROJECT_NAME}")
      set(_found "${_prefix}")
      break()
    endif()
  endforeach()
  set(${result} "${_found}" PARENT_SCOPE)
endfunction()

# aastar_msgs_skip_if_provided_elsewhere()
# Set AASTAR_MSGS_SKIPPED to TRUE, and say so, when another installation provides this
# project (see above) and AASTAR_MSGS_FORCE_BUILD is not set; the caller then returns
# before generating anything. Otherwise set it to FALSE.
macro(aastar_msgs_skip_if_provided_elsewhere)
  option(AASTAR_MSGS_FORCE_BUILD "Build this message package even where another installation provides it" OFF)
  set(AASTAR_MSGS_SKIPPED FALSE)
  if(NOT AASTAR_MSGS_FORCE_BUILD)
    aastar_msgs_provided_elsewhere(_aastar_msgs_elsewhere)
    if(_aastar_msgs_elsewhere)
      message(STATUS "${PROJECT_NAME}: already provided by ${_aastar_msgs_elsewhere}; "
        "generating nothing, that package is used (-DAASTAR_MSGS_FORCE_BUILD=ON builds this one)")
      set(AASTAR_MSGS_SKIPPED TRUE)
    endif()
  endif()
endmacro()

# aastar_msgs_drop_missing_include_dirs()
# The message packages from PyPI export an include directory of the machine that
# built the wheels, which does not exist here; CMake then fails the generate step.
# Drop include directories that do not exist from every imported target of this
# directory (generator expressions are kept). With a regular ROS install every
# entry exists and this changes nothing.
function(aastar_msgs_drop_missing_include_dirs)
  get_directory_property(_targets IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _includes)
      continue()
    endif()
    set(_kept "")
    set(_dropped FALSE)
    foreach(_dir IN LISTS _includes)
      if(_dir MATCHES "\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        set(_dropped TRUE)
      endif()
    endforeach()
    if(_dropped)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

# aastar_msgs_python_only()
# With -DAASTAR_MSGS_PYTHON_ONLY=ON, drop rosidl's C++ generators and typesupports before
# rosidl_generate_interfaces(): what is left is the C code, its typesupports and the Python
# package, all that rclpy uses. Call it after find_package(rosidl_default_generators).
# The venv's set-up (scripts/setup_env.sh) uses it: less than half the compile time. OFF
# (the default, as under colcon) builds the full package. A package built this way has no
# C++ headers, so a package built in full against it fails: build all of them the same way.
macro(aastar_msgs_python_only)
  option(AASTAR_MSGS_PYTHON_ONLY "Generate the C and Python code only (no C++ headers or typesupports)" OFF)
  if(AASTAR_MSGS_PYTHON_ONLY)
    set(_aastar_msgs_kept "")
    foreach(_aastar_msgs_ext IN LISTS AMENT_EXTENSIONS_rosidl_generate_idl_interfaces)
      if(NOT _aastar_msgs_ext MATCHES "^rosidl_(generator_cpp|typesupport_cpp|typesupport_fastrtps_cpp|typesupport_introspection_cpp):")
        list(APPEND _aastar_msgs_kept "${_aastar_msgs_ext}")
      endif()
    endforeach()
    set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces ${_aastar_msgs_kept})
    message(STATUS "${PROJECT_NAME}: C and Python only (AASTAR_MSGS_PYTHON_ONLY)")
  endif()
endmacro()
