// Fuzz target: a trial from arrays (trialFromArrays: the library's and the
// Python module's smooth/filter on numpy arrays). The input's first bytes
// choose the sample count, whether time stamps are given, the rate and the
// units; the rest are the arrays' doubles as raw bit patterns (so NaN, inf,
// denormals and huge values come up). What it accepts holds finite values
// within the sensors' range in SI units, strictly increasing times, n rows.
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "fuzz_common.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_arrays.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  if (size < 4) return 0;
  const std::size_t n = 1 + data[0] % 64;
  const bool with_t = data[1] & 1;
  const bool deg = data[1] & 2, in_g = data[1] & 4;
  // Rates that pass, fail and sit at the limits (and one from the bytes).
  static const double rates[8] = {100.0, 1.0, 1e5, 0.5, 2e5, -100.0, 0.0, NAN};
  double rate = rates[data[2] % 8];
  std::size_t at = 3;
  auto next = [&]() {
    double v = 0.0;
    if (at + sizeof v <= size) {
      std::memcpy(&v, data + at, sizeof v);
      at += sizeof v;
    } else if (at < size) {
      v = static_cast<double>(data[at++]) - 128.0;  // small values once the doubles run out
    }
    return v;
  };
  if (data[2] & 8) rate = next();
  std::vector<double> a[4];
  for (auto& x : a) {
    x.resize(3 * n);
    for (double& v : x) v = next();
  }
  std::vector<double> t;
  if (with_t) {
    t.resize(n);
    double now = 0.0;
    for (double& v : t) {
      // Mostly a uniform 100-Hz grid, with what the bytes add to it.
      now += 0.01;
      v = now + (at < size && (data[at] & 1) ? next() : 0.0);
    }
  }
  TrialReadOptions read = fuzz::readOptions();
  read.gyr_unit = deg ? GyrUnit::DegPerSecond : GyrUnit::RadPerSecond;
  read.acc_unit = in_g ? AccUnit::G : AccUnit::MetersPerSecond2;
  fuzz::expectOnlyJointkinErrors([&] {
    const ImuTrial tr = trialFromArrays(a[0].data(), a[1].data(), a[2].data(), a[3].data(), n, rate,
                                        with_t ? t.data() : nullptr, 0.0, "<fuzz>", read);
    if (tr.size() != n) std::abort();
    for (const auto* m : {&tr.acc1, &tr.gyr1, &tr.acc2, &tr.gyr2}) {
      if (m->cols() != static_cast<Eigen::Index>(n) || !m->allFinite()) std::abort();
    }
    // Within the physical ranges the readers enforce (text_file.hpp sensorValue).
    if (tr.gyr1.cwiseAbs().maxCoeff() > kMaxRate || tr.gyr2.cwiseAbs().maxCoeff() > kMaxRate ||
        tr.acc1.cwiseAbs().maxCoeff() > kMaxSpecificForce ||
        tr.acc2.cwiseAbs().maxCoeff() > kMaxSpecificForce) {
      std::abort();
    }
    for (std::size_t k = 1; k < tr.size(); ++k) {
      if (!(tr.t[k] > tr.t[k - 1])) std::abort();
    }
    if (!(tr.rate_hz > 0.0) || !std::isfinite(tr.rate_hz)) std::abort();
  });
  return 0;
}
