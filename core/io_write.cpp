// GLB writer: one node + mesh per TriangleMesh ("level_<k>"), positions (+ unit normals) and
// uint32 indices, either plain or KHR_draco_mesh_compression. Plain output is written to pass the
// Khronos validator without warnings: POSITION min/max from the stored float32 values, 4-byte
// aligned bufferViews with targets, buffer byteLength equal to the padded BIN chunk, a default
// scene. Draco output keeps the glTF accessors (count, min/max, no bufferView) the spec requires.
// The pieces are shared with write_level_glb (core/io_write_level.cpp) through io_write_internal.h.
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/io_formats.h"
#include "core/io_write_internal.h"

namespace pdemesh {
namespace glb {
namespace {

// Draco's edgebreaker (the default) renumbers vertices; sequential keeps them (DEPENDENCIES.md).
constexpr int kDracoSequential = 0;   // draco::MESH_SEQUENTIAL_ENCODING
constexpr int kDracoEdgebreaker = 1;  // draco::MESH_EDGEBREAKER_ENCODING

void pad_to_4(std::vector<std::uint8_t>& bytes, std::uint8_t fill) {
  while (bytes.size() % 4 != 0) bytes.push_back(fill);
}

template <class T>
void append_raw(std::vector<std::uint8_t>& out, const std::vector<T>& values) {
  const std::size_t at = out.size();
  out.resize(at + values.size() * sizeof(T));
  if (!values.empty()) std::memcpy(out.data() + at, values.data(), values.size() * sizeof(T));
}

draco::GeometryAttribute::Type draco_type(DracoAttribute::Kind kind) {
  switch (kind) {
    case DracoAttribute::Kind::position: return draco::GeometryAttribute::POSITION;
    case DracoAttribute::Kind::normal: return draco::GeometryAttribute::NORMAL;
    case DracoAttribute::Kind::color: return draco::GeometryAttribute::COLOR;
    case DracoAttribute::Kind::texcoord: return draco::GeometryAttribute::TEX_COORD;
    case DracoAttribute::Kind::generic: return draco::GeometryAttribute::GENERIC;
  }
  return draco::GeometryAttribute::GENERIC;
}

}  // namespace

std::vector<float> to_float3(const std::vector<Vec3>& v) {
  std::vector<float> out(v.size() * 3);
  for (std::size_t i = 0; i < v.size(); ++i) {
    out[3 * i] = static_cast<float>(v[i].x);
    out[3 * i + 1] = static_cast<float>(v[i].y);
    out[3 * i + 2] = static_cast<float>(v[i].z);
  }
  return out;
}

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
  for (int k = 0; k < 3; ++k)
    m[k] = want_max ? -std::numeric_limits<float>::max() : std::numeric_limits<float>::max();
  for (std::size_t i = 0; i < xyz.size(); i += 3) {
    for (std::size_t k = 0; k < 3; ++k)
      m[k] = want_max ? std::max(m[k], xyz[i + k]) : std::min(m[k], xyz[i + k]);
  }
  return json::array({m[0], m[1], m[2]});
}

std::vector<std::uint32_t> flat_indices(const TriangleMesh& mesh) {
  std::vector<std::uint32_t> indices;
  indices.reserve(mesh.faces.size() * 3);
  for (const Triangle& t : mesh.faces) indices.insert(indices.end(), t.begin(), t.end());
  return indices;
}

Status check_mesh_to_write(const TriangleMesh& mesh) {
  if (mesh.positions.empty() || mesh.faces.empty()) {
    return make_error(ErrorKind::invalid_option, "invalid_option",
                      "a mesh to write has no vertices or faces");
  }
  for (const Vec3& p : mesh.positions) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return make_error(ErrorKind::invalid_input, "non_finite_position",
                        "a mesh to write has a non-finite vertex");
    }
  }
  for (const Triangle& t : mesh.faces) {
    for (VertexId v : t) {
      if (v >= mesh.positions.size()) {
        return make_error(ErrorKind::invalid_input, "index_out_of_range",
                          "a mesh to write has a bad face index");
      }
    }
  }
  return Status::success();
}

