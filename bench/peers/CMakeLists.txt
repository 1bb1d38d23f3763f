# Peer comparisons (optional, -DFEMO_BUILD_PEERS=ON): packaged reconstructions run on the same
# oriented samples as femo's. CGAL (Debian's libcgal-dev, header-only) stays out of libfemo.
find_package(CGAL CONFIG REQUIRED)
include(CGAL_Eigen3_support)  # CGAL's Poisson solver is Eigen's (Eigen3 is found at the top)
if(NOT TARGET CGAL::Eigen3_support)
  message(FATAL_ERROR "CGAL's Poisson reconstruction needs Eigen3 (CGAL::Eigen3_support)")
endif()

add_executable(bench_peer_cgal bench_peer_cgal.cpp)
target_link_libraries(bench_peer_cgal PRIVATE femo CGAL::CGAL CGAL::Eigen3_support)
target_compile_definitions(bench_peer_cgal PRIVATE FEMO_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
set_target_properties(bench_peer_cgal PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
