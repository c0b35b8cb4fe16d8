// Draco decoding for raw .drc files and for glTF's KHR_draco_mesh_compression. Only
// draco::Decoder touches the bytes (the Draco authors' hardened entry point); we check what it
// returns (attribute present, at least 3 components, point and face counts within our limits) and
// never pass its error strings on.
#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>

#include "core/io_formats.h"

namespace pdemesh::io {
namespace {

// The attribute named by `id` (a unique id, as glTF's extension gives them), or when `id` is
// negative and `by_type` is set, the `nth` attribute of Draco type `type` (raw .drc files).
const draco::PointAttribute* find_attribute(const draco::Mesh& dm, int id, bool by_type,
                                            draco::GeometryAttribute::Type type, int nth = 0) {
  if (id >= 0) return dm.GetAttributeByUniqueId(static_cast<std::uint32_t>(id));
  if (!by_type || dm.NumNamedAttributes(type) <= nth) return nullptr;
  return dm.GetNamedAttribute(type, nth);
}

// Integer attributes that Draco does not mark normalized still mean 0..1 for colours and UVs
// (glTF allows only normalized integers there); Draco divides only when the flag is set.
double integer_scale(const draco::PointAttribute& a) {
  if (a.normalized()) return 1;
  switch (a.data_type()) {
    case draco::DT_UINT8: return 1.0 / 255;
    case draco::DT_UINT16: return 1.0 / 65535;
    case draco::DT_INT8: return 1.0 / 127;
    case draco::DT_INT16: return 1.0 / 32767;
    default: return 1;
  }
}

// Reads `components` floats per point into `out` (returns false, leaving `out` empty, when the
// attribute cannot be read for every point or holds non-finite values).
bool read_points(const draco::Mesh& dm, const draco::PointAttribute& a, int components, bool unit_scale,
                 std::vector<std::array<float, 4>>& out) {
  const std::uint32_t points = dm.num_points();
  out.assign(points, {0, 0, 0, 1});
  const double scale = unit_scale ? integer_scale(a) : 1;
  for (std::uint32_t i = 0; i < points; ++i) {
    float v[4] = {0, 0, 0, 1};
    const draco::AttributeValueIndex avi = a.mapped_index(draco::PointIndex(i));
    if (avi.value() >= a.size() || !a.ConvertValue<float>(avi, static_cast<std::int8_t>(components), v)) {
      out.clear();
      return false;
    }
    // Components the attribute lacks keep {0, 0, 0, 1}'s (an RGB colour is opaque); Draco would
    // have written zeros there.
    const int present = std::min<int>(components, a.num_components());
    for (int k = 0; k < present; ++k) {
      const double x = v[k] * scale;
      if (!std::isfinite(x)) {
        out.clear();
        return false;
      }
      out[i][static_cast<std::size_t>(k)] = static_cast<float>(x);
    }
  }
  return true;
}

}  // namespace

Result<DracoMesh> decode_draco(Bytes bytes, const DracoAttributeIds& ids, bool by_type,
                               const ReadLimits& limits, bool appearance) {
  if (bytes.empty()) return invalid("draco_decode_failed", "the Draco data is empty");
  draco::DecoderBuffer buffer;
  buffer.Init(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) return invalid("draco_decode_failed", "the Draco data has no valid header");
  if (type.value() != draco::TRIANGULAR_MESH) {
    return unsupported("draco_not_a_mesh", "the Draco data is a point cloud, not a triangle mesh");
  }
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok() || !decoded.value()) {
    return invalid("draco_decode_failed", "the Draco mesh data could not be decoded");
  }
  const draco::Mesh& dm = *decoded.value();
  const draco::PointAttribute* position =
      ids.position >= 0 ? dm.GetAttributeByUniqueId(static_cast<std::uint32_t>(ids.position))
                        : dm.GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!position || position->num_components() < 3) {
    return invalid("draco_missing_position", "the Draco mesh has no usable 3-component position attribute");
  }
  const std::uint64_t points = dm.num_points();
  const std::uint64_t faces = dm.num_faces();
  if (points > limits.max_vertices) {
    return too_large("too_many_vertices", "the Draco mesh has more vertices than the configured limit");
  }
  if (faces > limits.max_faces) {
    return too_large("too_many_faces", "the Draco mesh has more triangles than the configured limit");
  }
  DracoMesh out;
  TriangleMesh& mesh = out.mesh;
  mesh.positions.resize(static_cast<std::size_t>(points));
  for (std::uint32_t i = 0; i < points; ++i) {
    float v[3] = {0, 0, 0};
    const draco::AttributeValueIndex avi = position->mapped_index(draco::PointIndex(i));
    if (avi.value() >= position->size() || !position->ConvertValue<float>(avi, 3, v)) {
      return invalid("draco_decode_failed", "a Draco position could not be read");
    }
    mesh.positions[i] = Vec3{v[0], v[1], v[2]};
  }
  mesh.faces.resize(static_cast<std::size_t>(faces));
  for (std::uint32_t f = 0; f < faces; ++f) {
    const draco::Mesh::Face& face = dm.face(draco::FaceIndex(f));
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = face[k].value();
      if (v >= points) return invalid("index_out_of_range", "a Draco face refers to a missing point");
      mesh.faces[f][static_cast<std::size_t>(k)] = v;
    }
  }
  if (!appearance) return out;

  // Attributes: an id that names nothing, or an attribute that cannot be read, is dropped with a
  // warning; the geometry stands.
  using T = draco::GeometryAttribute;
  std::vector<std::array<float, 4>> values;
  auto attribute = [&](const char* name, int id, T::Type draco_type, int nth, int min_components,
                       int components, bool unit_scale) -> bool {
    const draco::PointAttribute* a = find_attribute(dm, id, by_type, draco_type, nth);
    if (!a) {
      if (id >= 0)
        out.warnings.push_back(std::string("Draco ") + name +
                               ": attribute id names nothing [draco_bad_attribute]");
      return false;
    }
    if (a->num_components() < min_components || !read_points(dm, *a, components, unit_scale, values)) {
      out.warnings.push_back(std::string("Draco ") + name +
                             ": attribute cannot be read [draco_bad_attribute]");
      return false;
    }
    return true;
  };
  VertexAttributes& attrs = out.attributes;
  if (attribute("NORMAL", ids.normal, T::NORMAL, 0, 3, 3, false)) {
    attrs.normals.resize(values.size());
    for (std::size_t i = 0; i < values.size(); ++i)
      attrs.normals[i] = Vec3{values[i][0], values[i][1], values[i][2]};
  }
  // Tangents have no Draco type of their own: only by glTF id.
  if (ids.tangent >= 0 && attribute("TANGENT", ids.tangent, T::GENERIC, 0, 4, 4, false))
    attrs.tangents = values;
  for (int set = 0; set < 2; ++set) {
    const int id = set == 0 ? ids.texcoord0 : ids.texcoord1;
    if (!attribute(set == 0 ? "TEXCOORD_0" : "TEXCOORD_1", id, T::TEX_COORD, set, 2, 2, true)) continue;
    std::vector<Vec2>& uv = set == 0 ? attrs.uv0 : attrs.uv1;
    uv.resize(values.size());
    for (std::size_t i = 0; i < values.size(); ++i) uv[i] = Vec2{values[i][0], values[i][1]};
  }
  if (attribute("COLOR_0", ids.color0, T::COLOR, 0, 3, 4, true)) attrs.color0 = values;
  return out;
}

