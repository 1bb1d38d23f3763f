#include "sweep.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "steps.h"

namespace femo::pipeline {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

/// A spec's error: one line naming the spec file.
[[noreturn]] void refuse(const std::string& spec, const std::string& reason) {
    throw InvalidInput(Subject::file(spec), reason);
}

/// Where STEP.KEY of a spec points in a pipeline's JSON.
struct KeyTarget {
    std::string step;    ///< the step's name ("phantom", "body", "fat")
    int fileIndex = -1;  ///< its index in the file's steps array (-1: inputs.phantom or body)
    std::string key;
};

/// @brief Resolve @a dotted ("fat.preset", "steps[2].voxel") against the base pipeline @a base.
/// @param at where the spec gives it ("axes[1] (fat)", "set")
KeyTarget resolveKey(const std::string& spec, const json& base, const std::string& dotted,
                     const std::string& at) {
    const auto dot = dotted.rfind('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == dotted.size())
        refuse(spec, at + ": key '" + dotted + "': give STEP.KEY (e.g. phantom.ga, fat.preset)");
    KeyTarget t;
    const std::string step = dotted.substr(0, dot);
    t.key = dotted.substr(dot + 1);
    const json steps = base.value("steps", json::array());
    if (step == "phantom") {
        if (!base.contains("inputs") || !base["inputs"].contains("phantom"))
            refuse(spec, at + ": key '" + dotted + "': the base pipeline has no phantom input");
        t.step = "phantom";
    } else if (step == "body") {
        t.step = "body";
    } else if (step.rfind("steps[", 0) == 0 && step.back() == ']') {
        const std::string n = step.substr(6, step.size() - 7);
        if (n.empty() || n.find_first_not_of("0123456789") != std::string::npos ||
            std::stoul(n) >= steps.size())
            refuse(spec, at + ": key '" + dotted + "': the base pipeline has " +
                             std::to_string(steps.size()) + " steps");
        t.fileIndex = int(std::stoul(n));
        t.step = steps[std::size_t(t.fileIndex)].value("step", "");
    } else {
        for (std::size_t i = 0; i < steps.size(); ++i) {
            if (!steps[i].is_object() || steps[i].value("step", "") != step) continue;
            if (t.fileIndex >= 0)
                refuse(spec, at + ": key '" + dotted + "': the base pipeline has several " + step +
                                 " steps: give steps[N]." + t.key);
            t.fileIndex = int(i);
        }
        if (t.fileIndex < 0) {
            std::string names = "phantom, body";
            for (const auto& s : steps)
                if (s.is_object()) names += ", " + s.value("step", std::string("?"));
            refuse(spec, at + ": key '" + dotted + "': the base pipeline has no " + step +
                             " step (steps: " + names + ")");
        }
        t.step = step;
    }
    // The key must be one of the step's parameters (an input or output set by femo run is not
    // swept: it names a file of the run).
    std::unique_ptr<Step> s;
    try {
        s = makeStep(t.step);
    } catch (const InvalidInput& e) {
        refuse(spec, at + ": key '" + dotted + "': " + e.reason());
    }
    const Param* p = nullptr;
    for (const auto& q : s->params())
        if (q.key == t.key) p = &q;
    if (!p || p->isOutput) {
        std::string keys;
        for (const auto& q : s->params())
            if (!q.isOutput) keys += (keys.empty() ? "" : ", ") + q.key;
        refuse(spec, at + ": key '" + dotted + "': the " + t.step + " step has no key '" + t.key +
                         "' (keys: " + keys + ")");
    }
    return t;
}

/// Set @a value at @a t in the pipeline JSON @a p.
void setKey(json& p, const KeyTarget& t, const json& value) {
    if (t.step == "phantom" && t.fileIndex < 0)
        p["inputs"]["phantom"][t.key] = value;
    else if (t.step == "body" && t.fileIndex < 0)
        p["body"][t.key] = value;
    else
        p["steps"][std::size_t(t.fileIndex)][t.key] = value;
}

/// A value as it appears in a folder name: numbers in their shortest form, text as it is with
/// every character outside [A-Za-z0-9.+-] replaced by '-'.
std::string valueName(const json& v) {
    std::string s;
    if (v.is_number_integer() || v.is_number_unsigned()) {
        s = v.dump();
    } else if (v.is_number()) {
        const double d = v.get<double>();
        s = (d == std::floor(d) && std::fabs(d) < 1e15) ? std::to_string(std::int64_t(d))
                                                        : formatted("%g", d);
    } else if (v.is_string()) {
        s = v.get<std::string>();
    } else {
        s = v.dump();
    }
    for (char& c : s)
        if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '+' && c != '-')
            c = '-';
    return s.empty() ? "-" : s;
}

/// The values of axis @a a: a list, or a range {from, to, step} (to included when it is hit).
json axisValues(const std::string& spec, const json& a, const std::string& at) {
    if (a.contains("values") == a.contains("range"))
        refuse(spec, at + ": give values (a list) or range ({\"from\", \"to\", \"step\"})");
    if (a.contains("values")) {
        if (!a["values"].is_array()) refuse(spec, at + ": values: expected a list");
        for (const auto& v : a["values"])
            if (!v.is_primitive() || v.is_null())
                refuse(spec, at + ": values: each value is a number, a string or true/false");
        return a["values"];
    }
    const json& r = a["range"];
    if (!r.is_object()) refuse(spec, at + ": range: expected {\"from\", \"to\", \"step\"}");
    io::requireKnownKeys(r, {"from", "to", "step"}, spec, at + ".range");
    for (const char* k : {"from", "to"})
        if (!r.contains(k) || !r[k].is_number())
            refuse(spec, at + ": range: " + k + ": expected a number");
    const double from = r["from"].get<double>(), to = r["to"].get<double>();
    const double step =
        r.contains("step") ? (r["step"].is_number() ? r["step"].get<double>() : 0) : 1.0;
    if (!(step > 0) || !std::isfinite(from) || !std::isfinite(to))
        refuse(spec, at + ": range: step must be a positive number");
    const bool integers =
        r["from"].is_number_integer() && (!r.contains("step") || r["step"].is_number_integer());
    json values = json::array();
    // Counted, not accumulated: from + i * step, to included within a millionth of a step.
    for (std::int64_t i = 0;; ++i) {
        const double v = from + double(i) * step;
        if (v > to + 1e-6 * step) break;
        if (i >= 100000) refuse(spec, at + ": range: more than 100000 values");
        if (integers)
            values.push_back(std::int64_t(std::llround(v)));
        else
            values.push_back(v);
    }
    return values;
}

/// The gestational age of a planned model (its phantom's), or 0.
double gaOf(const std::vector<PlannedStep>& steps) {
    for (const auto& s : steps)
        if (s.name == "phantom" && s.values.contains("ga") && s.values["ga"].is_number())
            return s.values["ga"].get<double>();
    return 0.0;
}

double rasterVoxelOf(const std::vector<PlannedStep>& steps) {
    for (const auto& s : steps)
        if (s.name == "rasterize" && s.values.contains("voxel") && s.values["voxel"].is_number())
            return s.values["voxel"].get<double>();
    return 2.0;
}

double number(const json& values, const char* key, double fallback) {
    const auto it = values.find(key);
    return it != values.end() && it->is_number() ? it->get<double>() : fallback;
}

/// The request for a job of steps estimated at @a seconds and @a mb (peak): memory with a
/// quarter and 200 MB of margin, rounded up to 100 MB; time ten times the estimate (a loaded
/// or slower node; a job over its limit is killed), at least 5 minutes.
JobResources request(double seconds, double mb) {
    JobResources r;
    r.estimateSeconds = seconds;
    r.estimateMb = mb;
    r.memMb = std::int64_t(std::ceil((1.25 * mb + 200.0) / 100.0)) * 100;
    r.runtimeMin = std::max<std::int64_t>(5, std::int64_t(std::ceil(10.0 * seconds / 60.0)));
    return r;
}

/// The model's assembly (model.vdb, labels.nii.gz, pictures, report): about 1 s and 300 MB at
/// 4 mm on machine A; the pictures and the label image grow with the labels.
JobResources estimateAssembly(double rasterVoxelMm) {
    const double f = std::pow(2.0 / rasterVoxelMm, 2.0);
    return {1.0 + 2.0 * f, 250.0 + 250.0 * f, 0, 0};
}

std::string content(const json& j) {
    return j.dump(2) + "\n";
}

/// Write @a text to @a path unless it already holds it.
void writeIfChanged(const std::string& path, const std::string& text, SweepWritten& w) {
    std::error_code ec;
    if (fs::is_regular_file(path, ec)) {
        try {
            if (io::readFile(path) == text) {
                ++w.unchanged;
                return;
            }
        } catch (const Error&) {
        }
    }
    io::makeDirectories(fs::path(path).parent_path().string());
    io::writeFileAtomic(path, text);
    ++w.written;
}

/// A Python string literal of @a s (the Snakefile's).
std::string py(const std::string& s) {
    std::string q = "\"";
    for (char c : s) {
        if (c == '\\' || c == '"') q += '\\';
        q += c;
    }
    return q + "\"";
}

/// A rule name of @a folder: a Python identifier.
std::string ruleName(const std::string& prefix, const std::string& folder) {
    std::string r = prefix;
    for (char c : folder) r += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
    return r;
}

}  // namespace

