cmake_minimum_required(VERSION 3.18)
project(aastar_native LANGUAGES CXX)

# The compiled search and checks of aastar_ros, as two Python extension modules of the package aastar_native:
#   _search  the search (no dependency beyond Python)
#   _robot   the state and motion checks and the workspace guide (Pinocchio + Coal)
#   _clearance  the distance queries of the trajectory step (Pinocchio + Coal)
#   _trajectory the replay of the trajectory step (no dependency beyond Python)
#   _cartesian  the loops of a straight tool move (Pinocchio)
# Built by scripts/setup_env.sh into the project venv, or by colcon in a ROS workspace.

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
# The search must round exactly as the Python reference: no fused multiply-add, no reassociation.
add_compile_options(-ffp-contract=off)
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH TRUE)

find_package(ament_cmake QUIET)
# colcon users pass -DPython3_EXECUTABLE (as for the interface package): the same interpreter here.
if(DEFINED Python3_EXECUTABLE AND NOT DEFINED Python_EXECUTABLE)
  set(Python_EXECUTABLE "${Python3_EXECUTABLE}")
endif()
find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _nb_status)
if(NOT _nb_status EQUAL 0)
  message(FATAL_ERROR "nanobind is not installed for ${Python_EXECUTABLE} (pip install nanobind)")
endif()
find_package(nanobind CONFIG REQUIRED)

# Pinocchio and Coal: a ROS install's, else the pin wheel's (its CMake configs live in site-packages/cmeel.prefix).
execute_process(COMMAND "${Python_EXECUTABLE}" -c
                "import os, sysconfig; print(os.path.join(sysconfig.get_paths()['purelib'], 'cmeel.prefix'))"
                OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE)
if(EXISTS "${_cmeel_prefix}")
  list(APPEND CMAKE_PREFIX_PATH "${_cmeel_prefix}")
endif()
find_package(pinocchio REQUIRED)
find_package(coal REQUIRED)

nanobind_add_module(_search NB_STATIC src/search.cpp)
nanobind_add_module(_robot NB_STATIC src/robot.cpp)
target_link_libraries(_robot PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_collision coal::coal)
# The trajectory step's distance queries (Pinocchio + Coal).
nanobind_add_module(_clearance NB_STATIC src/clearance.cpp)
target_link_libraries(_clearance PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_collision coal::coal)
# The trajectory step's replay (no dependency beyond Python).
nanobind_add_module(_trajectory NB_STATIC src/trajectory.cpp)
# The straight tool move's loops: the steps' Newton solutions, the link's positions, the chord test (Pinocchio).
nanobind_add_module(_cartesian NB_STATIC src/cartesian.cpp)
target_link_libraries(_cartesian PRIVATE pinocchio::pinocchio_default)

set(AASTAR_NATIVE_PYTHON_DIR "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/site-packages"
    CACHE STRING "Install folder of the Python package, relative to the prefix")
install(TARGETS _search _robot _clearance _trajectory _cartesian DESTINATION "${AASTAR_NATIVE_PYTHON_DIR}/aastar_native")
install(FILES aastar_native/__init__.py DESTINATION "${AASTAR_NATIVE_PYTHON_DIR}/aastar_native")

if(ament_cmake_FOUND)
  ament_package()
endif()
