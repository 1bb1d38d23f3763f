cmake_minimum_required(VERSION 3.22)
project(femo VERSION 0.1.0 LANGUAGES C CXX)  # C: ITK's config needs it

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(FEMO_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FEMO_BUILD_BENCH "Build the benchmark programs under bench/" ON)
set(FEMO_EXCLUDE "" CACHE STRING "Regexes of source paths to leave out (for building part of the tree while another part is being edited)")
option(FEMO_BUILD_PEERS "Build the peer comparisons (CGAL) under bench/" OFF)
# Unity builds: a stage's sources compiled as one unit. OpenVDB's and nlohmann-json's inline code
# (the math maps' virtual functions, tree and accessor methods, json's serializer) is otherwise
# optimised and emitted again in every unit: in the library's 92 objects, 12 of 18 MB of code were
# such copies. One unit per stage halves the library's compile time (docs/performance.md, "Build time and test time"). OFF
# compiles each file on its own, for quick rebuilds of one file and for checking that every file
# includes what it uses.
option(FEMO_UNITY "Compile each stage's sources (and the command's) as one unit" ON)
option(FEMO_PCH "Precompile the heavy third-party headers (cmake/femo_pch.h) once per target family" ON)
set(FEMO_PCH_HEADER ${CMAKE_CURRENT_SOURCE_DIR}/cmake/femo_pch.h)
set(FEMO_SANITIZE "" CACHE STRING
  "Sanitizers for every unit and link, e.g. address,undefined or thread (empty: none)")
option(FEMO_BUILD_FUZZERS "Build the libFuzzer targets under fuzz/ (clang only)" OFF)
set(FEMO_SANITIZE_OPT -O1 CACHE STRING
  "Optimisation of a sanitizer build (-O1; -O0 compiles in less time, for the fuzz smoke run)")
if(FEMO_SANITIZE)
  # -O1 and line tables only: readable stack traces, and a build that takes a fraction of -O3's
  # time with the instrumentation (the options come after the build type's -O3, so they win).
  add_compile_options(${FEMO_SANITIZE_OPT} -fsanitize=${FEMO_SANITIZE} -fno-omit-frame-pointer
                      $<IF:$<CXX_COMPILER_ID:Clang>,-gline-tables-only,-g1>)
  add_link_options(-fsanitize=${FEMO_SANITIZE})
  if(FEMO_SANITIZE MATCHES "thread")
    add_compile_options(-include ${CMAKE_CURRENT_SOURCE_DIR}/cmake/tsan-prelude.h)
  endif()
  if(FEMO_SANITIZE MATCHES "undefined")
    # A finding fails the run instead of scrolling past; vptr needs RTTI of every library linked
    # (TBB's and OpenVDB's are built without the check), so it is left to the other checks.
    add_compile_options(-fno-sanitize-recover=all -fno-sanitize=vptr)
    if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
      add_compile_options(-fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/cmake/sanitizer-ignorelist.txt)
    endif()
  endif()
endif()
if(FEMO_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FEMO_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)  # coverage for every unit, main() from the targets
endif()
# lld links the ~45 executables of a full build (tests, fuzz replays, the command) in a fraction
# of ld.bfd's time (docs/performance.md, "Build time and test time"); ld.bfd when the toolchain has no lld.
option(FEMO_LLD "Link with lld when the compiler accepts -fuse-ld=lld" ON)
if(FEMO_LLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX -fuse-ld=lld FEMO_HAVE_LLD)
  if(FEMO_HAVE_LLD)
    add_link_options(-fuse-ld=lld)
  endif()
endif()
if(FEMO_PCH)
  add_compile_options(-Winvalid-pch)  # say so if a unit falls back to parsing the headers
endif()
# femo's own code (library, command, tests, benches, fuzz targets) compiles without a warning
# under -Wall -Wextra; the third-party headers are system headers, whose warnings stay out. CI
# makes a warning an error (.ci/run sets FEMO_WERROR for ./scripts/setup).
option(FEMO_WERROR "Treat compiler warnings as errors" OFF)
add_compile_options(-Wall -Wextra $<$<BOOL:${FEMO_WERROR}>:-Werror>)

# Debian's OpenVDB ships its Find module outside CMake's default path.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenEXR CONFIG REQUIRED)
find_package(ITK REQUIRED COMPONENTS ITKCommon ITKIOImageBase ITKIONIFTI ITKIONRRD ITKIOMeta ITKIOPNG)
# ITK_USE_FILE is included in libfemo/io only (the one stage that sees ITK).
find_package(nlohmann_json REQUIRED)
find_package(CLI11 QUIET)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)  # image_completeness: inflating compressed image data to check it
find_package(Threads REQUIRED)
# CHOLMOD (SuiteSparse, Debian's libsuitesparse-dev ships no CMake package): the sim stage's
# supernodal Cholesky, through Eigen's CholmodSupport.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
# tinygltf (Debian's libtinygltf-dev, header-only): the fetus stage's glTF export.
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)

set(FEMO_DATA_INSTALL_DIR ${CMAKE_INSTALL_PREFIX}/share/femo)

function(femo_filter_sources var)
  set(kept)
  foreach(source ${${var}})
    set(skip FALSE)
    foreach(pattern ${FEMO_EXCLUDE})
      if(source MATCHES "${pattern}")
        set(skip TRUE)
      endif()
    endforeach()
    if(NOT skip)
      list(APPEND kept ${source})
    endif()
  endforeach()
  set(${var} ${kept} PARENT_SCOPE)
endfunction()

add_subdirectory(libfemo)
add_subdirectory(tools)
if(FEMO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FEMO_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(FEMO_BUILD_FUZZERS OR FEMO_BUILD_TESTS)
  add_subdirectory(fuzz)  # the libFuzzer programs, or their replay of the corpus in the tests
endif()