JobResources estimateStep(const std::string& step, const json& values, double gaWeeks,
                          double rasterVoxelMm) {
    // Figures of docs/performance.md (machine A, idle, unless noted): the default model's
    // steps (30 WG, femo run pipelines/default.json): phantom 2.2 s, body 5.9 s, mesh 2.8 s,
    // insert 7.7 s (0.66 GB), rasterize 0.5 s, an export 0.35 s; bench_insert at 10 / 20 / 5 mm
    // cells 0.93 / 0.81 / 2.81 GB; fat with posture 1.22 GB, 5.7 s (average; obese 72.8 s on
    // C); posture 9.4 s; pose 1.07 GB (B); femo mesh 0.60 GB; the rasterization at 2 / 1 mm
    // 0.38 / 0.48 GB. A UFU's surface grows as GA^2 (its size about linearly with GA over
    // 24-40 WG: Hadlock 1984's BPD and AC), a label map's surface as voxel^-2 and its volume as
    // voxel^-3.
    const double ga = gaWeeks > 0 ? gaWeeks : 30.0;
    const double ufu = std::pow(ga / 30.0, 2.0);
    double s = 1.0, mb = 150.0;
    if (step == "phantom") {
        s = 0.5 + 2.0 * ufu;
        mb = 100.0 + 150.0 * ufu;
    } else if (step == "body") {
        const double f = std::pow(2.5 / number(values, "voxel", 2.5), 2.0);
        s = 1.0 + 5.0 * f;
        mb = 100.0 + 200.0 * f;
    } else if (step == "mesh") {
        const double f = ufu * std::pow(1.0 / number(values, "voxel", 0.5), 2.0);
        s = 1.0 + 2.0 * f;
        mb = 150.0 + 450.0 * f;
    } else if (step == "pose") {
        s = 5.0 + 10.0 * ufu;
        mb = 300.0 + 800.0 * ufu;
    } else if (step == "insert") {
        const double f = std::pow(10.0 / number(values, "cell", 10.0), 3.0);
        s = 2.0 + 6.0 * f * std::max(1.0, ufu);
        mb = (850.0 + 250.0 * f) * std::max(1.0, ga / 30.0);
    } else if (step == "fat") {
        const std::string preset = values.value("preset", std::string());
        s = preset == "obese" ? 75.0 : 15.0;
        mb = 1300.0;
    } else if (step == "posture") {
        s = 10.0;
        mb = 1300.0;
    } else if (step == "rasterize") {
        const double v = number(values, "voxel", rasterVoxelMm);
        const bool fractions = values.value("fractions", false);
        s = 0.3 + 0.5 * std::pow(2.0 / v, 3.0) * (fractions ? 5.0 : 1.0);
        mb = 250.0 + 250.0 * std::pow(2.0 / v, 2.0) * (fractions ? 2.5 : 1.0);
    } else if (step == "export") {
        const double f = std::pow(2.0 / rasterVoxelMm, 3.0);
        s = 0.2 + 0.3 * f;
        mb = 150.0 + 150.0 * f;
    }
    return {s, mb, 0, 0};
}

