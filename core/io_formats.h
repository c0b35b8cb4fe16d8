// Internal to the mesh readers/writer (core/mesh_io.cpp, core/io_*.cpp): one reader per format,
// all taking untrusted bytes and returning a raw mesh or an Error with a stable code.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "core/mesh_io.h"

namespace pdemesh::io {

using Bytes = std::span<const std::uint8_t>;

inline Error invalid(std::string code, std::string message) {
  return make_error(ErrorKind::invalid_input, std::move(code), std::move(message));
}
inline Error unsupported(std::string code, std::string message) {
  return make_error(ErrorKind::unsupported, std::move(code), std::move(message));
}
inline Error too_large(std::string code, std::string message) {
  return make_error(ErrorKind::too_large, std::move(code), std::move(message));
}

Result<ReadResult> read_obj(Bytes bytes, const ReadLimits& limits);
Result<ReadResult> read_off(Bytes bytes, const ReadLimits& limits);
Result<ReadResult> read_ply(Bytes bytes, const ReadLimits& limits);
Result<ReadResult> read_stl(Bytes bytes, const ReadLimits& limits);
// GLB (binary container) or .gltf (JSON text) with embedded or, when options.resource_dir is set,
// local external buffers.
Result<ReadResult> read_gltf(Bytes bytes, bool binary, const ReadOptions& options);
// Raw Draco (.drc) point cloud or mesh; only meshes are accepted.
Result<ReadResult> read_drc(Bytes bytes, const ReadLimits& limits);

// Decodes one Draco mesh: positions from the attribute with unique id `position_id` (or the first
// POSITION attribute when negative), faces as stored. Shared by .drc and KHR_draco_mesh_compression.
Result<TriangleMesh> decode_draco(Bytes bytes, int position_id, const ReadLimits& limits);

// Binary STL has no magic: its size must be 84 + 50 * triangle count.
bool looks_like_binary_stl(Bytes bytes);

// Shared final checks: finite positions, indices in range, limits, at least one triangle.
Status check_mesh(const TriangleMesh& mesh, const ReadLimits& limits);

}  // namespace pdemesh::io
