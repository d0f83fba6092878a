#include "jointkin/io/units.hpp"

#include "jointkin/error.hpp"

namespace jointkin {

AccUnit parseAccUnit(const std::string& s) {
  if (s == "m/s2" || s == "m/s^2" || s == "mps2") return AccUnit::MetersPerSecond2;
  if (s == "g") return AccUnit::G;
  throw InputError::badSetting(Setting::AccUnit, "unknown accelerometer unit '" + s + "' (use m/s2 or g)");
}

GyrUnit parseGyrUnit(const std::string& s) {
  if (s == "rad/s") return GyrUnit::RadPerSecond;
  if (s == "deg/s" || s == "dps") return GyrUnit::DegPerSecond;
  throw InputError::badSetting(Setting::GyrUnit, "unknown gyroscope unit '" + s + "' (use rad/s or deg/s)");
}

}  // namespace jointkin
