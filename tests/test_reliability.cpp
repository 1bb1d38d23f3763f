// Reliability: files cut short are
// refused (not read as zeros), third-party messages do not reach the terminal, a mistyped
// command is named. The resource limits: headers claiming absurd sizes are refused before
// anything is allocated. Crash safety: a killed or failed write leaves no file under the final
// name (or the previous one intact), and an unwritable output is refused before any work.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "libfemo/core/error.h"
#include "libfemo/core/limits.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "test_support.h"

namespace femo {
namespace {

/// A 40 x 30 x 20 label map with a few labels (enough voxels that compression leaves bytes).
openvdb::Int32Grid::Ptr labels() {
    ImageGeometry g;
    g.size = {40, 30, 20};
    g.spacing = {1.0, 1.0, 4.0};
    auto grid = openvdb::Int32Grid::create(0);
    grid->setTransform(makeTransform(g));
    auto acc = grid->getAccessor();
    for (int z = 0; z < 20; ++z)
        for (int y = 0; y < 30; ++y)
            for (int x = 0; x < 40; ++x)
                if ((x * 7 + y * 3 + z * 11) % 5 != 0)
                    acc.setValue({x, y, z}, 1 + (x + y + z) % 13);
    grid->setName("labels");
    return grid;
}

int lines(const std::string& s) {
    return int(std::count(s.begin(), s.end(), '\n'));
}

class Truncated : public ::testing::TestWithParam<const char*> {};

TEST_P(Truncated, AFileCutShortIsRefusedWithOneLine) {
    test::ScratchDir dir("truncated");
    const std::string full = dir.file(std::string("full") + GetParam());
    const auto grid = labels();
    io::writeLabelImage(full, *grid, geometryOfGrid(*grid));
    const auto back = io::readLabelImage(full);
    EXPECT_EQ(back->activeVoxelCount(), grid->activeVoxelCount());
    const std::string cut = dir.file(std::string("cut") + GetParam());
    std::filesystem::copy_file(full, cut);
    std::filesystem::resize_file(cut, std::filesystem::file_size(full) * 6 / 10);
    try {
        io::readLabelImage(cut);
        FAIL() << "a truncated " << GetParam() << " was read";
    } catch (const IoError& e) {
        EXPECT_NE(e.reason().find("truncated"), std::string::npos) << e.reason();
    }
    const auto r = test::runFemo("inspect " + cut);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("femo: error: " + cut + ": truncated", 0), 0u) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
}

INSTANTIATE_TEST_SUITE_P(Formats, Truncated, ::testing::Values(".nii", ".nii.gz", ".nrrd", ".mha"),
                         [](const auto& info) {
                             std::string s = info.param + 1;
                             std::replace(s.begin(), s.end(), '.', '_');
                             return s;
                         });

TEST(Reliability, AnUncompressedMetaImageAndItsDetachedDataAreChecked) {
    test::ScratchDir dir("mhd");
    // A MetaImage header with its voxels in a separate raw file, 10 bytes short.
    const std::string mhd = dir.file("img.mhd");
    std::ofstream(mhd) << "ObjectType = Image\nNDims = 3\nBinaryData = True\n"
                          "BinaryDataByteOrderMSB = False\nCompressedData = False\n"
                          "ElementSpacing = 1 1 1\nDimSize = 10 10 10\nElementType = MET_UCHAR\n"
                          "ElementDataFile = img.raw\n";
    {
        std::ofstream raw(dir.file("img.raw"), std::ios::binary);
        for (int i = 0; i < 990; ++i) raw.put(char(i % 3));
    }
    try {
        io::readLabelImage(mhd);
        FAIL() << "a short raw file was read";
    } catch (const IoError& e) {
        EXPECT_EQ(e.subject(), Subject::file(dir.file("img.raw")));
        EXPECT_NE(e.reason().find("990 of 1000"), std::string::npos) << e.reason();
    }
    {
        std::ofstream raw(dir.file("img.raw"), std::ios::binary | std::ios::app);
        for (int i = 0; i < 10; ++i) raw.put(char(1));
    }
    EXPECT_GT(io::readLabelImage(mhd)->activeVoxelCount(), 0);
}

TEST(Reliability, ThirdPartyMessagesDoNotReachTheTerminal) {
    test::ScratchDir dir("baddt");
    const std::string path = dir.file("labels.nii");
    const auto grid = labels();
    io::writeLabelImage(path, *grid, geometryOfGrid(*grid));
    {  // an invalid datatype code in the header (offset 70): nifticlib prints its own error
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(70);
        const std::int16_t bad = 9999;
        f.write(reinterpret_cast<const char*>(&bad), 2);
    }
    const auto r = test::runFemo("inspect " + path);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("femo: error: " + path + ": ", 0), 0u) << r.err;
    EXPECT_EQ(r.err.find("**"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("0x"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("ITK"), std::string::npos) << r.err;
}

TEST(Reliability, AMistypedCommandIsNamedAndTheCommandsListed) {
    const auto r = test::runFemo("instert --body b");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("femo: error: instert: unknown command"), std::string::npos) << r.err;
    for (const char* c : {"inspect", "phantom", "mesh", "insert", "pose", "rasterize", "export"})
        EXPECT_NE(r.err.find(c), std::string::npos) << c;
}

// ---------------------------------------------------------------- resource limits

/// A NIfTI-1 header (348 bytes and the 4-byte extension flag) of uint8 voxels, @a n^3 of them.
std::string niftiHeader(std::int16_t n) {
    std::string h(352, '\0');
    auto put = [&](std::size_t at, auto v) { std::memcpy(h.data() + at, &v, sizeof v); };
    put(0, std::int32_t{348});
    const std::int16_t dim[8] = {3, n, n, n, 1, 1, 1, 1};
    std::memcpy(h.data() + 40, dim, sizeof dim);
    put(70, std::int16_t{2});  // DT_UNSIGNED_CHAR
    put(72, std::int16_t{8});  // bits per voxel
    const float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    std::memcpy(h.data() + 76, pixdim, sizeof pixdim);
    put(108, 352.0f);  // vox_offset
    std::memcpy(h.data() + 344, "n+1", 4);
    return h;
}

/// `femo -q ARGS` run by /bin/sh after @a shellPrefix (e.g. "ulimit -f 8192;"), which
/// test::runFemo has no room for.
test::RunResult runFemoAfter(const std::string& shellPrefix, const std::string& args) {
    test::ScratchDir capture("run_after");
    const std::string out = capture.file("out"), err = capture.file("err");
    const std::string cmd =
        shellPrefix + " exec " + FEMO_EXE + " --quiet " + args + " >" + out + " 2>" + err;
    const int raw = std::system(cmd.c_str());
    test::RunResult r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
    r.out = io::readFile(out);
    r.err = io::readFile(err);
    return r;
}

TEST(ResourceLimits, AnImageHeaderClaimingTooManyVoxelsIsRefusedBeforeReading) {
    test::ScratchDir dir("limits_image");
    // 30000^3 (NIfTI-1 dimensions are 16-bit): 2.7e13 voxels behind a 352-byte file.
    const std::string path = dir.file("huge.nii");
    std::ofstream(path, std::ios::binary) << niftiHeader(30000);
    try {
        io::readLabelImage(path);
        FAIL() << "the header was trusted";
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.subject(), Subject::file(path));
        EXPECT_NE(e.reason().find("claims 27000000000000 voxels"), std::string::npos) << e.reason();
        EXPECT_NE(e.reason().find("FEMO_MAX_VOXELS"), std::string::npos) << e.reason();
    }
    const auto r = test::runFemo("inspect " + path);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_THAT(r.err, ::testing::StartsWith("femo: error: " + path + ": the header claims"));
}

