# bench only: ProxQP (dense, header-only from the proxsuite wheel) and qpOASES (the cmeel-qpoases
# wheel's library) called from C++, so that the QP shoot-out times every solver's library call
# in C++ like the core's DAQP (leadthrough._native.DaqpBackend). Built by bench/native_solvers.py
# into bench/native/build (git-ignored); the packages come from the `bench` extra.
cmake_minimum_required(VERSION 3.18...3.31)
project(qp_shootout_native LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_BUILD_TYPE Release)
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")  # the core's flags (no -march, no vectorised ProxQP)

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import sys, pathlib; print(';'.join(sorted({str(p / 'cmeel.prefix') for p in map(pathlib.Path, sys.path) if (p / 'cmeel.prefix').is_dir()})))"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_PREFIXES)
list(APPEND CMAKE_PREFIX_PATH ${CMEEL_PREFIXES})
find_path(EIGEN3_INCLUDE_DIR Eigen/Core PATH_SUFFIXES include/eigen3 REQUIRED)
find_path(PROXSUITE_INCLUDE_DIR proxsuite/proxqp/dense/dense.hpp PATH_SUFFIXES include REQUIRED)
find_package(qpOASES CONFIG REQUIRED)
message(STATUS "Eigen ${EIGEN3_INCLUDE_DIR}, ProxSuite ${PROXSUITE_INCLUDE_DIR}, qpOASES ${qpOASES_VERSION} ${qpOASES_LIBRARY}")

nanobind_add_module(_qp_shootout NB_STATIC NOMINSIZE qp_shootout.cpp)
target_include_directories(_qp_shootout SYSTEM PRIVATE ${EIGEN3_INCLUDE_DIR} ${PROXSUITE_INCLUDE_DIR} ${qpOASES_INCLUDE_DIR})
target_link_libraries(_qp_shootout PRIVATE ${qpOASES_LIBRARY})
set_target_properties(_qp_shootout PROPERTIES BUILD_RPATH "${qpOASES_LIBRARY_DIR}")
