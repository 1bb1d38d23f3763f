# io is the only stage that sees ITK (its headers are slow to compile and its include directories
# and definitions would otherwise leak into every unit), HDF5, PNG and OpenEXR.
include(${ITK_USE_FILE})  # this directory only: include paths and the IO factory registration
femo_add_stage(io)
target_link_libraries(femo_io PRIVATE ${ITK_LIBRARIES} ${HDF5_C_LIBRARIES} PNG::PNG
  OpenEXR::OpenEXR ZLIB::ZLIB
  ITKniftiio)  # nifti_set_debug_level: silence nifticlib (image_io.cpp)
target_include_directories(femo_io PRIVATE ${HDF5_C_INCLUDE_DIRS})
# Its own precompiled header (ITK's flags differ), unless io is one unity unit: that unit parses
# the headers once anyway, in less time than compiling the header takes.
if(FEMO_PCH AND NOT FEMO_UNITY)
  target_precompile_headers(femo_io PRIVATE ${FEMO_PCH_HEADER})
endif()
