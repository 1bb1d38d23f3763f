// ITK lives here only (its headers take ~30 s and 1.4 GB to compile).
#include "image_io.h"

#include <fcntl.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

// Debian's ITK 5.2 headers were configured with GCC alone: itk_compiler_detection.h stops at
// any other compiler. Clang (the fuzz and sanitizer builds) reads them as the GCC whose
// features it has; the standard headers are included above, with clang's own macros intact.
#if defined(__clang__)
#define FEMO_ITK_AS_GNU
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wbuiltin-macro-redefined"
#pragma push_macro("__clang__")
#pragma push_macro("__GNUC__")
#pragma push_macro("__GNUC_MINOR__")
#undef __clang__
#undef __GNUC__
#undef __GNUC_MINOR__
#define __GNUC__ 12  // clang says 4.2; ITK 5 needs GCC >= 4.8, and clang has GCC 12's features
#define __GNUC_MINOR__ 2
#endif
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkImageIOBase.h>
#include <itkImageIOFactory.h>
#include <itkImageRegionConstIteratorWithIndex.h>
#include <itkOutputWindow.h>
#include <itkVectorImage.h>
#include <nifti1_io.h>
#ifdef FEMO_ITK_AS_GNU
#pragma pop_macro("__GNUC_MINOR__")
#pragma pop_macro("__GNUC__")
#pragma pop_macro("__clang__")
#pragma clang diagnostic pop
#undef FEMO_ITK_AS_GNU
#endif

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>

#include "atomic_file.h"
#include "image_completeness.h"
#include "libfemo/core/error.h"
#include "libfemo/core/limits.h"
#include "libfemo/core/metadata.h"
#include "vdb_io.h"

namespace femo::io {
namespace {

constexpr unsigned kDim = 3;

/// First line of an ITK exception in plain words: without the "ITK ERROR: Class(0x...): "
/// prefix (an object address means nothing to a user) and without the file name, which the
/// caller prints before the reason.
std::string itkReason(const itk::ExceptionObject& e, const std::string& path = "") {
    std::string d = e.GetDescription();
    const auto nl = d.find('\n');
    if (nl != std::string::npos) d = d.substr(0, nl);
    while (!d.empty() && (d.back() == ' ' || d.back() == '\r')) d.pop_back();
    if (d.rfind("ITK ERROR: ", 0) == 0) {
        const auto close = d.find("): ");
        d = close != std::string::npos ? d.substr(close + 3) : d.substr(11);
    }
    for (const std::string& name : {path, std::filesystem::path(path).filename().string()})
        if (!name.empty() && d.rfind(name, 0) == 0) {
            d = d.substr(name.size());
            while (!d.empty() && (d.front() == ' ' || d.front() == ':')) d.erase(0, 1);
            if (d.rfind("is ", 0) == 0) d.erase(0, 3);  // "x.nii is not recognized ..."
        }
    return d.empty() ? std::string("unreadable image") : d;
}

/// ITK's warnings (its output window) and nifticlib's own messages go to the terminal
/// unasked, over several lines; femo's one error line says what matters. Silenced once.
void silenceThirdPartyMessages() {
    static const bool once = [] {
        itk::OutputWindow::SetGlobalWarningDisplay(false);
        itk::Object::GlobalWarningDisplayOff();
        nifti_set_debug_level(0);
        return true;
    }();
    (void)once;
}

/// Standard error pointed at /dev/null while ITK reads a header or voxels: nifticlib prints
/// some errors ("** ERROR: nifti_convert_nhdr2nim: bad datatype") whatever its debug level.
/// femo's own line follows from the exception, after the stream is restored.
/// FEMO_THIRD_PARTY_STDERR=1 keeps the stream (the fuzz targets set it: a sanitizer's report of
/// a crash inside ITK must not go to /dev/null).
class QuietStderr {
  public:
    QuietStderr() {
        static const bool keep = std::getenv("FEMO_THIRD_PARTY_STDERR") != nullptr;
        if (keep) return;
        std::fflush(stderr);
        saved_ = dup(2);
        const int null = open("/dev/null", O_WRONLY);
        if (saved_ >= 0 && null >= 0) dup2(null, 2);
        if (null >= 0) close(null);
    }
    ~QuietStderr() {
        std::fflush(stderr);
        if (saved_ >= 0) {
            dup2(saved_, 2);
            close(saved_);
        }
    }
    QuietStderr(const QuietStderr&) = delete;
    QuietStderr& operator=(const QuietStderr&) = delete;

