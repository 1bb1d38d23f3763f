// Fixture: allowed.
#include "libfemo/surface/x.h"
