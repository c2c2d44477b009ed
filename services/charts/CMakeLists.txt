# PNG charts (line and grouped bar), drawn with OpenCV: the one home for drawing results.
add_library(behact_charts charts.cc)
target_link_libraries(behact_charts PUBLIC behact_common PRIVATE ${OpenCV_LIBS})

behact_test(charts_test SOURCES charts_test.cc LIBS behact_charts ${OpenCV_LIBS})
