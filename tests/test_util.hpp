// jointkin tests: shared helpers (temporary folders, files, running the CLI).
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"
#include "jointkin/simulate/simulator.hpp"

namespace jointkin::test {

namespace fs = std::filesystem;

/// Tolerances named once.
inline constexpr double kTolQuat = 1e-9;

/// A fresh temporary folder removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "jointkin_test_XXXXXX").string();
    char* p = mkdtemp(tmpl.data());
    if (!p) throw std::runtime_error("mkdtemp failed");
    path_ = p;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

inline void writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

inline std::string readText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct CommandResult {
  int exit_code = -1;
  std::string out;  ///< stdout
  std::string err;  ///< stderr
};

/// Runs the jointkin executable with `args` (a shell-quoted string).
inline CommandResult runJointkin(const std::string& args, const std::string& stdin_file = "") {
  TempDir tmp;
  const std::string out = tmp.file("out"), err = tmp.file("err");
  std::string cmd =
      std::string("'") + JOINTKIN_EXE + "' " + args + " >'" + out + "' 2>'" + err + "'";
  if (!stdin_file.empty()) cmd += " <'" + stdin_file + "'";
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = readText(out);
  r.err = readText(err);
  return r;
}

/// Where the repository's files are (sample_data/, tests/data/).
inline std::string sourcePath(const std::string& rel) {
  return (fs::path(JOINTKIN_SOURCE_DIR) / rel).string();
}

/// Simulator options for tests (dof 0 = the motion's own).
inline sim::SimulationOptions simOptions(const std::string& motion, double duration_s,
                                         const std::string& grade = "good",
                                         unsigned long long seed = 1, double rate_hz = 100.0,
                                         int dof = 0) {
  sim::SimulationOptions o;
  o.motion = motion;
  o.duration_s = duration_s;
  o.rate_hz = rate_hz;
  o.seed = seed;
  o.dof = dof;
  o.grade_name = grade;
  o.grade = sim::SensorGrade::named(grade);
  return o;
}

/// Rotation angle between two quaternions [deg], sign-invariant.
inline double angleDeg(const Quat& a, const Quat& b) { return rotationAngle(a, b) * kDegPerRad; }

/// Writes sensor `s` (1 or 2) of a trial as a generic per-sensor CSV: every
/// `step`-th sample, `offset` added to t, samples `drop` left out.
inline void writeSensor(const ImuTrial& tr, int s, const std::string& path, std::size_t step = 1,
                        double offset = 0.0, const std::vector<std::size_t>& drop = {}) {
  std::string out = "t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n";
  const Eigen::Matrix3Xd& a = s == 1 ? tr.acc1 : tr.acc2;
  const Eigen::Matrix3Xd& g = s == 1 ? tr.gyr1 : tr.gyr2;
  for (std::size_t k = 0; k < tr.size(); k += step) {
    if (std::find(drop.begin(), drop.end(), k) != drop.end()) continue;
    const auto c = static_cast<Eigen::Index>(k);
    appendNumber(out, tr.t[k] + offset, 15);
    for (const Eigen::Matrix3Xd* m : {&a, &g}) {
      for (int i = 0; i < 3; ++i) {
        out += ',';
        appendNumber(out, (*m)(i, c), 15);
      }
    }
    out += '\n';
  }
  writeText(path, out);
}

/// Expects read() to throw an InputError naming `path`, `line` and `column`
/// (column < 0: any) whose one-line message contains `text`.
template <typename Read>
void expectInputError(Read read, const std::string& path, long line, long column,
                      const std::string& text) {
  try {
    read();
    ADD_FAILURE() << "no error for " << path;
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_EQ(e.line(), line) << e.what();
    if (column >= 0) {
      EXPECT_EQ(e.column(), column) << e.what();
    }
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "one line";
  }
}

}  // namespace jointkin::test
