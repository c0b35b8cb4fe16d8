#include "core/io_formats.h"

namespace pdemesh::io {

Result<ReadResult> read_drc(Bytes, const ReadLimits&) {
  return unsupported("drc_unsupported", "Draco reading is not implemented yet");
}

}  // namespace pdemesh::io
