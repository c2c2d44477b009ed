add_library(behact_wire wire.cc)
target_link_libraries(behact_wire PUBLIC behact_common behact_types_proto gRPC::grpc++)

behact_test(wire_test SOURCES wire_test.cc LIBS behact_wire)
