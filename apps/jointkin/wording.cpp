#include "wording.hpp"

#include <spdlog/details/log_msg.h>

#include <utility>

#include "jointkin/error.hpp"

namespace jointkin::cli {

namespace {

const char* flagOf(Setting s) {
  switch (s) {
    case Setting::None: return "";
    case Setting::AccUnit: return "--acc-unit";
    case Setting::GyrUnit: return "--gyr-unit";
    case Setting::StaticSeconds: return "--static-seconds";
    case Setting::EulerSequence: return "--euler";
    case Setting::SensorGrade: return "--grade";
    case Setting::Rate: return "--rate";
    case Setting::Duration: return "--duration";
    case Setting::Motion: return "MOTION";
    case Setting::ClockOffset: return "--clock-offset";
    case Setting::Loss: return "--loss";
    case Setting::MaxIterations: return "--max-iterations";
    case Setting::JointCenterVectors: return "--r1, --r2";
    case Setting::MaxGap: return "--max-gap";
    case Setting::SplitAtGaps: return "--split-at-gaps";
    case Setting::SensorFiles: return "--imu1, --imu2";
    case Setting::Side: return "--side";
    case Setting::CalibPose: return "--calib-pose";
    case Setting::MinHeadingExcitation: return "--min-heading-excitation";
    case Setting::MaxHeadingSigma: return "--max-heading-sigma";
    case Setting::Knees: return "--knee";
    case Setting::Lowpass: return "--lowpass";
    case Setting::BiasSegment: return "--bias-segment";
    case Setting::CalibSeconds: return "--calib-seconds";
    case Setting::AnyPose: return "--any-pose";
    case Setting::AccLag: return "--acc-lag";
    case Setting::Resample: return "--resample";
  }
  return "";
}

bool endsToken(std::string_view text, std::size_t at) {
  return at == text.size() || text[at] == ' ' || text[at] == ')' || text[at] == ':';
}

}  // namespace

std::string cliWording(std::string_view text) {
  std::string out;
  out.reserve(text.size() + 16);
  std::size_t i = 0;
  while (i < text.size()) {
    // A token starts the text or follows "(" or "/ ".
    const bool start = i == 0 || text[i - 1] == '(' ||
                       (i >= 2 && text[i - 1] == ' ' && text[i - 2] == '/');
    bool replaced = false;
    if (start) {
      for (int k = 1; k <= static_cast<int>(Setting::Resample); ++k) {  // every setting
        const Setting s = static_cast<Setting>(k);
        const std::string_view name = settingName(s);
        if (text.compare(i, name.size(), name) == 0 && endsToken(text, i + name.size()) &&
            (i > 0 || (i + name.size() < text.size() && text[i + name.size()] == ':'))) {
          out += flagOf(s);
          i += name.size();
          replaced = true;
          break;
        }
      }
    }
    if (!replaced) out += text[i++];
  }
  return out;
}

namespace {

class WordingSink : public spdlog::sinks::sink {
 public:
  explicit WordingSink(std::shared_ptr<spdlog::sinks::sink> inner) : inner_(std::move(inner)) {}
  void log(const spdlog::details::log_msg& msg) override {
    const std::string text = cliWording(std::string_view(msg.payload.data(), msg.payload.size()));
    spdlog::details::log_msg copy = msg;
    copy.payload = spdlog::string_view_t(text.data(), text.size());
    inner_->log(copy);
  }
  void flush() override { inner_->flush(); }
  void set_pattern(const std::string& pattern) override { inner_->set_pattern(pattern); }
  void set_formatter(std::unique_ptr<spdlog::formatter> f) override {
    inner_->set_formatter(std::move(f));
  }

 private:
  std::shared_ptr<spdlog::sinks::sink> inner_;
};

}  // namespace

std::shared_ptr<spdlog::sinks::sink> wordingSink(std::shared_ptr<spdlog::sinks::sink> inner) {
  return std::make_shared<WordingSink>(std::move(inner));
}

}  // namespace jointkin::cli
