# DAQP's C sources, from the pinned PyPI sdist of the `daqp` package that the Python back end
# uses (same version, so both back ends run the same solver): downloaded at configure time,
# checked against its SHA-256, unpacked into the build directory. Nothing is vendored.
# Offline: -DDAQP_SDIST=/path/to/daqp-<version>.tar.gz (the same file, the hash is checked).
# The C files are compiled with the flags of the sdist's own setup.py (-O3 and the three
# fast-math flags below), so the arithmetic is the Python package's; but without its
# -DPROFILING, which only adds DAQP's own timers (clock_gettime around the setup and the solve,
# and the time_limit check, which the core leaves off: time_limit = 0): the core times the call
# itself (src/native/qp.cpp), and the two clock reads per solve were ~4 % of a solve's ~2 us.
set(DAQP_VERSION 0.11.0)
set(DAQP_SHA256 2f27baf18d2acca14186498e651b34e0bed455627e777d3fd8ba655e7e40f920)
set(DAQP_URL "https://files.pythonhosted.org/packages/c2/5d/6ae925a74c02e68a1356a49261dc42af98fa1cda75c16428e49cb7b1f0f9/daqp-${DAQP_VERSION}.tar.gz")
set(DAQP_SDIST "" CACHE FILEPATH "a local copy of daqp-${DAQP_VERSION}.tar.gz (else downloaded from PyPI)")

set(_daqp_archive "${CMAKE_BINARY_DIR}/_deps/daqp-${DAQP_VERSION}.tar.gz")
set(_daqp_root "${CMAKE_BINARY_DIR}/_deps/daqp-${DAQP_VERSION}")
if(NOT EXISTS "${_daqp_root}/csrc/src/daqp.c")
  if(DAQP_SDIST)
    file(SHA256 "${DAQP_SDIST}" _daqp_hash)
    if(NOT _daqp_hash STREQUAL DAQP_SHA256)
      message(FATAL_ERROR "DAQP_SDIST=${DAQP_SDIST} has SHA-256 ${_daqp_hash}, expected ${DAQP_SHA256} (daqp ${DAQP_VERSION})")
    endif()
    configure_file("${DAQP_SDIST}" "${_daqp_archive}" COPYONLY)
  else()
    message(STATUS "downloading the daqp ${DAQP_VERSION} sdist from PyPI")
    file(DOWNLOAD "${DAQP_URL}" "${_daqp_archive}" EXPECTED_HASH SHA256=${DAQP_SHA256}
         TLS_VERIFY ON STATUS _daqp_status)
    list(GET _daqp_status 0 _daqp_code)
    if(NOT _daqp_code EQUAL 0)
      message(FATAL_ERROR "could not download ${DAQP_URL} (${_daqp_status}); without network, "
                          "pass -DDAQP_SDIST=<path of daqp-${DAQP_VERSION}.tar.gz>")
    endif()
  endif()
  file(ARCHIVE_EXTRACT INPUT "${_daqp_archive}" DESTINATION "${CMAKE_BINARY_DIR}/_deps")
endif()

set(DAQP_INCLUDE_DIR "${_daqp_root}/csrc/include")
set(DAQP_C_SOURCES)
foreach(_f api auxiliary avi bnb daqp daqp_prox eq_elim factorization hierarchical presolve utils)
  list(APPEND DAQP_C_SOURCES "${_daqp_root}/csrc/src/${_f}.c")
endforeach()
# daqp_arena.h routes DAQP's malloc/calloc/free to the solver's preallocated arena (see
# src/native/qp.cpp): the DAQP workspace a DaqpBackend sets up once then costs no heap allocation.
set_source_files_properties(${DAQP_C_SOURCES} PROPERTIES
  COMPILE_OPTIONS "-O3;-fassociative-math;-fno-signed-zeros;-fno-trapping-math;-w;-include;${CMAKE_CURRENT_SOURCE_DIR}/src/native/daqp_arena.h")
