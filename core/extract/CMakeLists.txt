file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_extract STATIC ${SRC})
target_link_libraries(shardmesh_extract PUBLIC shardmesh_common shardmesh_mesh shardmesh_cases
  spdlog::spdlog PRIVATE OpenMP::OpenMP_CXX Eigen3::Eigen shardmesh_warnings)
# No FMA contraction on the host either: the fit's AVX-512 build (Transform.cpp) may use FMA
# instructions, and must round every product and sum as the portable SSE2 build does.
target_compile_options(shardmesh_extract PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=off>)
if(SHARDMESH_WITH_CUDA)
  # The .cu side (CudaSession.h): plain structs and the shared *Impl.h kernel bodies only; no
  # absl/spdlog/CGAL/gRPC headers, so it links only the include path.
  file(GLOB CUSRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cu)
  if(CUSRC)
    add_library(shardmesh_extract_cuda STATIC ${CUSRC})
    target_include_directories(shardmesh_extract_cuda PRIVATE ${PROJECT_SOURCE_DIR})
    # No FMA contraction: the device then rounds the shared bodies' arithmetic as the host does,
    # so CPU and GPU agree to the last bits where the Horn fit compares eigenvalues.
    target_compile_options(shardmesh_extract_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
    target_link_libraries(shardmesh_extract_cuda PRIVATE CUDA::cudart_static shardmesh_warnings)
    set_target_properties(shardmesh_extract_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
    target_link_libraries(shardmesh_extract PUBLIC shardmesh_extract_cuda CUDA::cudart_static)
    target_compile_definitions(shardmesh_extract PUBLIC SHARDMESH_HAVE_CUDA=1)
  endif()
endif()
