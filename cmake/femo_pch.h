// Precompiled header of femo's targets (FEMO_PCH): the heavy third-party headers nearly every
// unit includes. Parsing <openvdb/openvdb.h> alone takes about 6 s per unit on this project's
// 2-core machine; compiled once per target family, it is loaded in well under a second. Units
// still include what they use: a build with -DFEMO_PCH=OFF must compile as well.
#include <openvdb/openvdb.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <openvdb/util/NullInterrupter.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>
