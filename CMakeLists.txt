# Builds the adaptive_sph interface package (msg/FluidState.msg) in a colcon
# workspace and installs the node binary, launch file and configuration.
# The node itself is Rust: build it with `cargo build --release` first (or set
# ADAPTIVE_SPH_NODE_BINARY to the binary's path).
cmake_minimum_required(VERSION 3.8)
project(adaptive_sph)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FluidState.msg"
  DEPENDENCIES std_msgs
)

set(ADAPTIVE_SPH_NODE_BINARY "${CMAKE_CURRENT_SOURCE_DIR}/target/release/adaptive_sph_node"
    CACHE FILEPATH "the adaptive_sph_node binary built by cargo")
if(EXISTS "${ADAPTIVE_SPH_NODE_BINARY}")
  install(PROGRAMS "${ADAPTIVE_SPH_NODE_BINARY}" DESTINATION lib/${PROJECT_NAME})
else()
  message(WARNING "adaptive_sph_node not found at ${ADAPTIVE_SPH_NODE_BINARY}; run `cargo build --release` first")
endif()

install(DIRECTORY launch config DESTINATION share/${PROJECT_NAME})

ament_export_dependencies(rosidl_default_runtime)
ament_package()