TEST(ResourceLimits, TheLimitsAreSettableFromTheEnvironment) {
    test::ScratchDir dir("limits_env");
    const std::string path = dir.file("small.nii.gz");
    const auto grid = labels();  // 40 x 30 x 20 = 24000 voxels
    io::writeLabelImage(path, *grid, geometryOfGrid(*grid));
    EXPECT_EQ(test::runFemo("inspect " + path).status, 0);
    auto r = runFemoAfter("FEMO_MAX_VOXELS=23999", "inspect " + path);
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr("claims 24000 voxels, more than the limit of 23999"));
    r = runFemoAfter("FEMO_MAX_VOXELS=24000", "inspect " + path);
    EXPECT_EQ(r.status, 0) << r.err;
    r = runFemoAfter("FEMO_MAX_VOXELS=lots", "inspect " + path);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_THAT(r.err, ::testing::HasSubstr("FEMO_MAX_VOXELS: 'lots' is not a positive integer"));
    // In the library: the limits in force, replaced and restored.
    const ResourceLimits saved = resourceLimits();
    ResourceLimits tight = saved;
    tight.maxVoxels = 1000;
    setResourceLimits(tight);
    EXPECT_THROW(io::readLabelImage(path), InvalidInput);
    setResourceLimits(saved);
    EXPECT_EQ(io::readLabelImage(path)->activeVoxelCount(), grid->activeVoxelCount());
    EXPECT_EQ(voxelProduct(1 << 30, 1 << 30, 1 << 30), UINT64_MAX);  // saturates, never wraps
    EXPECT_EQ(voxelProduct(-5, 10, 10), 0u);
}

