// jointkin: error types shared by the library.
//
// The library throws; only apps/ chooses exit codes (CONVENTIONS.md):
//   InputError      -> exit 2 (bad input or usage; names file, line, column)
//   EstimationError -> exit 1 (diverged, did not converge, not enough excitation)
#pragma once

#include <stdexcept>
#include <string>

namespace jointkin {

/// Base of all jointkin errors.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad input: carries where in which file the problem is.
/// `line` and `column` are 1-based; 0 means "not applicable".
/// what() is one line: "FILE:LINE:COLUMN: message" (compiler style), with the
/// parts that are 0 left out.
class InputError : public Error {
 public:
  InputError(std::string file, long line, long column, const std::string& message)
      : Error(format(file, line, column, message)),
        file_(std::move(file)),
        line_(line),
        column_(column),
        message_(message) {}

  const std::string& file() const { return file_; }
  long line() const { return line_; }
  long column() const { return column_; }
  /// The message without the location prefix.
  const std::string& message() const { return message_; }

 private:
  static std::string format(const std::string& file, long line, long column,
                            const std::string& message) {
    std::string s = file.empty() ? std::string("<input>") : file;
    if (line > 0) s += ":" + std::to_string(line);
    if (line > 0 && column > 0) s += ":" + std::to_string(column);
    return s + ": " + message;
  }
  std::string file_;
  long line_;
  long column_;
  std::string message_;
};

/// The estimation could not produce a trustworthy result.
class EstimationError : public Error {
 public:
  using Error::Error;
};

}  // namespace jointkin
