// The Python module `jointkin` (pybind11): the public C++ API on numpy
// arrays. docs/python.md has the reference and a worked example.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <spdlog/details/null_mutex.h>
#include <spdlog/sinks/base_sink.h>

#include <mutex>
#include <sstream>

#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/reference_csv.hpp"
#include "jointkin/jointkin.hpp"
#include "jointkin/log.hpp"

namespace py = pybind11;
using namespace jointkin;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// A computation without the GIL that still hears Ctrl-C: between the
/// smoother's iterations the library asks (setInterruptCheck), the GIL is
/// taken for a moment and Python's signal handlers run; a KeyboardInterrupt
/// stops the computation (Interrupted, raised as KeyboardInterrupt).
class ComputeScope {
 public:
  ComputeScope() {
    setInterruptCheck([] {
      py::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() == 0) return false;
      PyErr_Clear();  // raised again as KeyboardInterrupt once the computation has unwound
      return true;
    });
  }
  ~ComputeScope() { setInterruptCheck(nullptr); }
  ComputeScope(const ComputeScope&) = delete;
  ComputeScope& operator=(const ComputeScope&) = delete;

 private:
  py::gil_scoped_release release_;
};

/// An (n, 3) array (or (3,) for n = 1) of `what`; throws ValueError.
Array rows3(const py::handle& obj, const char* what, std::size_t* n) {
  if (py::isinstance<py::array>(obj)) {
    // forcecast would turn booleans, strings, dates and complex numbers into
    // doubles without a word (a boolean acc1 ran to a 140-deg answer).
    const char kind = py::reinterpret_borrow<py::array>(obj).dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u') {
      throw py::type_error(std::string(what) + ": an array of dtype kind '" + std::string(1, kind) +
                           "' (" + py::str(py::reinterpret_borrow<py::array>(obj).dtype()).cast<std::string>() +
                           "); expected real numbers (float or int)");
    }
  }
  Array a = Array::ensure(obj);
  if (!a) throw py::value_error(std::string(what) + ": not an array of numbers");
  if (a.ndim() == 1 && a.shape(0) == 3) a = a.reshape({py::ssize_t(1), py::ssize_t(3)});
  if (a.ndim() != 2 || a.shape(1) != 3) {
    throw py::value_error(std::string(what) + ": expected shape (n, 3)");
  }
  if (*n == 0) *n = static_cast<std::size_t>(a.shape(0));
  if (static_cast<std::size_t>(a.shape(0)) != *n) {
    throw py::value_error(std::string(what) + ": " + std::to_string(a.shape(0)) +
                          " rows, the other arrays have " + std::to_string(*n));
  }
  return a;
}

std::optional<Vec3> vec3(const py::object& obj, const char* what) {
  if (obj.is_none()) return std::nullopt;
  Array a = Array::ensure(obj);
  if (!a || a.size() != 3) throw py::value_error(std::string(what) + ": expected 3 numbers");
  const Vec3 v(a.data()[0], a.data()[1], a.data()[2]);
  if (!v.allFinite()) throw py::value_error(std::string(what) + ": not finite");
  return v;
}

py::array_t<double> matrix(const std::vector<Quat>& q) {
  py::array_t<double> out({static_cast<py::ssize_t>(q.size()), py::ssize_t(4)});
  auto m = out.mutable_unchecked<2>();
  for (std::size_t k = 0; k < q.size(); ++k) {
    const auto w = quatToWxyz(q[k]);
    for (int i = 0; i < 4; ++i) m(static_cast<py::ssize_t>(k), i) = w[static_cast<std::size_t>(i)];
  }
  return out;
}

py::array_t<double> matrix(const std::vector<Vec3>& v, double scale = 1.0) {
  py::array_t<double> out({static_cast<py::ssize_t>(v.size()), py::ssize_t(3)});
  auto m = out.mutable_unchecked<2>();
  for (std::size_t k = 0; k < v.size(); ++k) {
    for (int i = 0; i < 3; ++i) m(static_cast<py::ssize_t>(k), i) = scale * v[k][i];
  }
  return out;
}

py::array_t<double> vector(const Vec3& v) { return py::array_t<double>(3, v.data()); }

py::object pyJson(const Json& j) {
  return py::module_::import("json").attr("loads")(json::dump(j, -1));
}

TrialReadOptions readOptions(const std::string& acc_unit, const std::string& gyr_unit,
                             bool resample, double time_tolerance) {
  TrialReadOptions r;
  r.acc_unit = parseAccUnit(acc_unit);
  r.gyr_unit = parseGyrUnit(gyr_unit);
  r.acc_unit_given = r.gyr_unit_given = true;
  r.resample = resample;
  r.time_tolerance = time_tolerance;
  return r;
}

double asCutoff(const py::handle& v, const char* what) {
  if (py::isinstance<py::str>(v)) {
    const std::string s = v.cast<std::string>();
    if (s == "auto") return -1.0;
    if (s == "off") return 0.0;
    throw py::value_error(std::string(what) + ": 'auto', 'off' or a cut-off in Hz");
  }
  const double x = v.cast<double>();
  if (!(x >= 0.0) || !std::isfinite(x)) throw py::value_error(std::string(what) + ": >= 0 Hz");
  return x;
}

void applyOption(EstimateOptions& o, PipelineOptions& p, const std::string& k, const py::handle& v,
                 std::optional<std::pair<double, double>>& calib_pose,
                 std::optional<KneeCalibration>& given, bool& any_pose);
void finishOptions(EstimateOptions& o, const std::optional<std::pair<double, double>>& calib_pose,
                   const std::optional<KneeCalibration>& given, bool any_pose);

