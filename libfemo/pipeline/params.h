/// @file params.h
/// @brief The parameters of a step, described once: the `femo` command binds them to flags
/// (`--margin`), a pipeline file to keys (`"margin": 10`), so both always agree on names, types
/// and defaults.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace femo::pipeline {

/// Where a parameter's value is stored (a member of the step or of its options struct).
using ParamTarget = std::variant<double*, float*, int*, std::int64_t*, std::uint64_t*, bool*,
                                 std::string*, std::vector<double>*, std::optional<double>*>;

/// @brief One parameter: its key (the flag without dashes, the pipeline's key), where its value
/// goes, and what it is.
struct Param {
    std::string key;
    ParamTarget target;
    std::string help;
    std::vector<std::string> fields;  ///< options-struct fields the library's errors name
    bool required = false;            ///< must be given (on the command line, or by the runner)
    bool positional = false;          ///< a positional argument of the command
    bool isInput = false;         ///< names a file or folder the step reads (hashed by a pipeline)
    bool isOutput = false;        ///< names what the step writes (set by the pipeline runner)
    bool outputIsFolder = false;  ///< the output is a folder (else a file)

    Param& field(std::string name) {
        fields.push_back(std::move(name));
        return *this;
    }
    Param& need() {
        required = true;
        return *this;
    }
    Param& asPositional() {
        positional = true;
        return *this;
    }
    Param& input() {
        isInput = true;
        return *this;
    }
    /// An output folder the step writes its files into.
    Param& outputFolder() {
        isOutput = outputIsFolder = true;
        return *this;
    }
    /// An output file.
    Param& outputFile() {
        isOutput = true;
        return *this;
    }
};

/// @brief The command-line spelling of @a p: "--key", "-k" for a one-letter key, or the key
/// itself for a positional argument.
std::string flagOf(const Param& p);

/// @brief The parameter whose key or one of whose fields is @a name, or nullptr.
const Param* findParam(const std::vector<Param>& params, const std::string& name);

/// @brief Set the parameters named by the keys of @a values (a JSON object).
/// @param where what to name in errors (e.g. "pipeline.json: steps[3] (insert)")
/// @param reserved keys of @a values that are not parameters and are skipped (e.g. "step")
/// @throw femo::InvalidInput naming @a where and the key: an unknown key (with the known ones),
///        a value of the wrong type, or a number out of its type's range
void applyJson(const std::vector<Param>& params, const nlohmann::json& values,
               const std::string& where, const std::vector<std::string>& reserved = {});

/// @brief Every parameter's current value, keyed as in a pipeline (an unset optional is null).
nlohmann::json valuesJson(const std::vector<Param>& params);

}  // namespace femo::pipeline
