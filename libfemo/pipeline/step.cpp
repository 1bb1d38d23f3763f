#include "step.h"

#include <chrono>
#include <cstdarg>
#include <cstdio>
#include <map>

#include "libfemo/core/error.h"
#include "steps.h"

namespace femo::pipeline {

const Param& Step::outputParam() const {
    for (const auto& p : params_)
        if (p.isOutput) return p;
    throw InvalidInput(Subject::object(name()), "the step names no output");  // a programming error
}

const std::vector<std::string>& stepNames() {
    static const std::vector<std::string> names{
        "phantom", "body", "mesh", "pose", "insert", "fat", "posture", "rasterize", "export"};
    return names;
}

std::unique_ptr<Step> makeStep(const std::string& name) {
    using Factory = std::unique_ptr<Step> (*)();
    static const std::map<std::string, Factory> factories{
        {"phantom", &makePhantomStep}, {"body", &makeBodyStep},
        {"mesh", &makeMeshStep},       {"pose", &makePoseStep},
        {"insert", &makeInsertStep},   {"fat", &makeFatStep},
        {"posture", &makePostureStep}, {"rasterize", &makeRasterizeStep},
        {"export", &makeExportStep}};
    const auto f = factories.find(name);
    if (f == factories.end()) {
        std::string known;
        for (const auto& n : stepNames()) known += (known.empty() ? "" : ", ") + n;
        throw InvalidInput(Subject::parameter("step"),
                           "femo has no step '" + name + "' (steps: " + known + ")");
    }
    return f->second();
}

std::string formatted(const char* format, ...) {
    char line[1024];
    va_list args;
    va_start(args, format);
    std::vsnprintf(line, sizeof(line), format, args);
    va_end(args);
    return line;
}

}  // namespace femo::pipeline
