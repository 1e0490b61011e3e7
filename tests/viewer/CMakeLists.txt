# The viewer tested in a real browser: tests/viewer/browser_test.mjs runs `shardmesh demo`,
# serves it with `shardmesh view`, and drives Debian's headless Chromium through playwright-core
# (installed into viewer/node_modules by scripts/setup). Missing node, chromium, playwright-core
# or the built page makes the test FAIL with a message saying what to install.

find_program(SHARDMESH_NODE node)
if(SHARDMESH_NODE AND TARGET shardmesh)
  add_test(NAME viewer_browser
           COMMAND ${SHARDMESH_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser_test.mjs
                   --shardmesh $<TARGET_FILE:shardmesh>
                   --viewer ${PROJECT_SOURCE_DIR}/viewer
                   --work ${CMAKE_CURRENT_BINARY_DIR}/work)
else()
  # Not a silent pass: the set-up installs node (Debian nodejs + npm).
  add_test(NAME viewer_browser COMMAND sh -c "echo 'viewer_browser: node (or the shardmesh target) not found: run scripts/setup'; exit 1")
endif()
set_tests_properties(viewer_browser PROPERTIES TIMEOUT 180 LABELS "viewer;browser")
