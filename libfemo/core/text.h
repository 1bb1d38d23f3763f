/// @file text.h
/// @brief Small text helpers shared by every stage: numbers as a person writes them in
/// messages, and the lower-casing and trimming of header and table parsers.
#pragma once

#include <string>

namespace femo {

/// @brief @a value as a person writes it in a message: six significant digits (or the whole
/// integer part), no
/// trailing zeros, no exponent between 1e-5 and 1e15 ("50", "0.45", "2.5", "1e-07" -> "1e-7").
/// Not for files: six digits do not round-trip a double.
std::string formatNumber(double value);

/// @brief @a s with ASCII letters lower-cased (the C locale's std::tolower).
std::string lower(std::string s);

/// @brief @a s without leading and trailing white space (std::isspace: space, tab, line feed,
/// vertical tab, form feed, carriage return).
std::string trim(const std::string& s);

}  // namespace femo
