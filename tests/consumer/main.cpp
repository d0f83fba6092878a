// consumer TRIAL.csv: the smoother's angles CSV on stdout, r1 on stderr.
#include <jointkin/jointkin.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer TRIAL.csv\n");
    return 2;
  }
  try {
    const jointkin::ImuTrial trial = jointkin::readTrialCsv(argv[1]);
    const jointkin::JointAngles a = jointkin::smooth(trial);
    jointkin::writeAnglesCsv("-", jointkin::anglesTable(a));
    const jointkin::Vec3& r1 = a.calibration.r1;
    std::fprintf(stderr, "jointkin %s: %zu samples, r1 = %.4f %.4f %.4f m\n", jointkin::version(),
                 a.t.size(), r1.x(), r1.y(), r1.z());
    return 0;
  } catch (const jointkin::InputError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  } catch (const jointkin::Error& e) {
    std::fprintf(stderr, "estimation failed: %s\n", e.what());
    return 1;
  }
}
