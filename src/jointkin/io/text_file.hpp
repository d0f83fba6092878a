// jointkin: small text-file helpers shared by the readers.
#pragma once

#include <cstddef>
#include <fstream>
#include <istream>
#include <string>
#include <string_view>
#include <vector>

namespace jointkin {

/// Opens an input file for reading; InputError naming it when it is a
/// folder, missing or unreadable (the system's reason).
std::ifstream openInputFile(const std::string& path);

/// Line `line_no` (1-based) of a file without its line end; "" if missing.
std::string readFileLine(const std::string& path, long line_no);

/// Reads lines until one that is neither blank nor a '#' comment; false at
/// the end of the input. A UTF-8 byte-order mark on line 1 is dropped.
/// `line` counts the lines read (1-based number of the returned line).
/// A line longer than kMaxLineBytes is an InputError naming `name` and the
/// line (a binary file, or a stream of zeros, would otherwise fill memory).
bool nextContentLine(std::istream& in, std::string& text, long& line,
                     const std::string& name = "");

/// The longest line any reader accepts [bytes].
constexpr std::size_t kMaxLineBytes = 1 << 20;

/// std::getline (without the '\n') with the kMaxLineBytes limit; `line` is
/// the number of the line being read, for the error. False at the end.
bool readLineLimited(std::istream& in, std::string& text, long line, const std::string& name);

/// The fields of the first content line (the header); empty at the end.
std::vector<std::string> readHeaderFields(std::istream& in, long& line,
                                          const std::string& name = "");

/// The positions of the columns `need` among the header's `names`; throws
/// InputError(path, line) "missing column 'X' in the header" for the first
/// one that is not there.
std::vector<std::size_t> requiredColumns(const std::vector<std::string>& names,
                                         const std::vector<const char*>& need,
                                         const std::string& path, long line);

/// Splits on `sep`, trimming spaces, tabs and a trailing '\r' from each field.
std::vector<std::string> splitFields(const std::string& line, char sep = ',');

/// The same as splitFields, into `out` as views of `line` (no allocation once
/// `out` has grown; for readers of large files).
void splitFieldViews(std::string_view line, char sep, std::vector<std::string_view>& out);

/// Removes a leading UTF-8 byte-order mark, if any.
void stripBom(std::string& s);

/// A number for messages: 6 significant digits ("%.6g").
std::string shortNumber(double v);

/// Parses a whole cell as a double. Returns false when it is not a number
/// (empty, trailing text, ...). NaN and inf parse and are returned as such.
bool parseDouble(const char* begin, const char* end, double& out);

/// One finite number from the cell [begin, end) of column `name`; throws
/// InputError(path, line, column) for an empty cell, text, NaN or inf.
double parseFiniteCell(const char* begin, const char* end, const std::string& name,
                       const std::string& path, long line, long column);

/// The physical range of the sensor channels, in SI units after unit
/// conversion: 50 g for specific force, 50 rad/s (2865 deg/s) for rates --
/// beyond any body-worn MEMS IMU (typically +-16 g, +-2000 deg/s). A value
/// outside is a sentinel, a unit mistake or a corrupt row.
constexpr double kMaxSpecificForce = 50.0 * 9.80665;  // [m/s^2]
constexpr double kMaxRate = 50.0;                      // [rad/s]

/// `value` (as read) times `scale` (to SI); throws InputError(path, line,
/// column) naming the column when the result is beyond the physical range of
/// an accelerometer (`gyro` false) or a gyroscope.
double sensorValue(double value, double scale, bool gyro, const std::string& name,
                   const std::string& path, long line, long column);

}  // namespace jointkin
