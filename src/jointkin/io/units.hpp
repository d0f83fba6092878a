// jointkin: the units of sensor files and their conversion to SI.
#pragma once

#include <string>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

enum class AccUnit { MetersPerSecond2, G };
enum class GyrUnit { RadPerSecond, DegPerSecond };

/// Standard gravity for accelerometers in g [m/s^2].
inline constexpr double kStandardGravity = 9.80665;

/// Factor from the file's unit to SI (m/s^2, rad/s).
inline double unitScale(AccUnit u) { return u == AccUnit::G ? kStandardGravity : 1.0; }
inline double unitScale(GyrUnit u) { return u == GyrUnit::DegPerSecond ? kPi / 180.0 : 1.0; }

/// Parses the unit options' spellings ("m/s2", "m/s^2", "g"; "rad/s", "deg/s").
AccUnit parseAccUnit(const std::string& s);
GyrUnit parseGyrUnit(const std::string& s);

}  // namespace jointkin
