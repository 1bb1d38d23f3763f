#include "params.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "libfemo/core/error.h"

namespace femo::pipeline {

std::string flagOf(const Param& p) {
    if (p.positional) return p.key;
    return (p.key.size() == 1 ? "-" : "--") + p.key;
}

const Param* findParam(const std::vector<Param>& params, const std::string& name) {
    for (const auto& p : params) {
        if (p.key == name) return &p;
        if (std::find(p.fields.begin(), p.fields.end(), name) != p.fields.end()) return &p;
    }
    return nullptr;
}

namespace {

std::string typeName(const nlohmann::json& v) {
    return v.is_null() ? "null" : v.type_name();
}

[[noreturn]] void wrongType(const std::string& where, const std::string& key, const char* wanted,
                            const nlohmann::json& v) {
    throw InvalidInput(Subject::file(where),
                       key + ": expected " + wanted + ", got " + typeName(v) + " " + v.dump());
}

double number(const std::string& where, const std::string& key, const nlohmann::json& v) {
    if (!v.is_number()) wrongType(where, key, "a number", v);
    const double x = v.get<double>();
    if (!std::isfinite(x)) wrongType(where, key, "a finite number", v);
    return x;
}

template <typename Int>
Int integer(const std::string& where, const std::string& key, const nlohmann::json& v) {
    if (!v.is_number_integer() &&
        !(v.is_number_float() && std::floor(v.get<double>()) == v.get<double>()))
        wrongType(where, key, "an integer", v);
    const double x = v.get<double>();
    if (x < double(std::numeric_limits<Int>::lowest()) ||
        x > double(std::numeric_limits<Int>::max()))
        throw InvalidInput(Subject::file(where), key + ": " + v.dump() + " is out of range");
    if (v.is_number_unsigned()) return Int(v.get<std::uint64_t>());
    if (v.is_number_integer()) return Int(v.get<std::int64_t>());
    return Int(x);
}

void assign(const Param& p, const nlohmann::json& v, const std::string& where) {
    const std::string& k = p.key;
    std::visit(
        [&](auto* t) {
            using T = std::remove_pointer_t<decltype(t)>;
            if constexpr (std::is_same_v<T, bool>) {
                if (!v.is_boolean()) wrongType(where, k, "true or false", v);
                *t = v.get<bool>();
            } else if constexpr (std::is_same_v<T, std::string>) {
                if (!v.is_string()) wrongType(where, k, "a string", v);
                *t = v.get<std::string>();
            } else if constexpr (std::is_same_v<T, double> || std::is_same_v<T, float>) {
                *t = T(number(where, k, v));
            } else if constexpr (std::is_same_v<T, std::optional<double>>) {
                if (v.is_null())
                    t->reset();
                else
                    *t = number(where, k, v);
            } else if constexpr (std::is_same_v<T, std::vector<double>>) {
                t->clear();
                if (v.is_array()) {
                    for (const auto& x : v) t->push_back(number(where, k, x));
                } else {
                    t->push_back(number(where, k, v));
                }
            } else {
                *t = integer<T>(where, k, v);
            }
        },
        p.target);
}

}  // namespace

void applyJson(const std::vector<Param>& params, const nlohmann::json& values,
               const std::string& where, const std::vector<std::string>& reserved) {
    if (!values.is_object())
        throw InvalidInput(Subject::file(where),
                           "expected an object of options, got " + typeName(values));
    for (const auto& item : values.items()) {
        // Named copies, not a structured binding: clang 14 (the sanitizer builds) cannot capture
        // a binding in the lambda below.
        const std::string& key = item.key();
        const nlohmann::json& v = item.value();
        if (std::find(reserved.begin(), reserved.end(), key) != reserved.end()) continue;
        const auto p = std::find_if(params.begin(), params.end(),
                                    [&](const Param& x) { return x.key == key; });
        if (p == params.end()) {
            std::string known;
            for (const auto& x : params)
                if (!x.isOutput) known += (known.empty() ? "" : ", ") + x.key;
            throw InvalidInput(Subject::file(where),
                               "unknown key '" + key + "' (keys: " + known + ")");
        }
        assign(*p, v, where);
    }
}

nlohmann::json valuesJson(const std::vector<Param>& params) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& p : params) {
        std::visit(
            [&](auto* t) {
                using T = std::remove_pointer_t<decltype(t)>;
                if constexpr (std::is_same_v<T, std::optional<double>>) {
                    out[p.key] = *t ? nlohmann::json(**t) : nlohmann::json(nullptr);
                } else {
                    out[p.key] = *t;
                }
            },
            p.target);
    }
    return out;
}

}  // namespace femo::pipeline