namespace {

/// readSweep() phase by phase, in order; each phase reads what the earlier ones set.
struct SweepReader {
    struct Axis {
        std::string name;
        KeyTarget target;
        json values;
    };
    SweepReader(const std::string& specPath, const TissueTable& tissues)
        : sp(specPath), tissues(tissues), spec(io::readJson(specPath)) {}

    /// The spec's own keys: version, name, threads.
    void header();
    /// The base pipeline (a file or inline), checked, and the fixed changes of "set".
    void basePipeline();
    /// The axes: names, keys, values.
    void readAxes();
    /// The product of the "sweep" entries (an axis, or a zip of axes of equal lengths).
    void product();
    /// One pipeline per model, checked as femo run checks it.
    void expandModels();
    /// The steps that several models share, grouped by the models that hold them.
    void groupSharedSteps();
    /// Each group's steps and its name from the axes its models share.
    void nameGroups();
    /// Each job's needs and its requested time and memory.
    void estimateResources();

    const std::string& sp;
    const TissueTable& tissues;
    const json spec;
    Sweep sw;
    fs::path specDir;
    json base;
    std::string basePath;
    json fixed;  ///< the base with the fixed changes
    std::vector<Axis> axes;
    std::map<std::string, std::size_t> axisIndex;
    std::vector<std::vector<std::size_t>> entries;  ///< the product's entries: axis indices
    std::size_t total = 1;                          ///< models
    std::map<std::string, std::size_t> groupOfKey;  ///< step key -> group
};

void SweepReader::header() {
    if (!spec.is_object()) refuse(sp, "a sweep spec is a JSON object");
    io::requireKnownKeys(
        spec, {"femo_sweep", "name", "description", "base", "set", "axes", "sweep", "threads"}, sp,
        "");
    if (spec.contains("femo_sweep") && spec["femo_sweep"] != 1)
        refuse(sp, "femo_sweep: this femo reads version 1");
    sw.spec = fs::absolute(sp).lexically_normal().string();
    specDir = fs::path(sw.spec).parent_path();
    sw.name = spec.value("name", json("")).is_string() ? spec.value("name", std::string()) : "";
    if (spec.contains("threads")) {
        if (!spec["threads"].is_number_integer() || spec["threads"].get<int>() < 1 ||
            spec["threads"].get<int>() > 1024)
            refuse(sp, "threads: expected an integer 1-1024");
        sw.threads = spec["threads"].get<int>();
    }
}

void SweepReader::basePipeline() {
    // The base pipeline: a file (relative to the spec) or inline; its paths relative to the
    // file's folder, or to the spec's for an inline one.
    if (!spec.contains("base")) refuse(sp, "base: give the base pipeline (a file or inline)");
    if (spec["base"].is_string()) {
        fs::path b(spec["base"].get<std::string>());
        if (b.is_relative()) b = specDir / b;
        basePath = b.lexically_normal().string();
        std::error_code ec;
        if (!fs::is_regular_file(basePath, ec))
            refuse(sp, "base: pipeline file " + basePath + " does not exist");
        base = io::readJson(basePath);
    } else if (spec["base"].is_object()) {
        base = spec["base"];
        basePath = (specDir / (fs::path(sp).stem().string() + ".base.json")).string();
    } else {
        refuse(sp, "base: expected a pipeline file name or a pipeline object");
    }
    // The base itself must be a valid pipeline (its errors name its file and key).
    parsePipeline(base, basePath);

    // Fixed changes, then the axes.
    fixed = base;
    if (spec.contains("set")) {
        if (!spec["set"].is_object()) refuse(sp, "set: expected {\"STEP.KEY\": value, ...}");
        for (const auto& [k, v] : spec["set"].items())
            setKey(fixed, resolveKey(sp, base, k, "set"), v);
    }
}

void SweepReader::readAxes() {
    if (!spec.contains("axes") || !spec["axes"].is_array() || spec["axes"].empty())
        refuse(sp, "axes: give a list of axes ({\"name\", \"key\", \"values\" or \"range\"})");
    for (std::size_t i = 0; i < spec["axes"].size(); ++i) {
        const json& a = spec["axes"][i];
        std::string at = "axes[" + std::to_string(i) + "]";
        if (!a.is_object() || !a.contains("name") || !a["name"].is_string() ||
            a["name"].get<std::string>().empty())
            refuse(sp, at + ": each axis is an object with \"name\": NAME");
        Axis axis;
        axis.name = a["name"].get<std::string>();
        at += " (" + axis.name + ")";
        io::requireKnownKeys(a, {"name", "key", "values", "range"}, sp, at);
        if (axis.name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                        "0123456789-") != std::string::npos)
            refuse(sp, at + ": an axis name is letters, digits and '-'");
        if (axisIndex.count(axis.name)) refuse(sp, at + ": a second axis named " + axis.name);
        if (!a.contains("key") || !a["key"].is_string())
            refuse(sp, at + ": key: give STEP.KEY (e.g. phantom.ga)");
        axis.target = resolveKey(sp, base, a["key"].get<std::string>(), at);
        axis.values = axisValues(sp, a, at);
        if (axis.values.empty()) refuse(sp, at + ": no values: the product is empty");
        axisIndex[axis.name] = axes.size();
        axes.push_back(std::move(axis));
    }
}

