#include "jointkin/profile.hpp"

#include <sys/resource.h>

namespace jointkin {

namespace {
thread_local StageProfile* t_profile = nullptr;
}  // namespace

void StageProfile::add(const char* stage, double seconds, double peak_rss_mb) {
  std::lock_guard<std::mutex> lock(m_);
  for (StageTime& s : stages_) {
    if (s.stage == stage) {
      s.seconds += seconds;
      ++s.calls;
      s.peak_rss_mb = peak_rss_mb;
      return;
    }
  }
  stages_.push_back({stage, seconds, 1, peak_rss_mb});
}

std::vector<StageTime> StageProfile::stages() const {
  std::lock_guard<std::mutex> lock(m_);
  return stages_;
}

StageProfile* currentProfile() { return t_profile; }
void setCurrentProfile(StageProfile* p) { t_profile = p; }

StageTimer::~StageTimer() {
  if (!profile_) return;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  profile_->add(stage_, s, peakRssMb());
}

double peakRssMb() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0.0;
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

}  // namespace jointkin
