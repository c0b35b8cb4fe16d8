// The one error channel of pdemesh (after Draco's Status/StatusOr).
//
// An Error has a coarse `kind`, which the server maps to an HTTP status and the CLI to an exit
// code, and a stable snake_case `code` that names the exact problem (users and tests rely on it:
// never rename a code, add new ones). `message` is for people: it names the problem in our own
// words and never echoes third-party library error strings or file-system paths.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace pdemesh {

enum class ErrorKind {
  invalid_input,   // the input is malformed or violates the format (HTTP 422, CLI exit 2)
  unsupported,     // well-formed but a feature we do not handle (HTTP 415/422, CLI exit 2)
  too_large,       // a configured limit was exceeded (HTTP 413, CLI exit 2)
  invalid_option,  // an option value is out of range (HTTP 400, CLI exit 2)
  cannot_process,  // valid input the pipeline cannot handle, e.g. no valid layout (HTTP 422, exit 1)
  canceled,        // the caller asked to stop
  internal,        // a bug or resource failure on our side (HTTP 500, CLI exit 1)
};

const char* to_string(ErrorKind kind);

struct Error {
  ErrorKind kind = ErrorKind::internal;
  std::string code;     // stable, snake_case, e.g. "gltf_bad_magic"
  std::string message;  // human readable, no library strings, no paths
};

inline Error make_error(ErrorKind kind, std::string code, std::string message) {
  return Error{kind, std::move(code), std::move(message)};
}

// Result<T>: a value or an Error. Deliberately tiny; mirrors std::expected's spelling so it can be
// swapped for it once the toolchain moves to C++23.
template <class T>
class Result {
 public:
  Result(T value) : data_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : data_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return data_.index() == 0; }
  explicit operator bool() const { return ok(); }

  T& value() & { return std::get<0>(data_); }
  const T& value() const& { return std::get<0>(data_); }
  T&& value() && { return std::get<0>(std::move(data_)); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

  const Error& error() const { return std::get<1>(data_); }

 private:
  std::variant<T, Error> data_;
};

// Status: success or an Error, for operations without a value.
class Status {
 public:
  Status() = default;
  Status(Error error) : error_(std::move(error)) {}  // NOLINT(google-explicit-constructor)
  static Status success() { return Status(); }

  bool ok() const { return !error_.has_value(); }
  explicit operator bool() const { return ok(); }
  const Error& error() const { return *error_; }

 private:
  std::optional<Error> error_;
};

}  // namespace pdemesh