void SweepReader::product() {
    // The sweep: a product of entries, each an axis or a zip of axes of equal lengths.
    json order = spec.value("sweep", json::array());
    if (!spec.contains("sweep"))
        for (const auto& a : axes) order.push_back(a.name);
    if (!order.is_array() || order.empty())
        refuse(sp, "sweep: expected a list of axis names and {\"zip\": [names]}");
    std::set<std::size_t> used;
    for (std::size_t i = 0; i < order.size(); ++i) {
        const std::string at = "sweep[" + std::to_string(i) + "]";
        std::vector<std::string> names;
        if (order[i].is_string()) {
            names.push_back(order[i].get<std::string>());
        } else if (order[i].is_object() && order[i].size() == 1 && order[i].contains("zip") &&
                   order[i]["zip"].is_array() && !order[i]["zip"].empty()) {
            for (const auto& n : order[i]["zip"]) {
                if (!n.is_string()) refuse(sp, at + ": zip: expected axis names");
                names.push_back(n.get<std::string>());
            }
        } else {
            refuse(sp, at + ": expected an axis name or {\"zip\": [names]}");
        }
        std::vector<std::size_t> entry;
        for (const auto& n : names) {
            const auto it = axisIndex.find(n);
            if (it == axisIndex.end()) {
                std::string known;
                for (const auto& a : axes) known += (known.empty() ? "" : ", ") + a.name;
                refuse(sp, at + ": unknown axis '" + n + "' (axes: " + known + ")");
            }
            if (!used.insert(it->second).second) refuse(sp, at + ": axis " + n + " swept twice");
            if (!entry.empty() &&
                axes[it->second].values.size() != axes[entry.front()].values.size())
                refuse(sp, at + ": zip: " + axes[entry.front()].name + " has " +
                               std::to_string(axes[entry.front()].values.size()) + " values, " + n +
                               " " + std::to_string(axes[it->second].values.size()));
            entry.push_back(it->second);
        }
        entries.push_back(entry);
    }
    for (std::size_t a = 0; a < axes.size(); ++a)
        if (!used.count(a)) refuse(sp, "sweep: axis " + axes[a].name + " is not swept");
    for (const auto& e : entries) {
        total *= axes[e.front()].values.size();
        if (total > 100000) refuse(sp, "sweep: more than 100000 models");
    }
    for (const auto& a : axes)
        sw.axes.push_back({{"name", a.name},
                           {"key", spec["axes"][axisIndex[a.name]]["key"]},
                           {"values", a.values}});
}

