// Internal to the GLB writers (core/io_write.cpp: write_glb and these helpers;
// core/io_write_level.cpp: write_level_glb): the pieces both assemble a GLB from.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/status.h"

namespace pdemesh::glb {

using json = nlohmann::json;

inline constexpr int kArrayBuffer = 34962;
inline constexpr int kElementArrayBuffer = 34963;
inline constexpr int kFloat = 5126;
inline constexpr int kUnsignedInt = 5125;

std::vector<float> to_float3(const std::vector<Vec3>& v);
// The validator wants unit normals (within ~1e-3 after float rounding); zero ones get +Z.
std::vector<float> unit_normals(const std::vector<Vec3>& normals);
// Per-axis min or max of xyz triples, from the stored float32 values (as the validator checks).
json min_max(const std::vector<float>& xyz, bool want_max);
std::vector<std::uint32_t> flat_indices(const TriangleMesh& mesh);

// Errors: invalid_option (no vertices or faces), non_finite_position, index_out_of_range.
Status check_mesh_to_write(const TriangleMesh& mesh);
// Errors: invalid_option (quantization bits outside 1..30, speed outside 0..10).
Status check_draco_options(const WriteOptions& options);

// The JSON arrays and the BIN chunk of a GLB being assembled.
struct GlbParts {
  json accessors = json::array();
  json views = json::array();
  std::vector<std::uint8_t> bin;

  std::size_t add_view(const std::vector<std::uint8_t>& data, int target);  // target 0: none
  // A float accessor of `type` ("VEC3", ...) over `values` in a bufferView of its own.
  std::size_t add_float_accessor(const std::vector<float>& values, std::size_t count, const char* type);
  std::size_t add_index_accessor(const TriangleMesh& mesh);
};

// One vertex attribute for Draco: `components` floats per point.
struct DracoAttribute {
  enum class Kind { position, normal, color, texcoord, generic };
  Kind kind = Kind::position;
  int components = 3;
  const std::vector<float>* values = nullptr;
  int quantization_bits = 16;
  int unique_id = -1;  // out: the id KHR_draco_mesh_compression's "attributes" names
};

// The mesh's faces and the attributes in the order given (POSITION first): the order fixes the
// bytes. Errors: internal "draco_encode_failed".
Result<std::vector<std::uint8_t>> draco_encode(const TriangleMesh& mesh,
                                               std::vector<DracoAttribute>& attributes,
                                               const WriteOptions& options);

// doc + parts -> the GLB container (sets accessors, bufferViews, buffers). Errors: too_large
// "output_too_large".
Result<std::vector<std::uint8_t>> assemble_glb(json& doc, GlbParts& parts);

}  // namespace pdemesh::glb
