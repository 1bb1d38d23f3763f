/// @file progress.h
/// @brief Progress/interrupt object in OpenVDB's util::NullInterrupter shape.
///
/// Long operations are templated on an interrupter type with start(name), end() and
/// wasInterrupted(percent). femo::Progress draws a bar on a terminal, plain lines in a log, or
/// nothing when quiet; it reports interruption after SIGINT.
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <string>

#include "error.h"

namespace femo {

/// @brief Seconds of the steady clock since @a t0 (the stages' timing reports).
inline double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

class Progress : public openvdb::util::NullInterrupter {
  public:
    enum class Mode { Auto, Bar, Lines, Quiet };
    explicit Progress(Mode mode = Mode::Auto);
    ~Progress() override;

    /// @brief Begin a named task (nested calls are shown as "outer / inner").
    void start(const char* name = nullptr) override;
    /// @brief End the current task.
    void end() override;
    /// @brief Update the bar with @a percent (0-100, or -1 for "busy") and tell whether the
    /// user asked to stop (SIGINT).
    bool wasInterrupted(int percent = -1) override;

    /// @brief Install a SIGINT handler that makes wasInterrupted() return true.
    static void installSignalHandler();
    /// @brief True once SIGINT has been received.
    static bool interruptRequested();

  private:
    void draw(int percent, bool force);
    Mode mode_;
    std::string task_;
    int lastPercent_ = -2;
    std::chrono::steady_clock::time_point started_, lastDraw_;
};

/// @brief Makes an interrupter safe to poll from many threads: calls to wasInterrupted() are
/// serialised, start()/end() are dropped when @a forwardTasks is false (concurrent tasks would
/// nest wrongly in a bar), and the percentage shown is the one set with setPercent() when it is
/// not negative (a parallel loop's chunk index says nothing of the whole).
class SerialInterrupter : public openvdb::util::NullInterrupter {
  public:
    explicit SerialInterrupter(openvdb::util::NullInterrupter* inner, bool forwardTasks = false)
        : inner_(inner), forwardTasks_(forwardTasks) {}
    void start(const char* name = nullptr) override {
        if (inner_ && forwardTasks_) inner_->start(name);
    }
    void end() override {
        if (inner_ && forwardTasks_) inner_->end();
    }
    bool wasInterrupted(int percent = -1) override {
        if (!inner_) return false;
        std::lock_guard<std::mutex> lock(mutex_);
        const int fixed = percent_.load();
        return inner_->wasInterrupted(fixed >= 0 ? fixed : percent);
    }
    /// @brief Percentage shown from now on (-1: the callers').
    void setPercent(int percent) { percent_ = percent; }

  private:
    openvdb::util::NullInterrupter* inner_;
    bool forwardTasks_;
    std::mutex mutex_;
    std::atomic<int> percent_{-1};
};

/// @brief Throw femo::Interrupted if @a interrupter (may be null) reports an interruption.
template <typename InterrupterT>
inline void checkInterrupt(InterrupterT* interrupter, int percent = -1) {
    if (interrupter && interrupter->wasInterrupted(percent)) {
        throw femo::Interrupted("", "interrupted");
    }
}

}  // namespace femo
