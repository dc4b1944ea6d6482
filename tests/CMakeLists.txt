desac_test(desac_common_test unit
  SOURCES common_test.cc
  DEPS desac_common)

desac_test(desac_env_test unit
  SOURCES env_test.cc fast_math_test.cc curriculum_test.cc
  DEPS desac_env)

desac_test(desac_cli_test unit
  SOURCES cli_test.cc
  DEPS desac_env nlohmann_json::nlohmann_json)
target_compile_definitions(desac_cli_test PRIVATE DESAC_BINARY="$<TARGET_FILE:desac>")
add_dependencies(desac_cli_test desac)