void SweepReader::expandModels() {
    // The models, the first entry varying slowest.
    std::map<std::string, std::size_t> names;
    const std::string modelsDir = "models";
    for (std::size_t m = 0; m < total; ++m) {
        std::vector<std::size_t> pick(axes.size(), 0);
        std::size_t rest = m;
        for (std::size_t e = entries.size(); e-- > 0;) {
            const std::size_t n = axes[entries[e].front()].values.size();
            for (std::size_t a : entries[e]) pick[a] = rest % n;
            rest /= n;
        }
        SweepModel model;
        json p = fixed;
        model.params = json::object();
        std::string folder;
        for (const auto& e : entries)
            for (std::size_t a : e) {
                const json& v = axes[a].values[pick[a]];
                setKey(p, axes[a].target, v);
                model.params[axes[a].name] = v;
                folder += (folder.empty() ? "" : "_") + axes[a].name + "-" + valueName(v);
            }
        model.name = folder;
        if (const auto clash = names.find(folder); clash != names.end())
            refuse(sp, "models " + std::to_string(clash->second + 1) + " and " +
                           std::to_string(m + 1) + " (" + model.params.dump() +
                           ") would both be written to models/" + folder +
                           ": give the axes values that differ as names");
        names[folder] = m;
        std::string title = base.value("name", std::string("model"));
        for (const auto& [k, v] : model.params.items())
            title += std::string(title.empty() ? "" : ", ") + k + " " +
                     (v.is_string() ? v.get<std::string>() : v.dump());
        p["name"] = sw.name.empty() ? title : sw.name + ": " + folder;
        // Checked as femo run checks it; the paths made absolute (the file is written
        // elsewhere).
        Pipeline parsed;
        try {
            parsed = parsePipeline(p, basePath);
        } catch (const InvalidInput& e) {
            refuse(sp, "model " + folder + ": " + e.what());
        } catch (const IoError& e) {
            refuse(sp, "model " + folder + ": " + e.what());
        }
        json written = p;
        std::size_t s = 0;
        if (written["inputs"].contains("phantom")) {
            ++s;
        } else {
            written["inputs"]["labels"] = parsed.labels;
            written["inputs"]["landmarks"] = parsed.landmarks;
        }
        written["body"] = parsed.steps[s++].options;
        for (std::size_t i = 0; s < parsed.steps.size(); ++s, ++i) {
            json o = parsed.steps[s].options;
            o["step"] = parsed.steps[s].name;
            written["steps"][i] = o;
        }
        model.pipeline = written;
        model.steps = planPipeline(parsed, tissues);
        sw.models.push_back(std::move(model));
    }
}

