cmake_minimum_required(VERSION 3.25)
project(behact VERSION 0.1.0 LANGUAGES C CXX)

# BehAct: language-commanded robot manipulation as network services.
# One CMake library per folder; dependencies flow common <- services <- tools.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# The libFuzzer build (scripts/fuzz, clang, into build-fuzz/): every object is instrumented for
# coverage and compiled with AddressSanitizer and UndefinedBehaviorSanitizer; only the targets in
# fuzz/ and the libraries they link are built there.
option(BEHACT_FUZZ "Build the libFuzzer targets of fuzz/ (clang only; see scripts/fuzz)" OFF)
if(BEHACT_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# The sanitizer build (scripts/test --sanitize, into build-asan/): the whole project, services and
# tests, with AddressSanitizer (leaks included) and UndefinedBehaviorSanitizer; any report ends
# the process that made it.
option(BEHACT_SANITIZE "Build everything with ASan + UBSan (see scripts/test --sanitize)" OFF)
if(BEHACT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(BehactDeps)
include(BehactHelpers)

enable_testing()

add_subdirectory(proto)
add_subdirectory(services)
add_subdirectory(sim)
add_subdirectory(robot_bridge)
add_subdirectory(interop)
add_subdirectory(gateway)
add_subdirectory(tests)
add_subdirectory(fuzz)
add_subdirectory(tools)
add_subdirectory(docker)
