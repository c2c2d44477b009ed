# Every third-party dependency, found once. All come from Debian packages installed by
# scripts/install-deps.

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(SQLite3 REQUIRED)
# libpq, the client of the gateway's PostgreSQL job store (PostgreSQL::PostgreSQL).
find_package(PostgreSQL REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(CycloneDDS REQUIRED)
find_package(urdfdom REQUIRED)
find_package(ompl REQUIRED)
find_package(Simbody REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Torch REQUIRED)
# OpenMP, LibTorch's threading: the actor sets its per-thread intra-op count (libgomp), and its
# files need -fopenmp, without which ATen's inline at::parallel_for runs on the calling thread alone.
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(PCL REQUIRED COMPONENTS common filters)
# eProsima Fast DDS and its IDL generator: only the ROS 2 interoperability tests (interop/) use
# them, and that folder is skipped when they are missing.
find_package(fastcdr QUIET)
find_package(fastrtps QUIET)
find_program(FASTDDSGEN_EXECUTABLE fastddsgen)

# Header-only libraries without CMake packages on Debian.
# Debian builds cpp-httplib as a compiled library (header plus libcpp-httplib.so).
find_path(HTTPLIB_INCLUDE_DIR httplib.h REQUIRED)
find_library(HTTPLIB_LIBRARY cpp-httplib REQUIRED)
add_library(behact_httplib INTERFACE)
target_include_directories(behact_httplib SYSTEM INTERFACE ${HTTPLIB_INCLUDE_DIR})
target_link_libraries(behact_httplib INTERFACE ${HTTPLIB_LIBRARY} Threads::Threads)
# The same feature macros the library was compiled with (its pkg-config Cflags), so the
# header declares the same classes.
target_compile_definitions(behact_httplib INTERFACE
  CPPHTTPLIB_OPENSSL_SUPPORT CPPHTTPLIB_ZLIB_SUPPORT CPPHTTPLIB_BROTLI_SUPPORT)

find_path(HNSWLIB_INCLUDE_DIR hnswlib/hnswlib.h REQUIRED)
add_library(behact_hnswlib INTERFACE)
target_include_directories(behact_hnswlib SYSTEM INTERFACE ${HNSWLIB_INCLUDE_DIR})

# urdfdom exports plain variables, not targets.
add_library(behact_urdfdom INTERFACE)
target_include_directories(behact_urdfdom SYSTEM INTERFACE ${urdfdom_INCLUDE_DIRS})
target_link_libraries(behact_urdfdom INTERFACE ${urdfdom_LIBRARIES})

add_library(behact_ompl INTERFACE)
target_include_directories(behact_ompl SYSTEM INTERFACE ${OMPL_INCLUDE_DIRS})
target_link_libraries(behact_ompl INTERFACE ${OMPL_LIBRARIES})

add_library(behact_simbody INTERFACE)
target_include_directories(behact_simbody SYSTEM INTERFACE ${Simbody_INCLUDE_DIR})
target_link_libraries(behact_simbody INTERFACE ${Simbody_LIBRARIES})

# LibTorch: its config adds flags we do not want everywhere; wrap it.
add_library(behact_torch INTERFACE)
target_include_directories(behact_torch SYSTEM INTERFACE ${TORCH_INCLUDE_DIRS})
target_link_libraries(behact_torch INTERFACE ${TORCH_LIBRARIES})

add_library(behact_pcl INTERFACE)
target_include_directories(behact_pcl SYSTEM INTERFACE ${PCL_INCLUDE_DIRS})
target_link_libraries(behact_pcl INTERFACE ${PCL_LIBRARIES})
target_compile_definitions(behact_pcl INTERFACE ${PCL_DEFINITIONS})