void SweepReader::groupSharedSteps() {
    // The shared steps: a key that several models' plans hold; grouped by the set of models
    // that hold it, each group one job.
    std::map<std::string, std::set<std::size_t>> holders;
    for (std::size_t m = 0; m < sw.models.size(); ++m)
        for (const auto& st : sw.models[m].steps) holders[st.key].insert(m);
    std::map<std::set<std::size_t>, std::size_t> groupOf;  // model set -> group index
    for (std::size_t m = 0; m < sw.models.size(); ++m) {
        for (std::size_t i = 0; i < sw.models[m].steps.size(); ++i) {
            const auto& st = sw.models[m].steps[i];
            const auto& who = holders[st.key];
            if (who.size() < 2 || groupOfKey.count(st.key)) continue;
            auto g = groupOf.find(who);
            if (g == groupOf.end()) {
                SweepGroup group;
                group.models.assign(who.begin(), who.end());
                group.representative = *who.begin();
                g = groupOf.emplace(who, sw.groups.size()).first;
                sw.groups.push_back(std::move(group));
            }
            groupOfKey[st.key] = g->second;
        }
    }
}

void SweepReader::nameGroups() {
    // Each group's steps in its representative, its name from the axes its models share.
    std::set<std::string> groupNames;
    for (std::size_t gi = 0; gi < sw.groups.size(); ++gi) {
        SweepGroup& g = sw.groups[gi];
        const SweepModel& rep = sw.models[g.representative];
        for (std::size_t i = 0; i < rep.steps.size(); ++i) {
            const auto k = groupOfKey.find(rep.steps[i].key);
            if (k != groupOfKey.end() && k->second == gi) g.steps.push_back(i);
        }
        std::string name;
        for (const auto& a : axes) {
            const json& v = sw.models[g.models.front()].params[a.name];
            bool same = true;
            for (std::size_t m : g.models) same = same && sw.models[m].params[a.name] == v;
            if (same) name += (name.empty() ? "" : "_") + a.name + "-" + valueName(v);
        }
        if (name.empty()) name = "all";
        const std::string plain = name;
        if (groupNames.count(name)) name = plain + "_" + rep.steps[g.steps.back()].name;
        for (int n = 2; groupNames.count(name); ++n) name = plain + "_" + std::to_string(n);
        groupNames.insert(name);
        g.name = name;
    }
}

