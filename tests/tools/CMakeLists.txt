# The tools users open our output in, run for real: ParaView (Debian python3-paraview,
# headless) reads a .pvd series the simulator wrote, with pieces and velocities
# (tests/tools/paraview_check.py). Without python3-paraview the test fails naming it
# (scripts/setup installs it).
if(TARGET shardmesh)
  add_test(NAME tools.paraview
    COMMAND bash -c "rm -rf pv && $<TARGET_FILE:shardmesh> sim ${PROJECT_SOURCE_DIR}/scenes/glass-plate.json \
--direct --backend cpu --frames 12 --out pv --format vtp --velocity -q && \
{ /usr/bin/python3 -c 'import paraview.simple' 2>/dev/null || { echo 'tools.paraview: python3-paraview is not installed: run scripts/setup'; exit 1; }; } && \
/usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/paraview_check.py pv"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tools.paraview PROPERTIES TIMEOUT 300 LABELS tools)
endif()
