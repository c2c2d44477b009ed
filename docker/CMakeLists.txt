# Schema validation of the Kubernetes manifests (node + kubernetes-models, installed by
# scripts/test with `npm ci` in docker/k8s). Skipped when node is not on the machine.
find_program(NODE_PROGRAM node)
if(NODE_PROGRAM)
  add_test(NAME k8s_manifests_validate COMMAND ${NODE_PROGRAM} ${CMAKE_CURRENT_SOURCE_DIR}/k8s/validate.mjs)
  set_tests_properties(k8s_manifests_validate PROPERTIES TIMEOUT 120)
endif()
