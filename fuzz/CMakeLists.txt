# Fuzz targets: one fuzz_<name>.cpp per reader, each defining LLVMFuzzerTestOneInput.
#
# - With FEMO_BUILD_FUZZERS (clang): fuzz_<name> is a libFuzzer program (bench/fuzz.sh runs each
#   for a fixed time); CTest replays the seed corpus and the kept findings through it, and
#   FuzzSmoke.<name> fuzzes for FEMO_FUZZ_SMOKE_SECONDS (default 10).
# - Otherwise (the ordinary build, with the tests): fuzz_replay_<name> is the same target with
#   replay_main.cpp's main(), and CTest replays the same files through it.
#
# Inputs: corpus/<name>/ (valid seeds, written by fuzz_make_seeds and nibabel: make_corpus.sh)
# and regressions/<name>/ (every finding, kept after its fix).
enable_testing()
set(FEMO_FUZZ_SMOKE_SECONDS 10 CACHE STRING "Seconds of fuzzing per target in CTest's smoke run")

# The stage each target needs (the others need only io): a target links no more of the library
# than it reads with, so the fast sanitizer subset of CI builds little.
set(FEMO_FUZZ_STAGE_pipeline pipeline)
set(FEMO_FUZZ_STAGE_pose fetus)
set(FEMO_FUZZ_STAGE_strokes fat)

if(NOT FEMO_BUILD_FUZZERS)
  add_library(fuzz_replay_main OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)  # compiled once
endif()

# fuzz/trusts_sizes.txt: targets run with allocator_may_return_null=1 (the file says why).
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/trusts_sizes.txt FEMO_FUZZ_TRUSTS_SIZES REGEX "^[a-z]+$")
set(FEMO_FUZZ_LSAN "LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/cmake/lsan-suppressions.txt")

file(GLOB FEMO_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(source ${FEMO_FUZZ_SOURCES})
  get_filename_component(file ${source} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" name ${file})
  set(stage io)
  if(DEFINED FEMO_FUZZ_STAGE_${name})
    set(stage ${FEMO_FUZZ_STAGE_${name}})
  endif()
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  # The target's own unit as position-independent objects: the stages' flags exactly, so the
  # stages' precompiled header is valid for it (an executable's unit would get -fPIE).
  add_library(fuzz_${name}_unit OBJECT ${source})
  target_link_libraries(fuzz_${name}_unit PUBLIC femo_${stage})
  target_include_directories(fuzz_${name}_unit PRIVATE ${PROJECT_SOURCE_DIR})
  set_target_properties(fuzz_${name}_unit PROPERTIES POSITION_INDEPENDENT_CODE ON)
  if(NOT FEMO_BUILD_FUZZERS)
    # The replay programs only read their few inputs: -O1 compiles each unit in two thirds of
    # -O3's time (after the build type's -O3, so it wins; the stages' precompiled header stays
    # valid, both define __OPTIMIZE__).
    target_compile_options(fuzz_${name}_unit PRIVATE -O1)
  endif()
  if(FEMO_PCH)
    target_precompile_headers(fuzz_${name}_unit REUSE_FROM femo_pch)
  endif()
  if(FEMO_BUILD_FUZZERS)
    set(target fuzz_${name})
    add_executable(${target} $<TARGET_OBJECTS:fuzz_${name}_unit>)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    # -runs=0: run every input once and stop.
    set(replayArgs -runs=0)
    set(asan "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1")
    if(name IN_LIST FEMO_FUZZ_TRUSTS_SIZES)
      list(APPEND replayArgs -malloc_limit_mb=0)
      set(asan "${asan}:allocator_may_return_null=1")
      target_sources(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/throwing_new.cpp)
    endif()
    add_test(NAME FuzzReplay.${name} COMMAND ${target} ${replayArgs} ${inputs})
    set_tests_properties(FuzzReplay.${name} PROPERTIES ENVIRONMENT "${asan};${FEMO_FUZZ_LSAN}")
    set(work ${CMAKE_CURRENT_BINARY_DIR}/work/${name})
    add_test(NAME FuzzSmoke.${name}
      COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh $<TARGET_FILE:${target}>
              ${FEMO_FUZZ_SMOKE_SECONDS} ${work} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(FuzzSmoke.${name} PROPERTIES LABELS fuzz-smoke TIMEOUT 300)
  else()
    set(target fuzz_replay_${name})
    add_executable(${target} $<TARGET_OBJECTS:fuzz_${name}_unit>
                             $<TARGET_OBJECTS:fuzz_replay_main>)
    add_test(NAME FuzzReplay.${name} COMMAND ${target} ${inputs})
  endif()
  target_link_libraries(${target} PRIVATE femo_${stage})
  set_tests_properties(FuzzReplay.${name} PROPERTIES LABELS fuzz-replay TIMEOUT 300)
endforeach()

# The seed writer: small valid files of every format, by femo's own writers. Outside the default
# build, as the benches are: make_corpus.sh builds it, and scripts/test compiles it.
if(NOT FEMO_BUILD_FUZZERS)
  add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cpp)
  target_link_libraries(fuzz_make_seeds PRIVATE femo_io)
endif()
