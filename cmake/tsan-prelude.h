// Forced first include of the ThreadSanitizer build (FEMO_SANITIZE=thread, CMakeLists.txt).
// Debian's libopenvdb.so holds explicit instantiations of OpenVDB's parallel tools, compiled
// without instrumentation, and oneTBB's task hand-over is inline header code: run from there,
// TSan cannot see TBB's synchronisation and reports every parallel body as a race with its
// caller. Without the explicit-instantiation declarations, femo's own units instantiate those
// templates, instrumented.
#pragma once
#include <openvdb/version.h>
#undef OPENVDB_USE_EXPLICIT_INSTANTIATION
