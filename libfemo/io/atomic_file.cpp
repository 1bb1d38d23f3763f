#include "atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/text.h"

namespace femo::io {
namespace fs = std::filesystem;

AtomicFile::AtomicFile(std::string target) : target_(std::move(target)) {
    const fs::path t(target_);
    if (t.filename().empty()) throw IoError(Subject::file(target_), "not a file name");
    const fs::path dir = t.has_parent_path() ? t.parent_path() : fs::path(".");
    if (!fs::is_directory(dir))
        throw IoError(Subject::file(target_), "folder " + dir.string() + " does not exist");
    temp_ =
        (dir / (".femo-tmp-" + std::to_string(getpid()) + "-" + t.filename().string())).string();
}

AtomicFile::~AtomicFile() {
    if (!committed_) {
        std::error_code ec;
        fs::remove(temp_, ec);
    }
}

void AtomicFile::commit() {
    std::error_code ec;
    fs::rename(temp_, target_, ec);
    if (ec) throw IoError(Subject::file(target_), "cannot rename temporary file: " + ec.message());
    committed_ = true;
}

std::string writeFailure() {
    // The streams keep errno of the failed write(2): ENOSPC, EFBIG (ulimit -f), EIO, ...
    return errno != 0 ? std::string("write failed: ") + std::strerror(errno)
                      : std::string("write failed (disk full?)");
}

void writeFileAtomic(const std::string& path, const std::string& bytes) {
    AtomicFile file(path);
    {
        std::ofstream out(file.path(), std::ios::binary);
        if (!out) throw IoError(Subject::file(path), "cannot open for writing");
        errno = 0;  // writeFailure() names the write's own errno
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        out.close();
        if (!out) throw IoError(Subject::file(path), writeFailure());
    }
    file.commit();
}

void requireFile(const std::string& path) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(Subject::file(path), "no such file");
    if (fs::is_directory(path, ec)) throw IoError(Subject::file(path), "is a folder, not a file");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(Subject::file(path), "cannot open (permission denied?)");
}

std::string readFile(const std::string& path) {
    requireFile(path);
    std::ifstream in(path, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

void requireWritableOutput(const std::string& path, bool isFolder) {
    if (path.empty()) throw IoError(Subject::file(path), "no output named");
    std::error_code ec;
    const fs::path target = fs::absolute(path, ec).lexically_normal();
    if (fs::exists(target, ec)) {
        if (isFolder && !fs::is_directory(target, ec))
            throw IoError(Subject::file(path), "is a file, not a folder");
        if (!isFolder && fs::is_directory(target, ec))
            throw IoError(Subject::file(path), "is a folder, not a file");
    }
    fs::path folder = isFolder ? target : target.parent_path();
    if (!isFolder && !fs::exists(folder, ec)) {
        // Writers do not make a file's folder (a typo would grow a tree): say so now.
        fs::path above = folder;
        while (!fs::exists(above, ec) && above.has_parent_path() && above != above.parent_path())
            above = above.parent_path();
        if (fs::is_directory(above, ec))
            throw IoError(Subject::file(path), "folder " + folder.string() + " does not exist");
    }
    while (!fs::exists(folder, ec) && folder.has_parent_path() && folder != folder.parent_path())
        folder = folder.parent_path();
    if (!fs::is_directory(folder, ec))
        throw IoError(Subject::file(path), folder.string() + " is a file, not a folder");
    const std::string probe = (folder / (".femo-probe-" + std::to_string(getpid()))).string();
    const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd < 0)
        throw IoError(Subject::file(path),
                      "cannot write in " + folder.string() + ": " + std::strerror(errno));
    ::close(fd);
    ::unlink(probe.c_str());
}

void makeDirectories(const std::string& dir) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec || !fs::is_directory(dir))
        throw IoError(Subject::file(dir), "cannot create folder: " + ec.message());
}

std::string extensionOf(const std::string& path) {
    const std::string name = lower(fs::path(path).filename().string());
    for (const char* two : {".nii.gz", ".seg.nrrd", ".mrk.json", ".tar.gz"}) {
        const std::string s(two);
        if (name.size() > s.size() && name.compare(name.size() - s.size(), s.size(), s) == 0)
            return s;
    }
    const auto dot = name.rfind('.');
    return dot == std::string::npos ? std::string() : name.substr(dot);
}

}  // namespace femo::io