Result<ReadResult> read_drc(Bytes bytes, const ReadOptions& options) {
  Result<DracoMesh> decoded =
      decode_draco(bytes, DracoAttributeIds{}, true, options.limits, options.appearance);
  if (!decoded) return decoded.error();
  for (Vec3& n : decoded->attributes.normals) {
    const double len = norm(n);
    n = len > 0 ? n * (1.0 / len) : Vec3{0, 0, 0};
  }
  // A raw .drc says nothing of colour spaces; its colours come from PLY/OBJ (8-bit display values),
  // so sRGB, as three.js's DRACOLoader takes them too. glTF's Draco colours are linear already.
  for (std::array<float, 4>& c : decoded->attributes.color0) {
    for (int k = 0; k < 3; ++k)
      c[static_cast<std::size_t>(k)] = static_cast<float>(srgb_to_linear(c[static_cast<std::size_t>(k)]));
  }
  Status s = check_mesh(decoded->mesh, options.limits);
  if (!s) return s.error();
  ReadResult r;
  r.mesh = std::move(decoded->mesh);
  r.format = MeshFormat::drc;
  r.primitives = 1;
  r.appearance.attributes = std::move(decoded->attributes);
  r.appearance.warnings = std::move(decoded->warnings);
  return r;
}

}  // namespace pdemesh::io
