# Cross-process tests: the whole stack through `behact up`. They skip until every
# service binary is built.
behact_test(stack_e2e_test
  SOURCES stack_e2e_test.cc
  LIBS behact_common behact_httplib nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 900)

# One episode of every seen variation with the shipped model: the Table I subset that guards the seen bar.
add_test(NAME table1_seen_subset COMMAND bash ${CMAKE_SOURCE_DIR}/tests/table1_subset.sh)
set_tests_properties(table1_seen_subset PROPERTIES
  LABELS "e2e;table1" TIMEOUT 600 SKIP_RETURN_CODE 77
  ENVIRONMENT "BEHACT_ROOT=${CMAKE_SOURCE_DIR};BEHACT_BIN=${CMAKE_BINARY_DIR}/bin")
