// Internal to the mesh readers/writer (core/mesh_io.cpp, core/io_*.cpp): one reader per format,
// all taking untrusted bytes and returning a raw mesh or an Error with a stable code.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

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

// Text from the file (a material or extension name) as it may appear in a warning: at most `max`
// bytes, printable ASCII only, so a warning never carries control characters or megabytes.
inline std::string printable(std::string_view text, std::size_t max = 64) {
  std::string out;
  for (char c : text.substr(0, max)) out.push_back(c >= 0x20 && c < 0x7F ? c : '?');
  if (text.size() > max) out += "...";
  return out;
}

// OBJ reads its mtllib and map_Kd files under options.resource_dir (the rule of glTF buffers).
Result<ReadResult> read_obj(Bytes bytes, const ReadOptions& options);
Result<ReadResult> read_off(Bytes bytes, const ReadOptions& options);
Result<ReadResult> read_ply(Bytes bytes, const ReadOptions& options);
Result<ReadResult> read_stl(Bytes bytes, const ReadLimits& limits);
// GLB (binary container) or .gltf (JSON text) with embedded or, when options.resource_dir is set,
// local external buffers and images.
Result<ReadResult> read_gltf(Bytes bytes, bool binary, const ReadOptions& options);
// Raw Draco (.drc) point cloud or mesh; only meshes are accepted.
Result<ReadResult> read_drc(Bytes bytes, const ReadOptions& options);

// Draco attribute unique ids as KHR_draco_mesh_compression's "attributes" map gives them; -1 = not
// listed.
struct DracoAttributeIds {
  int position = -1;  // -1: the first POSITION attribute
  int normal = -1;
  int tangent = -1;
  int texcoord0 = -1;
  int texcoord1 = -1;
  int color0 = -1;
};
struct DracoMesh {
  TriangleMesh mesh;
  VertexAttributes attributes;        // per point, local space, not normalised; colours as stored
  std::vector<std::string> warnings;  // attributes that were named but could not be read
};
// Decodes one Draco mesh: positions, faces as stored and (when `appearance`) the attributes `ids`
// names, or with `by_type` (raw .drc) the first NORMAL, COLOR and two TEX_COORD attributes. Shared by
// .drc and KHR_draco_mesh_compression.
Result<DracoMesh> decode_draco(Bytes bytes, const DracoAttributeIds& ids, bool by_type,
                               const ReadLimits& limits, bool appearance);

// A file that a mesh refers to (glTF buffers and images, OBJ mtllib and map_Kd), read only from
// inside `dir`: `relative` (percent-decoding already done) must be a relative path without "..",
// and after resolving symbolic links it must still lie in `dir`. Callers map the problem to codes.
enum class ResourceProblem { none, denied, bad_path, outside_folder, missing, too_large };
struct Resource {
  ResourceProblem problem = ResourceProblem::none;
  std::vector<std::uint8_t> bytes;
};
// Empty `dir`: denied (the server reads uploads alone).
Resource read_resource(const std::string& dir, const std::string& relative, std::uint64_t max_bytes);

// Binary STL has no magic: its size must be 84 + 50 * triangle count.
bool looks_like_binary_stl(Bytes bytes);

// Shared final checks: finite positions, indices in range, limits, at least one triangle.
Status check_mesh(const TriangleMesh& mesh, const ReadLimits& limits);

}  // namespace pdemesh::io
