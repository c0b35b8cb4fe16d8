// GLB writer: one node + mesh per TriangleMesh ("level_<k>"), positions (+ unit normals) and
// uint32 indices, either plain or KHR_draco_mesh_compression. Plain output is written to pass the
// Khronos validator without warnings: POSITION min/max from the stored float32 values, 4-byte
// aligned bufferViews with targets, buffer byteLength equal to the padded BIN chunk, a default
// scene. Draco output keeps the glTF accessors (count, min/max, no bufferView) the spec requires.
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "core/io_formats.h"

namespace pdemesh {
namespace {

using json = nlohmann::json;

constexpr int kArrayBuffer = 34962;
constexpr int kElementArrayBuffer = 34963;
constexpr int kFloat = 5126;
constexpr int kUnsignedInt = 5125;
// Draco's edgebreaker (the default) renumbers vertices; sequential keeps them (DEPENDENCIES.md).
constexpr int kDracoSequential = 0;  // draco::MESH_SEQUENTIAL_ENCODING
constexpr int kDracoEdgebreaker = 1; // draco::MESH_EDGEBREAKER_ENCODING

void pad_to_4(std::vector<std::uint8_t>& bytes, std::uint8_t fill) {
  while (bytes.size() % 4 != 0) bytes.push_back(fill);
}

template <class T>
void append_raw(std::vector<std::uint8_t>& out, const std::vector<T>& values) {
  const std::size_t at = out.size();
  out.resize(at + values.size() * sizeof(T));
  if (!values.empty()) std::memcpy(out.data() + at, values.data(), values.size() * sizeof(T));
}

std::vector<float> to_float3(const std::vector<Vec3>& v) {
  std::vector<float> out(v.size() * 3);
  for (std::size_t i = 0; i < v.size(); ++i) {
    out[3 * i] = static_cast<float>(v[i].x);
    out[3 * i + 1] = static_cast<float>(v[i].y);
    out[3 * i + 2] = static_cast<float>(v[i].z);
  }
  return out;
}

// The validator wants unit normals (within ~1e-3 after float rounding); zero ones get +Z.
std::vector<float> unit_normals(const std::vector<Vec3>& normals) {
  std::vector<Vec3> n(normals.size());
  for (std::size_t i = 0; i < normals.size(); ++i) {
    const Vec3 u = normalized(normals[i]);
    n[i] = squared_norm(u) > 0.5 ? u : Vec3{0, 0, 1};
  }
  return to_float3(n);
}

json min_max(const std::vector<float>& xyz, bool want_max) {
  float m[3];
  for (int k = 0; k < 3; ++k) m[k] = want_max ? -std::numeric_limits<float>::max() : std::numeric_limits<float>::max();
  for (std::size_t i = 0; i < xyz.size(); i += 3) {
    for (std::size_t k = 0; k < 3; ++k) m[k] = want_max ? std::max(m[k], xyz[i + k]) : std::min(m[k], xyz[i + k]);
  }
  return json::array({m[0], m[1], m[2]});
}

Result<std::vector<std::uint8_t>> draco_encode(const TriangleMesh& mesh, const std::vector<float>& xyz,
                                               const std::vector<float>* normals, const WriteOptions& options,
                                               int& position_id, int& normal_id) {
  draco::Mesh dm;
  const auto n = static_cast<std::uint32_t>(mesh.positions.size());
  dm.set_num_points(n);
  draco::GeometryAttribute pos;
  pos.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int pos_att = dm.AddAttribute(pos, true, n);
  for (std::uint32_t i = 0; i < n; ++i) {
    dm.attribute(pos_att)->SetAttributeValue(draco::AttributeValueIndex(i), &xyz[3 * std::size_t{i}]);
  }
  position_id = static_cast<int>(dm.attribute(pos_att)->unique_id());
  normal_id = -1;
  if (normals) {
    draco::GeometryAttribute nor;
    nor.Init(draco::GeometryAttribute::NORMAL, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
    const int nor_att = dm.AddAttribute(nor, true, n);
    for (std::uint32_t i = 0; i < n; ++i) {
      dm.attribute(nor_att)->SetAttributeValue(draco::AttributeValueIndex(i), &(*normals)[3 * std::size_t{i}]);
    }
    normal_id = static_cast<int>(dm.attribute(nor_att)->unique_id());
  }
  dm.SetNumFaces(mesh.faces.size());
  for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(mesh.faces[f][static_cast<std::size_t>(k)]);
    dm.SetFace(draco::FaceIndex(f), face);
  }
  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.position_quantization_bits);
  if (normals) encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, options.normal_quantization_bits);
  encoder.SetSpeedOptions(options.draco_speed, options.draco_speed);
  encoder.SetEncodingMethod(options.preserve_order ? kDracoSequential : kDracoEdgebreaker);
  draco::EncoderBuffer buffer;
  if (!encoder.EncodeMeshToBuffer(dm, &buffer).ok()) {
    return make_error(ErrorKind::internal, "draco_encode_failed", "Draco could not encode the mesh");
  }
  return std::vector<std::uint8_t>(reinterpret_cast<const std::uint8_t*>(buffer.data()),
                                   reinterpret_cast<const std::uint8_t*>(buffer.data()) + buffer.size());
}

}  // namespace

