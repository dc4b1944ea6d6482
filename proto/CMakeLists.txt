# Generated code goes to the build tree only.
add_library(desac_proto STATIC)
target_link_libraries(desac_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(desac_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET desac_proto LANGUAGE cpp
                  PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/desac.proto
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET desac_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/desac.proto
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
