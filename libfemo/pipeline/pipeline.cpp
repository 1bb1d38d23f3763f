#include "pipeline.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>

#include "html_report.h"
#include "libfemo/core/error.h"
#include "libfemo/core/hash.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/process.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "model_report.h"
#include "steps.h"

namespace femo::pipeline {
namespace fs = std::filesystem;

namespace {

/// What the steps so far have made, by role: a step's wired inputs are read from here.
struct State {
    std::string labels;         ///< the UFU label map (phantom or the user's)
    std::string landmarks;      ///< its landmarks (maternal and fetal)
    std::string body;           ///< the body folder (femo body)
    std::string surfaces;       ///< the UFU's level sets (mesh, then pose)
    std::string model;          ///< the whole-body model.vdb (insert, fat, posture)
    std::string envelope;       ///< the outer surface of the body (insert, fat, posture)
    std::string raster;         ///< labels.vdb (rasterize)
    std::string phantomReport;  ///< phantom.json
    std::vector<std::string> exports;
    std::optional<double> leastWallMarginMm;  ///< of the last insert or posture
};

/// The file name an export of @a format gets inside its step folder.
std::string exportFileName(const std::string& format) {
    static const std::map<std::string, std::string> names{
        {"nifti", "labels.nii.gz"}, {"mha", "labels.mha"},   {"nrrd", "labels.nrrd"},
        {"raw", "labels.raw"},      {"gprmax", "gprmax.h5"}, {"openems", "openems.h5"},
        {"meep", "meep.h5"},        {"vti", "labels.vti"}};
    const auto f = names.find(format);
    return f == names.end() ? "labels." + format : f->second;
}

/// Where the value of @a step's parameter @a key of type T lives, or null (another type, none).
template <typename T>
T* target(const Step& step, const std::string& key) {
    const Param* p = findParam(step.params(), key);
    auto* t = p ? std::get_if<T*>(&p->target) : nullptr;
    return t ? *t : nullptr;
}

template <typename T>
void set(Step& step, const std::string& key, const T& value) {
    if (T* t = target<T>(step, key)) *t = value;
}

/// @brief Set the inputs of @a step from @a state (the file's options are applied after, and
/// may override them). @return what the step still lacks, or empty
std::string wire(Step& step, const State& s) {
    const std::string n = step.name();
    if (n == "phantom") {
        set(step, "no-truth", true);  // benchmark material, not a model input
    } else if (n == "mesh") {
        if (s.labels.empty()) return "a label map (inputs)";
        set<std::string>(step, "input", s.labels);
    } else if (n == "pose") {
        if (s.surfaces.empty()) return "a mesh step before it";
        set<std::string>(step, "input", s.surfaces);
        set<std::string>(step, "landmarks", s.landmarks);
    } else if (n == "insert") {
        if (s.surfaces.empty()) return "a mesh step before it";
        if (s.body.empty()) return "a body";
        set<std::string>(step, "body", s.body);
        set<std::string>(step, "ufu", s.surfaces);
        set<std::string>(step, "ufu-landmarks", s.landmarks);
    } else if (n == "fat" || n == "posture") {
        if (s.model.empty()) return "an insert step before it";
        set<std::string>(step, "model", s.model);
    } else if (n == "rasterize") {
        const std::string model = s.model.empty() ? s.surfaces : s.model;
        if (model.empty()) return "a mesh or insert step before it";
        set<std::string>(step, "model", model);
        set(step, "force", true);
    } else if (n == "export") {
        if (s.raster.empty()) return "a rasterize step before it";
        set<std::string>(step, "labels", s.raster);
        set(step, "force", true);
    }
    return {};
}

/// Set the output of @a step (a folder, or a file inside it) to @a dir; return it.
std::string setOutput(Step& step, const std::string& dir) {
    std::string out = dir;
    if (step.name() == "rasterize") out = dir + "/labels.vdb";
    if (step.name() == "export")
        out = dir + "/" + exportFileName(*target<std::string>(step, "format"));
    set<std::string>(step, step.outputParam().key, out);
    return out;
}

/// The least wall margin in an insert or posture step's report (fresh, or read back from its
/// record), mm.
std::optional<double> wallMargin(const nlohmann::json& report) {
    const auto it = report.find("least_wall_margin_mm");
    if (it == report.end() || !it->is_number()) return std::nullopt;
    return it->get<double>();
}

/// After @a step ran (or was found done) into @a dir: what it made.
void advance(State& s, const Step& step, const std::string& dir, const nlohmann::json& report) {
    const std::string n = step.name();
    if (n == "phantom") {
        s.labels = dir + "/labels.nii.gz";
        s.landmarks = dir + "/landmarks.json";
        s.phantomReport = dir + "/phantom.json";
    } else if (n == "body") {
        s.body = dir;
    } else if (n == "mesh") {
        s.surfaces = dir + "/surfaces.vdb";
    } else if (n == "pose") {
        s.surfaces = dir + "/model.vdb";
    } else if (n == "insert") {
        s.model = dir + "/model.vdb";
        s.envelope = dir + "/body.ply";
        s.leastWallMarginMm = wallMargin(report);
    } else if (n == "fat") {
        s.model = dir + "/model.vdb";
        s.envelope = dir + "/envelope.ply";
    } else if (n == "posture") {
        s.model = dir + "/model.vdb";
        s.envelope = dir + "/body.ply";
        s.leastWallMarginMm = wallMargin(report);
    } else if (n == "rasterize") {
        s.raster = dir + "/labels.vdb";
    } else if (n == "export") {
        // The files by name in this step's folder (a record's paths are those of the run that
        // wrote it, and the output folder may have moved since).
        for (const auto& f : report.value("files", nlohmann::json::array()))
            s.exports.push_back(dir + "/" + fs::path(f.get<std::string>()).filename().string());
    }
}

/// The content hash of a file, or of every file under a folder (names and bytes).
std::string contentHash(const std::string& path) {
    Fnv128 h;
    std::vector<fs::path> files;
    if (fs::is_directory(path)) {
        for (const auto& e : fs::recursive_directory_iterator(path))
            if (e.is_regular_file()) files.push_back(e.path());
        std::sort(files.begin(), files.end());
    } else {
        files.push_back(path);
    }
    std::vector<char> buffer(1 << 20);
    for (const auto& f : files) {
        h.update(fs::relative(f, path).generic_string());
        std::ifstream in(f, std::ios::binary);
        if (!in) throw IoError(Subject::file(f.string()), "cannot read it");
        while (in.read(buffer.data(), std::streamsize(buffer.size())) || in.gcount() > 0)
            h.update(buffer.data(), std::size_t(in.gcount()));
    }
    return h.hex();
}

/// The step @a spec of @a p as messages name it: the file, then where the file gives the step.
std::string where(const Pipeline& p, const StepSpec& spec) {
    return p.path + ": " + spec.origin;
}

/// Make a relative path of an input absolute against @a base, and require that it exists.
void resolveInputs(const Step& step, nlohmann::json& options, const fs::path& base,
                   const std::string& at) {
    for (const auto& p : step.params()) {
        if (!p.isInput || !options.contains(p.key) || !options[p.key].is_string()) continue;
        std::string v = options[p.key].get<std::string>();
        if (v.empty()) continue;
        fs::path path(v);
        if (path.is_relative()) path = base / path;
        path = path.lexically_normal();
        std::error_code ec;
        if (!fs::exists(path, ec))
            throw InvalidInput(Subject::file(at),
                               p.key + ": input file " + path.string() + " does not exist");
        options[p.key] = path.string();
    }
}

}  // namespace

namespace {
Pipeline pipelineFromJson(const nlohmann::json& j, const std::string& path) {
    if (!j.is_object()) throw InvalidInput(Subject::file(path), "a pipeline is a JSON object");
    io::requireKnownKeys(j, {"femo_pipeline", "name", "description", "inputs", "body", "steps"},
                         path, "");
    Pipeline p;
    p.path = path;
    const fs::path base = fs::absolute(path).parent_path();
    auto text = [&](const char* key) {
        if (!j.contains(key)) return std::string();
        if (!j[key].is_string())
            throw InvalidInput(Subject::file(path), std::string(key) + ": expected a string");
        return j[key].get<std::string>();
    };
    p.name = text("name");
    p.description = text("description");
    if (j.contains("femo_pipeline") && j["femo_pipeline"] != 1)
        throw InvalidInput(Subject::file(path), "femo_pipeline: this femo reads version 1");

    // The inputs: phantom parameters, or a segmentation with its landmarks.
    if (!j.contains("inputs") || !j["inputs"].is_object())
        throw InvalidInput(Subject::file(path),
                           "inputs: give {\"phantom\": {...}} or {\"labels\": FILE, "
                           "\"landmarks\": FILE}");
    const nlohmann::json& in = j["inputs"];
    io::requireKnownKeys(in, {"phantom", "labels", "landmarks"}, path, "inputs");
    if (in.contains("phantom") == in.contains("labels"))
        throw InvalidInput(Subject::file(path),
                           "inputs: give a phantom or a label map (labels), one of them");
    if (in.contains("phantom")) {
        if (in.contains("landmarks"))
            throw InvalidInput(Subject::file(path),
                               "inputs: landmarks come with a label map, not a phantom");
        p.steps.push_back({"phantom", in["phantom"], "inputs.phantom"});
    } else {
        nlohmann::json files = in;
        for (const char* k : {"labels", "landmarks"}) {
            if (!files.contains(k) || !files[k].is_string())
                throw InvalidInput(Subject::file(path),
                                   std::string("inputs: ") + k + ": expected a file name");
            fs::path f(files[k].get<std::string>());
            if (f.is_relative()) f = base / f;
            f = f.lexically_normal();
            std::error_code ec;
            if (!fs::exists(f, ec))
                throw InvalidInput(
                    Subject::file(path),
                    std::string("inputs: ") + k + ": input file " + f.string() + " does not exist");
            (std::string(k) == "labels" ? p.labels : p.landmarks) = f.string();
        }
    }
    p.steps.push_back({"body", j.value("body", nlohmann::json::object()), "body"});
    if (!j.contains("steps") || !j["steps"].is_array())
        throw InvalidInput(Subject::file(path), "steps: expected an array of steps");
    for (std::size_t i = 0; i < j["steps"].size(); ++i) {
        const nlohmann::json& s = j["steps"][i];
        const std::string at = "steps[" + std::to_string(i) + "]";
        if (!s.is_object() || !s.contains("step") || !s["step"].is_string())
            throw InvalidInput(Subject::file(path),
                               at + ": each step is an object with \"step\": NAME");
        const std::string name = s["step"].get<std::string>();
        if (name == "phantom" || name == "body")
            throw InvalidInput(Subject::file(path), at + ": " + name + " is given under " +
                                                        (name == "phantom" ? "inputs" : "body") +
                                                        ", not as a step");
        p.steps.push_back({name, s, at + " (" + name + ")"});
    }

    // Every step known, its keys its parameters' with the right types, its inputs present, and
    // what it needs made by a step before it.
    State state;
    state.labels = p.labels;
    state.landmarks = p.landmarks;
    for (std::size_t i = 0; i < p.steps.size(); ++i) {
        StepSpec& spec = p.steps[i];
        const std::string at = where(p, spec);
        std::unique_ptr<Step> step;
        try {
            step = makeStep(spec.name);
        } catch (const InvalidInput& e) {
            throw InvalidInput(Subject::file(at), e.reason());
        }
        const std::string out = step->outputParam().key;
        if (spec.options.contains(out))
            throw InvalidInput(Subject::file(at),
                               out + ": set by femo run (DIR/steps/NN-" + spec.name + ")");
        spec.options.erase("step");
        resolveInputs(*step, spec.options, base, at);
        applyJson(step->params(), spec.options, at);
        const std::string lacks = wire(*step, state);
        if (!lacks.empty()) throw InvalidInput(Subject::file(at), "needs " + lacks);
        advance(state, *step, "<" + spec.name + ">", {{"files", nlohmann::json::array()}});
    }
    return p;
}
}  // namespace

Pipeline readPipeline(const std::string& path) {
    io::requireFile(path);
    return io::readJsonWith(path,
                            [&](const nlohmann::json& j) { return pipelineFromJson(j, path); });
}

Pipeline parsePipeline(const nlohmann::json& pipeline, const std::string& path) {
    try {
        return pipelineFromJson(pipeline, path);
    } catch (const nlohmann::json::exception& e) {
        io::throwMalformedJson(path, e);  // as readJsonWith: JSON of the wrong shape
    }
}

namespace {

/// The record a finished step leaves in its folder (written last: no record, not done).
constexpr const char* kRecord = "step.json";

nlohmann::json fileList(const std::string& dir) {
    nlohmann::json files = nlohmann::json::array();
    std::vector<fs::path> all;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        if (e.is_regular_file() && e.path().filename() != kRecord) all.push_back(e.path());
    std::sort(all.begin(), all.end());
    for (const auto& f : all)
        files.push_back({{"path", fs::relative(f, dir).generic_string()},
                         {"bytes", std::uintmax_t(fs::file_size(f))}});
    return files;
}

/// The record of @a dir if it is whole and its key is @a key.
std::optional<nlohmann::json> validRecord(const std::string& dir, const std::string& key) {
    std::error_code ec;
    if (!fs::exists(dir + "/" + kRecord, ec)) return std::nullopt;
    nlohmann::json r;
    try {
        r = io::readJson(dir + "/" + kRecord);
    } catch (const Error&) {
        return std::nullopt;
    }
    if (r.value("key", "") != key) return std::nullopt;
    for (const auto& f : r.value("files", nlohmann::json::array())) {
        const std::string p = dir + "/" + f.value("path", "");
        if (!fs::exists(p, ec) || fs::file_size(p, ec) != f.value("bytes", std::uintmax_t(0)))
            return std::nullopt;
    }
    return r;
}

/// The key of a step: femo's version, the step, its options and its inputs' content (an
/// earlier step's output by that step's key, any other file by its bytes).
std::string stepKey(const Step& step, const std::string& stepsDir,
                    const std::map<std::string, std::string>& producedKeys,
                    const TissueTable& tissues) {
    nlohmann::json values = valuesJson(step.params());
    values.erase(step.outputParam().key);
    for (const auto& p : step.params()) {
        if (!p.isInput) continue;
        const std::string v = values[p.key].is_string() ? values[p.key].get<std::string>() : "";
        if (v.empty()) continue;
        std::string fingerprint;
        if (v.rfind(stepsDir, 0) == 0) {
            const std::string rel = v.substr(stepsDir.size());
            const std::string folder = rel.substr(0, rel.find('/', 1));
            const auto k = producedKeys.find(folder);
            fingerprint = "step " + rel + " " + (k == producedKeys.end() ? "?" : k->second);
        } else {
            fingerprint = "file " + contentHash(v);
        }
        values[p.key] = fingerprint;
    }
    // A user's table by its bytes (edited in place, it is another table); the built-in by name.
    std::error_code ec;
    const std::string tablePrint = fs::is_regular_file(tissues.source(), ec)
                                       ? "file " + contentHash(tissues.source())
                                       : tissues.source();
    Fnv128 h;
    h.update(nlohmann::json{
        {"femo", version()}, {"step", step.name()}, {"options", values}, {"tissues", tablePrint}}
                 .dump());
    return h.hex();
}

/// @brief After the step writing into @a dir failed: remove what it wrote, except the last
/// state of a model that did not converge (DIR/unconverged/, which its error names), then, if
/// that leaves @a dir empty, it and every folder above it up to @a created (the highest folder
/// the run made; empty: none) that is left empty. A failure on the first step thus leaves nothing;
/// the steps done stay (a re-run resumes after them), and a folder that existed before the run is
/// never removed.
void removeFailedStep(const std::string& dir, const fs::path& created) {
    std::error_code ec;
    std::vector<fs::path> written;
    for (const auto& e : fs::directory_iterator(dir, ec))
        if (e.path().filename() != "unconverged") written.push_back(e.path());
    for (const auto& f : written) fs::remove_all(f, ec);
    if (!fs::is_empty(dir, ec) || !fs::remove(dir, ec) || created.empty()) return;
    for (fs::path f = fs::path(dir).parent_path(); f != f.parent_path(); f = f.parent_path()) {
        if (!fs::is_empty(f, ec) || !fs::remove(f, ec) || f == created) break;
    }
}

/// Rethrow a step's error with the step named (InvalidInput's parameter as the file's key).
[[noreturn]] void rethrowFromStep(const Step& step, const std::string& label) {
    try {
        throw;
    } catch (const Interrupted& e) {
        throw Interrupted(label, e.what());
    } catch (const InvalidInput& e) {
        // A parameter is named by the step's key, as the pipeline file spells it.
        const Param* p =
            e.subject().isParameter() ? findParam(step.params(), e.subject().name) : nullptr;
        if (p) throw InvalidInput(Subject::file(label), p->key + ": " + e.reason());
        throw InvalidInput(Subject::file(label), e.what());
    } catch (const SolverError& e) {
        throw SolverError(Subject::file(label), e.what());
    } catch (const IoError& e) {
        throw IoError(Subject::file(label), e.what());
    } catch (const Error& e) {
        throw Error(Subject::file(label), e.what());
    }
}

}  // namespace

namespace {

/// One step of a run, wired and keyed before anything runs.
struct Prepared {
    std::unique_ptr<Step> step;
    std::string folder, dir, key;
    std::vector<std::size_t> reads;  ///< the earlier steps it reads
};

/// @brief Every step of @a pipeline wired to the outputs of the steps before it under
/// @a stepsDir ("DIR/steps/"), with its key and the steps it reads.
std::vector<Prepared> prepareSteps(const Pipeline& pipeline, const std::string& stepsDir,
                                   const TissueTable& tissues) {
    std::vector<Prepared> steps;
    State state;
    state.labels = pipeline.labels;
    state.landmarks = pipeline.landmarks;
    std::map<std::string, std::string> producedKeys;
    std::map<std::string, std::size_t> index;
    for (std::size_t i = 0; i < pipeline.steps.size(); ++i) {
        const StepSpec& spec = pipeline.steps[i];
        Prepared p;
        p.folder = formatted("%02zu-%s", i + 1, spec.name.c_str());
        p.dir = stepsDir + p.folder;
        p.step = makeStep(spec.name);
        wire(*p.step, state);
        applyJson(p.step->params(), spec.options, where(pipeline, spec));
        setOutput(*p.step, p.dir);
        p.key = stepKey(*p.step, stepsDir, producedKeys, tissues);
        const nlohmann::json values = valuesJson(p.step->params());
        for (const auto& param : p.step->params()) {
            if (!param.isInput || !values[param.key].is_string()) continue;
            const std::string v = values[param.key].get<std::string>();
            if (v.rfind(stepsDir, 0) != 0) continue;
            const std::string rel = v.substr(stepsDir.size());
            const auto read = index.find(rel.substr(0, rel.find('/')));
            if (read != index.end() &&
                std::find(p.reads.begin(), p.reads.end(), read->second) == p.reads.end())
                p.reads.push_back(read->second);
        }
        std::sort(p.reads.begin(), p.reads.end());
        producedKeys[p.folder] = p.key;
        index[p.folder] = i;
        // Only the wiring matters here: a report adds the exports and the margin, which the
        // assembly reads, not a later step.
        advance(state, *p.step, p.dir, {{"files", nlohmann::json::array()}});
        steps.push_back(std::move(p));
    }
    return steps;
}

/// @brief Make the new folder @a to hold the files of @a from: hard links where the file system
/// allows, copies elsewhere; the record (step.json) copied, last, so that an interrupted link
/// leaves a folder without a record, i.e. not done. The record is a file of its own in each
/// folder: its time is when the step was taken, which make-like tools (Snakemake) compare, and
/// a link would share one time among every folder that holds the step.
void linkStepFolder(const fs::path& from, const fs::path& to) {
    std::error_code ec;
    fs::create_directories(to, ec);
    if (ec) throw IoError(Subject::file(to.string()), "cannot create it: " + ec.message());
    auto link = [&](const fs::path& f) {
        const fs::path t = to / fs::relative(f, from);
        std::error_code lec;
        fs::create_directories(t.parent_path(), lec);
        if (f.filename() != kRecord) fs::create_hard_link(f, t, lec);
        if ((lec || f.filename() == kRecord) &&
            !fs::copy_file(f, t, fs::copy_options::overwrite_existing, lec))
            throw IoError(Subject::file(t.string()),
                          "cannot link or copy " + f.string() + ": " + lec.message());
    };
    std::vector<fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(from))
        if (e.is_regular_file() && e.path().filename() != kRecord) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) link(f);
    link(from / kRecord);
}

