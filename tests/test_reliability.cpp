// Regression tests of the defects of issue 15 found by trying femo as a new user: files cut
// short are refused (not read as zeros), third-party messages do not reach the terminal, a
// mistyped command is named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "libfemo/core/error.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/image_io.h"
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
        EXPECT_EQ(e.file(), dir.file("img.raw"));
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

}  // namespace
}  // namespace femo
