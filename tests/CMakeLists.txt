# The main of every test binary (a temporary directory per test process).
add_library(desac_test_main STATIC support/test_main.cc)
target_link_libraries(desac_test_main PUBLIC GTest::gtest PRIVATE desac_warnings)

desac_test(desac_common_test unit
  SOURCES common_test.cc
  DEPS desac_common)

desac_test(desac_learning_curves_test unit
  SOURCES learning_curves_test.cc
  DEPS desac_learning_curves)

desac_test(desac_env_test unit
  SOURCES env_test.cc fast_math_test.cc curriculum_test.cc
  DEPS desac_env)

desac_test(desac_cli_test unit
  SOURCES cli_test.cc signals_test.cc app_test.cc
  DEPS desac_cli_app desac_env nlohmann_json::nlohmann_json ZLIB::ZLIB)
target_compile_definitions(desac_cli_test PRIVATE DESAC_BINARY="$<TARGET_FILE:desac>"
                                                  DESAC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(desac_cli_test desac)

desac_test(desac_replay_test unit
  SOURCES replay_test.cc
  DEPS desac_replay)

desac_test(desac_actor_test unit
  SOURCES actor_test.cc
  DEPS desac_actor)

desac_test(desac_learner_math_test unit
  SOURCES learner_math_test.cc iqn_head_test.cc eigen_policy_test.cc shapes_test.cc
  DEPS desac_learner desac_eigen_policy ${TORCH_LIBRARIES})

desac_test(desac_learner_test unit
  SOURCES learner_test.cc
  DEPS desac_learner desac_eval ${TORCH_LIBRARIES})

desac_test(desac_trainer_test unit
  SOURCES trainer_test.cc training_flags_test.cc
  DEPS desac_job desac_training_flags)

desac_test(desac_learning_test learning
  SOURCES learning_test.cc
  DEPS desac_job desac_env
  TIMEOUT 600)

desac_test(desac_rpc_test unit
  SOURCES rpc_test.cc learner_service_test.cc dashboard_test.cc
  DEPS desac_rpc desac_fault_proxy nlohmann_json::nlohmann_json)
target_compile_definitions(desac_rpc_test PRIVATE DESAC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

desac_test(desac_actor_transport_test unit
  SOURCES actor_transport_test.cc
  DEPS desac_rpc_actor)

desac_test(desac_integration_test integration
  SOURCES integration_test.cc
  DEPS desac_rpc nlohmann_json::nlohmann_json
  TIMEOUT 400)
target_compile_definitions(desac_integration_test PRIVATE DESAC_BINARY="$<TARGET_FILE:desac>"
                                                         DESAC_ACTOR_BINARY="$<TARGET_FILE:desac-actor>"
                                                         DESAC_REPLAY_BINARY="$<TARGET_FILE:desac-replay>"
                                                         DESAC_STATUS_BINARY="$<TARGET_FILE:desac-status>"
                                                         DESAC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(desac_integration_test desac desac-actor desac-replay desac-status)

# A TCP proxy that injects delay, bandwidth caps, resets and blackholes (no netem here).
add_library(desac_fault_proxy STATIC support/fault_proxy.cc)
target_include_directories(desac_fault_proxy PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(desac_fault_proxy PUBLIC Threads::Threads PRIVATE desac_warnings)
add_executable(desac-fault-proxy support/fault_proxy_main.cc)
target_link_libraries(desac-fault-proxy PRIVATE desac_fault_proxy desac_warnings)
set_target_properties(desac-fault-proxy PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

desac_test(desac_reliability_test reliability
  SOURCES reliability_test.cc fault_proxy_test.cc
  DEPS desac_common desac_proto desac_fault_proxy nlohmann_json::nlohmann_json fmt::fmt
  TIMEOUT 400)
target_compile_definitions(desac_reliability_test PRIVATE DESAC_BINARY="$<TARGET_FILE:desac>")
add_dependencies(desac_reliability_test desac)

# Every C++ source as clang-format writes it.
add_test(NAME Format.SourcesAreClangFormatted
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(Format.SourcesAreClangFormatted PROPERTIES LABELS static TIMEOUT 120)

# Clang's thread-safety analysis of the annotated locks (never skipped: the install script installs clang).
add_test(NAME ThreadSafety.AnnotatedLocksAreHeld
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-thread-safety.sh ${CMAKE_BINARY_DIR}
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(ThreadSafety.AnnotatedLocksAreHeld PROPERTIES LABELS static TIMEOUT 300)

# The paths and test names the README and docs quote exist (scripts/check-docs.py), and the checker's own tests.
find_program(DESAC_PYTHON3 python3)
if(DESAC_PYTHON3)
  add_test(NAME Docs.QuotedPathsAndTestsExist
           COMMAND ${DESAC_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check-docs.py ${PROJECT_SOURCE_DIR})
  add_test(NAME Docs.CheckerReportsDanglingReferences
           COMMAND ${DESAC_PYTHON3} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/scripts)
  set_tests_properties(Docs.QuotedPathsAndTestsExist Docs.CheckerReportsDanglingReferences
                       PROPERTIES LABELS static TIMEOUT 60)
  # The dashboard in headless Chromium against a short real `desac train` (and its screenshot).
  add_test(NAME Browser.DashboardShowsALiveRunAndSaysWhenItsServerIsGone
           COMMAND ${DESAC_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard_browser_test.py $<TARGET_FILE:desac>
                   --screenshot ${CMAKE_BINARY_DIR}/dashboard.png)
  # Seven renders of 3-10 s each when well; the cap is for a hung Chromium (its own cap is 300 s a render).
  set_tests_properties(Browser.DashboardShowsALiveRunAndSaysWhenItsServerIsGone
                       PROPERTIES LABELS integration TIMEOUT 900)
endif()
