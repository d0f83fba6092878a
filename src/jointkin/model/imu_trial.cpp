#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

ImuTrial trialFromRows(const std::vector<TrialRow>& rows, const std::string& source,
                       double rate_hz) {
  ImuTrial tr;
  tr.source = source;
  tr.resize(rows.size());
  tr.rate_hz = rate_hz;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    tr.t[k] = rows[k].t;
    tr.acc1.col(c) = rows[k].acc1;
    tr.gyr1.col(c) = rows[k].gyr1;
    tr.acc2.col(c) = rows[k].acc2;
    tr.gyr2.col(c) = rows[k].gyr2;
  }
  return tr;
}

}  // namespace jointkin
