// jointkin: where a run's time and memory go, stage by stage.
//
// A run (PipelineResult, a chain's) owns a StageProfile and makes it the
// current one of its thread (ProfileScope); the worker pool hands the
// current one to its workers (parallel.hpp), so a stage timed on a worker
// counts for the run that started it, also when a batch runs trials side
// by side. Stages are the leaves of the work (a solve, a fit, a pass),
// not nested: their seconds are thread-seconds, and stages that ran
// concurrently (the smoother's windows) add up to more than the wall time.
#pragma once

#include <chrono>
#include <mutex>
#include <string>
#include <vector>

namespace jointkin {

struct StageTime {
  std::string stage;
  double seconds = 0.0;  ///< summed over calls and threads
  int calls = 0;
  /// The process's peak resident set when the stage last ended [MB]
  /// (process-wide: in a batch of parallel trials, theirs together).
  double peak_rss_mb = 0.0;
};

class StageProfile {
 public:
  StageProfile() = default;
  StageProfile(const StageProfile& o) : stages_(o.stages()) {}
  StageProfile& operator=(const StageProfile& o) {
    if (this != &o) {
      std::vector<StageTime> s = o.stages();
      std::lock_guard<std::mutex> lock(m_);
      stages_ = std::move(s);
    }
    return *this;
  }
  void add(const char* stage, double seconds, double peak_rss_mb);
  /// In the order the stages first ended.
  std::vector<StageTime> stages() const;

 private:
  mutable std::mutex m_;
  std::vector<StageTime> stages_;
};

/// The calling thread's current profile (nullptr: stages are not recorded).
StageProfile* currentProfile();
void setCurrentProfile(StageProfile* p);

/// Makes `p` the thread's current profile for the scope's life.
class ProfileScope {
 public:
  explicit ProfileScope(StageProfile* p) : previous_(currentProfile()) { setCurrentProfile(p); }
  ~ProfileScope() { setCurrentProfile(previous_); }
  ProfileScope(const ProfileScope&) = delete;
  ProfileScope& operator=(const ProfileScope&) = delete;

 private:
  StageProfile* previous_;
};

/// Times its scope as `stage` of the thread's current profile.
class StageTimer {
 public:
  explicit StageTimer(const char* stage)
      : stage_(stage), profile_(currentProfile()), t0_(std::chrono::steady_clock::now()) {}
  ~StageTimer();
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  const char* stage_;
  StageProfile* profile_;
  std::chrono::steady_clock::time_point t0_;
};

/// The process's peak resident set so far [MB] (getrusage; 0 where unknown).
double peakRssMb();

}  // namespace jointkin