/// @brief If the store @a store holds the step of key @a key whole, link it into @a dir (which
/// is emptied first). @return whether it did
bool takeFromStore(const std::string& store, const std::string& key, const std::string& dir) {
    const std::string entry = store + "/" + key;
    if (!validRecord(entry, key)) return false;
    std::error_code ec;
    fs::remove_all(dir, ec);
    linkStepFolder(entry, dir);
    return true;
}

/// @brief Add the finished step in @a dir (key @a key) to the store @a store, unless it is
/// there: linked into a temporary folder of the store, then renamed to STORE/<key>.
void addToStore(const std::string& store, const std::string& key, const std::string& dir) {
    const std::string entry = store + "/" + key;
    if (validRecord(entry, key)) return;
    std::error_code ec;
    const std::string temp =
        store + "/.tmp-" + key + "-" + std::to_string(std::uintmax_t(::getpid()));
    fs::remove_all(temp, ec);
    linkStepFolder(dir, temp);
    if (fs::exists(entry, ec)) fs::remove_all(entry, ec);  // a broken entry (checked above)
    fs::rename(temp, entry, ec);
    // Another run may have added the same step meanwhile: its entry stands, this one goes.
    if (ec) fs::remove_all(temp, ec);
}

}  // namespace

std::vector<PlannedStep> planPipeline(const Pipeline& pipeline, const TissueTable& tissues) {
    // Any folder name serves: the keys name earlier steps relative to it.
    const std::vector<Prepared> prepared = prepareSteps(pipeline, "/<plan>/steps/", tissues);
    std::vector<PlannedStep> plan;
    for (const auto& p : prepared)
        plan.push_back({p.step->name(), p.folder, p.key, p.reads, valuesJson(p.step->params())});
    return plan;
}

