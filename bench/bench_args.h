/// @file bench_args.h
/// @brief Command-line helpers shared by the benchmark drivers (header only).
#pragma once

#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

namespace femo::bench {

/// @brief "a,b,c" -> {"a", "b", "c"}.
inline std::vector<std::string> split(const std::string& s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string x;
    while (std::getline(ss, x, ',')) out.push_back(x);
    return out;
}

/// @brief True if @a name is one of @a wanted.
inline bool wanted(const std::vector<std::string>& wanted, const std::string& name) {
    return std::find(wanted.begin(), wanted.end(), name) != wanted.end();
}

}  // namespace femo::bench
