# io is the only stage that sees ITK (its headers are slow to compile and its include directories
# and definitions would otherwise leak into every unit), HDF5, PNG and OpenEXR.
include(${ITK_USE_FILE})  # this directory only: include paths and the IO factory registration
femo_add_stage(io)
target_link_libraries(femo_io PRIVATE ${ITK_LIBRARIES} ${HDF5_C_LIBRARIES} PNG::PNG
  OpenEXR::OpenEXR ZLIB::ZLIB
  ITKniftiio)  # nifti_set_debug_level: silence nifticlib (image_io.cpp)
target_include_directories(femo_io PRIVATE ${HDF5_C_INCLUDE_DIRS})
if(FEMO_PCH)
  target_precompile_headers(femo_io PRIVATE ${FEMO_PCH_HEADER})  # its own: ITK's flags differ
endif()