RunResult runPipeline(const Pipeline& pipeline, const RunOptions& options,
                      const StepContext& context) {
    const auto t0 = std::chrono::steady_clock::now();
    if (options.out.empty())
        throw ParameterError(Subject::parameter("out"), "an output folder is required");
    const std::string out = fs::absolute(options.out).lexically_normal().string();
    io::requireWritableOutput(options.out, true);
    const std::string store =
        options.store.empty() ? "" : fs::absolute(options.store).lexically_normal().string();
    if (!store.empty()) io::requireWritableOutput(options.store, true);
    // The highest folder of DIR/steps that does not exist yet: a failed run removes the folders
    // it created, and never one that was there before.
    std::error_code existsEc;
    fs::path created;
    for (fs::path f = out + "/steps"; !fs::exists(f, existsEc) && f != f.parent_path();
         f = f.parent_path())
        created = f;
    const std::string stepsDir = out + "/steps/";  // made by the first step that runs
    const std::vector<Prepared> prepared = prepareSteps(pipeline, stepsDir, *context.tissues);

    // --only: the steps named, and the steps they read (directly or not), which must be done.
    std::vector<bool> selected(prepared.size(), options.only.empty());
    for (const std::string& name : options.only) {
        std::size_t found = prepared.size();
        for (std::size_t i = 0; i < prepared.size(); ++i) {
            if (name == prepared[i].folder || name == pipeline.steps[i].name) {
                if (found != prepared.size())
                    throw ParameterError(Subject::parameter("only"),
                                         "'" + name + "' names several steps: give NN-name");
                found = i;
            }
        }
        if (found == prepared.size())
            throw ParameterError(Subject::parameter("only"),
                                 "the pipeline has no step '" + name + "'");
        selected[found] = true;
    }
    std::vector<bool> needed = selected;
    for (std::size_t i = prepared.size(); i-- > 0;)
        if (needed[i])
            for (std::size_t r : prepared[i].reads) needed[r] = true;

    RunResult result;
    State state;
    state.labels = pipeline.labels;
    state.landmarks = pipeline.landmarks;
    std::map<std::string, std::string> producedKeys;
    for (std::size_t i = 0; i < prepared.size(); ++i) {
        if (!needed[i]) continue;
        const StepSpec& spec = pipeline.steps[i];
        const Prepared& prep = prepared[i];
        Step& step = *prep.step;
        const std::string& folder = prep.folder;
        const std::string& dir = prep.dir;
        const std::string& key = prep.key;

        StepRecord rec;
        rec.name = spec.name;
        rec.dir = dir;
        const bool forced = options.force && selected[i];
        std::optional<nlohmann::json> done = forced ? std::nullopt : validRecord(dir, key);
        if (!done && !forced && !store.empty()) {
            try {
                if (takeFromStore(store, key, dir)) {
                    done = validRecord(dir, key);
                    rec.fromStore = done.has_value();
                }
            } catch (const std::exception& e) {
                throw IoError(Subject::file(pipeline.path + ": steps/" + folder),
                              std::string("taking it from the store: ") + e.what());
            }
        }
        if (!done && !selected[i])
            throw InvalidInput(Subject::file(out),
                               "steps/" + folder +
                                   " is not done or is out of date: run the pipeline without "
                                   "--only first");
        if (done) {
            rec.cached = true;
            rec.seconds = done->value("seconds", 0.0);
            rec.peakMemoryMb = done->value("peak_memory_mb", 0.0);
            rec.report = done->value("report", nlohmann::json::object());
            if (!context.quiet)
                context.tell("femo: run: steps/" + folder + " is up to date" +
                             (rec.fromStore ? " (from the store)" : ""));
        } else {
            std::error_code ec;
            fs::remove_all(dir, ec);
            io::makeDirectories(dir);
            releaseFreeMemory();
            resetPeakMemory();
            const auto ts = std::chrono::steady_clock::now();
            const std::string task =
                formatted("run %zu/%zu: %s", i + 1, pipeline.steps.size(), spec.name.c_str());
            StepOutcome outcome;
            if (auto* bar = context.bar()) bar->start(task.c_str());
            try {
                outcome = step.run(context);
            } catch (...) {
                if (auto* bar = context.bar()) bar->end();
                removeFailedStep(dir, created);
                rethrowFromStep(step, pipeline.path + ": steps/" + folder);
            }
            if (auto* bar = context.bar()) bar->end();
            rec.seconds = secondsSince(ts);
            rec.peakMemoryMb = peakMemoryMb();
            rec.report = outcome.report;
            if (!context.quiet && !outcome.summary.empty()) context.tell(outcome.summary);
            io::writeJson(dir + "/" + kRecord, {{"step", spec.name},
                                                {"key", key},
                                                {"femo_version", version()},
                                                {"options", valuesJson(step.params())},
                                                {"seconds", rec.seconds},
                                                {"peak_memory_mb", rec.peakMemoryMb},
                                                {"files", fileList(dir)},
                                                {"report", rec.report}});
        }
        if (!store.empty() && !rec.fromStore) {
            try {
                addToStore(store, key, dir);
            } catch (const std::exception& e) {
                throw IoError(Subject::file(pipeline.path + ": steps/" + folder),
                              std::string("adding it to the store: ") + e.what());
            }
        }
        producedKeys[folder] = key;
        advance(state, step, dir, rec.report);
        result.steps.push_back(std::move(rec));
    }
    if (!options.only.empty()) {
        result.report = {{"only", options.only}, {"seconds_this_run", secondsSince(t0)}};
        return result;
    }

    // The finished model in the output folder, unless it is already there for these steps.
    Fnv128 h;
    for (const auto& [folder, key] : producedKeys) h.update(folder + " " + key + "\n");
    const std::string assemblyKey = h.hex();
    ModelInputs mi;
    mi.model = state.model.empty() ? state.surfaces : state.model;
    mi.raster = state.raster;
    mi.envelope = state.envelope;
    mi.phantomReport = state.phantomReport;
    mi.leastWallMarginMm = state.leastWallMarginMm;
    mi.exports = state.exports;
    nlohmann::json steps = nlohmann::json::array();
    for (const auto& r : result.steps)
        steps.push_back({{"step", r.name},
                         {"dir", fs::relative(r.dir, out).generic_string()},
                         {"cached", r.cached},
                         {"from_store", r.fromStore},
                         {"seconds", r.seconds},
                         {"peak_memory_mb", r.peakMemoryMb}});
    const std::string reportPath = out + "/report.json";
    std::optional<nlohmann::json> previous;
    std::error_code ec;
    if (!options.force && fs::exists(reportPath, ec)) {
        try {
            previous = io::readJson(reportPath);
        } catch (const Error&) {
        }
    }
    bool whole = previous && previous->value("assembly_key", "") == assemblyKey;
    for (const auto& f :
         previous ? previous->value("files", nlohmann::json::array()) : nlohmann::json::array())
        whole = whole && fs::exists(out + "/" + f.get<std::string>(), ec);
    nlohmann::json report;
    if (whole) {
        report = *previous;
        if (!context.quiet) context.tell("femo: run: the model in " + out + " is up to date");
    } else {
        if (auto* bar = context.bar()) bar->start("run: assemble the model and its report");
        report = assembleModel(mi, out, *context.tissues, context.bar());
        if (auto* bar = context.bar()) bar->end();
    }
    report["pipeline"] = {{"file", fs::absolute(pipeline.path).lexically_normal().string()},
                          {"name", pipeline.name},
                          {"description", pipeline.description}};
    report["femo_version"] = version();
    report["assembly_key"] = assemblyKey;
    report["steps"] = steps;
    double total = 0.0, peak = 0.0;
    for (const auto& r : result.steps) {
        total += r.seconds;
        peak = std::max(peak, r.peakMemoryMb);
    }
    report["seconds_steps"] = total;
    report["peak_memory_mb"] = peak;
    report["seconds_this_run"] = secondsSince(t0);
    io::writeJson(reportPath, report);
    writeHtmlReport(out + "/report.html", report);
    result.report = report;
    return result;
}

}  // namespace femo::pipeline
