// jointkin: small text-file helpers shared by the readers.
#pragma once

#include <string>
#include <vector>

namespace jointkin {

/// Line `line_no` (1-based) of a file without its line end; "" if missing.
std::string readFileLine(const std::string& path, long line_no);

/// Splits on `sep`, trimming spaces, tabs and a trailing '\r' from each field.
std::vector<std::string> splitFields(const std::string& line, char sep = ',');

/// Removes a leading UTF-8 byte-order mark, if any.
void stripBom(std::string& s);

/// Parses a whole cell as a double. Returns false when it is not a number
/// (empty, trailing text, ...). NaN and inf parse and are returned as such.
bool parseDouble(const char* begin, const char* end, double& out);

}  // namespace jointkin
