# The GoogleTest suite (tests/test_*.cpp), each test discovered by CTest.
find_package(GTest REQUIRED)
# The tests' own units at -O1 (after the build type's -O3, so it wins): their work runs in the
# library, which keeps -O3, and -O1 compiles these template-heavy units in about half the time
# (docs/performance.md, "Build time and test time").
add_compile_options(-O1)
include(GoogleTest)

# Shared helpers (scratch folders, running the femo executable), compiled once.
add_library(femo_test_support STATIC ${CMAKE_CURRENT_SOURCE_DIR}/test_support.cpp)
target_compile_definitions(femo_test_support PUBLIC
  FEMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FEMO_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared"
  FEMO_EXE="$<TARGET_FILE:femo_cli>")
target_link_libraries(femo_test_support PUBLIC femo GTest::gtest)
target_include_directories(femo_test_support PUBLIC ${HDF5_C_INCLUDE_DIRS})
if(FEMO_PCH)
  # Compiled once here, reused by every test executable (same flags).
  target_precompile_headers(femo_test_support PRIVATE ${FEMO_PCH_HEADER} <gtest/gtest.h>)
endif()

file(GLOB FEMO_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
list(FILTER FEMO_TEST_SOURCES EXCLUDE REGEX "test_support\\.cpp$")  # the helpers above
femo_filter_sources(FEMO_TEST_SOURCES)
# With FEMO_UNITY the test files share one executable, compiled six files per unit: each
# file's GoogleTest, OpenVDB and json code is then optimised once per unit rather than once per
# file, and one link replaces 33 (docs/performance.md, "Build time and test time"). The CTest names are the same either way.
if(FEMO_UNITY)
  set(FEMO_TEST_TARGETS femo_tests)
  add_executable(femo_tests ${FEMO_TEST_SOURCES})
  set_target_properties(femo_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 6)
else()
  set(FEMO_TEST_TARGETS)
  foreach(source ${FEMO_TEST_SOURCES})
    get_filename_component(name ${source} NAME_WE)
    add_executable(${name} ${source})
    list(APPEND FEMO_TEST_TARGETS ${name})
  endforeach()
endif()
foreach(name ${FEMO_TEST_TARGETS})
  target_link_libraries(${name} PRIVATE femo_test_support femo GTest::gtest GTest::gtest_main)
  target_link_libraries(${name} PRIVATE ${HDF5_C_LIBRARIES})
  # The fetus tests read the glTF they write with tinygltf (header-only, libtinygltf-dev).
  target_include_directories(${name} PRIVATE ${TINYGLTF_INCLUDE_DIR})
  if(FEMO_PCH)
    target_precompile_headers(${name} REUSE_FROM femo_test_support)
  endif()
  add_dependencies(${name} femo_cli)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endforeach()

# The stage rule: no include goes sideways or up against libfemo/stages.txt, ITK only in io.
# The second test runs the same check on a fixture tree that breaks the rule three ways.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME StageRule.Includes
  COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/check_includes.py ${PROJECT_SOURCE_DIR})
add_test(NAME StageRule.CatchesViolations
  COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/check_includes.py
          ${CMAKE_CURRENT_SOURCE_DIR}/data/include_check)
set_tests_properties(StageRule.CatchesViolations PROPERTIES PASS_REGULAR_EXPRESSION
  "core/upward.h:3: stage 'core' includes 'libfemo/io/mesh_io.h'.*shape/sideways.cpp:3: stage 'shape' includes 'libfemo/io/vdb_io.h'.*surface/itk.cpp:2: ITK header.*3 violations")