void SweepReader::estimateResources() {
    for (auto& g : sw.groups) {
        const SweepModel& rep = sw.models[g.representative];
        std::set<std::string> needs;
        double seconds = 0.0, mb = 0.0;
        const double ga = gaOf(rep.steps), voxel = rasterVoxelOf(rep.steps);
        for (std::size_t i : g.steps) {
            for (std::size_t r : rep.steps[i].reads) {
                const std::string& other = sw.groups[groupOfKey.at(rep.steps[r].key)].name;
                if (other != g.name) needs.insert(other);
            }
            const JobResources e = estimateStep(rep.steps[i].name, rep.steps[i].values, ga, voxel);
            seconds += e.estimateSeconds;
            mb = std::max(mb, e.estimateMb);
        }
        g.needs.assign(needs.begin(), needs.end());
        g.resources = request(seconds, mb);
        // The representative's pipeline up to the group's last step (the file's steps are the
        // plan's after the phantom or not, and the body).
        json p = rep.pipeline;
        const std::size_t implicit = rep.pipeline["inputs"].contains("phantom") ? 2 : 1;
        const std::size_t last = g.steps.back();
        json steps = json::array();
        for (std::size_t i = implicit; i <= last; ++i) steps.push_back(p["steps"][i - implicit]);
        p["steps"] = steps;
        p["name"] = "shared steps: " + g.name;
        g.pipeline = p;
    }
    for (auto& m : sw.models) {
        std::set<std::string> groups;
        double seconds = 0.0, mb = 0.0;
        const double ga = gaOf(m.steps), voxel = rasterVoxelOf(m.steps);
        for (const auto& st : m.steps) {
            const auto k = groupOfKey.find(st.key);
            if (k != groupOfKey.end()) {
                groups.insert(sw.groups[k->second].name);
                continue;
            }
            const JobResources e = estimateStep(st.name, st.values, ga, voxel);
            seconds += e.estimateSeconds;
            mb = std::max(mb, e.estimateMb);
        }
        const JobResources a = estimateAssembly(voxel);
        m.groups.assign(groups.begin(), groups.end());
        m.resources = request(seconds + a.estimateSeconds, std::max(mb, a.estimateMb));
    }
}

}  // namespace

Sweep readSweep(const std::string& specPath, const TissueTable& tissues) {
    io::requireFile(specPath);
    SweepReader r(specPath, tissues);
    r.header();
    r.basePipeline();
    r.readAxes();
    r.product();
    r.expandModels();
    r.groupSharedSteps();
    r.nameGroups();
    r.estimateResources();
    return std::move(r.sw);
}

