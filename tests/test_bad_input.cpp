// Bad input never yields an answer, and nothing is lost (issue 12): a table of
// bad fixtures made from the sample trial, each checked for the exit code, the
// message (with line and column where there is one), no output and no
// temporary file left, and inputs untouched.
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <sstream>

#include "jointkin/io/json_file.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

namespace fs = std::filesystem;
using test::runJointkin;
using test::TempDir;

std::string q(const std::string& s) { return "'" + s + "'"; }

/// The sample trial's lines.
std::vector<std::string> sampleLines() {
  std::istringstream in(test::readText(test::sourcePath("sample_data/sim_gait.csv")));
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}

std::string joinLines(const std::vector<std::string>& lines, const std::string& eol = "\n") {
  std::string s;
  for (const auto& l : lines) s += l + eol;
  return s;
}

/// The lines with every ',' replaced by `sep`, joined.
std::string withSeparator(std::vector<std::string> lines, char sep) {
  for (auto& l : lines) std::replace(l.begin(), l.end(), ',', sep);
  return joinLines(lines);
}

/// Sets field `col` (0-based) of line `line` (0-based, 0 = header) to `value`.
void setField(std::vector<std::string>& lines, std::size_t line, std::size_t col,
              const std::string& value) {
  std::vector<std::string> f;
  std::stringstream ss(lines[line]);
  for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
  f[col] = value;
  std::string out;
  for (std::size_t i = 0; i < f.size(); ++i) out += (i ? "," : "") + f[i];
  lines[line] = out;
}

/// A CSV text with its first column (time) t -> scale t + shift below the header.
std::string withTimes(const std::string& text, double scale, double shift = 0.0) {
  std::istringstream in(text);
  std::string out, line;
  for (long k = 0; std::getline(in, line); ++k) {
    if (k > 0) {
      const auto c = line.find(',');
      line = std::to_string(scale * std::stod(line.substr(0, c)) + shift) + line.substr(c);
    }
    out += line + "\n";
  }
  return out;
}

bool anyTempFile(const fs::path& dir) {
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().filename().string().find(".tmp.") != std::string::npos) return true;
  }
  return false;
}

struct BadCase {
  std::string name;
  std::function<std::string(const std::vector<std::string>&)> make;  ///< the trial text
  std::string command;  ///< "smooth", "filter", "info"
  int exit_code;
  std::string needle;  ///< in stderr
};