/// The estimators' keyword options (docs/python.md lists them).
void applyOptions(EstimateOptions& o, const py::kwargs& kw) {
  PipelineOptions& p = o.pipeline;
  std::optional<std::pair<double, double>> calib_pose;
  std::optional<KneeCalibration> given;
  bool any_pose = false;
  for (const auto& item : kw) {
    const std::string k = item.first.cast<std::string>();
    const py::handle v = item.second;
    try {
      applyOption(o, p, k, v, calib_pose, given, any_pose);
    } catch (const py::cast_error&) {
      // pybind's "Unable to cast ..." without the keyword.
      throw py::type_error(k + ": " + py::str(py::type::of(v).attr("__name__")).cast<std::string>() +
                           " " + py::repr(v).cast<std::string>() + " is not of the type this option takes");
    }
  }
  finishOptions(o, calib_pose, given, any_pose);
}

void applyOption(EstimateOptions& o, PipelineOptions& p, const std::string& k, const py::handle& v,
                 std::optional<std::pair<double, double>>& calib_pose,
                 std::optional<KneeCalibration>& given, bool& any_pose) {
  {
    if (k == "euler") o.euler = EulerSequence::parse(v.cast<std::string>());
    else if (k == "still_s") o.still_s = v.cast<double>();
    else if (k == "lowpass") p.derivative.lowpass_hz = asCutoff(v, "lowpass");
    else if (k == "jc_lowpass") p.joint_center.lowpass_hz = asCutoff(v, "jc_lowpass");
    else if (k == "jc_acc_bias") p.joint_center.acc_bias_sigma = v.cast<double>();
    else if (k == "align_window_s") p.align_window_s = v.cast<double>();
    else if (k == "min_heading_excitation") p.min_heading_excitation = v.cast<double>();
    else if (k == "max_heading_sigma_deg") p.max_heading_sigma_deg = v.cast<double>();
    else if (k == "acc_lag_s") {
      // One lag for both accelerometers or (sensor 1, sensor 2) [s].
      if (py::isinstance<py::float_>(v) || py::isinstance<py::int_>(v)) {
        const double l = v.cast<double>();
        p.acc_lag_s = std::pair<double, double>{l, l};
      } else {
        p.acc_lag_s = v.cast<std::pair<double, double>>();
      }
      if (!(std::abs(p.acc_lag_s->first) <= 0.1 && std::abs(p.acc_lag_s->second) <= 0.1)) {
        throw py::value_error("acc_lag_s must be within +-0.1 s");
      }
    }
    else if (k == "as_delivered") p.reinterpolate = !v.cast<bool>();
    else if (k == "link_sigma") p.smoother.link_sigma = v.cast<double>();
    else if (k == "loss") p.smoother.loss = v.cast<std::string>();
    else if (k == "loss_scale") p.smoother.loss_scale = v.cast<double>();
    else if (k == "bias_segment_s") p.smoother.bias_segment_s = v.cast<double>();
    else if (k == "max_iterations") p.smoother.max_iterations = v.cast<int>();
    else if (k == "threads") p.smoother.threads = v.cast<int>();
    else if (k == "calibrate") {
      // The filter too (as `filter --calibrate`: also on a calibration buffer).
      setCalibrationMode(p.smoother, v.cast<std::string>());
      p.stream.refine_in_window = true;
    }
    else if (k == "filter_link_sigma") p.filter.link_sigma = v.cast<double>();
    else if (k == "lost_lock_nis") {
      p.filter.lost_lock_nis = v.cast<double>();
      if (!(p.filter.lost_lock_nis >= 0.0)) throw py::value_error("lost_lock_nis must be >= 0 (0: no monitor)");
    }
    else if (k == "calib_s") p.stream.calib_s = v.cast<double>();
    else if (k == "estimate_bias") p.filter.estimate_bias = v.cast<bool>();
    else if (k == "bias_rw") p.filter.bias_random_walk = v.cast<double>();
    else if (k == "side") {
      if (!o.anatomical) o.anatomical = KneeCalibrationOptions{};
      o.anatomical->side = parseSide(v.cast<std::string>());
    } else if (k == "calib_pose") {
      calib_pose = v.cast<std::pair<double, double>>();  // checked by checkEstimateOptions
    } else if (k == "any_pose") any_pose = v.cast<bool>();
    else if (k == "knee_calibration") {
      // A report (dict) of an earlier --anatomical run, its "anatomical", or a report's path.
      if (py::isinstance<py::str>(v)) {
        const std::string path = v.cast<std::string>();
        given = kneeCalibrationFromJson(json::parseFile(path), path);
      } else {
        const std::string text = py::module_::import("json").attr("dumps")(v).cast<std::string>();
        given = kneeCalibrationFromJson(json::parse(text), "knee_calibration");
      }
    }
    else if (k == "gait") o.gait = v.cast<bool>();
    else {
      throw py::type_error("unknown option '" + k +
                           "' (euler, still_s, lowpass, jc_lowpass, jc_acc_bias, "
                           "align_window_s, min_heading_excitation, max_heading_sigma_deg, acc_lag_s, as_delivered, link_sigma, loss, loss_scale, bias_segment_s, "
                           "max_iterations, threads, calibrate, filter_link_sigma, lost_lock_nis, calib_s, "
                           "estimate_bias, bias_rw, side, calib_pose, any_pose, gait, "
                           "knee_calibration)");
    }
  }
}

void finishOptions(EstimateOptions& o, const std::optional<std::pair<double, double>>& calib_pose,
                   const std::optional<KneeCalibration>& given, bool any_pose) {
  if (o.anatomical) {
    o.anatomical->pose = calib_pose;
    o.anatomical->require_upright = !any_pose;
    o.anatomical->given = given;
  } else if (calib_pose || any_pose || o.gait || given) {
    throw InputError::badSetting(Setting::Side,
                                 "calib_pose, any_pose, gait and knee_calibration need side='left' or 'right' "
                                 "(the anatomical angles)");
  }
  checkEstimateOptions(o);  // before any array is converted
}

