# Fuzz targets for every parser that takes outside bytes (see fuzz/README.md).
# Each <name>_fuzz.cc defines LLVMFuzzerTestOneInput and calls the project's own parser.
#  - With BEHACT_FUZZ=ON (scripts/fuzz, clang): <name>_fuzz, a libFuzzer binary with ASan + UBSan.
#  - Otherwise: <name>_fuzz_replay, the same source with replay_main.cc, which feeds it every file
#    of corpus/<name>/ and regressions/<name>/; registered as the test fuzz_regressions_<name>, so
#    the seed inputs and every crash once found are run by scripts/test. These binaries, and the
#    parsers they reach (sanitized copies of the libraries, <lib>_san), are built with ASan and
#    UBSan too (float-cast-overflow included, which GCC leaves out of "undefined"), so that a kept
#    input fails its test if its bug comes back.
if(NOT BEHACT_FUZZ)
  set(BEHACT_REPLAY_SANITIZE -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all
      -fno-omit-frame-pointer)
  # <lib>_san: `lib` compiled again from the same sources with BEHACT_REPLAY_SANITIZE, linking the
  # sanitized copies of the project libraries it links (which must be copied first).
  function(behact_sanitized_copy lib)
    get_target_property(dir ${lib} SOURCE_DIR)
    get_target_property(srcs ${lib} SOURCES)
    set(abs_srcs)
    foreach(src ${srcs})
      if(IS_ABSOLUTE "${src}")
        list(APPEND abs_srcs "${src}")
      else()
        list(APPEND abs_srcs "${dir}/${src}")
      endif()
    endforeach()
    add_library(${lib}_san STATIC EXCLUDE_FROM_ALL ${abs_srcs})
    foreach(prop INCLUDE_DIRECTORIES COMPILE_DEFINITIONS COMPILE_OPTIONS)
      get_target_property(values ${lib} ${prop})
      if(values)
        set_property(TARGET ${lib}_san PROPERTY ${prop} ${values})
      endif()
    endforeach()
    get_target_property(deps ${lib} LINK_LIBRARIES)
    set(san_deps)
    foreach(dep ${deps})
      if(TARGET ${dep}_san)
        list(APPEND san_deps ${dep}_san)
      else()
        list(APPEND san_deps ${dep})
      endif()
    endforeach()
    target_include_directories(${lib}_san PUBLIC ${CMAKE_SOURCE_DIR})
    target_link_libraries(${lib}_san PUBLIC ${san_deps})
    target_compile_options(${lib}_san PRIVATE ${BEHACT_REPLAY_SANITIZE})
  endfunction()
  behact_sanitized_copy(behact_common)
  behact_sanitized_copy(behact_brain)
  behact_sanitized_copy(behact_demos)
endif()

# behact_fuzz_target(NAME [SOURCES src...] [LIBS project_lib...] [SYSTEM_LIBS lib...]): LIBS are
# project libraries (their sanitized copies in the replay build), SYSTEM_LIBS anything else.
function(behact_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;SYSTEM_LIBS" ${ARGN})
  if(BEHACT_FUZZ)
    set(exe ${name}_fuzz)
    add_executable(${exe} ${name}_fuzz.cc ${ARG_SOURCES})
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(${exe} PRIVATE behact_common ${ARG_LIBS})
  else()
    set(exe ${name}_fuzz_replay)
    add_executable(${exe} ${name}_fuzz.cc replay_main.cc ${ARG_SOURCES})
    set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
    target_compile_options(${exe} PRIVATE ${BEHACT_REPLAY_SANITIZE})
    target_link_options(${exe} PRIVATE ${BEHACT_REPLAY_SANITIZE})
    list(TRANSFORM ARG_LIBS APPEND _san)
    target_link_libraries(${exe} PRIVATE behact_common_san ${ARG_LIBS})
    add_test(NAME fuzz_regressions_${name}
             COMMAND ${exe} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    set_tests_properties(fuzz_regressions_${name} PROPERTIES TIMEOUT 60 LABELS fuzz
      ENVIRONMENT "BEHACT_ROOT=${CMAKE_SOURCE_DIR};OPENBLAS_NUM_THREADS=1")
  endif()
  target_include_directories(${exe} PRIVATE ${CMAKE_SOURCE_DIR})
  target_link_libraries(${exe} PRIVATE nlohmann_json::nlohmann_json ${ARG_SYSTEM_LIBS})
endfunction()

# DDS images (sensor_msgs/Image fields as they come off the wire) -> rgb8 / metres.
behact_fuzz_target(image_decode SOURCES ${CMAKE_SOURCE_DIR}/services/dds/image_encoding.cc)
# configs/cell.json: the cell and its "ros" section.
behact_fuzz_target(cell_config SOURCES ${CMAKE_SOURCE_DIR}/services/dds/ros_interface.cc)
# configs/actor_*.json presets.
behact_fuzz_target(actor_config SOURCES ${CMAKE_SOURCE_DIR}/services/actor/actor_config.cc)
# The actor's checkpoint container (models/*.pt); the LibTorch archives inside stay opaque bytes.
behact_fuzz_target(checkpoint SOURCES ${CMAKE_SOURCE_DIR}/services/actor/checkpoint.cc)
# RGB-D frames into the voxelizer: sizes, intrinsics, pose and depth values.
behact_fuzz_target(voxelizer SOURCES ${CMAKE_SOURCE_DIR}/services/actor/voxelizer.cc)
# configs/brain.json, configs/knowledge_base.json, the LLM's answers, user commands.
behact_fuzz_target(brain_config LIBS behact_brain)
behact_fuzz_target(knowledge_base LIBS behact_brain)
behact_fuzz_target(llm_reply LIBS behact_brain)
behact_fuzz_target(command LIBS behact_brain)
# The gateway's POST /v1/commands body.
behact_fuzz_target(command_request
  SOURCES ${CMAKE_SOURCE_DIR}/gateway/command_request.cc ${CMAKE_SOURCE_DIR}/gateway/job.cc)
# behact-demos/1 episodes (episode.json next to its PNG frames).
behact_fuzz_target(demo_episode LIBS behact_demos)
# The gateway's HTTP server: request line, headers, bodies, limits, pipelining, routing, static files.
behact_fuzz_target(http_request
  SOURCES ${CMAKE_SOURCE_DIR}/gateway/http_server.cc
  SYSTEM_LIBS Boost::headers OpenSSL::SSL OpenSSL::Crypto Threads::Threads)
