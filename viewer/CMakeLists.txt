# viewer/: the browser page the server serves on --http (docs/viewer.md). Nothing is built here:
# the page is plain ES modules, and its libraries come pinned from npm (package-lock.json) into
# viewer/node_modules, installed by scripts/install-deps.sh. This file registers the browser test.
if(TWINSERT_BUILD_TESTS)
  find_program(NODE_EXECUTABLE node REQUIRED)
  # Headless Debian Chromium, software WebGL, driven by playwright-core against a real server.
  # Serial: its bounds on rendering and stream latency should not compete with other tests for CPU.
  add_test(NAME viewer_browser
    COMMAND ${NODE_EXECUTABLE} --test --test-reporter=spec ${CMAKE_CURRENT_SOURCE_DIR}/tests/viewer.test.mjs
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(viewer_browser PROPERTIES RUN_SERIAL TRUE TIMEOUT 180
    ENVIRONMENT "TWINSERT_SERVER=$<TARGET_FILE:twinsert-server>;TWINSERT_ARTIFACTS=${CMAKE_CURRENT_BINARY_DIR}")
endif()
