# Cross-process tests: the whole stack through `behact up`. They skip until every
# service binary is built.
behact_test(stack_e2e_test
  SOURCES stack_e2e_test.cc
  LIBS behact_httplib nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 900)