TEST(ResourceLimits, APlyClaimingBillionsOfFacesIsRefusedBeforeReserving) {
    test::ScratchDir dir("limits_ply");
    const std::string head =
        "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
        "property float y\nproperty float z\n";
    const std::string vertices(36, '\0');
    const std::string huge = dir.file("huge.ply");
    std::ofstream(huge, std::ios::binary)
        << head << "element face 4000000000\nproperty list uchar int vertex_indices\nend_header\n"
        << vertices;
    try {
        io::readMesh(huge);
        FAIL() << "4 billion faces were believed";
    } catch (const InvalidInput& e) {
        EXPECT_NE(e.reason().find("PLY element 'face' claims 4000000000"), std::string::npos)
            << e.reason();
        EXPECT_NE(e.reason().find("FEMO_MAX_MESH_ELEMENTS"), std::string::npos) << e.reason();
    }
    // Within the limit but more than the file holds: truncated, before anything is reserved.
    const std::string shortPly = dir.file("short.ply");
    std::ofstream(shortPly, std::ios::binary)
        << head << "element face 1000000\nproperty list uchar int vertex_indices\nend_header\n"
        << vertices << std::string(13, '\0');
    try {
        io::readMesh(shortPly);
        FAIL() << "a million faces were read from 13 bytes";
    } catch (const IoError& e) {
        EXPECT_NE(e.reason().find("truncated (the header promises at least 1000036 bytes"),
                  std::string::npos)
            << e.reason();
    }
    // A negative count is malformed, not 2^64 - 1.
    const std::string negative = dir.file("negative.ply");
    std::ofstream(negative, std::ios::binary)
        << head << "element face -1\nproperty list uchar int vertex_indices\nend_header\n"
        << vertices;
    EXPECT_THROW(io::readMesh(negative), IoError);
    const auto r = test::runFemo("inspect " + huge);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
}

TEST(ResourceLimits, AVdbGridWithAbsurdBoundsIsRefused) {
    test::ScratchDir dir("limits_vdb");
    io::initialize();
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("labels");
    grid->tree().setValue({-1000000000, 0, 0}, 1);
    grid->tree().setValue({1000000000, 5, 5}, 1);
    const std::string path = dir.file("absurd.vdb");
    io::writeVdb(path, {grid});
    try {
        io::readVdb(path);
        FAIL() << "a 2e9-voxel-wide grid was accepted";
    } catch (const InvalidInput& e) {
        EXPECT_NE(e.reason().find("grid 'labels' (its active bounding box) claims"),
                  std::string::npos)
            << e.reason();
    }
    EXPECT_THROW(io::readVdbGrid(path, "labels"), InvalidInput);
    const auto r = test::runFemo("inspect " + path);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_THAT(r.err, ::testing::HasSubstr("FEMO_MAX_VOXELS"));
}