py::dict resultDict(const JointAngles& a) {
  py::dict d;
  d["method"] = a.method;
  d["t"] = py::array_t<double>(static_cast<py::ssize_t>(a.t.size()), a.t.data());
  d["q_GS1"] = matrix(a.q_GS1);
  d["q_GS2"] = matrix(a.q_GS2);
  d["q_S1S2"] = matrix(a.q_S1S2);
  d["euler"] = a.euler.name();
  d["angles_deg"] = matrix(a.angles_deg);
  d["sigma_deg"] = a.sigma_rad.empty() ? py::object(py::none())
                                       : py::object(matrix(a.sigma_rad, kDegPerRad));
  d["r1"] = vector(a.calibration.r1);
  d["r2"] = vector(a.calibration.r2);
  d["acc_bias1"] = vector(a.calibration.b1);
  d["acc_bias2"] = vector(a.calibration.b2);
  d["calibration_source"] = a.calibration_source;
  if (a.calibration_covariance.size() == 144) {
    py::array_t<double> c({12, 12});
    auto m = c.mutable_unchecked<2>();
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < 12; ++j) m(i, j) = a.calibration_covariance(i, j);
    d["calibration_covariance"] = c;
  } else {
    d["calibration_covariance"] = py::none();
  }
  if (a.anatomical) {
    d["anatomical_deg"] = matrix(a.anatomical->angles_deg);
    d["anatomical_sigma_deg"] = a.anatomical->sigma_deg.empty()
                                    ? py::object(py::none())
                                    : py::object(matrix(a.anatomical->sigma_deg));
  }
  d["warnings"] = a.warnings;
  d["report"] = pyJson(a.report);
  return d;
}

ImuTrial trialOf(const py::object& acc1, const py::object& gyr1, const py::object& acc2,
                 const py::object& gyr2, double rate_hz, const py::object& t, double t0,
                 const TrialReadOptions& read) {
  std::size_t n = 0;
  const Array a1 = rows3(acc1, "acc1", &n), g1 = rows3(gyr1, "gyr1", &n),
              a2 = rows3(acc2, "acc2", &n), g2 = rows3(gyr2, "gyr2", &n);
  Array tt;
  if (!t.is_none()) {
    tt = Array::ensure(t);
    if (!tt || tt.ndim() != 1 || static_cast<std::size_t>(tt.shape(0)) != n) {
      throw py::value_error("t: expected shape (n,) with n the rows of the sensor arrays");
    }
  }
  py::gil_scoped_release release;
  return trialFromArrays(a1.data(), g1.data(), a2.data(), g2.data(), n, rate_hz,
                         t.is_none() ? nullptr : tt.data(), t0, "<arrays>", read);
}

/// Options with the given r and biases (applyOptions checks them).
EstimateOptions givenCalibration(const py::object& r1, const py::object& r2,
                                 const py::object& acc_bias1, const py::object& acc_bias2) {
  EstimateOptions o;
  o.pipeline.r1 = vec3(r1, "r1");
  o.pipeline.r2 = vec3(r2, "r2");
  o.pipeline.acc_bias1 = vec3(acc_bias1, "acc_bias1");
  o.pipeline.acc_bias2 = vec3(acc_bias2, "acc_bias2");
  return o;
}

py::dict run(const char* method, const py::object& acc1, const py::object& gyr1,
             const py::object& acc2, const py::object& gyr2, double rate_hz, const py::object& r1,
             const py::object& r2, const py::object& acc_bias1, const py::object& acc_bias2,
             const py::object& t, double t0, const std::string& acc_unit,
             const std::string& gyr_unit, const py::kwargs& kw) {
  EstimateOptions o = givenCalibration(r1, r2, acc_bias1, acc_bias2);
  o.pipeline.method = method;
  applyOptions(o, kw);
  const ImuTrial trial = trialOf(acc1, gyr1, acc2, gyr2, rate_hz, t, t0,
                                 readOptions(acc_unit, gyr_unit, false,
                                             TrialReadOptions().time_tolerance));
  JointAngles a;
  {
    ComputeScope compute;
    a = estimate(trial, o);
  }
  return resultDict(a);
}

/// jointkin.StreamFilter: rows in, angle rows out, as `filter --online`.
class PyStreamFilter {
 public:
  PyStreamFilter(const py::object& r1, const py::object& r2, const py::object& acc_bias1,
                 const py::object& acc_bias2, const std::string& euler, const py::kwargs& kw)
      : euler_(EulerSequence::parse(euler)) {
    EstimateOptions o = givenCalibration(r1, r2, acc_bias1, acc_bias2);
    o.pipeline.stream.calib_s = 0.0;  // the stream's default, 20 s (onlineStreamOptions)
    applyOptions(o, kw);
    o.pipeline.stream.static_s = o.still_s;
    filter_ = std::make_unique<StreamFilter>(o.pipeline.onlineStreamOptions(), "<stream>");
  }

  py::dict push(const py::object& t, const py::object& acc1, const py::object& gyr1,
                const py::object& acc2, const py::object& gyr2) {
    std::size_t n = 0;
    const Array a1 = rows3(acc1, "acc1", &n), g1 = rows3(gyr1, "gyr1", &n),
                a2 = rows3(acc2, "acc2", &n), g2 = rows3(gyr2, "gyr2", &n);
    Array tt = Array::ensure(t);
    if (!tt || static_cast<std::size_t>(tt.size()) != n) {
      throw py::value_error("t: one time stamp per row");
    }
    std::vector<AngleRow> out;
    {
      ComputeScope compute;
      for (std::size_t k = 0; k < n; ++k) {
        const TrialRow row = rowFromArrays(tt.data()[k], a1.data() + 3 * k, g1.data() + 3 * k,
                                           a2.data() + 3 * k, g2.data() + 3 * k, ++rows_,
                                           "<stream>");
        filter_->push(row, out);
      }
    }
    return rowsDict(out);
  }

