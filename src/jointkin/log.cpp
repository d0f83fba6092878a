#include "jointkin/log.hpp"

#include <spdlog/sinks/stdout_sinks.h>

namespace jointkin {

namespace {

std::shared_ptr<spdlog::logger> defaultLogger() {
  auto l = std::make_shared<spdlog::logger>("jointkin",
                                            std::make_shared<spdlog::sinks::stderr_sink_mt>());
  l->set_pattern("jointkin: %l: %v");
  l->set_level(spdlog::level::warn);
  return l;
}

std::shared_ptr<spdlog::logger>& current() {
  static std::shared_ptr<spdlog::logger> l = defaultLogger();
  return l;
}

}  // namespace

spdlog::logger& logger() { return *current(); }

void setLogger(std::shared_ptr<spdlog::logger> l) { current() = l ? std::move(l) : defaultLogger(); }

namespace {
thread_local std::function<bool()> t_interrupt_check;
}  // namespace

void setInterruptCheck(std::function<bool()> check) { t_interrupt_check = std::move(check); }

bool interruptRequested() { return t_interrupt_check && t_interrupt_check(); }

}  // namespace jointkin
