#include "core/io_formats.h"

namespace pdemesh {

Result<std::vector<std::uint8_t>> write_glb(std::span<const TriangleMesh>, const WriteOptions&) {
  return make_error(ErrorKind::internal, "not_implemented", "GLB writing is not implemented yet");
}

}  // namespace pdemesh