Status check_draco_options(const WriteOptions& options) {
  bool ok = options.draco_speed >= 0 && options.draco_speed <= 10;
  for (int bits : {options.position_quantization_bits, options.normal_quantization_bits,
                   options.texcoord_quantization_bits, options.tangent_quantization_bits,
                   options.color_quantization_bits}) {
    ok = ok && bits >= 1 && bits <= 30;
  }
  if (!ok) {
    return make_error(ErrorKind::invalid_option, "invalid_option",
                      "Draco quantization bits must be 1..30 and speed 0..10");
  }
  return Status::success();
}

std::size_t GlbParts::add_view(const std::vector<std::uint8_t>& data, int target) {
  pad_to_4(bin, 0);
  json v = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", data.size()}};
  if (target) v["target"] = target;
  bin.insert(bin.end(), data.begin(), data.end());
  views.push_back(v);
  return views.size() - 1;
}

std::size_t GlbParts::add_float_accessor(const std::vector<float>& values, std::size_t count,
                                         const char* type) {
  std::vector<std::uint8_t> data;
  append_raw(data, values);
  accessors.push_back({{"componentType", kFloat},
                       {"count", count},
                       {"type", type},
                       {"bufferView", add_view(data, kArrayBuffer)},
                       {"byteOffset", 0}});
  return accessors.size() - 1;
}

std::size_t GlbParts::add_index_accessor(const TriangleMesh& mesh) {
  std::vector<std::uint8_t> data;
  append_raw(data, flat_indices(mesh));
  accessors.push_back({{"componentType", kUnsignedInt},
                       {"count", mesh.faces.size() * 3},
                       {"type", "SCALAR"},
                       {"bufferView", add_view(data, kElementArrayBuffer)},
                       {"byteOffset", 0}});
  return accessors.size() - 1;
}

Result<std::vector<std::uint8_t>> draco_encode(const TriangleMesh& mesh,
                                               std::vector<DracoAttribute>& attributes,
                                               const WriteOptions& options) {
  draco::Mesh dm;
  const auto n = static_cast<std::uint32_t>(mesh.positions.size());
  dm.set_num_points(n);
  draco::Encoder encoder;
  for (DracoAttribute& a : attributes) {
    draco::GeometryAttribute ga;
    ga.Init(draco_type(a.kind), nullptr, static_cast<std::uint8_t>(a.components), draco::DT_FLOAT32, false,
            static_cast<std::int64_t>(sizeof(float)) * a.components, 0);
    const int att = dm.AddAttribute(ga, true, n);
    const auto c = static_cast<std::size_t>(a.components);
    for (std::uint32_t i = 0; i < n; ++i) {
      dm.attribute(att)->SetAttributeValue(draco::AttributeValueIndex(i), &(*a.values)[c * std::size_t{i}]);
    }
    a.unique_id = static_cast<int>(dm.attribute(att)->unique_id());
    encoder.SetAttributeQuantization(draco_type(a.kind), a.quantization_bits);
  }
  dm.SetNumFaces(mesh.faces.size());
  for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(mesh.faces[f][static_cast<std::size_t>(k)]);
    dm.SetFace(draco::FaceIndex(f), face);
  }
  encoder.SetSpeedOptions(options.draco_speed, options.draco_speed);
  encoder.SetEncodingMethod(options.preserve_order ? kDracoSequential : kDracoEdgebreaker);
  draco::EncoderBuffer buffer;
  if (!encoder.EncodeMeshToBuffer(dm, &buffer).ok()) {
    return make_error(ErrorKind::internal, "draco_encode_failed", "Draco could not encode the mesh");
  }
  return std::vector<std::uint8_t>(reinterpret_cast<const std::uint8_t*>(buffer.data()),
                                   reinterpret_cast<const std::uint8_t*>(buffer.data()) + buffer.size());
}

Result<std::vector<std::uint8_t>> assemble_glb(json& doc, GlbParts& parts) {
  doc["accessors"] = std::move(parts.accessors);
  doc["bufferViews"] = std::move(parts.views);
  std::vector<std::uint8_t>& bin = parts.bin;
  pad_to_4(bin, 0);
  doc["buffers"] = json::array({{{"byteLength", bin.size()}}});

  // Replace, not throw, on bytes that are not UTF-8: a material name is text from the input.
  const std::string text = doc.dump(-1, ' ', false, json::error_handler_t::replace);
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

}  // namespace glb

