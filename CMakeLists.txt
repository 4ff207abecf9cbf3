# The compiled real-time core: leadthrough._native (issue 15), built by scikit-build-core.
# Pinocchio and Eigen from their PyPI wheels (cmeel.prefix in the build environment). The
# algorithms (crba, rnea, Jacobians, ...) are called with the argument types that
# libpinocchio_default instantiates, and the core links that library, as Python's pinocchio does:
# compiling them in every translation unit took ~80 % of the build (docs/decisions.md).
cmake_minimum_required(VERSION 3.18...3.31)
project(leadthrough_native LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# -O2, no -march: the same instruction set (SSE2) as the Python wheels' Pinocchio
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
# DAQP's C files: the CPython extension flags its setup.py builds with (see cmake/daqp.cmake)
set(CMAKE_C_FLAGS_RELEASE "-O3 -DNDEBUG -fwrapv")
include(cmake/daqp.cmake)

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# the include directories of the pin, cmeel-boost and cmeel-eigen wheels
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import sys, pathlib; print(';'.join(sorted({str(p / 'cmeel.prefix' / 'include') for p in map(pathlib.Path, sys.path) if (p / 'cmeel.prefix' / 'include').is_dir()})))"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_INCLUDE_DIRS)
find_path(PINOCCHIO_INCLUDE_DIR pinocchio/algorithm/crba.hpp PATHS ${CMEEL_INCLUDE_DIRS} NO_DEFAULT_PATH REQUIRED)
find_path(EIGEN3_INCLUDE_DIR Eigen/Core PATHS ${CMEEL_INCLUDE_DIRS} PATH_SUFFIXES eigen3 NO_DEFAULT_PATH REQUIRED)
find_path(BOOST_INCLUDE_DIR boost/variant.hpp PATHS ${CMEEL_INCLUDE_DIRS} NO_DEFAULT_PATH REQUIRED)
message(STATUS "pinocchio headers: ${PINOCCHIO_INCLUDE_DIR}; Eigen: ${EIGEN3_INCLUDE_DIR}")
string(REPLACE "cmeel.prefix/include" "cmeel.prefix/lib" CMEEL_LIB_DIRS "${CMEEL_INCLUDE_DIRS}")
find_library(PINOCCHIO_DEFAULT_LIBRARY pinocchio_default PATHS ${CMEEL_LIB_DIRS} NO_DEFAULT_PATH REQUIRED)
message(STATUS "pinocchio's instantiated algorithms: ${PINOCCHIO_DEFAULT_LIBRARY}")

# coal is linked (the obstacle rows' distances): libcoal and its CMake config from the coal wheel
# of the build environment (cmeel.prefix/lib); at run time the module finds the runtime
# environment's libcoal beside it (site-packages/cmeel.prefix/lib, the RPATH below). pyproject
# pins coal to one minor version in both (docs/decisions.md, "coal in the core").
string(REPLACE "cmeel.prefix/include" "cmeel.prefix" CMEEL_PREFIXES "${CMEEL_INCLUDE_DIRS}")
list(APPEND CMAKE_PREFIX_PATH ${CMEEL_PREFIXES})
find_package(coal 3.0 CONFIG REQUIRED)
message(STATUS "coal ${coal_VERSION}: ${coal_DIR}")

# NOMINSIZE: nanobind would add -Os, which makes Pinocchio and Eigen ~2x slower
nanobind_add_module(_native NB_STATIC NOMINSIZE
  src/native/module.cpp
  src/native/observer.cpp
  src/native/guidance.cpp
  src/native/supervisor.cpp src/native/bind_supervisor.cpp
  src/native/distances.cpp src/native/safety_rows.cpp src/native/bind_rows.cpp
  src/native/alloc_counter.cpp
  # the QPs (26), (27) and their fallbacks, solved by DAQP's C code
  src/native/qp.cpp src/native/motion_qp.cpp src/native/relaxed_qp.cpp src/native/braking_qp.cpp
  src/native/redundancy_qp.cpp src/native/bind_qp.cpp ${DAQP_C_SOURCES}
  src/native/torque_rows.cpp src/native/bind_torque_rows.cpp
  # admittance, joint bounds (26c), references (28, 29), kinematics, the axis speed cap, the task
  src/native/admittance.cpp src/native/joint_bounds.cpp src/native/references.cpp src/native/kinematics.cpp
  src/native/axis_speed_cap.cpp src/native/task.cpp
  src/native/bind_blocks.cpp
  # the motion stage of Fig. 2 in one call
  src/native/stage.cpp src/native/bind_stage.cpp
  src/native/controller.cpp src/native/bind_controller.cpp
  # the simulated robot's servo and MuJoCo steps of a control period (MuJoCo's headers only)
  src/native/plant_period.cpp src/native/bind_plant.cpp)
# MuJoCo's headers from its wheel: the plant period reads mjData; it calls mj_step through the
# loaded library's address, so nothing links libmujoco
execute_process(COMMAND "${Python_EXECUTABLE}" -c "import mujoco, pathlib; print(pathlib.Path(mujoco.HEADERS_DIR).parent)"
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE MUJOCO_INCLUDE_DIR)
find_path(MUJOCO_HEADERS mujoco/mjdata.h PATHS ${MUJOCO_INCLUDE_DIR} NO_DEFAULT_PATH REQUIRED)
target_include_directories(_native SYSTEM PRIVATE ${MUJOCO_HEADERS} ${DAQP_INCLUDE_DIR} ${PINOCCHIO_INCLUDE_DIR} ${EIGEN3_INCLUDE_DIR} ${BOOST_INCLUDE_DIR})
# what pinocchio's CMake target pinocchio::pinocchio_default defines (pinocchioTargets.cmake):
# PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION declares the library's instantiations extern
target_compile_definitions(_native PRIVATE PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
  BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30 BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  BOOST_FUSION_INVOKE_MAX_ARITY=12)
target_compile_options(_native PRIVATE -Wall)
target_link_libraries(_native PRIVATE coal::coal ${PINOCCHIO_DEFAULT_LIBRARY})
set_target_properties(_native PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
# the allocation counter: every heap allocation the module's own code makes goes through it
target_link_options(_native PRIVATE
  "LINKER:--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc"
  "LINKER:--wrap=_Znwm,--wrap=_Znam,--wrap=_ZnwmSt11align_val_t,--wrap=_ZnamSt11align_val_t")
install(TARGETS _native LIBRARY DESTINATION leadthrough)
