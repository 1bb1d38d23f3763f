#include "text.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace femo {

std::string formatNumber(double value) {
    if (std::isnan(value)) return "nan";
    if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
    if (value == 0.0) return "0";  // and -0
    char buffer[64];
    // The decimal exponent after rounding to six significant digits (9.9999996 is 1.00000e+01).
    std::snprintf(buffer, sizeof buffer, "%.5e", value);
    const int exponent = std::atoi(std::strchr(buffer, 'e') + 1);
    std::string s;
    if (exponent >= -5 && exponent < 15) {
        std::snprintf(buffer, sizeof buffer, "%.*f", std::max(0, 5 - exponent), value);
        s = buffer;
        if (s.find('.') != std::string::npos) {
            while (s.back() == '0') s.pop_back();
            if (s.back() == '.') s.pop_back();
        }
    } else {
        std::snprintf(buffer, sizeof buffer, "%.6g", value);
        s = buffer;
        // "1e-07" -> "1e-7", "1.5e+20" -> "1.5e+20"'s exponent without leading zeros.
        const auto e = s.find('e');
        std::size_t digits = e + 2;
        while (digits + 1 < s.size() && s[digits] == '0') s.erase(digits, 1);
    }
    return s == "-0" ? "0" : s;
}

std::string lower(std::string s) {
    for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string trim(const std::string& s) {
    std::size_t b = 0, e = s.size();
    while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
    while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
    return s.substr(b, e - b);
}

}  // namespace femo
