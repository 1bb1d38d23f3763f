/// @file atomic_file.h
/// @brief Write-to-temporary-then-rename, so a failure or a kill never leaves a half-written
/// file that looks whole (docs/design.md, File conventions).
#pragma once

#include <string>

namespace femo::io {

/// @brief A temporary file beside @a target that becomes @a target on commit().
///
/// The temporary keeps the target's full file name as a suffix, so writers that dispatch on
/// the extension (ITK: .nii.gz, .nrrd, .mha) still see it. If commit() is never called the
/// temporary is removed by the destructor.
class AtomicFile {
  public:
    explicit AtomicFile(std::string target);
    ~AtomicFile();
    AtomicFile(const AtomicFile&) = delete;
    AtomicFile& operator=(const AtomicFile&) = delete;

    /// Path to write to.
    const std::string& path() const { return temp_; }
    /// Final path.
    const std::string& target() const { return target_; }
    /// @brief Rename the temporary onto the target.
    /// @throw femo::IoError if the rename fails
    void commit();

  private:
    std::string target_, temp_;
    bool committed_ = false;
};

/// @brief Why the last write failed, from errno: "write failed: No space left on device".
std::string writeFailure();

/// @brief Write @a bytes to @a path atomically.
/// @throw femo::IoError
void writeFileAtomic(const std::string& path, const std::string& bytes);

/// @brief Whole content of a file.
/// @throw femo::IoError if it is missing or unreadable
std::string readFile(const std::string& path);

/// @brief Throw femo::IoError(path, "no such file") unless @a path is a readable regular file.
void requireFile(const std::string& path);

/// @brief Throw unless @a path can be written, checked before any work is done so that a long
/// run does not fail at its end. An output folder (@a isFolder) must be a folder or creatable:
/// its nearest existing ancestor must be a folder that accepts a new file (a probe file is
/// created there and removed). A file output's folder must exist and accept a new file.
/// Nothing is left behind.
/// @throw femo::IoError (subject: the file @a path) naming what is in the way
void requireWritableOutput(const std::string& path, bool isFolder);

/// @brief Create @a dir (and parents) if needed.
/// @throw femo::IoError
void makeDirectories(const std::string& dir);

/// @brief Lower-case extension including compression suffix: ".nii.gz", ".seg.nrrd", ".ply".
std::string extensionOf(const std::string& path);

}  // namespace femo::io
