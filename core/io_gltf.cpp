#include "core/io_formats.h"

namespace pdemesh::io {

Result<ReadResult> read_gltf(Bytes, bool, const ReadOptions&) {
  return unsupported("gltf_unsupported", "glTF reading is not implemented yet");
}

}  // namespace pdemesh::io
