/// @file error.h
/// @brief femo's small exception hierarchy (PMP style): every error names the file (or the
/// object) it concerns and the reason, so the command can print `femo: error: <file>: <reason>`.
#pragma once

#include <stdexcept>
#include <string>

namespace femo {

/// @brief Base of every femo exception.
class Error : public std::runtime_error {
  public:
    Error(std::string file, std::string reason)
        : std::runtime_error(file.empty() ? reason : file + ": " + reason),
          file_(std::move(file)),
          reason_(std::move(reason)) {}
    /// The file (or object) concerned; may be empty.
    const std::string& file() const { return file_; }
    /// Why it failed, one line.
    const std::string& reason() const { return reason_; }

  private:
    std::string file_;
    std::string reason_;
};

/// Input that is well-formed but unusable (absent label, out-of-range option, ...).
class InvalidInput : public Error {
    using Error::Error;
};
/// @brief A parameter given wrongly in form rather than in value: missing, a companion
/// missing or clashing, an unknown choice, a malformed list. Its file() is the parameter's name
/// (a step's key or an options field); the command reports it as bad usage (exit status 2).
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
