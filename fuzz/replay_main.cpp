// A main() for a fuzz target without libFuzzer: runs LLVMFuzzerTestOneInput once on each file
// named (or on each file of each folder named) and reports the first input that lets something
// other than femo::Error escape. CTest replays the seed corpus and the kept findings with it.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {
int replay(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::binary);
    const std::vector<char> bytes{std::istreambuf_iterator<char>(in), {}};
    try {
        LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "%s: escaped: %s\n", file.c_str(), e.what());
        return 1;
    } catch (...) {
        std::fprintf(stderr, "%s: escaped: a non-standard exception\n", file.c_str());
        return 1;
    }
    return 0;
}
}  // namespace

int main(int argc, char** argv) {
    int inputs = 0, failures = 0;
    for (int i = 1; i < argc; ++i) {
        const std::filesystem::path arg = argv[i];
        std::vector<std::filesystem::path> files;
        if (std::filesystem::is_directory(arg)) {
            for (const auto& entry : std::filesystem::directory_iterator(arg))
                if (entry.is_regular_file()) files.push_back(entry.path());
            std::sort(files.begin(), files.end());
        } else if (std::filesystem::is_regular_file(arg)) {
            files.push_back(arg);
        } else {
            std::fprintf(stderr, "%s: no such file or folder\n", arg.c_str());
            return 2;
        }
        for (const auto& f : files) {
            ++inputs;
            failures += replay(f);
        }
    }
    std::printf("%d inputs replayed, %d escaped\n", inputs, failures);
    return failures == 0 && inputs > 0 ? 0 : 1;
}