Result<std::vector<std::uint8_t>> write_glb(std::span<const TriangleMesh> meshes,
                                            const WriteOptions& options) {
  using glb::json;
  if (meshes.empty()) return make_error(ErrorKind::invalid_option, "invalid_option", "no mesh to write");
  const bool draco = options.compression == Compression::draco;
  if (draco) {
    if (Status s = glb::check_draco_options(options); !s) return s.error();
  }
  json doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "pdemesh"}};
  doc["scene"] = 0;
  json nodes = json::array(), gl_meshes = json::array();
  glb::GlbParts parts;

  for (std::size_t k = 0; k < meshes.size(); ++k) {
    const TriangleMesh& mesh = meshes[k];
    if (Status s = glb::check_mesh_to_write(mesh); !s) return s.error();
    const std::vector<float> xyz = glb::to_float3(mesh.positions);
    const bool with_normals = options.write_normals && mesh.normals.size() == mesh.positions.size();
    const std::vector<float> normals = with_normals ? glb::unit_normals(mesh.normals) : std::vector<float>{};
    json primitive = {{"mode", 4}};
    std::size_t position = 0, normal = 0;
    if (draco) {
      using Kind = glb::DracoAttribute::Kind;
      std::vector<glb::DracoAttribute> attributes = {
          {Kind::position, 3, &xyz, options.position_quantization_bits}};
      if (with_normals) attributes.push_back({Kind::normal, 3, &normals, options.normal_quantization_bits});
      Result<std::vector<std::uint8_t>> encoded = glb::draco_encode(mesh, attributes, options);
      if (!encoded) return encoded.error();
      const std::size_t view = parts.add_view(*encoded, 0);
      json ids = {{"POSITION", attributes[0].unique_id}};
      if (with_normals) ids["NORMAL"] = attributes[1].unique_id;
      primitive["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view}, {"attributes", ids}};
      parts.accessors.push_back(
          {{"componentType", glb::kFloat}, {"count", mesh.positions.size()}, {"type", "VEC3"}});
      position = parts.accessors.size() - 1;
      if (with_normals) {
        parts.accessors.push_back(
            {{"componentType", glb::kFloat}, {"count", mesh.positions.size()}, {"type", "VEC3"}});
        normal = parts.accessors.size() - 1;
      }
      parts.accessors.push_back(
          {{"componentType", glb::kUnsignedInt}, {"count", mesh.faces.size() * 3}, {"type", "SCALAR"}});
    } else {
      position = parts.add_float_accessor(xyz, mesh.positions.size(), "VEC3");
      if (with_normals) normal = parts.add_float_accessor(normals, mesh.positions.size(), "VEC3");
      parts.add_index_accessor(mesh);
    }
    parts.accessors[position]["min"] = glb::min_max(xyz, false);
    parts.accessors[position]["max"] = glb::min_max(xyz, true);
    primitive["attributes"]["POSITION"] = position;
    if (with_normals) primitive["attributes"]["NORMAL"] = normal;
    primitive["indices"] = parts.accessors.size() - 1;
    const std::string name = "level_" + std::to_string(k);
    gl_meshes.push_back({{"name", name}, {"primitives", json::array({primitive})}});
    nodes.push_back({{"name", name}, {"mesh", k}});
  }
  json scene_nodes = json::array();
  for (std::size_t k = 0; k < meshes.size(); ++k) scene_nodes.push_back(k);
  doc["scenes"] = json::array({{{"nodes", scene_nodes}}});
  doc["nodes"] = nodes;
  doc["meshes"] = gl_meshes;
  if (draco) {
    doc["extensionsUsed"] = json::array({"KHR_draco_mesh_compression"});
    doc["extensionsRequired"] = json::array({"KHR_draco_mesh_compression"});
  }
  return glb::assemble_glb(doc, parts);
}

}  // namespace pdemesh