  py::dict finish() {
    std::vector<AngleRow> out;
    {
      ComputeScope compute;
      filter_->finish(out);
    }
    return rowsDict(out);
  }

 private:
  py::dict rowsDict(const std::vector<AngleRow>& rows) const {
    std::vector<double> t;
    std::vector<Quat> q;
    std::vector<Vec3> e, s;
    for (const auto& r : rows) {
      if (!r.q_S1S2.coeffs().allFinite()) {
        throw EstimationError("the filter diverged (NaN) at t = " + std::to_string(r.t) + " s");
      }
      t.push_back(r.t);
      q.push_back(r.q_S1S2);
      e.push_back(eulerDegrees(r.q_S1S2, euler_));
      s.push_back(r.sigma_rad);
    }
    py::dict d;
    d["t"] = py::array_t<double>(static_cast<py::ssize_t>(t.size()), t.data());
    d["q_S1S2"] = matrix(q);
    d["angles_deg"] = matrix(e);
    d["sigma_deg"] = matrix(s, kDegPerRad);
    return d;
  }

  EulerSequence euler_;
  std::unique_ptr<StreamFilter> filter_;
  long rows_ = 0;
};

/// The `tree` keyword: (parent, child) name pairs; TypeError naming it otherwise.
std::vector<std::pair<std::string, std::string>> treeLinks(const py::object& tree) {
  try {
    return tree.cast<std::vector<std::pair<std::string, std::string>>>();
  } catch (const py::cast_error&) {
    throw py::type_error("tree: expected a list of (parent, child) pairs of sensor names, got " +
                         py::repr(tree).cast<std::string>());
  }
}

/// A chain CSV and its joints (chain = names from the root down, or tree =
/// (parent, child) pairs; neither: the file's order).
std::pair<ChainTrial, ChainSpec> readChain(const std::string& path, const py::object& chain,
                                           const py::object& tree, const std::string& acc_unit,
                                           const std::string& gyr_unit, bool resample) {
  if (!chain.is_none() && !tree.is_none()) throw py::value_error("give chain or tree, not both");
  ChainTrial trial = readChainCsv(path, readOptions(acc_unit, gyr_unit, resample,
                                                     TrialReadOptions().time_tolerance));
  ChainSpec spec =
      !tree.is_none()
          ? treeOf(treeLinks(tree), trial.names, "tree")
          : chainOf(trial, chain.is_none() ? std::vector<std::string>{}
                                           : chain.cast<std::vector<std::string>>(),
                    "chain");
  return {std::move(trial), std::move(spec)};
}

/// jointkin.ChainStreamFilter: the chain filter as a stream (as `filter
/// --online` with a chain on standard input).
class PyChainStreamFilter {
 public:
  PyChainStreamFilter(const std::vector<std::string>& sensors, const py::object& chain,
                      const py::object& tree, double calib_seconds, const std::string& euler)
      : names_(sensors), euler_(EulerSequence::parse(euler)) {
    if (!(calib_seconds > 0.0)) throw py::value_error("calib_seconds must be > 0 (the calibration window)");
    spec_ = !tree.is_none()
                ? treeOf(treeLinks(tree), names_, "tree")
                : chainFromNames(chain.is_none() ? names_ : chain.cast<std::vector<std::string>>(),
                                 names_, "chain");
    ChainOptions co;
    co.method = "filter";
    co.calib_s = calib_seconds;
    filter_ = std::make_unique<ChainStreamFilter>(names_, spec_, co, "<stream>");
    for (const std::string& n : names_) columns_.push_back(chainColumns(n));
  }

  /// Rows: t (k,), acc and gyr (k, S, 3) in m/s^2 and rad/s.
  py::dict push(const py::object& t, const py::object& acc, const py::object& gyr) {
    Array tt = Array::ensure(t);
    Array a = Array::ensure(acc), g = Array::ensure(gyr);
    const auto S = static_cast<py::ssize_t>(names_.size());
    if (!tt || tt.ndim() != 1) throw py::value_error("t: expected shape (k,)");
    const py::ssize_t k = tt.size();
    for (const auto* x : {&a, &g}) {
      if (!*x || x->ndim() != 3 || x->shape(0) != k || x->shape(1) != S || x->shape(2) != 3) {
        throw py::value_error(std::string(x == &a ? "acc" : "gyr") + ": expected shape (k, " +
                              std::to_string(S) + ", 3) for the k time stamps");
      }
    }
    std::vector<ChainStreamRow> out;
    {
      ComputeScope compute;
      std::vector<Vec3> av(names_.size()), gv(names_.size());
      for (py::ssize_t r = 0; r < k; ++r) {
        ++rows_;
        for (std::size_t i = 0; i < names_.size(); ++i) {
          for (int ax = 0; ax < 3; ++ax) {
            const std::size_t off = (static_cast<std::size_t>(r) * names_.size() + i) * 3 + static_cast<std::size_t>(ax);
            const std::vector<std::string>& cols = columns_[i];
            av[i][ax] = sensorValue(a.data()[off], 1.0, false, cols[static_cast<std::size_t>(ax)], "<stream>", rows_, 0);
            gv[i][ax] = sensorValue(g.data()[off], 1.0, true, cols[3 + static_cast<std::size_t>(ax)], "<stream>", rows_, 0);
          }
        }
        filter_->push(tt.data()[r], av, gv, rows_, out);
      }
    }
    return rowsDict(out);
  }

