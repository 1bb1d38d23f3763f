// femo inspect FILE [--json] [--frame F]
#include "libfemo/io/inspect.h"

#include <cstdio>
#include <iostream>

#include "tools/command.h"

namespace femo::tools {
namespace {

struct InspectArgs {
    std::string file;
    bool json = false;
    std::string frame;
};

void setupInspect(CLI::App& parent) {
    auto args = std::make_shared<InspectArgs>();
    auto* cmd = parent.add_subcommand(
        "inspect", "Describe a .vdb, an image (NIfTI/NRRD/MetaImage) or a mesh (PLY/OBJ/STL)");
    cmd->add_option("FILE", args->file, "File to describe")->required();
    cmd->add_flag("--json", args->json, "Print one JSON object");
    cmd->add_option("--frame", args->frame,
                    "Frame a mesh is declared in: lps (default), ras, makehuman, blender, or "
                    "units=dm,left=+x,up=+y,anterior=+z");
    cmd->callback([args] {
        const io::Frame frame = io::Frame::parse(args->frame);
        const auto report = io::inspectFile(args->file, activeTissueTable(), frame);
        if (args->json)
            std::cout << report.dump(2) << "\n";
        else
            std::cout << io::formatInspection(report);
    });
}

CommandRegistrar inspectCommand("inspect", 10, &setupInspect);

}  // namespace
}  // namespace femo::tools