TEST(BadInput, TrialsThatAreRefusedWithLineAndColumn) {
  TempDir d;
  const std::vector<BadCase> cases = {
      {"huge cell", [](auto l) { setField(l, 1500, 5, "1e308"); return joinLines(l); }, "filter",
       2, "t.csv:1501:6: column 'gyr1_y': 1e+308 is beyond any gyroscope's range"},
      {"float sentinel",
       [](auto l) { setField(l, 1500, 1, "3.4028235e38"); return joinLines(l); }, "smooth", 2,
       "t.csv:1501:2: column 'acc1_x'"},
      {"spikes of 1e4",
       [](auto l) {
         for (std::size_t k = 500; k < l.size(); k += 500) setField(l, k, 8, "1e4");
         return joinLines(l);
       },
       "smooth", 2, "t.csv:501:9: column 'acc2_y'"},
      {"out of double range",
       [](auto l) { setField(l, 10, 3, "1e400"); return joinLines(l); }, "info", 2,
       "t.csv:11:4: column 'acc1_z': number out of range"},
      {"time in ms",
       [](auto l) {
         for (std::size_t k = 1; k < l.size(); ++k) setField(l, k, 0, std::to_string(10 * (k - 1)));
         return joinLines(l);
       },
       "info", 2, "must be in seconds"},
      {"semicolons", [](auto l) { return withSeparator(l, ';'); }, "info", 2, "separated by ';'"},
      {"bare CR", [](auto l) { return joinLines(l, "\r"); }, "info", 2, "carriage return"},
      {"upper case",
       [](auto l) {
         std::transform(l[0].begin(), l[0].end(), l[0].begin(), ::toupper);
         return joinLines(l);
       },
       "info", 2, "case-sensitive"},
      {"no line breaks", [](auto) { return std::string(2 << 20, '0'); }, "info", 2,
       "t.csv:1: line longer than 1 MiB"},
      {"NUL byte",
       [](auto l) {
         l[100][20] = '\0';
         return joinLines(l);
       },
       "info", 2, "t.csv:101:3: NUL byte"},
      {"an indented comment before the header is a comment",
       [](auto l) {
         l[0] = "   # exported by a logger\n" + l[0];
         setField(l, 5, 2, "x");
         return joinLines(l);
       },
       "info", 2, "t.csv:7:3: column 'acc1_y': not a number"},
      {"tabs", [](auto l) { return withSeparator(l, '\t'); }, "info", 2, "separated by tabs"},
      {"quoted names",
       [](auto l) {
         l[0] = "\"t\",\"acc1_x\"" + l[0].substr(l[0].find(",acc1_y"));
         return joinLines(l);
       },
       "info", 2, "quoted column names"},
      {"UTF-16",
       [](auto l) {
         std::string u = "\xFF\xFE";
         for (char ch : joinLines(l)) u += std::string(1, ch) + '\0';
         return u.substr(0, 200000);
       },
       "info", 2, "UTF-16"},
      {"DOT orientation-only export given as a sensor file",
       [](auto) {
         return std::string(
             "PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z\n1,1000,1,0,0,0\n");
       },
       "info --imu2 " + q(test::sourcePath("tests/data/formats/generic.csv")) + " --imu1", 2,
       "no Acc_X"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string trial = d.file("t.csv"), out = d.file("out.csv");
    test::writeText(trial, c.make(sampleLines()));
    const std::string before = test::readText(trial);
    const auto r = runJointkin("-q " + c.command + " " + q(trial) +
                               (c.command.rfind("info", 0) == 0 ? "" : " -o " + q(out)));
    EXPECT_EQ(r.exit_code, c.exit_code) << r.err;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_FALSE(anyTempFile(d.path()));
    EXPECT_EQ(test::readText(trial), before);
  }
}

TEST(BadInput, SaturationDeadSensorAndLowRateAreWarned) {
  TempDir d;
  auto lines = sampleLines();
  // Gyro 2 clipped at +-2 rad/s; gyro 1's x axis dead (always 0).
  for (std::size_t k = 1; k < lines.size(); ++k) {
    std::stringstream ss(lines[k]);
    std::vector<std::string> f;
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    for (int c = 10; c <= 12; ++c) {
      const double v = std::stod(f[static_cast<std::size_t>(c)]);
      if (v > 2.0) f[static_cast<std::size_t>(c)] = "2";
      if (v < -2.0) f[static_cast<std::size_t>(c)] = "-2";
    }
    f[4] = "0";
    std::string s;
    for (std::size_t i = 0; i < f.size(); ++i) s += (i ? "," : "") + f[i];
    lines[k] = s;
  }
  test::writeText(d.file("clip.csv"), joinLines(lines));
  const auto r = runJointkin("info " + q(d.file("clip.csv")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("saturates at 2"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("gyr1_x is constant"), std::string::npos) << r.err;
  const auto warnings = json::parse(r.out).at("warnings");
  EXPECT_NE(warnings.dump().find("saturates"), std::string::npos);
  // The untouched sample: no such warnings.
  const auto ok = runJointkin("info " + q(test::sourcePath("sample_data/sim_gait.csv")));
  EXPECT_EQ(ok.err.find("saturates"), std::string::npos) << ok.err;
  EXPECT_EQ(ok.err.find("spike"), std::string::npos) << ok.err;
  EXPECT_EQ(ok.err.find("constant"), std::string::npos) << ok.err;
}

TEST(BadInput, PipesSymlinksDevicesAndFullDisks) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  // A trial from a pipe is read once.
  const std::string piped = d.file("piped.json");
  const int st_pipe = std::system(("cat " + q(src) + " | '" + JOINTKIN_EXE +
                                   "' -q info /dev/stdin > " + q(piped))
                                      .c_str());
  EXPECT_EQ(st_pipe, 0);
  EXPECT_NE(test::readText(piped).find("\"samples\": 3000"), std::string::npos);
  test::CommandResult r;
  // A folder is not a trial.
  r = runJointkin("-q info " + q(d.path().string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is a folder"), std::string::npos) << r.err;
  // -o a symlink: written through, the link stays a link.
  const std::string target = d.file("target.csv"), link = d.file("link.csv");
  test::writeText(target, "old\n");
  fs::create_symlink(target, link);
  r = runJointkin("-q filter " + q(src) + " -o " + q(link));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::is_symlink(link));
  EXPECT_EQ(test::readText(target).rfind("t,", 0), 0u);
  // A device is written directly (not replaced by a regular file).
  r = runJointkin("-q joint-center " + q(src) + " -o /dev/null");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  struct stat st {};
  ASSERT_EQ(::stat("/dev/null", &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode));
  // A full disk: not exit 0.
  if (fs::exists("/dev/full")) {
    auto full = [&](const std::string& args) {
      const std::string cmd =
          std::string("'") + JOINTKIN_EXE + "' -q " + args + " > /dev/full 2>/dev/null";
      const int status = std::system(cmd.c_str());
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    };
    EXPECT_EQ(full("info " + q(src)), 2);
    EXPECT_EQ(full("filter " + q(src) + " -o -"), 2);
  }
}

TEST(BadInput, OutputsThatWouldLoseAFile) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  // pair: -o is --imu1; --imu1 and --imu2 one file.
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 3));
  test::writeSensor(s.trial, 1, d.file("a.csv"));
  test::writeSensor(s.trial, 2, d.file("b.csv"));
  const std::string before = test::readText(d.file("a.csv"));
  auto r = runJointkin("-q pair --imu1 " + q(d.file("a.csv")) + " --imu2 " + q(d.file("b.csv")) +
                       " -o " + q(d.file("a.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("refusing to overwrite"), std::string::npos) << r.err;
  EXPECT_EQ(test::readText(d.file("a.csv")), before);
  r = runJointkin("-q pair --imu1 " + q(d.file("a.csv")) + " --imu2 " + q(d.file("a.csv")) +
                  " -o " + q(d.file("p.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("same file"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d.file("p.csv")));
  r = runJointkin("-q pair --imu1 " + q(d.file("a.csv")) + " --imu2 " + q(d.file("b.csv")) +
                  " -o " + q(d.file("p.csv")) + " --rate 1e6");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  // evaluate: a reference whose time is in ms.
  test::writeText(d.file("ref_ms.csv"),
                  withTimes(test::readText(test::sourcePath("sample_data/sim_gait_ref.csv")), 1000.0));
  r = runJointkin("-q filter " + q(src) + " -o " + q(d.file("f.csv")) + " --ref " +
                  q(d.file("ref_ms.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("not in seconds"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d.file("f.csv")));
  EXPECT_FALSE(anyTempFile(d.path()));
}

// Rows 13, 19, 21, 23: options checked before computing, a stream of zeros
// on --online, a low rate warned, names that a shell would split.
TEST(BadInput, OptionsStreamsRatesAndOddNames) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  auto r = runJointkin("-q smooth " + q(src) + " -o " + q(d.file("a.csv")) + " --ref " +
                       q(d.file("missing_ref.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--ref: no such file"), std::string::npos) << r.err;
  fs::create_directories(d.path() / "folder");
  r = runJointkin("-q smooth " + q(src) + " -o " + q(d.file("a.csv")) + " --report " +
                  q(d.file("folder")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is a folder"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d.file("a.csv")));
  // "nan" for a number: CLI11's ranges let it through (NaN fails no
  // comparison); refused before anything is read.
  for (const char* opt : {"--align-window nan", "--min-heading-excitation NaN", "--jc-acc-bias -nan",
                          "--max-heading-sigma nan", "--acc-lag nan"}) {
    r = runJointkin("-q smooth " + q(src) + " -o " + q(d.file("a.csv")) + " " + opt);
    EXPECT_EQ(r.exit_code, 2) << opt;
    EXPECT_NE(r.err.find("is not a number"), std::string::npos) << opt << ": " << r.err;
    EXPECT_FALSE(fs::exists(d.file("a.csv"))) << opt;
  }
  // simulate's sampling options: the flag named, nothing written.
  for (const auto& [opt, flag] :
       {std::pair{"--acc-rate nan", "--acc-rate"}, std::pair{"--acc-rate 0.5", "--acc-rate"},
        std::pair{"--gyr-rate 0.2", "--gyr-rate"}, std::pair{"--interp cubic", "--interp"},
        std::pair{"--jitter -1", "--jitter"}, std::pair{"--acc-lag 1,2,3", "--acc-lag"},
        std::pair{"--limb --acc-lag 5", "--limb"}}) {
    r = runJointkin(std::string("-q simulate gait --duration 10 -o ") + q(d.file("sim")) + " " + opt);
    EXPECT_EQ(r.exit_code, 2) << opt;
    EXPECT_NE(r.err.find(flag), std::string::npos) << opt << ": " << r.err;
    EXPECT_FALSE(fs::exists(d.file("sim.csv"))) << opt;
  }
  // 2 MiB of zeros without a line break on the online stream: an error, not memory.
  test::writeText(d.file("zeros"), std::string(2 << 20, '\0'));
  r = runJointkin("-q filter --online", d.file("zeros"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line longer than 1 MiB"), std::string::npos) << r.err;
  // A 5 Hz trial: warned.
  auto lines = sampleLines();
  std::vector<std::string> slow = {lines[0]};
  for (std::size_t k = 1; k < lines.size(); k += 20) slow.push_back(lines[k]);
  test::writeText(d.file("slow.csv"), joinLines(slow));
  r = runJointkin("info " + q(d.file("slow.csv")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("sampling rate is low (5 Hz)"), std::string::npos) << r.err;
  // A trial whose name holds a quote and a space runs in a batch (no shell).
  fs::create_directories(d.path() / "study" / "s 1");
  fs::copy_file(src, d.path() / "study" / "s 1" / "it's a trial.csv");
  r = runJointkin("-q batch " + q(d.file("study")) + " -o " + q(d.file("out")) +
                  " --method filter");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(d.path() / "out" / "s 1" / "it's a trial_filter.csv"));
}

// The second hostile pass (issue 37): outputs planned and checked before
// anything is read, written all together or not at all; settings that would
// give a wrong answer with exit 0 refused; a spike repaired, saturation that
// dominates refused. Inputs untouched, nothing half-written, no temporaries.
TEST(BadInput, SecondHostilePassOutputsAndPlausibility) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  const std::string ref = test::sourcePath("sample_data/sim_gait_ref.csv");
  fs::copy_file(src, d.path() / "w.csv");
  const std::string w = d.file("w.csv");
  const std::string before = test::readText(w);
  auto refused = [&](const std::string& args, const std::string& needle, int code = 2) {
    const auto r = runJointkin("-q " + args);
    EXPECT_EQ(r.exit_code, code) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << args << "\n" << r.err;
    return r;
  };
  // Two names of one file; the default output's name; an input as the default output.
  refused("smooth " + q(w) + " -o " + q(d.file("a.csv")) + " --report " + q(d.path().string() + "/./a.csv"),
          "--report and -o name one file");
  EXPECT_FALSE(fs::exists(d.file("a.csv")));
  refused("smooth " + q(w) + " --report " + q(d.file("w_smooth.csv")),
          "--report and the default output name one file");
  fs::copy_file(ref, d.path() / "w_filter.csv");
  const std::string ref_before = test::readText(d.file("w_filter.csv"));
  refused("filter " + q(w) + " --ref " + q(d.file("w_filter.csv")), "refusing to overwrite it");
  EXPECT_EQ(test::readText(d.file("w_filter.csv")), ref_before);
  // Folders that do not exist, or are files: before computing, nothing left.
  refused("filter " + q(w) + " -o " + q(d.file("ok.csv")) + " --report " + q(d.file("nodir/x.json")),
          "the folder " + d.file("nodir") + " does not exist");
  refused("filter " + q(w) + " -o " + q(d.file("w.csv/x.csv")), "is not a folder");
  EXPECT_FALSE(fs::exists(d.file("ok.csv")));
  // A report that cannot be written: the angles are not left behind either.
  if (fs::exists("/dev/full")) {
    refused("filter " + q(w) + " -o " + q(d.file("ok.csv")) + " --report /dev/full", "No space left");
    EXPECT_FALSE(fs::exists(d.file("ok.csv")));
  }
  // A 251-byte name (its temporary name would pass NAME_MAX) is written.
  const std::string long_name = d.file(std::string(251, 'a') + ".csv");
  auto r = runJointkin("-q filter " + q(w) + " -o " + q(long_name));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(long_name));
  // Sensor names become file names: no '/', '..' or control characters.
  refused("smooth --imu 'x/../../escaped=" + w + "' --imu b=" + q(w), "names become file names");
  refused("smooth --imu 'a\tb=" + w + "' --imu b=" + q(w), "control character");
  // A chain: a folder as its tree file; --side against the sensors' names
  // (thigh_l, shank_l: ab/adduction and rotation flipped with exit 0 before);
  // --knee naming no joint of the chain.
  r = runJointkin("-q simulate gait --limb --duration 20 -o " + q(d.file("leg")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  refused("smooth " + q(d.file("leg.csv")) + " --tree " + q(d.path().string()), "is a folder, not a file");
  refused("smooth " + q(d.file("leg.csv")) + " --anatomical --side right",
          "knee 'thigh_l-shank_l': --side right contradicts its sensor names (left)");
  refused("smooth " + q(d.file("leg.csv")) + " --anatomical --knee pelvis-foot_l",
          "'pelvis-foot_l' is not a joint of the chain");
  EXPECT_FALSE(fs::exists(d.file("leg_thigh_l-shank_l.csv")));
  // A report may not replace simulate's truth sidecar (leg.json) without --force.
  const std::string sidecar = test::readText(d.file("leg.json"));
  refused("smooth " + q(d.file("leg.csv")) + " --report " + q(d.file("leg.json")),
          "is not a smooth or filter report");
  EXPECT_EQ(test::readText(d.file("leg.json")), sidecar);
  EXPECT_FALSE(fs::exists(d.file("leg_orientations.csv")));
  // Settings that gave a wrong answer with exit 0.
  refused("smooth " + q(w) + " -o " + q(d.file("a.csv")) + " --static-seconds 20",
          "--static-seconds: static_s 20 s holds motion");
  refused("smooth " + q(w) + " -o " + q(d.file("a.csv")) + " --lowpass 0.001",
          "--lowpass: lowpass 0.001 Hz is far below the motion's band");
  refused("filter " + q(w) + " -o " + q(d.file("a.csv")) + " --r1 0,0,0 --r2 0,0,0",
          "puts the sensor at the joint centre");
  refused("smooth " + q(w) + " -o " + q(d.file("a.csv")) + " --bias-segment 0.01",
          "--bias-segment: bias_segment_s 0.01 s");
  EXPECT_FALSE(fs::exists(d.file("a.csv")));
  // One accelerometer sample of 400 m/s^2: repaired (it moved r1 by 0.66 m).
  auto lines = sampleLines();
  setField(lines, 1500, 1, "400");
  test::writeText(d.file("spike.csv"), joinLines(lines));
  r = runJointkin("smooth " + q(d.file("spike.csv")) + " -o " + q(d.file("spike_out.csv")) + " --ref " +
                  q(ref) + " --report " + q(d.file("spike.json")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("replace each by the mean of its neighbours"), std::string::npos) << r.err;
  const double err = json::parseFile(d.file("spike.json")).at("evaluation").at("error_angle_deg").at("rms").get<double>();
  EXPECT_LT(err, 0.5);
  // Sensor 2's gyro clipped at +-2 rad/s (113 deg RMS with exit 0 before).
  lines = sampleLines();
  for (std::size_t k = 1; k < lines.size(); ++k) {
    for (std::size_t c = 10; c <= 12; ++c) {
      std::stringstream ss(lines[k]);
      std::vector<std::string> f;
      for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
      const double v = std::stod(f[c]);
      if (std::abs(v) > 2.0) setField(lines, k, c, v > 0 ? "2" : "-2");
    }
  }
  test::writeText(d.file("clip.csv"), joinLines(lines));
  refused("filter " + q(d.file("clip.csv")) + " -o " + q(d.file("a.csv")), "sensor 2's gyro saturates on", 1);
  EXPECT_FALSE(fs::exists(d.file("a.csv")));
  EXPECT_EQ(test::readText(w), before);
  EXPECT_FALSE(anyTempFile(d.path()));
}

// Batch (issue 37): a trial that is a link keeps its place in the study (its
// outputs went beside the link's target, overwriting a file there); links to
// nothing and FIFOs named *.csv are rows, not silence; two recordings that map
// to one trial name are refused before anything runs.
TEST(BadInput, BatchLinksFifosAndCollidingNames) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  fs::create_directories(d.path() / "study" / "s1");
  fs::create_directories(d.path() / "elsewhere");
  fs::copy_file(src, d.path() / "elsewhere" / "walk.csv");
  test::writeText(d.file("elsewhere/walk_filter.csv"), "unrelated\n");
  fs::create_symlink(d.path() / "elsewhere" / "walk.csv", d.path() / "study" / "s1" / "walk.csv");
  fs::create_symlink(d.path() / "nowhere.csv", d.path() / "study" / "s1" / "dangling.csv");
  ASSERT_EQ(::mkfifo(d.file("study/s1/fifo.csv").c_str(), 0600), 0);
  auto r = runJointkin("-q batch " + q(d.file("study")) + " -o " + q(d.file("out")) + " --method filter");
  EXPECT_EQ(r.exit_code, 1) << r.err;  // two failed rows
  EXPECT_EQ(test::readText(d.file("elsewhere/walk_filter.csv")), "unrelated\n");
  EXPECT_TRUE(fs::exists(d.path() / "out" / "s1" / "walk_filter.csv"));
  const std::string summary = test::readText(d.file("out/summary.csv"));
  EXPECT_NE(summary.find("s1,walk,3000"), std::string::npos) << summary;
  EXPECT_NE(summary.find("s1,dangling,0,0,filter,0,,,,,,\"failed: not a regular file"), std::string::npos) << summary;
  EXPECT_NE(summary.find("s1,fifo,"), std::string::npos) << summary;
  // Paired recordings: thigh_walk / shank_walk and walk_thigh / walk_shank are both "walk".
  const auto sim = sim::simulate(test::simOptions("gait", 20, "good", 3));
  fs::create_directories(d.path() / "pairs" / "s1");
  for (const char* stem : {"pairs/s1/thigh_walk.csv", "pairs/s1/walk_thigh.csv"}) test::writeSensor(sim.trial, 1, d.file(stem));
  for (const char* stem : {"pairs/s1/shank_walk.csv", "pairs/s1/walk_shank.csv"}) test::writeSensor(sim.trial, 2, d.file(stem));
  r = runJointkin("-q batch " + q(d.file("pairs")) + " --imu1-tag thigh --imu2-tag shank -o " + q(d.file("pout")));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("maps to the trial name s1/walk"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d.file("pout")));
}

// Messages of the second hostile pass: the flag, file, line and column named,
// the right exit code, the cause said.
TEST(BadInput, SecondHostilePassMessages) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  auto expect = [&](const std::string& args, int code, const std::string& needle) {
    const auto r = runJointkin("-q " + args);
    EXPECT_EQ(r.exit_code, code) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << args << "\n" << r.err;
  };
  // cycles: an empty period range is bad usage (exit 1 before).
  expect("filter " + q(src) + " -o " + q(d.file("f.csv")), 0, "");
  expect("cycles " + q(d.file("f.csv")) + " --min-period 5 --max-period 1", 2, "--min-period: must be below --max-period");
  // pair --rate below 1 Hz: named (was "do not overlap").
  const auto sim = sim::simulate(test::simOptions("gait", 30, "good", 3));
  test::writeSensor(sim.trial, 1, d.file("a.csv"));
  test::writeSensor(sim.trial, 2, d.file("b.csv"));
  expect("pair --imu1 " + q(d.file("a.csv")) + " --imu2 " + q(d.file("b.csv")) + " -o " + q(d.file("p.csv")) +
             " --rate 0.5", 2, "--rate");
  // Per-sensor time stamps in ms: said so (was "0.1 Hz", then "do not overlap").
  test::writeSensor(sim.trial, 1, d.file("ms.csv"));
  test::writeText(d.file("ms.csv"), withTimes(test::readText(d.file("ms.csv")), 1000.0));
  expect("smooth --imu1 " + q(d.file("ms.csv")) + " --imu2 " + q(d.file("b.csv")), 2, "is the column in ms or us?");
  // A binary file is not "UTF-16 encoded"; a per-sensor export in UTF-16 is.
  expect("info /bin/ls", 2, "a binary file, not a CSV");
  {
    const std::string utf8 = test::readText(d.file("a.csv"));
    std::string utf16 = "\xFF\xFE";
    for (char c : utf8) utf16 += std::string(1, c) + '\0';
    test::writeText(d.file("u16.csv"), utf16);
  }
  expect("smooth --imu1 " + q(d.file("u16.csv")) + " --imu2 " + q(d.file("b.csv")), 2,
         "u16.csv:1: the file looks UTF-16 encoded");
  // A knee calibration with a number beyond double's range: its line and column.
  test::writeText(d.file("k.json"), "{\n  \"a\": [1,\n 1e400]}\n");
  expect("smooth " + q(src) + " -o " + q(d.file("k.csv")) + " --anatomical --side left --knee-calibration " +
             q(d.file("k.json")), 2, "k.json:3:2: invalid JSON: number overflow");
  // An -o path beyond PATH_MAX: bad input, not an internal error.
  std::string deep = d.path().string();
  while (deep.size() < 4200) deep += "/sub";
  expect("filter " + q(src) + " -o " + q(deep + "/x.csv"), 2, "longer than 4095 bytes");
  // evaluate --anatomical against a truth 1000 s later: the file and both spans named.
  expect("smooth " + q(src) + " -o " + q(d.file("an.csv")) + " --anatomical --side left", 0, "");
  test::writeText(d.file("late_truth.csv"),
                  withTimes(test::readText(test::sourcePath("sample_data/sim_gait_truth.csv")), 1.0, 1000.0));
  expect("evaluate --anatomical " + q(d.file("an.csv")) + " --ref " + q(d.file("late_truth.csv")), 2,
         "late_truth.csv: only 0 of its samples match the angles in time: the reference spans 1000");
  EXPECT_FALSE(anyTempFile(d.path()));
}

// SIGTERM while an output is being written: the temporary file goes too.
TEST(BadInput, TerminatedWriteLeavesNoTemporaryFile) {
  TempDir d;
  test::writeText(d.file("run.sh"),
                  "cd " + q(d.path().string()) + " || exit 9\n'" + std::string(JOINTKIN_EXE) +
                      "' -q simulate gait --duration 8000 -o big & p=$!\n"
                      "while kill -0 $p 2>/dev/null; do\n"
                      "  if ls | grep -q '\\.tmp\\.'; then kill -TERM $p; break; fi\n"
                      "  sleep 0.01\n"
                      "done\n"
                      "wait $p\n");
  const int status = std::system(("sh " + q(d.file("run.sh")) + " 2>/dev/null").c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGTERM) << "terminated while writing";
  EXPECT_FALSE(anyTempFile(d.path()));
}

// SIGTERM during a batch: the running trial stops, the summary of what ran is
// written, exit 128 + 15, no temporary file left, the trials' logs say why.
TEST(BadInput, TerminatedBatchStopsCleanly) {
  TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 60, "good", 4));
  for (int i = 0; i < 8; ++i) {
    fs::create_directories(d.path() / "study" / "s1");
    sim::writeSimulation(s, d.file("study/s1/t" + std::to_string(i)));
  }
  const std::string out = d.file("out");
  test::writeText(d.file("run.sh"), "'" + std::string(JOINTKIN_EXE) + "' -q batch " +
                                        q(d.file("study")) + " -o " + q(out) +
                                        " -j 1 & p=$!; sleep 1; kill -TERM $p; wait $p\n");
  const int status = std::system(("sh " + q(d.file("run.sh")) + " 2>/dev/null").c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGTERM);
  const std::string csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("interrupted"), std::string::npos) << csv;
  EXPECT_FALSE(anyTempFile(d.path()));
  // The interrupted trials' logs say so: a summary made later from the
  // folder (a Slurm task's, scripts/slurm_array.sh) gives the same reason.
  fs::remove(out + "/summary.csv");
  test::runJointkin("-q batch " + q(d.file("study")) + " --summarize " + q(out));
  EXPECT_NE(test::readText(out + "/summary.csv").find("interrupted (signal 15)"), std::string::npos);
}

}  // namespace
}  // namespace jointkin