  py::dict finish() {
    std::vector<ChainStreamRow> out;
    {
      ComputeScope compute;
      filter_->finish(out);
    }
    return rowsDict(out);
  }

 private:
  py::dict rowsDict(const std::vector<ChainStreamRow>& rows) const {
    std::vector<double> t;
    for (const auto& r : rows) t.push_back(r.t);
    py::dict joints;
    for (std::size_t j = 0; j < spec_.joints.size(); ++j) {
      const ChainLink& l = spec_.joints[j];
      std::vector<Quat> q;
      std::vector<Vec3> e, sig;
      for (const auto& r : rows) {  // finite: the stream stops at a diverged row
        q.push_back(r.q_rel[j]);
        e.push_back(eulerDegrees(q.back(), euler_));
        sig.push_back(r.sigma_rad[j]);
      }
      py::dict d;
      d["q"] = matrix(q);
      d["angles_deg"] = matrix(e);
      d["sigma_deg"] = matrix(sig, kDegPerRad);
      joints[py::str(ChainSpec::jointName(names_, l))] = d;
    }
    py::dict d;
    d["t"] = py::array_t<double>(static_cast<py::ssize_t>(t.size()), t.data());
    d["joints"] = joints;
    return d;
  }
  std::vector<std::string> names_;
  EulerSequence euler_;
  ChainSpec spec_;
  std::unique_ptr<ChainStreamFilter> filter_;
  std::vector<std::vector<std::string>> columns_;  // per sensor: acc_NAME_x .. gyr_NAME_z
  long rows_ = 0;
};

/// A chain run as the dict of smooth_chain/filter_chain.
py::dict chainDict(const ChainAngles& a) {
  py::dict d;
  d["t"] = py::array_t<double>(static_cast<py::ssize_t>(a.t.size()), a.t.data());
  py::dict q_GS;
  for (std::size_t i = 0; i < a.sensors.size(); ++i) q_GS[py::str(a.sensors[i])] = matrix(a.q_GS[i]);
  d["q_GS"] = q_GS;
  py::dict joints;
  for (const auto& j : a.joints) {
    py::dict e;
    e["parent"] = j.parent;
    e["child"] = j.child;
    e["q"] = matrix(j.q);
    e["angles_deg"] = matrix(j.angles_deg);
    if (!j.sigma_rad.empty()) e["sigma_deg"] = matrix(j.sigma_rad, kDegPerRad);
    e["r_parent"] = vector(j.calibration.r1);
    e["r_child"] = vector(j.calibration.r2);
    if (j.anatomical) {
      e["anatomical_deg"] = matrix(j.anatomical->angles_deg);
      if (!j.anatomical->sigma_deg.empty()) e["anatomical_sigma_deg"] = matrix(j.anatomical->sigma_deg);
    }
    joints[py::str(j.name)] = e;
  }
  d["joints"] = joints;
  d["report"] = pyJson(a.report);
  return d;
}

/// knees = {"parent-child": "left" | "right", ...}: the joints given
/// anatomical knee angles (the pose: the still start, an upright stand).
std::vector<ChainKnee> chainKnees(const py::object& knees) {
  std::vector<ChainKnee> out;
  if (knees.is_none()) return out;
  for (const auto& [joint, side] : knees.cast<std::map<std::string, std::string>>()) {
    ChainKnee k;
    k.joint = joint;
    k.options.side = parseSide(side);
    out.push_back(k);
  }
  return out;
}

/// A chain CSV read and estimated (options.method), the GIL released.
py::dict runChainFile(const std::string& path, const py::object& chain, const py::object& tree,
                      ChainOptions co, const std::string& method, const std::string& euler,
                      const std::string& acc_unit, const std::string& gyr_unit, bool resample,
                      const py::object& knees) {
  co.method = method;
  checkChainOptions(co);  // before the file is read
  const std::vector<ChainKnee> kn = chainKnees(knees);
  const EulerSequence seq = EulerSequence::parse(euler);
  const auto [trial, spec] = readChain(path, chain, tree, acc_unit, gyr_unit, resample);
  ChainAngles a;
  {
    ComputeScope compute;
    a = method == "filter" ? filterChain(trial, spec, co, seq, kn) : smoothChain(trial, spec, co, seq, kn);
  }
  return chainDict(a);
}

/// jointkin.smooth_chain: a chain CSV of N sensors, one smoother over all.
py::dict smoothChainFile(const std::string& path, const py::object& chain, const py::object& tree,
                         const std::string& calibrate, const std::string& euler,
                         const std::string& acc_unit, const std::string& gyr_unit, bool resample,
                         double min_heading_excitation, double max_heading_sigma_deg,
                         const py::object& knees) {
  ChainOptions co;
  co.calibrate = calibrate;
  co.pipeline.min_heading_excitation = min_heading_excitation;
  co.pipeline.max_heading_sigma_deg = max_heading_sigma_deg;
  // Checked before the file is read ("pairs": the chain's own mode).
  if (calibrate != "pairs") setCalibrationMode(co.pipeline.smoother, calibrate);
  return runChainFile(path, chain, tree, co, "smooth", euler, acc_unit, gyr_unit, resample, knees);
}

/// jointkin.filter_chain: the same with one filter over all sensors.
py::dict filterChainFile(const std::string& path, const py::object& chain, const py::object& tree,
                         double calib_seconds, int refits, const std::string& euler,
                         const std::string& acc_unit, const std::string& gyr_unit, bool resample,
                         const std::string& calibrate, double min_heading_excitation,
                         double max_heading_sigma_deg, const py::object& knees) {
  if (!(calib_seconds >= 0.0)) throw py::value_error("calib_seconds must be >= 0");
  if (refits < 0) throw py::value_error("refits must be >= 0");
  ChainOptions co;
  co.calib_s = calib_seconds;
  co.filter_refits = refits;
  co.calibrate = calibrate;
  co.pipeline.min_heading_excitation = min_heading_excitation;
  co.pipeline.max_heading_sigma_deg = max_heading_sigma_deg;
  // Checked before the file is read ("pairs" is "rb" for the filter).
  if (calibrate != "pairs") setCalibrationMode(co.pipeline.smoother, calibrate);
  return runChainFile(path, chain, tree, co, "filter", euler, acc_unit, gyr_unit, resample, knees);
}

