#include "core/status.h"

namespace pdemesh {

const char* to_string(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::invalid_input: return "invalid_input";
    case ErrorKind::unsupported: return "unsupported";
    case ErrorKind::too_large: return "too_large";
    case ErrorKind::invalid_option: return "invalid_option";
    case ErrorKind::cannot_process: return "cannot_process";
    case ErrorKind::canceled: return "canceled";
    case ErrorKind::internal: return "internal";
  }
  return "internal";
}

}  // namespace pdemesh
