// femo render MODEL.vdb --view front|back|left|right|side|coronal|sagittal|axial
//             [--cut none|sagittal|coronal] [--height PX] --out view.png
// 3-D views ray-traced from the level sets; slices of the label grid through the fetus
// (libfemo/io/render.h).
#include "libfemo/io/render.h"

#include <cstdio>

#include "libfemo/core/error.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/picture.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct RenderArgs {
    std::string model, view = "front", cut = "none", out;
    io::RenderOptions options;
};

void run(const CLI::App* cmd, RenderArgs a) {
    if (io::extensionOf(a.out) != ".png")
        throw ParameterError(Subject::file(a.out), "must end in .png");
    try {
        a.options.cut = io::parseRenderCut(a.cut);
    } catch (const InvalidInput& e) {
        throw ParameterError(Subject::parameter(flagName(cmd, e.subject().name)), e.reason());
    }
    if (a.view != "coronal" && a.view != "sagittal" && a.view != "axial") {
        try {
            io::parseRenderView(a.view);
        } catch (const InvalidInput&) {
            throw ParameterError(Subject::parameter("--view"),
                                 "must be front, back, left, right, side, coronal, "
                                 "sagittal or axial, not '" +
                                     a.view + "'");
        }
    }
    io::requireFile(a.model);
    io::requireWritableOutput(a.out, false);
    const openvdb::GridPtrVec grids = io::readVdb(a.model);
    femo::Progress progress = makeProgress();
    if (!globalOptions().quiet) progress.start(("render: " + a.view).c_str());
    const io::Picture p = io::renderView(grids, activeTissueTable(), a.view, a.options,
                                         globalOptions().quiet ? nullptr : &progress);
    if (!globalOptions().quiet) progress.end();
    io::writePng(a.out, p.width, p.height, p.rgb);
    if (!globalOptions().quiet)
        std::printf("femo render: %s, %d x %d pixels of %.2f mm -> %s\n", a.view.c_str(), p.width,
                    p.height, p.pixelMm, a.out.c_str());
}

void setupRender(CLI::App& parent) {
    auto a = std::make_shared<RenderArgs>();
    auto* cmd = parent.add_subcommand(
        "render", "Pictures of a model: 3-D views ray-traced from its level sets, or slices");
    cmd->add_option("model", a->model, "A model.vdb (femo run, insert, fat, posture, mesh)")
        ->required();
    cmd->add_option("--view", a->view,
                    "front, back, left, right, side (3-D), or coronal, sagittal, axial (a slice "
                    "of the labels through the fetus)");
    cmd->add_option("--cut", a->cut,
                    "none, sagittal or coronal: cut the maternal tissues away on the viewer's "
                    "side of a plane through the fetus");
    cmd->add_option("--height", a->options.heightPx, "Picture height, pixels (3-D views)");
    cmd->add_option("--out", a->out, "Output PNG")->required();
    nameFlags(cmd, {{"view", "--view"}, {"cut", "--cut"}, {"heightPx", "--height"}});
    cmd->callback([cmd, a] { run(cmd, *a); });
}

CommandRegistrar renderCommand("render", 115, &setupRender);

}  // namespace
}  // namespace femo::tools
