/// @file step.h
/// @brief The modelling steps (phantom, body, mesh, pose, insert, fat, posture, rasterize,
/// export) as objects with described parameters: the `femo` command runs one of them with its
/// flags, `femo run` runs a pipeline of them with the same options read from a file.
///
/// A step reads files and writes files; everything it computes is computed before anything is
/// written, each file is written atomically, so a failed step leaves no half-written output.
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/progress.h"
#include "libfemo/core/tissue.h"
#include "libfemo/pipeline/params.h"

namespace femo::pipeline {

/// What a step runs with.
struct StepContext {
    const TissueTable* tissues = nullptr;  ///< the tissue table in force (never null)
    Progress* progress = nullptr;          ///< its progress bar (never null; Quiet mode if quiet)
    bool quiet = false;                    ///< no progress, notes or summary
    /// Notes and warnings for the user, one line each ("femo: warning: ..." is added by the
    /// caller); may be empty (then they are dropped).
    std::function<void(const std::string&)> note;

    /// The interrupter to hand to the library: null when quiet.
    Progress* bar() const { return quiet ? nullptr : progress; }
    void tell(const std::string& line) const {
        if (note) note(line);
    }
};

/// What a step made.
struct StepOutcome {
    nlohmann::json report;  ///< its report (also written by the step where it writes one)
    std::string summary;    ///< one line for the terminal ("femo insert: 24 iterations, ...")
};

/// @brief A step: its name, its parameters (bound to its own members) and how it runs.
class Step {
  public:
    virtual ~Step() = default;
    Step(const Step&) = delete;
    Step& operator=(const Step&) = delete;

    /// The command's name ("insert").
    virtual std::string name() const = 0;
    /// One line for `femo --help`.
    virtual std::string description() const = 0;
    /// @brief Run with the parameters as set.
    /// @throw femo::InvalidInput naming a parameter (its key or an options field) or a file;
    ///        femo::IoError, femo::SolverError, femo::Interrupted
    virtual StepOutcome run(const StepContext& context) = 0;

    /// The parameters, in the order of the command's help.
    const std::vector<Param>& params() const { return params_; }
    /// The parameter that names the output ("out").
    const Param& outputParam() const;

  protected:
    Step() = default;
    Param& param(std::string key, ParamTarget target, std::string help) {
        Param p;
        p.key = std::move(key);
        p.target = target;
        p.help = std::move(help);
        params_.push_back(std::move(p));
        return params_.back();
    }

  private:
    std::vector<Param> params_;
};

/// @brief A new step of kind @a name with the defaults of its options.
/// @throw femo::InvalidInput ("step") for an unknown name, listing the known ones
std::unique_ptr<Step> makeStep(const std::string& name);

/// The steps femo has, in pipeline order.
const std::vector<std::string>& stepNames();

}  // namespace femo::pipeline
