# Generated-code libraries: one per .proto, one for the DDS IDL. Services link these
# and never run protoc or idlc themselves.

set(BEHACT_PROTO_OUT ${CMAKE_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${BEHACT_PROTO_OUT})
get_target_property(BEHACT_GRPC_PLUGIN gRPC::grpc_cpp_plugin LOCATION)

# behact_proto_library(NAME proto_file [DEPS lib...]) -> library NAME with .pb and .grpc.pb.
function(behact_proto_library name proto)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  get_filename_component(stem ${proto} NAME_WE)
  get_filename_component(dir ${proto} DIRECTORY)
  set(out ${BEHACT_PROTO_OUT}/${dir}/${stem})
  add_custom_command(
    OUTPUT ${out}.pb.cc ${out}.pb.h ${out}.grpc.pb.cc ${out}.grpc.pb.h
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${BEHACT_PROTO_OUT}
      --grpc_out=${BEHACT_PROTO_OUT}
      --plugin=protoc-gen-grpc=${BEHACT_GRPC_PLUGIN}
      ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} protobuf::protoc
    COMMENT "protoc ${proto}")
  add_library(${name} ${out}.pb.cc ${out}.grpc.pb.cc)
  target_include_directories(${name} SYSTEM PUBLIC ${BEHACT_PROTO_OUT})
  target_link_libraries(${name} PUBLIC protobuf::libprotobuf gRPC::grpc++ ${ARG_DEPS})
  target_compile_options(${name} PRIVATE -w)
endfunction()

behact_proto_library(behact_types_proto behact/v1/types.proto)
behact_proto_library(behact_brain_proto behact/v1/brain.proto)
behact_proto_library(behact_actor_proto behact/v1/actor.proto DEPS behact_types_proto)
behact_proto_library(behact_bridge_proto behact/v1/robot_bridge.proto DEPS behact_types_proto)
behact_proto_library(behact_sim_proto behact/v1/sim.proto DEPS behact_types_proto)
# Client stubs of the standard health service (servers use gRPC's built-in implementation).
behact_proto_library(behact_health_proto grpc/health/v1/health.proto)

# DDS types (ROS 2-compatible names) compiled by Cyclone's idlc into one static library.
idlc_generate(TARGET behact_dds_idl
  FILES
    dds/builtin_interfaces.idl dds/std_msgs.idl dds/geometry_msgs.idl dds/sensor_msgs.idl
    dds/trajectory_msgs.idl dds/tf2_msgs.idl dds/behact_msgs.idl
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/dds
  WARNINGS no-implicit-extensibility)
add_library(behact_dds STATIC)
target_link_libraries(behact_dds PRIVATE behact_dds_idl PUBLIC CycloneDDS::ddsc)
target_include_directories(behact_dds SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(behact_dds PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/dds)
