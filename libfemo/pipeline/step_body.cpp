// femo body [--height CM] [--chest MM ...] [--from MESH --frame F --landmarks JSON] --out DIR
// -> DIR/body.ply, DIR/landmarks.json, DIR/body.vdb, DIR/body.json
#include "libfemo/body/envelope.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

class BodyStep final : public Step {
  public:
    BodyStep() {
        // The range of --height is reported in mm, heightMm's unit, though the flag takes cm.
        param("height", &heightCm_, "Stature, cm (parametric body)").field("heightMm");
        param("chest", &o_.chestGirthMm, "Chest (bust) girth, mm").field("chestGirthMm");
        param("waist", &o_.waistGirthMm, "Waist girth, mm").field("waistGirthMm");
        param("hip", &o_.hipGirthMm, "Hip (buttock) girth, mm").field("hipGirthMm");
        param("thigh", &o_.thighGirthMm, "Thigh girth, mm").field("thighGirthMm");
        param("neck", &o_.neckGirthMm, "Neck girth, mm").field("neckGirthMm");
        param("shoulders", &o_.shoulderBreadthMm, "Biacromial breadth, mm")
            .field("shoulderBreadthMm");
        param("arm-abduction", &o_.armAbductionDeg, "Arms away from the trunk, degrees")
            .field("armAbductionDeg");
        param("leg-gap", &o_.legGapMm, "Gap between the thighs, mm").field("legGapMm");
        param("voxel", &o_.voxelMm, "Level-set voxel, mm").field("voxelMm");
        param("from", &from_, "A closed body mesh (PLY/OBJ/STL) to use instead").input();
        param("frame", &frame_,
              "Frame of --from: lps, ras, makehuman, blender or units=..,left=..,up=..,"
              "anterior=..");
        param("landmarks", &landmarks_, "Landmarks JSON of --from (femoral heads, L3/L4 disc)")
            .input();
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "body"; }
    std::string description() const override {
        return "Whole-body female envelope: parametric, or checked from a user mesh";
    }

    StepOutcome run(const StepContext& ctx) override {
        if (out_.empty())
            throw ParameterError(Subject::parameter("out"), "an output folder is required");
        body::BodyOptions o = o_;
        body::Envelope e;
        if (!from_.empty()) {
            if (landmarks_.empty())
                throw ParameterError(Subject::parameter("landmarks"),
                                     "a body mesh (from) needs its landmarks JSON");
            const io::Frame frame = io::Frame::parse(frame_.empty() ? "lps" : frame_);
            e = body::meshEnvelope(from_, frame, landmarks_, o.voxelMm);
        } else {
            o.heightMm = 10.0 * heightCm_;
            e = body::parametricEnvelope(o, ctx.bar());
        }
        io::makeDirectories(out_);
        io::writeMesh(out_ + "/body.ply", e.mesh);
        io::writeLandmarks(out_ + "/landmarks.json", e.landmarks, e.landmarksExtra);
        io::writeVdb(out_ + "/body.vdb", {e.levelSet});
        io::writeJson(out_ + "/body.json", e.report);
        return {e.report,
                formatted("femo body: height %.1f mm, volume %.2f L, %zu faces -> %s",
                          e.report["height_mm"].get<double>(), e.report["volume_l"].get<double>(),
                          e.meshReport.faces, out_.c_str())};
    }

  private:
    double heightCm_ = 167.0;
    body::BodyOptions o_;
    std::string from_, frame_, landmarks_, out_;
};

}  // namespace

std::unique_ptr<Step> makeBodyStep() {
    return std::make_unique<BodyStep>();
}

}  // namespace femo::pipeline
