/// @file error.h
/// @brief femo's small exception hierarchy (PMP style): every error names its subject (the file,
/// the parameter or the object it concerns, or nothing) and the reason, so the command can print
/// `femo: error: <subject>: <reason>`.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>

namespace femo {

/// @brief What an error concerns, and of what kind. The kind decides how a command reports it:
/// a parameter is named by the flag (or the pipeline's step key) the user typed, a file or an
/// object by its name as it is.
struct Subject {
    enum class Kind {
        None,       ///< nothing in particular: the reason says it all
        File,       ///< a file or folder, by its path
        Parameter,  ///< an options-struct field or a step's key (e.g. "gaWeeks", "margin")
        Object,     ///< a thing in memory: a grid, a tissue, a landmark, a bone, a solve
    };
    Kind kind = Kind::None;
    std::string name;  ///< the path, the parameter's name or the object's description

    static Subject none() { return {}; }
    /// @param path the file's path as the user gave it (or as femo derived it)
    static Subject file(std::string path) { return {Kind::File, std::move(path)}; }
    /// @param name the options-struct field or step key, never a command-line flag's spelling
    /// unless the error is raised by the command itself
    static Subject parameter(std::string name) { return {Kind::Parameter, std::move(name)}; }
    /// @param what a short description, e.g. "fetal envelope" or a grid's name
    static Subject object(std::string what) { return {Kind::Object, std::move(what)}; }

    bool isFile() const { return kind == Kind::File; }
    bool isParameter() const { return kind == Kind::Parameter; }
    bool operator==(const Subject&) const = default;
};

/// @brief Base of every femo exception.
class Error : public std::runtime_error {
  public:
    /// @param subject what the error concerns; its name prefixes what() unless empty
    /// @param reason why it failed, one line
    Error(Subject subject, std::string reason)
        : std::runtime_error(subject.name.empty() ? reason : subject.name + ": " + reason),
          subject_(std::move(subject)),
          reason_(std::move(reason)) {}
    /// What the error concerns (its name may be empty).
    const Subject& subject() const { return subject_; }
    /// Why it failed, one line.
    const std::string& reason() const { return reason_; }

  private:
    Subject subject_;
    std::string reason_;
};

/// Input that is well-formed but unusable (absent label, out-of-range option, ...).
class InvalidInput : public Error {
    using Error::Error;
};
/// @brief A parameter given wrongly in form rather than in value: missing, a companion
/// missing or clashing, an unknown choice, a malformed list. Its subject is the parameter (a
/// Subject::parameter: a step's key or an options field), or the file when a file name is of the
/// wrong type for its parameter; the command reports it as bad usage (exit status 2).
class ParameterError : public InvalidInput {
    using InvalidInput::InvalidInput;
};
/// A file that cannot be read or written, or whose content is malformed.
class IoError : public Error {
    using Error::Error;
};
/// A numerical method that did not converge or whose factorisation failed.
class SolverError : public Error {
    using Error::Error;
};
/// A mesh or grid whose topology is wrong for the operation (open, non-manifold, inside-out).
class TopologyError : public Error {
    using Error::Error;
};
/// @brief The user interrupted a long operation (Ctrl-C). Not an Error: code that recovers
/// from a bad file with `catch (const Error&)` must not swallow an interruption.
class Interrupted : public std::runtime_error {
  public:
    /// @param where what was running (a step's folder, or empty)
    explicit Interrupted(const std::string& where = "", const std::string& reason = "interrupted")
        : std::runtime_error(where.empty() ? reason : where + ": " + reason) {}
};

}  // namespace femo