py::dict readTrial(const std::string& path, const std::string& acc_unit,
                   const std::string& gyr_unit, bool resample, double time_tolerance) {
  ImuTrial tr;
  {
    ComputeScope compute;
    tr = readTrialCsv(path, readOptions(acc_unit, gyr_unit, resample, time_tolerance));
  }
  auto cols = [](const Eigen::Matrix3Xd& m) {
    py::array_t<double> out({static_cast<py::ssize_t>(m.cols()), py::ssize_t(3)});
    std::copy(m.data(), m.data() + m.size(), out.mutable_data());  // column-major 3xN = (N,3)
    return out;
  };
  py::dict d;
  d["t"] = py::array_t<double>(static_cast<py::ssize_t>(tr.t.size()), tr.t.data());
  d["acc1"] = cols(tr.acc1);
  d["gyr1"] = cols(tr.gyr1);
  d["acc2"] = cols(tr.acc2);
  d["gyr2"] = cols(tr.gyr2);
  d["rate_hz"] = tr.rate_hz;
  d["source"] = tr.source;
  return d;
}

std::vector<Quat> quats(const py::object& obj) {
  Array a = Array::ensure(obj);
  if (!a || a.ndim() != 2 || a.shape(1) != 4) throw py::value_error("q_S1S2: expected (n, 4)");
  std::vector<Quat> q(static_cast<std::size_t>(a.shape(0)));
  for (std::size_t k = 0; k < q.size(); ++k) {
    const double* w = a.data() + 4 * k;
    q[k] = Quat(w[0], w[1], w[2], w[3]).normalized();
  }
  return q;
}

py::object evaluate(const py::object& t, const py::object& q, const std::string& ref,
                    bool align, int max_shift, const std::string& euler, const py::object& trial,
                    bool keep_reference_glitches, const py::object& joint, bool sub_sample_shift,
                    bool clock_rate) {
  AnglesTable est;
  Array tt = Array::ensure(t);
  if (!tt || tt.ndim() != 1) throw py::value_error("t: expected shape (n,)");
  est.t.assign(tt.data(), tt.data() + tt.size());
  est.q_S1S2 = quats(q);
  if (est.q_S1S2.size() != est.t.size()) throw py::value_error("t and q_S1S2 differ in length");
  EvaluationOptions o;
  o.align = align;
  o.max_shift = max_shift;
  o.euler = EulerSequence::parse(euler);
  est.euler = o.euler;
  o.drop_reference_glitches = !keep_reference_glitches;
  o.sub_sample_shift = sub_sample_shift;
  o.clock_rate = clock_rate;
  const std::string trial_path = trial.is_none() ? std::string() : trial.cast<std::string>();
  const std::string joint_name = joint.is_none() ? std::string() : joint.cast<std::string>();
  Evaluation e;
  {
    ComputeScope compute;
    Reference r;
    std::optional<ImuTrial> tr;
    if (joint_name.empty()) {
      r = readReferenceCsv(ref);
      if (!trial_path.empty()) tr = readTrialCsv(trial_path);
    } else {
      // A chain's reference (one body per sensor): the joint's two bodies,
      // and of a chain trial its two sensors.
      const ChainReference chain = readChainReferenceCsv(ref);
      const auto j = chain.findJoint(joint_name);
      if (!j) throw InputError(ref, 1, 0, "joint '" + joint_name + "': no PARENT-CHILD of the reference's bodies");
      r = chain.pair(j->first, j->second);
      if (!trial_path.empty() && isChainCsv(trial_path)) {
        tr = readChainCsv(trial_path).pairNamed(chain.names[j->first], chain.names[j->second]);
      } else if (!trial_path.empty()) {
        tr = readTrialCsv(trial_path);
      }
    }
    e = tr ? evaluateAngles(est, r, *tr, o) : evaluateAngles(est, r, o);
  }
  return pyJson(evaluationJson(e, o.euler));
}

void writeAngles(const std::string& path, const py::dict& result) {
  for (const char* key : {"t", "q_S1S2"}) {
    if (!result.contains(key)) {
      throw py::value_error(std::string("result: no '") + key +
                            "' (write_angles_csv takes a dict of smooth() or filter())");
    }
  }
  AnglesTable table;
  Array tt = Array::ensure(result["t"]);
  table.t.assign(tt.data(), tt.data() + tt.size());
  table.q_S1S2 = quats(result["q_S1S2"]);
  table.euler = EulerSequence::parse(result.contains("euler") ? result["euler"].cast<std::string>()
                                                              : std::string("xyz"));
  if (result.contains("sigma_deg") && !result["sigma_deg"].is_none()) {
    std::size_t n = table.t.size();
    const Array s = rows3(result["sigma_deg"], "sigma_deg", &n);
    for (std::size_t k = 0; k < n; ++k) {
      table.sigma_rad.push_back(Vec3(s.data()[3 * k], s.data()[3 * k + 1], s.data()[3 * k + 2]) /
                                kDegPerRad);
    }
  }
  for (const char* key : {"anatomical_deg", "anatomical_sigma_deg"}) {
    if (!result.contains(key) || result[key].is_none()) continue;
    std::size_t n = table.t.size();
    const Array s = rows3(result[key], key, &n);
    auto& dst = std::string(key) == "anatomical_deg" ? table.anatomical_deg : table.anatomical_sigma_deg;
    for (std::size_t k = 0; k < n; ++k) {
      dst.push_back(Vec3(s.data()[3 * k], s.data()[3 * k + 1], s.data()[3 * k + 2]));
    }
  }
  if (table.q_S1S2.size() != table.t.size()) throw py::value_error("t and q_S1S2 differ in length");
  writeAnglesCsv(path, table);
}