SweepWritten writeSweep(const Sweep& sw, const std::string& outArg, const std::string& femoExe) {
    io::requireWritableOutput(outArg, true);
    const std::string out = fs::absolute(outArg).lexically_normal().string();
    const std::string summaryScript = TissueTable::dataFile("sweep_summary.py");
    SweepWritten w;
    auto steps = [](const std::vector<PlannedStep>& st, const std::vector<std::size_t>& only) {
        json a = json::array();
        for (std::size_t i : only) a.push_back({{"folder", st[i].folder}, {"key", st[i].key}});
        return a;
    };
    auto resources = [](const JobResources& r) {
        return json{{"estimate_s", std::round(r.estimateSeconds * 10) / 10},
                    {"estimate_mb", std::round(r.estimateMb)},
                    {"mem_mb", r.memMb},
                    {"runtime_min", r.runtimeMin}};
    };
    json manifest = {
        {"femo_sweep_manifest", 1},  {"spec", sw.spec},       {"name", sw.name}, {"femo", femoExe},
        {"femo_version", version()}, {"threads", sw.threads}, {"axes", sw.axes}};
    manifest["models"] = json::array();
    for (const auto& m : sw.models) {
        std::vector<std::size_t> all(m.steps.size());
        for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
        manifest["models"].push_back({{"name", m.name},
                                      {"params", m.params},
                                      {"ga", gaOf(m.steps)},
                                      {"dir", "models/" + m.name},
                                      {"steps", steps(m.steps, all)},
                                      {"shared", m.groups},
                                      {"resources", resources(m.resources)}});
    }
    manifest["shared"] = json::array();
    for (const auto& g : sw.groups) {
        json models = json::array();
        for (std::size_t m : g.models) models.push_back(sw.models[m].name);
        manifest["shared"].push_back({{"name", g.name},
                                      {"dir", "shared/" + g.name},
                                      {"models", models},
                                      {"steps", steps(sw.models[g.representative].steps, g.steps)},
                                      {"needs", g.needs},
                                      {"resources", resources(g.resources)}});
    }

    // The Snakefile: a rule per shared group and per model, the summary, all.
    std::string sf;
    sf += "# Written by `femo sweep` (femo " + version() + ") from " + sw.spec +
          ".\n# Do not edit: run femo sweep again.\n"
          "#   locally:  snakemake --cores 2 -s " +
          out + "/Snakefile -d " + out +
          "\n#   on Slurm: snakemake --profile FEMO/profiles/slurm -s " + out + "/Snakefile -d " +
          out +
          "\n"
          "# Each rule runs `femo run` with the step store DIR/store: the steps that several "
          "models share\n# are computed once, in the shared_* rules, and linked into each "
          "model's folder.\n\n";
    sf += "FEMO = " + py(femoExe) + "\n\nlocalrules: all, summary\n\n";
    sf += "rule all:\n    input: \"summary.csv\", \"summary.html\"\n\n";
    auto groupOutputs = [&](const SweepGroup& g) {
        std::vector<std::string> o;
        const auto& st = sw.models[g.representative].steps;
        for (std::size_t i : g.steps)
            o.push_back("shared/" + g.name + "/steps/" + st[i].folder + "/step.json");
        return o;
    };
    std::map<std::string, const SweepGroup*> byName;
    for (const auto& g : sw.groups) byName[g.name] = &g;
    auto list = [](const std::vector<std::string>& files) {
        std::string s;
        for (const auto& f : files) s += (s.empty() ? "" : ",\n           ") + py(f);
        return s;
    };
    auto job = [&](const std::string& rule, const std::vector<std::string>& in,
                   const std::vector<std::string>& outputs, const std::string& logName,
                   const JobResources& r, const std::string& command) {
        sf += "rule " + rule + ":\n";
        sf += "    input: " + list(in) + "\n";
        sf += "    output: " + list(outputs) + "\n";
        sf += "    log: " + py("logs/" + logName + ".log") + "\n";
        sf += "    benchmark: " + py("benchmarks/" + logName + ".tsv") + "\n";
        sf += "    threads: " + std::to_string(sw.threads) + "\n";
        sf += "    resources: mem_mb=" + std::to_string(r.memMb) +
              ", runtime=" + std::to_string(r.runtimeMin) + "\n";
        sf += "    shell: " + py(command) + "\n\n";
    };
    for (const auto& g : sw.groups) {
        std::vector<std::string> in{"shared/" + g.name + "/pipeline.json"};
        for (const auto& n : g.needs)
            for (const auto& f : groupOutputs(*byName.at(n))) in.push_back(f);
        std::string only;
        for (std::size_t i : g.steps)
            only += " --only " + sw.models[g.representative].steps[i].folder;
        job(ruleName("shared_", g.name), in, groupOutputs(g), "shared/" + g.name, g.resources,
            "{FEMO} --threads {threads} run shared/" + g.name + "/pipeline.json --out shared/" +
                g.name + " --store store" + only + " > {log} 2>&1");
    }
    for (const auto& m : sw.models) {
        std::vector<std::string> in{"models/" + m.name + "/pipeline.json"};
        for (const auto& n : m.groups)
            for (const auto& f : groupOutputs(*byName.at(n))) in.push_back(f);
        job(ruleName("model_", m.name), in, {"models/" + m.name + "/report.json"},
            "models/" + m.name, m.resources,
            "{FEMO} --threads {threads} run models/" + m.name + "/pipeline.json --out models/" +
                m.name + " --store store > {log} 2>&1");
    }
    std::vector<std::string> reports{"sweep.json", "summary.py"};
    for (const auto& m : sw.models) reports.push_back("models/" + m.name + "/report.json");
    sf += "rule summary:\n    input: " + list(reports) +
          "\n    output: \"summary.csv\", \"summary.html\"\n"
          "    shell: \"/usr/bin/python3 summary.py sweep.json summary.csv summary.html\"\n";

    // Everything is computed: now write (unchanged files untouched).
    for (const auto& m : sw.models)
        writeIfChanged(out + "/models/" + m.name + "/pipeline.json", content(m.pipeline), w);
    for (const auto& g : sw.groups)
        writeIfChanged(out + "/shared/" + g.name + "/pipeline.json", content(g.pipeline), w);
    writeIfChanged(out + "/sweep.json", content(manifest), w);
    writeIfChanged(out + "/summary.py", io::readFile(summaryScript), w);
    writeIfChanged(out + "/Snakefile", sf, w);
    return w;
}

}  // namespace femo::pipeline
