/// @file text.h
/// @brief Small text helpers shared by every stage: the lower-casing and trimming of header and
/// table parsers.
#pragma once

#include <string>

namespace femo {

/// @brief @a s with ASCII letters lower-cased (the C locale's std::tolower).
std::string lower(std::string s);

/// @brief @a s without leading and trailing white space (std::isspace: space, tab, line feed,
/// vertical tab, form feed, carriage return).
std::string trim(const std::string& s);

}  // namespace femo