// ---------------------------------------------------------------- crash safety

/// labels.vdb of a 512 x 512 x 256 block of tissue 1 with a core of 2 (active tiles: a small
/// file whose raw export is 64 MB, long enough to be caught writing).
std::string bigLabels(const test::ScratchDir& dir) {
    io::initialize();
    ImageGeometry g;
    g.size = {512, 512, 256};
    auto grid = openvdb::Int32Grid::create(0);
    grid->setTransform(makeTransform(g));
    grid->setName("labels");
    grid->tree().fill(openvdb::CoordBBox({0, 0, 0}, {511, 511, 255}), 1, true);
    grid->tree().fill(openvdb::CoordBBox({128, 128, 64}, {383, 383, 191}), 2, true);
    const std::string path = dir.file("labels.vdb");
    io::writeVdb(path, {grid});
    return path;
}

/// Start `femo ARGS` in the background, wait until a temporary of @a finalName appears in
/// @a folder (the write is under way), then SIGKILL it. False if the write was never seen.
bool killWhileWriting(const std::string& args, const std::string& folder,
                      const std::string& finalName) {
    const pid_t pid = fork();
    if (pid == 0) {
        execl("/bin/sh", "sh", "-c", (std::string("exec ") + FEMO_EXE + " -q " + args).c_str(),
              static_cast<char*>(nullptr));
        _exit(127);
    }
    bool seen = false;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (!seen && std::chrono::steady_clock::now() < deadline) {
        for (const auto& e : std::filesystem::directory_iterator(folder)) {
            const std::string name = e.path().filename().string();
            if (name.rfind(".femo-tmp-", 0) == 0 && name.size() > finalName.size() &&
                name.compare(name.size() - finalName.size(), finalName.size(), finalName) == 0 &&
                e.file_size() > 0)
                seen = true;
        }
        if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(2));
        int status = 0;
        if (!seen && waitpid(pid, &status, WNOHANG) == pid) return false;  // it finished first
    }
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    return seen && WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
}

TEST(CrashSafety, AKilledExportLeavesNoFileOrThePreviousOneIntact) {
    test::ScratchDir dir("crash_kill");
    const std::string labelsVdb = bigLabels(dir);
    const std::string out = dir.file("out");
    std::filesystem::create_directories(out);
    // Killed during its first write: nothing under the final name.
    ASSERT_TRUE(killWhileWriting(
        "export " + labelsVdb + " --format raw --out " + out + "/model.raw", out, "model.raw"));
    EXPECT_FALSE(std::filesystem::exists(out + "/model.raw"));
    EXPECT_FALSE(std::filesystem::exists(out + "/model.json"));
    // A whole export, then one killed while it overwrites it: the first is intact.
    auto r = test::runFemo("export " + labelsVdb + " --format raw --out " + out + "/model.raw");
    ASSERT_EQ(r.status, 0) << r.err;
    const std::string before = io::readFile(out + "/model.raw");
    ASSERT_EQ(before.size(), 512u * 512u * 256u);
    ASSERT_TRUE(killWhileWriting(
        "export " + labelsVdb + " --format raw --force --out " + out + "/model.raw", out,
        "model.raw"));
    EXPECT_TRUE(io::readFile(out + "/model.raw") == before);
}

