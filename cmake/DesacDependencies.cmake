# Every external dependency, found once, each failing with the Debian package
# that provides it. scripts/install-deps.sh installs them all.

macro(desac_require package debian_package)
  find_package(${package} ${ARGN} QUIET)
  if(NOT ${package}_FOUND)
    message(FATAL_ERROR
      "${package} not found: install the Debian package '${debian_package}' "
      "(scripts/install-deps.sh installs every dependency of this project)")
  endif()
endmacro()

find_package(Threads REQUIRED)
desac_require(absl libabsl-dev CONFIG)
desac_require(Protobuf "libprotobuf-dev protobuf-compiler")
desac_require(gRPC "libgrpc++-dev protobuf-compiler-grpc" CONFIG)
desac_require(ZLIB zlib1g-dev)  # the replay snapshot's checksum
desac_require(Eigen3 libeigen3-dev CONFIG)
desac_require(fmt libfmt-dev CONFIG)
desac_require(spdlog libspdlog-dev CONFIG)
desac_require(CLI11 libcli11-dev CONFIG)
desac_require(nlohmann_json nlohmann-json3-dev CONFIG)
desac_require(Torch libtorch-dev CONFIG)
# The /metrics endpoints: prometheus-cpp's metric types and text format, served by cpp-httplib.
desac_require(prometheus-cpp prometheus-cpp-dev CONFIG)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB IMPORTED_TARGET cpp-httplib)
if(NOT HTTPLIB_FOUND)
  message(FATAL_ERROR "cpp-httplib not found: install the Debian package 'libcpp-httplib-dev' "
                      "(scripts/install-deps.sh installs every dependency of this project)")
endif()
if(DESAC_BUILD_TESTS)
  desac_require(GTest libgtest-dev CONFIG)
  include(GoogleTest)
endif()
if(DESAC_BUILD_BENCHMARKS)
  desac_require(benchmark libbenchmark-dev CONFIG)
endif()
