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

/// @brief Give the heap's free pages back to the kernel (glibc: malloc_trim). femo keeps freed
/// memory in the process while a stage works (tools/main.cpp's mallopt), so between the steps of
/// a pipeline each step would otherwise start on the heap the earlier ones left, and the
/// process's peak would grow with their fragments; does nothing where there is no such call.
void releaseFreeMemory();

}  // namespace femo
