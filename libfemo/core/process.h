/// @file process.h
/// @brief What the running process has used: its peak resident memory (the reports'
/// peak_memory_mb), resettable so a pipeline can report each step's own peak.
#pragma once

namespace femo {

/// @brief The process's peak resident memory since it started or since the last
/// resetPeakMemory(), MB (Linux: VmHWM of /proc/self/status; elsewhere getrusage's maxrss).
double peakMemoryMb();

/// @brief Start a new peak: the next peakMemoryMb() counts from the current resident memory
/// (Linux: writes 5 to /proc/self/clear_refs); does nothing where that is not possible.
void resetPeakMemory();

}  // namespace femo