  private:
    int saved_ = -1;
};

itk::ImageIOBase::Pointer openImageIO(const std::string& path) {
    requireFile(path);
    silenceThirdPartyMessages();
    const QuietStderr quiet;
    auto imageIO = itk::ImageIOFactory::CreateImageIO(
        path.c_str(), itk::ImageIOFactory::IOFileModeEnum::ReadMode);
    // ITK chooses its reader by content; only these three are femo's (its PNG reader aborts
    // the process on a corrupt PNG, whatever the file is called).
    const std::string reader = imageIO ? imageIO->GetNameOfClass() : "";
    if (reader != "NiftiImageIO" && reader != "NrrdImageIO" && reader != "MetaImageIO")
        throw IoError(Subject::file(path), "not an image femo can read (NIfTI, NRRD, MetaImage)");
    requireParsableHeader(path);
    imageIO->SetFileName(path);
    try {
        imageIO->ReadImageInformation();
    } catch (const itk::ExceptionObject& e) {
        throw IoError(Subject::file(path), itkReason(e, path));
    }
    return imageIO;
}

bool isIntegerComponent(itk::IOComponentEnum c) {
    using C = itk::IOComponentEnum;
    switch (c) {
        case C::UCHAR:
        case C::CHAR:
        case C::USHORT:
        case C::SHORT:
        case C::UINT:
        case C::INT:
        case C::ULONG:
        case C::LONG:
        case C::ULONGLONG:
        case C::LONGLONG:
            return true;
        default:
            return false;
    }
}

template <typename ImageT>
ImageGeometry geometryOfImage(const ImageT& image) {
    ImageGeometry g;
    const auto region = image.GetLargestPossibleRegion();
    // A non-zero start index is folded into the origin, so femo's index 0 is the first voxel.
    typename ImageT::PointType first;
    image.TransformIndexToPhysicalPoint(region.GetIndex(), first);
    for (unsigned r = 0; r < kDim; ++r) {
        g.origin[r] = first[r];
        g.spacing[r] = image.GetSpacing()[r];
        g.size[r] = static_cast<int>(region.GetSize()[r]);
        for (unsigned c = 0; c < kDim; ++c) g.direction(r, c) = image.GetDirection()(r, c);
    }
    return g;
}

template <typename ImageT>
void applyGeometry(ImageT& image, const ImageGeometry& g) {
    typename ImageT::RegionType region;
    typename ImageT::SizeType size;
    typename ImageT::PointType origin;
    typename ImageT::SpacingType spacing;
    typename ImageT::DirectionType direction;
    for (unsigned r = 0; r < kDim; ++r) {
        if (g.size[r] <= 0) throw InvalidInput(Subject::none(), "image has an empty dimension");
        size[r] = static_cast<itk::SizeValueType>(g.size[r]);
        origin[r] = g.origin[r];
        spacing[r] = g.spacing[r];
        for (unsigned c = 0; c < kDim; ++c) direction(r, c) = g.direction(r, c);
    }
    region.SetSize(size);
    image.SetRegions(region);
    image.SetOrigin(origin);
    image.SetSpacing(spacing);
    image.SetDirection(direction);
}

/// ITK's readers allocate what a header says (MetaIO: CompressedDataSize) before reading it.
constexpr const char* kUnallocatable =
    "the header claims more data than can be allocated (a corrupt header?)";

template <typename PixelT>
typename itk::Image<PixelT, kDim>::Pointer readScalar(const std::string& path) {
    using ImageT = itk::Image<PixelT, kDim>;
    auto reader = itk::ImageFileReader<ImageT>::New();
    reader->SetFileName(path);
    try {
        const QuietStderr quiet;
        reader->Update();
    } catch (const itk::ExceptionObject& e) {
        throw IoError(Subject::file(path), itkReason(e, path));
    } catch (const std::bad_alloc&) {
        throw IoError(Subject::file(path), kUnallocatable);
    }
    return reader->GetOutput();
}

/// Copy the non-zero voxels of a dense ITK buffer into a sparse grid, slice-parallel.
template <typename GridT, typename PixelT>
typename GridT::Ptr denseToGrid(const PixelT* buffer, const ImageGeometry& g,
                                typename GridT::ValueType background) {
    using ValueT = typename GridT::ValueType;
    auto grid = GridT::create(background);
    grid->setTransform(makeTransform(g));
    const std::size_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
    // One tree per slab of 8 slices (a leaf's depth), merged afterwards: lock-free and
    // leaf-aligned, so the merge only steals leaves.
    const std::size_t slabs = (nz + 7) / 8;
    std::vector<typename GridT::TreeType::Ptr> trees(slabs);
    tbb::parallel_for(std::size_t(0), slabs, [&](std::size_t s) {
        auto tree = std::make_shared<typename GridT::TreeType>(background);
        typename openvdb::tree::ValueAccessor<typename GridT::TreeType> acc(*tree);
        for (std::size_t k = s * 8; k < std::min(nz, s * 8 + 8); ++k)
            for (std::size_t j = 0; j < ny; ++j) {
                const PixelT* row = buffer + (k * ny + j) * nx;
                for (std::size_t i = 0; i < nx; ++i) {
                    const ValueT v = static_cast<ValueT>(row[i]);
                    if (v != background) acc.setValueOn(openvdb::Coord(int(i), int(j), int(k)), v);
                }
            }
        trees[s] = tree;
    });
    for (auto& t : trees) grid->tree().merge(*t, openvdb::MERGE_ACTIVE_STATES);
    grid->insertMeta(meta::kImageSize,
                     openvdb::Vec3IMetadata(openvdb::Vec3i(g.size[0], g.size[1], g.size[2])));
    stampCommonMetadata(*grid);
    return grid;
}

/// Fill a dense buffer over @a g from a grid (nearest voxel; exact when the grid shares the
/// geometry's linear map, which is the usual case).
template <typename PixelT, typename GridT>
void gridToDense(const GridT& grid, const ImageGeometry& g, PixelT* buffer) {
    const std::size_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
    const auto& xf = grid.constTransform();
    // Offset between image index and grid index, if the linear parts agree.
    const openvdb::Vec3d o = xf.worldToIndex(g.origin);
    const openvdb::Vec3d ex = xf.worldToIndex(g.indexToWorld({1, 0, 0})) - o;
    const openvdb::Vec3d ey = xf.worldToIndex(g.indexToWorld({0, 1, 0})) - o;
    const openvdb::Vec3d ez = xf.worldToIndex(g.indexToWorld({0, 0, 1})) - o;
    tbb::parallel_for(std::size_t(0), nz, [&](std::size_t k) {
        auto acc = grid.getConstAccessor();
        for (std::size_t j = 0; j < ny; ++j) {
            PixelT* row = buffer + (k * ny + j) * nx;
            for (std::size_t i = 0; i < nx; ++i) {
                const openvdb::Vec3d p = o + ex * double(i) + ey * double(j) + ez * double(k);
                const openvdb::Coord c(int(std::floor(p[0] + 0.5)), int(std::floor(p[1] + 0.5)),
                                       int(std::floor(p[2] + 0.5)));
                row[i] = static_cast<PixelT>(acc.getValue(c));
            }
        }
    });
}

template <typename PixelT, typename GridT>
void writeDense(const std::string& path, const GridT& grid, const ImageGeometry& g) {
    using ImageT = itk::Image<PixelT, kDim>;
    auto image = ImageT::New();
    applyGeometry(*image, g);
    try {
        image->Allocate();
    } catch (const itk::ExceptionObject& e) {
        throw IoError(Subject::file(path), "cannot allocate the image: " + itkReason(e));
    }
    gridToDense(grid, g, image->GetBufferPointer());
    auto write = [&](const std::string& target) {
        auto writer = itk::ImageFileWriter<ImageT>::New();
        writer->SetFileName(target);
        writer->SetInput(image);
        writer->SetUseCompression(true);
        try {
            const QuietStderr quiet;  // nifticlib prints a short write ("** ERROR: NWAD") ...
            writer->Update();
        } catch (const itk::ExceptionObject& e) {
            throw IoError(Subject::file(path), itkReason(e, path));
        }
        // ... and ITK does not report it: read back that every promised byte is there.
        try {
            requireCompleteImage(
                target, std::uint64_t(image->GetPixelContainer()->Size()) * sizeof(PixelT));
        } catch (const IoError&) {
            throw IoError(Subject::file(path),
                          "write failed: the file is short (disk full, or a file-size "
                          "limit?)");
        }
    };
    const std::string ext = extensionOf(path);
    if (ext == ".mhd" || ext == ".nhdr") {
        // Detached header + data file: the header names its data file, so both are written
        // with their final names inside a temporary folder, then moved data first, header last.
        namespace fs = std::filesystem;
        const fs::path target(path);
        const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
        const fs::path temp = dir / (".femo-tmp-" + std::to_string(::getpid()) + "-" +
                                     target.filename().string() + ".d");
        std::error_code ec;
        fs::create_directory(temp, ec);
        if (ec)
            throw IoError(Subject::file(path), "cannot create a temporary folder: " + ec.message());
        try {
            write((temp / target.filename()).string());
            for (const auto& e : fs::directory_iterator(temp)) {
                if (e.path().filename() != target.filename())
                    fs::rename(e.path(), dir / e.path().filename());
            }
            fs::rename(temp / target.filename(), target);
        } catch (...) {
            fs::remove_all(temp, ec);
            throw;
        }
        fs::remove_all(temp, ec);
        return;
    }
    AtomicFile file(path);
    write(file.path());
    file.commit();
}

}  // namespace

bool isImagePath(const std::string& path) {
    const std::string ext = extensionOf(path);
    return ext == ".nii" || ext == ".nii.gz" || ext == ".nrrd" || ext == ".seg.nrrd" ||
           ext == ".nhdr" || ext == ".mha" || ext == ".mhd";
}

namespace {
ImageInfo probeOpenedImage(const std::string& path, itk::ImageIOBase& io) {
    // The header's claim, before ITK or the completeness check allocates or reads for it.
    std::uint64_t values = std::max<std::uint64_t>(io.GetNumberOfComponents(), 1);
    for (unsigned d = 0; d < io.GetNumberOfDimensions(); ++d)
        values = saturatingProduct(values, io.GetDimensions(d));
    checkVoxelCount(path, values, "the header");
    // ITK pads a file cut short with zeros (or warns and goes on): refuse it first.
    requireCompleteImage(path, std::uint64_t(io.GetImageSizeInBytes()));
    if (io.GetNumberOfDimensions() != 3 &&
        !(io.GetNumberOfDimensions() == 4 && io.GetDimensions(3) == 1)) {
        throw IoError(
            Subject::file(path),
            "not a 3-D image (" + std::to_string(io.GetNumberOfDimensions()) + " dimensions)");
    }
    ImageInfo info;
    info.componentType = itk::ImageIOBase::GetComponentTypeAsString(io.GetComponentType());
    info.components = static_cast<int>(io.GetNumberOfComponents());
    info.integer = isIntegerComponent(io.GetComponentType());
    // Geometry from the reader of a 1-voxel-cheap path: read the header through a float
    // image reader's information pass (same origin/spacing/direction conventions as reading).
    using ImageT = itk::Image<float, kDim>;
    auto reader = itk::ImageFileReader<ImageT>::New();
    reader->SetFileName(path);
    try {
        const QuietStderr quiet;
        reader->UpdateOutputInformation();
    } catch (const itk::ExceptionObject& e) {
        throw IoError(Subject::file(path), itkReason(e, path));
    }
    info.geometry = geometryOfImage(*reader->GetOutput());
    try {
        makeTransform(info.geometry);  // refused here, with the file named, not when gridded
    } catch (const InvalidInput& e) {
        throw IoError(Subject::file(path), e.reason());
    }
    return info;
}

}  // namespace

ImageInfo probeImage(const std::string& path) {
    auto io = openImageIO(path);
    try {
        return probeOpenedImage(path, *io);
    } catch (const itk::ExceptionObject& e) {
        // A header ITK parsed but cannot size (an unknown component type, ...).
        throw IoError(Subject::file(path), itkReason(e, path));
    }
}

openvdb::Int32Grid::Ptr readLabelImage(const std::string& path, bool allowEmpty) {
    initialize();
    const ImageInfo info = probeImage(path);
    if (!info.integer) {
        throw IoError(Subject::file(path), "not a label map: pixel type is " + info.componentType +
                                               ", labels must be integers");
    }
    openvdb::Int32Grid::Ptr grid;
    if (info.components == 1) {
        auto image = readScalar<std::int32_t>(path);
        grid =
            denseToGrid<openvdb::Int32Grid>(image->GetBufferPointer(), geometryOfImage(*image), 0);
    } else {
        // 3D Slicer .seg.nrrd with several layers: one component per layer; where layers
        // overlap, the later layer wins (Slicer draws later segments on top).
        using VImageT = itk::VectorImage<std::int32_t, kDim>;
        auto reader = itk::ImageFileReader<VImageT>::New();
        reader->SetFileName(path);
        try {
            const QuietStderr quiet;
            reader->Update();
        } catch (const itk::ExceptionObject& e) {
            throw IoError(Subject::file(path), itkReason(e, path));
        } catch (const std::bad_alloc&) {
            throw IoError(Subject::file(path), kUnallocatable);
        }
        auto image = reader->GetOutput();
        const ImageGeometry g = geometryOfImage(*image);
        const std::size_t n = static_cast<std::size_t>(g.size[0]) * g.size[1] * g.size[2];
        const unsigned layers = image->GetNumberOfComponentsPerPixel();
        std::vector<std::int32_t> merged(n, 0);
        const std::int32_t* buf = image->GetBufferPointer();
        for (std::size_t v = 0; v < n; ++v)
            for (unsigned l = 0; l < layers; ++l)
                if (buf[v * layers + l] != 0) merged[v] = buf[v * layers + l];
        grid = denseToGrid<openvdb::Int32Grid>(merged.data(), g, 0);
    }
    grid->setName("labels");
    grid->setGridClass(openvdb::GRID_UNKNOWN);
    grid->insertMeta(meta::kSource, openvdb::StringMetadata(path));
    if (!allowEmpty && grid->activeVoxelCount() == 0) {
        throw InvalidInput(Subject::file(path), "label map has no labels (every voxel is 0)");
    }
    return grid;
}

openvdb::FloatGrid::Ptr readIntensityImage(const std::string& path) {
    initialize();
    const ImageInfo info = probeImage(path);
    if (info.components != 1)
        throw IoError(Subject::file(path),
                      "multi-component images are not supported as intensities");
    auto image = readScalar<float>(path);
    auto grid =
        denseToGrid<openvdb::FloatGrid>(image->GetBufferPointer(), geometryOfImage(*image), 0.0f);
    grid->setName("image");
    grid->insertMeta(meta::kSource, openvdb::StringMetadata(path));
    return grid;
}

void writeLabelImage(const std::string& path, const openvdb::Int32Grid& labels,
                     const ImageGeometry& geometry) {
    if (!isImagePath(path))
        throw IoError(Subject::file(path),
                      "unknown image extension (use .nii, .nii.gz, .nrrd, .mha, .mhd)");
    openvdb::Int32 lo = 0, hi = 0;
    bool first = true;
    for (auto it = labels.cbeginValueOn(); it; ++it) {
        if (first) {
            lo = hi = *it;
            first = false;
        }
        lo = std::min(lo, *it);
        hi = std::max(hi, *it);
    }
    if (lo >= 0 && hi <= 255) {
        writeDense<std::uint8_t>(path, labels, geometry);
    } else if (lo >= std::numeric_limits<std::int16_t>::min() &&
               hi <= std::numeric_limits<std::int16_t>::max()) {
        writeDense<std::int16_t>(path, labels, geometry);
    } else {
        writeDense<std::int32_t>(path, labels, geometry);
    }
}

}  // namespace femo::io
