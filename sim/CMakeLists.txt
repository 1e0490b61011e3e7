file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(SRC)
  add_library(shardmesh_sim STATIC ${SRC})
  target_link_libraries(shardmesh_sim PUBLIC shardmesh_core Threads::Threads PRIVATE OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json shardmesh_warnings)
  # "$ASSETS/" in scene files resolves here unless SHARDMESH_ASSETS is set.
  target_compile_definitions(shardmesh_sim PRIVATE SHARDMESH_DEFAULT_ASSETS="${SHARDMESH_ASSETS_DIR}")
  if(SHARDMESH_WITH_CUDA)
    # The CUDA backend (CudaSim.h): the shared PeridynamicsImpl.h bodies and CUB only.
    file(GLOB CUSRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cu)
    add_library(shardmesh_sim_cuda STATIC ${CUSRC})
    target_include_directories(shardmesh_sim_cuda PRIVATE ${PROJECT_SOURCE_DIR})
    # No FMA contraction: the device rounds the shared bodies' arithmetic as the host does, so
    # the CPU and CUDA backends give the same bits (docs/simulator.md).
    target_compile_options(shardmesh_sim_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
    target_link_libraries(shardmesh_sim_cuda PRIVATE CUDA::cudart_static shardmesh_warnings)
    target_link_libraries(shardmesh_sim PRIVATE shardmesh_sim_cuda CUDA::cudart_static)
    # SHARDMESH_HAVE_CUDA comes with shardmesh_core (core/extract), built under the same switch.
  endif()
endif()
