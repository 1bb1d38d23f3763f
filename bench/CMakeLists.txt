# One program per bench/bench_*.cpp (Google Benchmark or a small driver printing JSON). They are
# not part of the default build (a newcomer's build is the library, the command and the tests):
# `cmake --build build --target bench` builds them all, and each bench/*.sh builds its own.
find_package(benchmark QUIET)
file(GLOB FEMO_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
femo_filter_sources(FEMO_BENCH_SOURCES)
foreach(source ${FEMO_BENCH_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} EXCLUDE_FROM_ALL ${source})
  list(APPEND FEMO_BENCH_TARGETS ${name})
  target_link_libraries(${name} PRIVATE femo)
  if(TARGET benchmark::benchmark)
    target_link_libraries(${name} PRIVATE benchmark::benchmark)
  endif()
  target_compile_definitions(${name} PRIVATE FEMO_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
  if(FEMO_PCH)
    if(NOT FEMO_BENCH_PCH_OWNER)
      set(FEMO_BENCH_PCH_OWNER ${name})  # the first bench compiles it, the others reuse it
      target_precompile_headers(${name} PRIVATE ${FEMO_PCH_HEADER})
    else()
      target_precompile_headers(${name} REUSE_FROM ${FEMO_BENCH_PCH_OWNER})
    endif()
  endif()
endforeach()

add_custom_target(bench)
if(FEMO_BENCH_TARGETS)
  add_dependencies(bench ${FEMO_BENCH_TARGETS})
endif()

if(FEMO_BUILD_PEERS)
  add_subdirectory(peers)
endif()
