#include "client/cli_util.h"

#include <cstdio>

namespace pdemesh::cli {

void print_error(const Error& error) {
  std::fprintf(stderr, "pdemesh: error [%s]: %s\n", error.code.c_str(), error.message.c_str());
}

void print_usage_error(const std::string& message, const char* usage) {
  std::fprintf(stderr, "pdemesh: error [usage]: %s\nusage: %s\n", message.c_str(), usage);
}

int exit_code_for(const Error& error) {
  switch (error.kind) {
    case ErrorKind::invalid_input:
    case ErrorKind::unsupported:
    case ErrorKind::too_large:
    case ErrorKind::invalid_option:
      return 2;
    case ErrorKind::cannot_process:
    case ErrorKind::canceled:
    case ErrorKind::internal:
      return 1;
  }
  return 1;
}

}  // namespace pdemesh::cli
