// Fixture: a core header that includes a stage above it.
#pragma once
#include "libfemo/io/mesh_io.h"
