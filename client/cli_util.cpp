#include "client/cli_util.h"

#include <cstdio>

namespace pdemesh::cli {

void print_error(const std::string& code, const std::string& message) {
  std::fprintf(stderr, "pdemesh: error [%s]: %s\n", code.c_str(), message.c_str());
}

void print_error(const Error& error) { print_error(error.code, error.message); }

int exit_code_for(const Error& error) {
  switch (error.kind) {
    case ErrorKind::invalid_input:
    case ErrorKind::unsupported:
    case ErrorKind::too_large:
    case ErrorKind::invalid_option: return kExitUsage;
    case ErrorKind::cannot_process:
    case ErrorKind::canceled:
    case ErrorKind::internal: return kExitFailed;
  }
  return kExitFailed;
}

}  // namespace pdemesh::cli
