// jointkin: small text-file helpers shared by the readers.
#pragma once

#include <istream>
#include <string>
#include <string_view>
#include <vector>

namespace jointkin {

/// Line `line_no` (1-based) of a file without its line end; "" if missing.
std::string readFileLine(const std::string& path, long line_no);

/// Reads lines until one that is neither blank nor a '#' comment; false at
/// the end of the input. A UTF-8 byte-order mark on line 1 is dropped.
/// `line` counts the lines read (1-based number of the returned line).
bool nextContentLine(std::istream& in, std::string& text, long& line);

/// The fields of the first content line (the header); empty at the end.
std::vector<std::string> readHeaderFields(std::istream& in, long& line);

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

}  // namespace jointkin