TEST(CrashSafety, AFullDiskGivesOneLineAndNoPartialFile) {
    test::ScratchDir dir("crash_full");
    const std::string labelsVdb = bigLabels(dir);
    const std::string out = dir.file("out");
    std::filesystem::create_directories(out);
    for (const char* format : {"raw", "openems", "nifti"}) {
        const std::string file = out + "/model." +
                                 (std::string(format) == "raw"       ? "raw"
                                  : std::string(format) == "openems" ? "h5"
                                                                     : "nii");
        // 8192 blocks (of 512 bytes in sh, 1024 in bash): 4-8 MB of the 64 MB the export needs.
        const std::string extra =
            std::string(format) == "openems" ? " --frequency 9e8 --no-compress" : "";
        const auto r = runFemoAfter("ulimit -f 8192;", "export " + labelsVdb + " --format " +
                                                           format + extra + " --out " + file);
        EXPECT_EQ(r.status, 1) << format << ": " << r.err;
        EXPECT_EQ(lines(r.err), 1) << format << ": " << r.err;
        EXPECT_THAT(r.err, ::testing::StartsWith("femo: error: " + file + ": ")) << format;
        EXPECT_THAT(r.err, ::testing::HasSubstr("write")) << format;
        // Nothing left: neither the file nor its temporary.
        EXPECT_TRUE(std::filesystem::is_empty(out)) << format;
    }
}

TEST(CrashSafety, AnUnwritableOutputIsRefusedBeforeAnyWork) {
    test::ScratchDir dir("crash_unwritable");
    const std::string blocker = dir.file("a-file");
    std::ofstream(blocker) << "not a folder\n";
    // Under a regular file (root may write anywhere else): the phantom would take a minute;
    // the refusal comes first, names the output and writes nothing.
    const auto start = std::chrono::steady_clock::now();
    auto r = test::runFemo("phantom --ga 30 --out " + blocker + "/phantom");
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_EQ(r.err,
              "femo: error: " + blocker + "/phantom: " + blocker + " is a file, not a folder\n");
    EXPECT_LT(seconds, 20.0);  // the phantom was not made first
    // An output folder that is a file; a file output that is a folder.
    r = test::runFemo("phantom --ga 30 --out " + blocker);
    EXPECT_EQ(r.err, "femo: error: " + blocker + ": is a file, not a folder\n");
    const std::string labelsPath = dir.file("labels.nii.gz");
    const auto grid = labels();
    io::writeLabelImage(labelsPath, *grid, geometryOfGrid(*grid));
    r = test::runFemo("mesh " + labelsPath + " --out " + blocker + "/m");
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr("is a file, not a folder"));
    r = test::runFemo("export " + dir.file("labels.vdb") + " --format raw --out " + dir.path());
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr(dir.path() + ": is a folder, not a file"));
    // femo run, femo render: the same check.
    r = test::runFemo("run " + std::string(FEMO_SOURCE_DIR) + "/pipelines/default.json --out " +
                      blocker + "/model");
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr(blocker + " is a file, not a folder"));
    // A folder without write permission (only a user without root's rights is stopped by it).
    if (geteuid() != 0) {
        const std::string locked = dir.file("locked");
        std::filesystem::create_directories(locked);
        std::filesystem::permissions(
            locked, std::filesystem::perms::owner_read | std::filesystem::perms::owner_exec);
        r = test::runFemo("phantom --ga 30 --out " + locked + "/p");
        EXPECT_EQ(r.status, 1);
        EXPECT_THAT(r.err, ::testing::HasSubstr("cannot write in " + locked));
        std::filesystem::permissions(locked, std::filesystem::perms::owner_all);
    }
    // A file output's folder must exist (writers do not make it).
    r = test::runFemo("export " + dir.file("labels.vdb") + " --format raw --out " +
                      dir.file("no/such/model.raw"));
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr("folder " + dir.file("no/such") + " does not exist"));
    // In the library: nothing is left behind by the check itself.
    io::requireWritableOutput(dir.file("new/deeper/folder"), true);
    EXPECT_FALSE(std::filesystem::exists(dir.file("new")));
    for (const auto& e : std::filesystem::directory_iterator(dir.path()))
        EXPECT_EQ(e.path().filename().string().rfind(".femo-probe", 0), std::string::npos);
}

}  // namespace
}  // namespace femo
