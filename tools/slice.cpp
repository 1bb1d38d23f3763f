// femo slice FILE --axis coronal|sagittal|axial [--at MM] --out view.png|view.exr
#include "libfemo/io/slice.h"

#include <cstdio>
#include <optional>

#include "libfemo/core/error.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct SliceArgs {
    std::string file, axis = "coronal", out, grid;
    std::optional<double> at;
};

void setupSlice(CLI::App& parent) {
    auto args = std::make_shared<SliceArgs>();
    auto* cmd = parent.add_subcommand(
        "slice", "Picture of a label grid, image or level set through a plane");
    cmd->add_option("FILE", args->file, ".vdb or image")->required();
    cmd->add_option("--axis", args->axis, "coronal, sagittal or axial")
        ->check(CLI::IsMember({"coronal", "sagittal", "axial"}));
    cmd->add_option("--at", args->at, "Plane position along the axis, world mm (default: centre)");
    cmd->add_option("--grid", args->grid,
                    "Grid of a .vdb to show (default: labels, else the first)");
    cmd->add_option("--out", args->out, "view.png (tissue colours) or view.exr (float values)")
        ->required();
    nameFlags(cmd, {{"axis", "--axis"}});
    cmd->callback([args] {
        const auto axis = io::parseSliceAxis(args->axis);
        try {
            io::checkSlicePath(args->out);
        } catch (const InvalidInput& e) {
            throw ParameterError(e.subject(), e.reason());  // --out of another type: bad usage
        }
        const io::Slice s =
            io::sliceFile(args->file, axis, args->at, activeTissueTable(), args->grid);
        io::writeSlice(args->out, s);
        if (!globalOptions().quiet) {
            std::fprintf(stderr, "femo: %s: %s plane at %.2f mm, %d x %d pixels of %.3f mm\n",
                         args->out.c_str(), args->axis.c_str(), s.atMm, s.width, s.height,
                         s.pixelMm);
        }
    });
}

CommandRegistrar sliceCommand("slice", 20, &setupSlice);

}  // namespace
}  // namespace femo::tools