Result<std::vector<std::uint8_t>> write_glb(std::span<const TriangleMesh> meshes, const WriteOptions& options) {
  if (meshes.empty()) return make_error(ErrorKind::invalid_option, "invalid_option", "no mesh to write");
  const bool draco = options.compression == Compression::draco;
  if (draco && (options.position_quantization_bits < 1 || options.position_quantization_bits > 30 ||
                options.normal_quantization_bits < 1 || options.normal_quantization_bits > 30 ||
                options.draco_speed < 0 || options.draco_speed > 10)) {
    return make_error(ErrorKind::invalid_option, "invalid_option",
                      "Draco quantization bits must be 1..30 and speed 0..10");
  }
  json doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "pdemesh"}};
  doc["scene"] = 0;
  json nodes = json::array(), gl_meshes = json::array(), accessors = json::array(), views = json::array();
  std::vector<std::uint8_t> bin;
  auto add_view = [&](const std::vector<std::uint8_t>& data, int target) {
    pad_to_4(bin, 0);
    json v = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", data.size()}};
    if (target) v["target"] = target;
    bin.insert(bin.end(), data.begin(), data.end());
    views.push_back(v);
    return views.size() - 1;
  };

  for (std::size_t k = 0; k < meshes.size(); ++k) {
    const TriangleMesh& mesh = meshes[k];
    if (mesh.positions.empty() || mesh.faces.empty()) {
      return make_error(ErrorKind::invalid_option, "invalid_option", "a mesh to write has no vertices or faces");
    }
    for (const Vec3& p : mesh.positions) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
        return make_error(ErrorKind::invalid_input, "non_finite_position", "a mesh to write has a non-finite vertex");
      }
    }
    for (const Triangle& t : mesh.faces) {
      for (VertexId v : t) {
        if (v >= mesh.positions.size()) {
          return make_error(ErrorKind::invalid_input, "index_out_of_range", "a mesh to write has a bad face index");
        }
      }
    }
    const std::vector<float> xyz = to_float3(mesh.positions);
    const bool with_normals = options.write_normals && mesh.normals.size() == mesh.positions.size();
    const std::vector<float> normals = with_normals ? unit_normals(mesh.normals) : std::vector<float>{};
    json position_accessor = {{"componentType", kFloat}, {"count", mesh.positions.size()}, {"type", "VEC3"},
                              {"min", min_max(xyz, false)}, {"max", min_max(xyz, true)}};
    json normal_accessor = {{"componentType", kFloat}, {"count", mesh.positions.size()}, {"type", "VEC3"}};
    json index_accessor = {{"componentType", kUnsignedInt}, {"count", mesh.faces.size() * 3}, {"type", "SCALAR"}};
    json primitive = {{"mode", 4}};
    if (draco) {
      int position_id = -1, normal_id = -1;
      Result<std::vector<std::uint8_t>> encoded =
          draco_encode(mesh, xyz, with_normals ? &normals : nullptr, options, position_id, normal_id);
      if (!encoded) return encoded.error();
      const std::size_t view = add_view(*encoded, 0);
      json attributes = {{"POSITION", position_id}};
      if (with_normals) attributes["NORMAL"] = normal_id;
      primitive["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view}, {"attributes", attributes}};
    } else {
      std::vector<std::uint8_t> data;
      append_raw(data, xyz);
      position_accessor["bufferView"] = add_view(data, kArrayBuffer);
      position_accessor["byteOffset"] = 0;
      if (with_normals) {
        data.clear();
        append_raw(data, normals);
        normal_accessor["bufferView"] = add_view(data, kArrayBuffer);
        normal_accessor["byteOffset"] = 0;
      }
      std::vector<std::uint32_t> indices;
      indices.reserve(mesh.faces.size() * 3);
      for (const Triangle& t : mesh.faces) indices.insert(indices.end(), t.begin(), t.end());
      data.clear();
      append_raw(data, indices);
      index_accessor["bufferView"] = add_view(data, kElementArrayBuffer);
      index_accessor["byteOffset"] = 0;
    }
    accessors.push_back(position_accessor);
    primitive["attributes"]["POSITION"] = accessors.size() - 1;
    if (with_normals) {
      accessors.push_back(normal_accessor);
      primitive["attributes"]["NORMAL"] = accessors.size() - 1;
    }
    accessors.push_back(index_accessor);
    primitive["indices"] = accessors.size() - 1;
    const std::string name = "level_" + std::to_string(k);
    gl_meshes.push_back({{"name", name}, {"primitives", json::array({primitive})}});
    nodes.push_back({{"name", name}, {"mesh", k}});
  }
  json scene_nodes = json::array();
  for (std::size_t k = 0; k < meshes.size(); ++k) scene_nodes.push_back(k);
  doc["scenes"] = json::array({{{"nodes", scene_nodes}}});
  doc["nodes"] = nodes;
  doc["meshes"] = gl_meshes;
  doc["accessors"] = accessors;
  doc["bufferViews"] = views;
  pad_to_4(bin, 0);
  doc["buffers"] = json::array({{{"byteLength", bin.size()}}});
  if (draco) {
    doc["extensionsUsed"] = json::array({"KHR_draco_mesh_compression"});
    doc["extensionsRequired"] = json::array({"KHR_draco_mesh_compression"});
  }

  const std::string text = doc.dump();
  std::vector<std::uint8_t> json_chunk(text.begin(), text.end());
  pad_to_4(json_chunk, ' ');
  const std::uint64_t total = 12 + 8 + json_chunk.size() + 8 + bin.size();
  if (total > 0xFFFFFFFFull) {
    return make_error(ErrorKind::too_large, "output_too_large", "the GLB would exceed 4 GiB");
  }
  std::vector<std::uint8_t> out;
  out.reserve(static_cast<std::size_t>(total));
  auto put32 = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  };
  put32(0x46546C67);  // "glTF"
  put32(2);
  put32(static_cast<std::uint32_t>(total));
  put32(static_cast<std::uint32_t>(json_chunk.size()));
  put32(0x4E4F534A);  // "JSON"
  out.insert(out.end(), json_chunk.begin(), json_chunk.end());
  put32(static_cast<std::uint32_t>(bin.size()));
  put32(0x004E4942);  // "BIN\0"
  out.insert(out.end(), bin.begin(), bin.end());
  return out;
}

}  // namespace pdemesh
