# One library target per stage (femo_<stage>), each linked to the stages below it as
# libfemo/stages.txt lists them; `femo` is the umbrella the tools, tests and benches link.
# Sources are globbed per stage so a stage adds files without touching this list.
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/stages.txt FEMO_STAGE_LINES REGEX "^[a-z]+:")

# femo_add_stage(NAME) builds libfemo/NAME/*.cpp into femo_NAME, linked PUBLIC to the stages
# it may use (a stage's headers may include theirs). A stage without sources yet is an INTERFACE
# target, so the graph stays whole while a stage is being written.
function(femo_add_stage stage)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/libfemo/${stage}/*.cpp)
  femo_filter_sources(sources)
  set(deps)
  foreach(dep ${FEMO_DEPS_${stage}})
    list(APPEND deps femo_${dep})
  endforeach()
  if(sources)
    add_library(femo_${stage} STATIC ${sources})
    target_link_libraries(femo_${stage} PUBLIC femo_base ${deps})
    set_target_properties(femo_${stage} PROPERTIES POSITION_INDEPENDENT_CODE ON
      UNITY_BUILD ${FEMO_UNITY} UNITY_BUILD_BATCH_SIZE 0)
    if(FEMO_PCH AND NOT stage STREQUAL "io")  # io's ITK flags differ: no shared PCH there
      target_precompile_headers(femo_${stage} REUSE_FROM femo_pch)
    endif()
    install(TARGETS femo_${stage} ARCHIVE DESTINATION lib)
  else()
    add_library(femo_${stage} INTERFACE)
    target_link_libraries(femo_${stage} INTERFACE femo_base ${deps})
  endif()
endfunction()

foreach(line ${FEMO_STAGE_LINES})
  string(REGEX MATCH "^([a-z]+):(.*)$" _ "${line}")
  set(stage ${CMAKE_MATCH_1})
  separate_arguments(deps UNIX_COMMAND "${CMAKE_MATCH_2}")
  set(FEMO_DEPS_${stage} ${deps})
  if(NOT stage STREQUAL "tools")
    list(APPEND FEMO_STAGE_NAMES ${stage})
  endif()
endforeach()

# The third-party interface every stage shares (PUBLIC through femo_core).
add_library(femo_base INTERFACE)
target_include_directories(femo_base INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_compile_definitions(femo_base INTERFACE
  __TBB_USE_CONSTRAINTS=0   # oneTBB 2021.8 rejects OpenVDB ranges under C++20 otherwise
  FEMO_VERSION="${PROJECT_VERSION}"
  FEMO_SOURCE_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  FEMO_INSTALL_DATA_DIR="${FEMO_DATA_INSTALL_DIR}")
target_link_libraries(femo_base INTERFACE OpenVDB::openvdb TBB::tbb Eigen3::Eigen
  nlohmann_json::nlohmann_json Threads::Threads)

if(FEMO_PCH)
  # One precompiled header of the heavy third-party headers every stage includes, compiled once
  # and reused by every stage target (same flags, so REUSE_FROM is valid).
  add_library(femo_pch OBJECT ${CMAKE_SOURCE_DIR}/cmake/femo_pch.cpp)
  target_link_libraries(femo_pch PUBLIC femo_base)
  target_precompile_headers(femo_pch PRIVATE ${FEMO_PCH_HEADER})
  set_target_properties(femo_pch PROPERTIES POSITION_INDEPENDENT_CODE ON)
endif()

foreach(stage ${FEMO_STAGE_NAMES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})  # a stage with build settings of its own (io: ITK)
  else()
    femo_add_stage(${stage})
  endif()
endforeach()

# CHOLMOD for the FEM solver only (its headers stay out of every other stage).
target_include_directories(femo_sim PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(femo_sim PRIVATE ${CHOLMOD_LIBRARY})
# tinygltf for the fetus stage's glTF export only.
target_include_directories(femo_fetus PRIVATE ${TINYGLTF_INCLUDE_DIR})

# The umbrella target: every stage (tools, tests and benches link this).
add_library(femo INTERFACE)
foreach(stage ${FEMO_STAGE_NAMES})
  target_link_libraries(femo INTERFACE femo_${stage})
endforeach()
install(DIRECTORY data/ DESTINATION share/femo)
