#include "progress.h"

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>

namespace femo {
namespace {
std::atomic<bool> gInterrupted{false};
extern "C" void onSigint(int) {
    gInterrupted = true;
}
}  // namespace

Progress::Progress(Mode mode) : mode_(mode) {
    if (mode_ == Mode::Auto) mode_ = isatty(STDERR_FILENO) ? Mode::Bar : Mode::Lines;
}

Progress::~Progress() {
    if (mode_ == Mode::Bar && !task_.empty()) std::fputc('\n', stderr);
}

void Progress::installSignalHandler() {
    std::signal(SIGINT, onSigint);
}
bool Progress::interruptRequested() {
    return gInterrupted.load();
}

void Progress::start(const char* name) {
    task_ = name ? name : "working";
    lastPercent_ = -2;
    started_ = std::chrono::steady_clock::now();
    if (mode_ == Mode::Lines) std::fprintf(stderr, "femo: %s ...\n", task_.c_str());
    draw(0, true);
}

void Progress::end() {
    const double s = secondsSince(started_);
    if (mode_ == Mode::Bar) {
        std::fprintf(stderr, "\r\033[K%-40s done (%.2f s)\n", task_.c_str(), s);
    } else if (mode_ == Mode::Lines) {
        std::fprintf(stderr, "femo: %s done (%.2f s)\n", task_.c_str(), s);
    }
    task_.clear();
}

bool Progress::wasInterrupted(int percent) {
    draw(percent, false);
    return gInterrupted.load();
}

void Progress::draw(int percent, bool force) {
    if (mode_ != Mode::Bar || task_.empty()) return;
    const auto now = std::chrono::steady_clock::now();
    if (!force && (percent == lastPercent_ || now - lastDraw_ < std::chrono::milliseconds(100))) {
        return;
    }
    lastDraw_ = now;
    lastPercent_ = percent;
    constexpr int width = 30;
    char bar[width + 1];
    const int filled = percent < 0 ? 0 : percent * width / 100;
    for (int i = 0; i < width; ++i) bar[i] = i < filled ? '#' : '.';
    bar[width] = 0;
    if (percent < 0) {
        std::fprintf(stderr, "\r\033[K%-40s [%s]", task_.c_str(), bar);
    } else {
        std::fprintf(stderr, "\r\033[K%-40s [%s] %3d%%", task_.c_str(), bar, percent);
    }
    std::fflush(stderr);
}

}  // namespace femo
