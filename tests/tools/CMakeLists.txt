# The tools users open our output in, run for real. ParaView (Debian python3-paraview,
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

# Blender (Debian blender 3.4, headless) imports a glb, a PLY and an OBJ frame of the
# simulated glass plate (tests/tools/blender_check.py: triangles and vertices against the
# files, the boundary / interior parts, and which attributes the importers keep).
if(TARGET shardmesh)
  set(_sim "$<TARGET_FILE:shardmesh> sim ${PROJECT_SOURCE_DIR}/scenes/glass-plate.json --direct --backend cpu --frames 6 -q")
  add_test(NAME tools.blender
    COMMAND bash -c "command -v blender >/dev/null || { echo 'tools.blender: blender is not installed: run scripts/setup'; exit 1; }; \
rm -rf bl && for f in glb ply obj; do ${_sim} --out bl/$f --format $f || exit 1; done && \
blender -b --factory-startup --python-exit-code 1 --python ${CMAKE_CURRENT_SOURCE_DIR}/blender_check.py -- \
bl/glb/frame_000005.glb bl/ply/frame_000005.ply bl/obj/frame_000005.obj"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tools.blender PROPERTIES TIMEOUT 300 LABELS tools)
endif()
