# The brain service: knowledge base, retrieval, planners, gRPC service, CLI.
add_library(behact_brain
  text.cc
  knowledge_base.cc
  document_store.cc
  document_store_pg.cc
  analyzer.cc
  planner.cc
  embedded_planner.cc
  http_client.cc
  embedder.cc
  indices.cc
  retriever.cc
  llm_planner.cc
  brain.cc
)
target_link_libraries(behact_brain
  PUBLIC behact_common nlohmann_json::nlohmann_json
  PRIVATE SQLite::SQLite3 behact_postgres behact_httplib behact_hnswlib)
# hnswlib's distance kernels use AVX2 when compiled for it; only when the build host has it.
if(EXISTS /proc/cpuinfo)
  file(STRINGS /proc/cpuinfo BEHACT_CPU_FLAGS REGEX "^flags" LIMIT_COUNT 1)
  if(BEHACT_CPU_FLAGS MATCHES " avx2 " AND BEHACT_CPU_FLAGS MATCHES " fma ")
    set_source_files_properties(indices.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  endif()
endif()
# hnswlib 0.6.2's SSE prefetch reads one entry past a full neighbour list (nmslib/hnswlib#107,
# open upstream). The sanitizer builds compile it without its hand-written SIMD, so that their
# reports are about our code; the normal build keeps the SIMD kernels.
if(BEHACT_SANITIZE OR BEHACT_FUZZ)
  set_source_files_properties(indices.cc PROPERTIES COMPILE_DEFINITIONS NO_MANUAL_VECTORIZATION)
endif()

behact_test(brain_test
  SOURCES text_test.cc devset_test.cc
  LIBS behact_brain nlohmann_json::nlohmann_json)

# The gRPC service and its binary.
add_library(behact_brain_service brain_service.cc)
target_link_libraries(behact_brain_service PUBLIC behact_brain behact_brain_proto behact_wire gRPC::grpc++)

add_executable(behact-brain main.cc)
target_link_libraries(behact-brain PRIVATE behact_brain_service behact_grpc_security behact_postgres)

behact_test(brain_service_test
  SOURCES brain_test.cc llm_planner_test.cc brain_service_test.cc
  LIBS behact_brain_service behact_httplib nlohmann_json::nlohmann_json)

# Brains sharing a knowledge base in a private PostgreSQL server (skips without the server
# binaries, Debian: postgresql).
behact_test(brain_kb_pg_test
  SOURCES brain_kb_pg_test.cc
  LIBS behact_brain_service behact_postgres behact_health_proto gRPC::grpc++)

add_executable(bench_brain bench_brain.cc)
target_link_libraries(bench_brain PRIVATE behact_brain)
