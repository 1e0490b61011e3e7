# The viewer tested in a real browser: tests/viewer/browser_test.mjs runs `shardmesh demo`,
# serves it with `shardmesh view`, and drives Debian's headless Chromium through playwright-core
# (installed into viewer/node_modules by scripts/setup). Missing node, chromium, playwright-core
# or the built page makes the test FAIL with a message saying what to install.

# cpp-httplib (Debian libcpp-httplib-dev) for `shardmesh view`. It belongs in client/CMakeLists.txt;
# until it moves there it is linked from here (CMP0079 allows it), so `view` exists whenever the
# tests are configured. Without it `view` reports that it was built without cpp-httplib.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(CPPHTTPLIB QUIET IMPORTED_TARGET GLOBAL cpp-httplib)
endif()
if(TARGET PkgConfig::CPPHTTPLIB AND TARGET shardmesh)
  target_link_libraries(shardmesh PRIVATE PkgConfig::CPPHTTPLIB)
  target_compile_definitions(shardmesh PRIVATE SHARDMESH_HAVE_HTTPLIB=1)
else()
  message(WARNING "cpp-httplib not found (Debian libcpp-httplib-dev): `shardmesh view` will refuse to run")
endif()

# client/CMakeLists.txt links shardmesh_sim only `if(TARGET shardmesh_sim)`, but client/ is
# configured before sim/, so `shardmesh sim` does not link; the test needs the CLI to link.
# Linking it again here is harmless once client/ or sim/ does it.
if(TARGET shardmesh AND TARGET shardmesh_sim)
  target_link_libraries(shardmesh PRIVATE shardmesh_sim)
endif()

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