/// The library's log messages into Python's `logging` (logger "jointkin"):
/// warnings show as Python shows warnings (stderr by default), info and
/// debug when the program asks for them.
// No sink mutex: the GIL serialises the calls (a mutex taken before the GIL
// could deadlock against a thread that holds the GIL and logs).
class PythonLoggingSink : public spdlog::sinks::base_sink<spdlog::details::null_mutex> {
 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    const std::string text(msg.payload.data(), msg.payload.size());
    int level = 20;  // logging.INFO
    switch (msg.level) {
      case spdlog::level::trace:
      case spdlog::level::debug: level = 10; break;
      case spdlog::level::info: level = 20; break;
      case spdlog::level::warn: level = 30; break;
      default: level = 40; break;
    }
    if (!Py_IsInitialized()) return;
    py::gil_scoped_acquire gil;
    try {
      py::module_::import("logging").attr("getLogger")("jointkin").attr("log")(level, text);
    } catch (const py::error_already_set& e) {
      // A logging handler that fails must not end the estimation; but a
      // Ctrl-C that Python delivered inside the handler is handed back, so
      // that the computation's next interrupt check (ComputeScope) sees it
      // (it was swallowed here: under load, a SIGINT 2 s into a long
      // smooth() left it running its 1000 iterations).
      if (e.matches(PyExc_KeyboardInterrupt)) PyErr_SetInterrupt();
    }
  }
  void flush_() override {}
};

}  // namespace

