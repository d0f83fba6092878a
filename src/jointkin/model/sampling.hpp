// jointkin: channels that were sampled at a native rate of their own and
// interpolated onto the trial's grid, as some recorders and exports deliver
// them (an accelerometer at 25 Hz and a gyro at 50 Hz written out at 100 Hz).
//
// Detection from the samples alone. Linear interpolation between native
// samples makes a channel piecewise linear: its second difference
// x[k+1] - 2 x[k] + x[k-1] vanishes (to the file's digits) wherever three
// grid samples lie between the same two native ones, and is non-zero only
// around each native instant. Sample-and-hold makes it piecewise constant:
// the first difference vanishes between native samples. So the native
// instants are the runs of non-vanishing differences; their count over the
// span they cover is the native rate. A channel counts as resampled only
// when, over the samples where it moves, at least 30 % of the differences
// vanish and the runs come at regular spacings (the spread of the spacing
// within 1.5 grid samples of its mean, at most 90 % of the grid rate): a
// quantized channel's flat stretches are neither.
//
// Why it matters (paper eq. 4): the link compares the accelerometer with
// terms made from the gyro (K r) sample by sample, so both must carry the
// same filter. Linear interpolation from f_n acts on a channel as its
// triangle kernel (half-width 1/f_n; response sinc^2(f/f_n), -12 % at
// 5 Hz from 25.8 Hz), sample-and-hold as a box of 1/f_n (sinc(f/f_n) and
// a delay of half a native sample). applySamplingKernel() gives a
// resampled accelerometer's kernel to its sensor's angular acceleration
// (DerivativeOptions::acc1/2; opt-in, PipelineOptions::equalize_bands).
#pragma once

#include <array>
#include <string>

#include <Eigen/Core>

#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

struct ChannelSampling {
  /// "native" (not resampled, or not told), "linear" or "hold".
  std::string kind = "native";
  double native_hz = 0.0;        ///< the estimated native rate (0 when native) [Hz]
  double flat_fraction = 0.0;    ///< vanishing differences among the moving samples
  /// Native samples the channel was interpolated again through
  /// (reinterpolate()); 0: used as delivered.
  std::size_t knots = 0;
  std::string interpolant;  ///< "spline" or "bessel" when knots > 0
  bool resampled() const { return kind != "native"; }
};

struct SensorSampling {
  ChannelSampling acc, gyr;
};

struct TrialSampling {
  SensorSampling sensor1, sensor2;
  bool any() const {
    return sensor1.acc.resampled() || sensor1.gyr.resampled() || sensor2.acc.resampled() ||
           sensor2.gyr.resampled();
  }
};

/// One channel (3 x n at rate_hz) as described above.
ChannelSampling detectSampling(const Eigen::Matrix3Xd& x, double rate_hz);

TrialSampling detectSampling(const ImuTrial& trial);

/// x (3 x n at rate_hz) through the kernel of a channel resampled as `c`
/// says (the triangle of linear interpolation, the box of sample-and-
/// hold); x itself when c is native.
Eigen::Matrix3Xd applySamplingKernel(const Eigen::Matrix3Xd& x, const ChannelSampling& c,
                                     double rate_hz);

/// A resampled channel interpolated again from its native samples: those
/// recovered from the grid (linear: where the lines between kinks meet;
/// hold: each step, at the middle of its grid interval) and passed through
/// by a cubic: a natural cubic spline, whose error on a band well inside
/// the native Nyquist falls as the fourth power of the native interval
/// instead of the square (linear), or, where that predicts held-out native
/// samples worse (content near the native Nyquist, aliased impacts: the
/// spline rings), the local Bessel cubic. x itself when c is native or the
/// native samples cannot be told apart. Fills c.knots and c.interpolant.
Eigen::Matrix3Xd reinterpolate(const Eigen::Matrix3Xd& x, ChannelSampling& c);

/// The trial with every resampled channel of `s` interpolated again
/// (reinterpolate()); fills each channel's knots.
ImuTrial reinterpolate(const ImuTrial& trial, TrialSampling& s);

/// Half-width of shiftKernel's weights [samples].
inline constexpr int kShiftKernelHalf = 12;

/// The weights that read a series `shift` samples on, band-limited: a
/// Hann-windowed sinc low-pass at `cutoff` cycles per sample (its spectrum
/// ends about 0.08 above, below Nyquist for a cutoff up to 0.42), centred
/// on the shift: x(floor(shift) + m - kShiftKernelHalf) weighs w[m], unit
/// gain at 0 Hz. Its magnitude response is the same for every shift and
/// its delay is the shift at every frequency it passes; linear
/// interpolation's is neither (between two samples it averages, more so
/// the higher the frequency).
struct ShiftKernel {
  std::array<double, 2 * kShiftKernelHalf + 2> w{};
  int base = 0;  ///< floor(shift)
  /// The shifted value: sum over m of w[m] x(base + m - kShiftKernelHalf),
  /// x(o) = at(o), the series' column o samples from the one read.
  template <class At>
  Eigen::Vector3d apply(const At& at) const {
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    for (int m = 0; m < 2 * kShiftKernelHalf + 2; ++m) {
      v.noalias() += w[static_cast<std::size_t>(m)] * at(base + m - kShiftKernelHalf);
    }
    return v;
  }
};
ShiftKernel shiftKernel(double shift, double cutoff);

/// The trial with each sensor's accelerometer advanced by its lag behind
/// its gyro [s] (its sample at t becomes the one at t + lag, read by
/// shiftKernel at 0.4 cycles per sample; held at the ends).
ImuTrial shiftAccelerometers(const ImuTrial& trial, double lag1_s, double lag2_s);

}  // namespace jointkin
