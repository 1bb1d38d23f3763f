// Fixture: a stage that includes a sibling.
#include "libfemo/core/error.h"
#include "libfemo/io/vdb_io.h"
