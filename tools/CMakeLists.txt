file(GLOB FEMO_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
femo_filter_sources(FEMO_TOOL_SOURCES)
add_executable(femo_cli ${FEMO_TOOL_SOURCES})
set_target_properties(femo_cli PROPERTIES OUTPUT_NAME femo RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
  UNITY_BUILD ${FEMO_UNITY} UNITY_BUILD_BATCH_SIZE 0)
target_link_libraries(femo_cli PRIVATE femo)
if(TARGET CLI11::CLI11)
  target_link_libraries(femo_cli PRIVATE CLI11::CLI11)
endif()
if(FEMO_PCH)
  target_precompile_headers(femo_cli PRIVATE ${FEMO_PCH_HEADER} <CLI/CLI.hpp>)  # CLI11: ~7 s a unit
endif()
install(TARGETS femo_cli RUNTIME DESTINATION bin)
