# MCAP recordings (written from the format's specification; no MCAP library is packaged in
# Debian) and the ROS 2 message definitions their ros2msg schemas carry.
find_package(ZLIB REQUIRED)
add_library(behact_mcap mcap_writer.cc ros2_definitions.cc)
target_link_libraries(behact_mcap PUBLIC behact_common PRIVATE ZLIB::ZLIB)

behact_test(mcap_writer_test SOURCES mcap_writer_test.cc LIBS behact_mcap ZLIB::ZLIB)