PYBIND11_MODULE(jointkin, m) {
  {
    auto log = std::make_shared<spdlog::logger>("jointkin", std::make_shared<PythonLoggingSink>());
    log->set_level(spdlog::level::debug);  // Python's logging filters by its own level
    setLogger(log);
  }
  m.doc() =
      "jointkin: drift-free 3-D joint angles from two body-worn IMUs (Weygers et al. 2020). "
      "See docs/python.md.";
  m.attr("__version__") = version();
  static py::exception<InputError> input_error(m, "InputError", PyExc_ValueError);
  static py::exception<EstimationError> estimation_error(m, "EstimationError", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Interrupted&) {
      PyErr_SetNone(PyExc_KeyboardInterrupt);  // Ctrl-C during a computation
    } catch (const InputError& e) {
      input_error(e.what());
    } catch (const EstimationError& e) {
      estimation_error(e.what());
    }
  });

  const char* estimate_doc =
      "(acc1, gyr1, acc2, gyr2, rate_hz, r1=None, r2=None, acc_bias1=None, acc_bias2=None, "
      "t=None, t0=0.0, acc_unit='m/s2', gyr_unit='rad/s', **options) -> dict. Arrays (n, 3) "
      "in the sensors' frames; returns t, q_GS1, q_GS2, q_S1S2 ((n, 4), w first), angles_deg, "
      "sigma_deg (filter), r1, r2, acc_bias1, acc_bias2, calibration_covariance, warnings, "
      "report.";
  for (const char* method : {"smooth", "filter"}) {
    m.def(
        method,
        [method](const py::object& acc1, const py::object& gyr1, const py::object& acc2,
                 const py::object& gyr2, double rate_hz, const py::object& r1, const py::object& r2,
                 const py::object& b1, const py::object& b2, const py::object& t, double t0,
                 const std::string& acc_unit, const std::string& gyr_unit, const py::kwargs& kw) {
          return run(method, acc1, gyr1, acc2, gyr2, rate_hz, r1, r2, b1, b2, t, t0, acc_unit,
                     gyr_unit, kw);
        },
        py::arg("acc1"), py::arg("gyr1"), py::arg("acc2"), py::arg("gyr2"), py::arg("rate_hz"),
        py::arg("r1") = py::none(), py::arg("r2") = py::none(), py::arg("acc_bias1") = py::none(),
        py::arg("acc_bias2") = py::none(), py::arg("t") = py::none(), py::arg("t0") = 0.0,
        py::arg("acc_unit") = "m/s2", py::arg("gyr_unit") = "rad/s",
        (std::string(method == std::string("smooth") ? "Opt.-algorithm 2 (smoother)"
                                                     : "Filt.-algorithm 1 (causal EKF)") +
         estimate_doc)
            .c_str());
  }
  m.def("smooth_chain", &smoothChainFile, py::arg("path"), py::arg("chain") = py::none(),
        py::arg("tree") = py::none(), py::arg("calibrate") = "pairs", py::arg("euler") = "xyz",
        py::arg("acc_unit") = "m/s2", py::arg("gyr_unit") = "rad/s", py::arg("resample") = false,
        py::arg("min_heading_excitation") = kMinHeadingExcitation,
        py::arg("max_heading_sigma_deg") = kMaxHeadingSigmaDeg, py::arg("knees") = py::none(),
        "(path, chain=None, tree=None, calibrate='pairs', euler='xyz', acc_unit='m/s2', "
        "gyr_unit='rad/s', resample=False, min_heading_excitation=0, max_heading_sigma_deg=20, "
        "knees=None) -> dict. A chain CSV (t, acc_NAME_x ... gyr_NAME_z "
        "per sensor) smoothed as one chain (calibrate 'pairs': every joint by its own "
        "two-sensor calibration solve, then the chain with them held; or 'rb', 'r', 'b', "
        "'none' in the chain's own solve, as `smooth --calibrate`): chain = the sensor names from the root down "
        "(default the file's order; a part of the sensors may be named), or tree = [(parent, "
        "child), ...]. knees = {'thigh_l-shank_l': 'left', ...}: joints that also get "
        "anatomical knee angles (calibrated on the still start, an upright stand). Returns t, "
        "q_GS {name: (n, 4)}, joints {'parent-child': {parent, child, q (n, 4), angles_deg (n, 3), "
        "r_parent, r_child, and for a knee anatomical_deg (n, 3): flexion, adduction, rotation}}, report.");
  m.def("filter_chain", &filterChainFile, py::arg("path"), py::arg("chain") = py::none(),
        py::arg("tree") = py::none(), py::arg("calib_seconds") = 0.0,
        py::arg("refits") = ChainOptions::kFilterRefits, py::arg("euler") = "xyz",
        py::arg("acc_unit") = "m/s2", py::arg("gyr_unit") = "rad/s", py::arg("resample") = false,
        py::arg("calibrate") = "rb", py::arg("min_heading_excitation") = kMinHeadingExcitation,
        py::arg("max_heading_sigma_deg") = kMaxHeadingSigmaDeg, py::arg("knees") = py::none(),
        "(path, chain=None, tree=None, calib_seconds=0, refits=8, euler='xyz', acc_unit='m/s2', "
        "gyr_unit='rad/s', resample=False, calibrate='rb', min_heading_excitation=0, "
        "max_heading_sigma_deg=20, knees=None) -> dict. A chain CSV filtered as one "
        "chain (as `jointkin filter CHAIN.csv`): calib_seconds > 0 calibrates every joint on the "
        "first seconds only (as `filter --online`, no refits, no heading check); else on the whole trial by the "
        "chain smoother's calibration solve (calibrate 'rb', 'r' or 'b'), or with "
        "calibrate='none' by the joint-centre fits and up to `refits` r refits. Returns "
        "smooth_chain's dict; each joint also has sigma_deg (n, 3), a knee anatomical_sigma_deg.");
  m.def("read_trial", &readTrial, py::arg("path"), py::arg("acc_unit") = "m/s2",
        py::arg("gyr_unit") = "rad/s", py::arg("resample") = false,
        py::arg("time_tolerance") = 0.25,
        "A trial CSV (docs/conventions.md) as a dict: t, acc1, gyr1, acc2, gyr2 ((n, 3), SI "
        "units), rate_hz, source.");
  m.def("evaluate", &evaluate, py::arg("t"), py::arg("q_S1S2"), py::arg("ref"),
        py::arg("align") = true, py::arg("max_shift") = 5, py::arg("euler") = "xyz",
        py::arg("trial") = py::none(), py::arg("keep_reference_glitches") = false,
        py::arg("joint") = py::none(), py::arg("sub_sample_shift") = false,
        py::arg("clock_rate") = false,
        "Scores angles against a reference CSV (as `jointkin evaluate`): dict of metrics. "
        "trial = the trial CSV the angles came from: the reference samples its gyros "
        "contradict (tracking glitches) are left out unless keep_reference_glitches "
        "(reference_glitches in the dict). joint = 'PARENT-CHILD': ref is a chain's "
        "reference (NAME_q_w..z per sensor) and the angles are that joint's (trial may "
        "then be the chain trial). sub_sample_shift: the time shift refined below a sample "
        "(time_shift_sub_sample in the dict); clock_rate: also the clocks' relative rate "
        "(clock_rate_ppm, as --clock-rate).");
  m.def("write_angles_csv", &writeAngles, py::arg("path"), py::arg("result"),
        "Writes a result of smooth()/filter() as the CLI's angles CSV ('-' = stdout).");
  py::class_<PyStreamFilter>(m, "StreamFilter",
                             "The filter as a stream (as `filter --online`): push rows, get the "
                             "angle rows that are ready (at most two samples behind).")
      .def(py::init<const py::object&, const py::object&, const py::object&, const py::object&,
                    const std::string&, const py::kwargs&>(),
           py::arg("r1") = py::none(), py::arg("r2") = py::none(),
           py::arg("acc_bias1") = py::none(), py::arg("acc_bias2") = py::none(),
           py::arg("euler") = "xyz")
      .def("push", &PyStreamFilter::push, py::arg("t"), py::arg("acc1"), py::arg("gyr1"),
           py::arg("acc2"), py::arg("gyr2"),
           "Rows (t (k,), arrays (k, 3) or (3,)); returns the ready rows: t, q_S1S2, "
           "angles_deg, sigma_deg.")
      .def("finish", &PyStreamFilter::finish, "Ends the stream; returns the last rows.");
  py::class_<PyChainStreamFilter>(m, "ChainStreamFilter",
                                  "The chain filter as a stream (as `filter --online` with a chain "
                                  "on standard input): push rows of every sensor, get each joint's "
                                  "rows that are ready (at most two link steps behind); the same "
                                  "rows as filter_chain(path, calib_seconds=...).")
      .def(py::init<const std::vector<std::string>&, const py::object&, const py::object&, double,
                    const std::string&>(),
           py::arg("sensors"), py::arg("chain") = py::none(), py::arg("tree") = py::none(),
           py::arg("calib_seconds") = 20.0, py::arg("euler") = "xyz")
      .def("push", &PyChainStreamFilter::push, py::arg("t"), py::arg("acc"), py::arg("gyr"),
           "Rows: t (k,), acc and gyr (k, sensors, 3) [m/s^2, rad/s]; returns the ready rows: "
           "t, joints {'parent-child': {q (m, 4), angles_deg, sigma_deg}}.")
      .def("finish", &PyChainStreamFilter::finish, "Ends the stream; returns the last rows.");
}
