# The behact-demos/1 demonstration format: one reader and writer.
add_library(behact_demos demo_format.cc)
target_link_libraries(behact_demos
  PUBLIC behact_common
  PRIVATE nlohmann_json::nlohmann_json ${OpenCV_LIBS})

behact_test(demos_test SOURCES demo_format_test.cc LIBS behact_demos)
