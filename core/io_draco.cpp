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

// Draco converts a DT_BOOL attribute by loading its bytes as C++ bool, undefined for any byte but
// 0 and 1 (fuzz_drc: a NORMAL stored as bool with a byte 95); no glTF or mesh attribute is
// boolean, so such an attribute is not read at all.
bool numeric(const draco::PointAttribute& a) {
  switch (a.data_type()) {
    case draco::DT_INT8:
    case draco::DT_UINT8:
    case draco::DT_INT16:
    case draco::DT_UINT16:
    case draco::DT_INT32:
    case draco::DT_UINT32:
    case draco::DT_INT64:
    case draco::DT_UINT64:
    case draco::DT_FLOAT32:
    case draco::DT_FLOAT64: return true;
    default: return false;
  }
}

// Reads `components` floats per point into `out` (returns false, leaving `out` empty, when the
// attribute cannot be read for every point or holds non-finite values).
bool read_points(const draco::Mesh& dm, const draco::PointAttribute& a, int components, bool unit_scale,
                 std::vector<std::array<float, 4>>& out) {
  const std::uint32_t points = dm.num_points();
  out.clear();
  if (!numeric(a)) return false;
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

// Draco sizes its buffers by the counts its header claims (the Edgebreaker corner table by the
// face count) before it reads the data that would back them: a 20-byte file claiming 400 million
// faces made it ask for 4.7 GB (fuzz_drc). So the claims are read here first, the fields in the
// order Draco reads them (draco/compression: the file header, the optional metadata, then the
// connectivity header of the sequential or Edgebreaker coder), and checked against the limits and
// against what the bytes can hold: real meshes carry at most 0.8 faces per byte (the Draco files
// of ../shared/data, docs/decisions/fuzzing.md), so a claim of more than kMaxCountPerByte faces or
// points per byte is not a mesh. Anything this reader cannot follow is left to Draco, which then
// fails on the same field before allocating.
constexpr std::uint64_t kMaxCountPerByte = 64;

class HeaderReader {
 public:
  explicit HeaderReader(Bytes bytes) : bytes_(bytes) {}
  bool skip(std::uint64_t n) {
    if (n > bytes_.size() - pos_) return false;
    pos_ += static_cast<std::size_t>(n);
    return true;
  }
  bool u8(std::uint32_t& v) {
    if (pos_ >= bytes_.size()) return false;
    v = bytes_[pos_++];
    return true;
  }
  bool u32(std::uint32_t& v) {
    if (bytes_.size() - pos_ < 4) return false;
    v = 0;
    for (int i = 3; i >= 0; --i) v = v << 8 | bytes_[pos_ + static_cast<std::size_t>(i)];
    pos_ += 4;
    return true;
  }
  // Draco's unsigned varint: 7 bits per byte, least significant first, at most 5 bytes, computed in
  // 32 bits as Draco does (so a long one wraps the same way).
  bool varint(std::uint32_t& v) {
    std::size_t n = 0;
    while (true) {
      if (pos_ + n >= bytes_.size() || n == 5) return false;
      if (!(bytes_[pos_ + n++] & 0x80)) break;
    }
    v = 0;
    for (std::size_t i = n; i-- > 0;) v = v << 7 | (bytes_[pos_ + i] & 0x7Fu);
    pos_ += n;
    return true;
  }
  // Either 32 bits (bitstreams before `varint_from`) or a varint.
  bool count(std::uint32_t& v, bool as_varint) { return as_varint ? varint(v) : u32(v); }

 private:
  Bytes bytes_;
  std::size_t pos_ = 0;
};

// One Draco metadata block with its sub-metadata (draco/metadata/metadata_decoder.cc): named binary
// entries, then a count of sub-metadata, each of which starts with its name. Draco reads them
// depth first; for skipping only their number matters.
bool skip_metadata_block(HeaderReader& in) {
  auto name = [&in] {
    std::uint32_t len = 0;
    return in.u8(len) && in.skip(len);
  };
  std::uint64_t blocks_left = 1;  // the root; each block read adds its sub-metadata count
  for (bool root = true; blocks_left > 0; root = false) {
    --blocks_left;
    std::uint32_t entries = 0, subs = 0;
    if ((!root && !name()) || !in.varint(entries)) return false;
    for (std::uint32_t e = 0; e < entries; ++e) {
      std::uint32_t size = 0;
      if (!name() || !in.varint(size) || size == 0 || !in.skip(size)) return false;
    }
    if (!in.varint(subs)) return false;
    blocks_left += subs;  // each costs at least 3 bytes, so running out of bytes ends the loop
  }
  return true;
}

// Geometry metadata: per-attribute blocks (each after its attribute id), then the geometry's own.
bool skip_metadata(HeaderReader& in) {
  std::uint32_t attributes = 0;
  if (!in.varint(attributes)) return false;
  for (std::uint32_t i = 0; i < attributes; ++i) {
    std::uint32_t id = 0;
    if (!in.varint(id) || !skip_metadata_block(in)) return false;
  }
  return skip_metadata_block(in);
}

Status check_claimed_counts(Bytes bytes, const ReadLimits& limits) {
  HeaderReader in(bytes);
  std::uint32_t major = 0, minor = 0, type = 0, method = 0, flags_lo = 0, flags_hi = 0;
  if (!in.skip(5) || !in.u8(major) || !in.u8(minor) || !in.u8(type) || !in.u8(method) || !in.u8(flags_lo) ||
      !in.u8(flags_hi)) {
    return Status::success();
  }
  const std::uint32_t version = major << 8 | minor;
  if (type != 1 || major < 1 || major > 2) return Status::success();
  if (version >= 0x0103 && (flags_hi & 0x80) && !skip_metadata(in)) return Status::success();
  std::uint32_t faces = 0, points = 0;
  if (method == 0) {  // sequential
    if (!in.count(faces, version >= 0x0202) || !in.count(points, version >= 0x0202)) return Status::success();
  } else if (method == 1) {  // Edgebreaker
    std::uint32_t traversal = 0, new_vertices = 0;
    if (!in.u8(traversal)) return Status::success();
    if (version < 0x0202 && !in.count(new_vertices, version >= 0x0200)) return Status::success();
    if (!in.count(points, version >= 0x0200) || !in.count(faces, version >= 0x0200)) return Status::success();
  } else {
    return Status::success();
  }
  if (points > limits.max_vertices) {
    return too_large("too_many_vertices", "the Draco mesh has more vertices than the configured limit");
  }
  if (faces > limits.max_faces) {
    return too_large("too_many_faces", "the Draco mesh has more triangles than the configured limit");
  }
  if (std::max(faces, points) > kMaxCountPerByte * bytes.size()) {
    return invalid("draco_decode_failed", "the Draco header claims " +
                                              std::to_string(std::max(faces, points)) +
                                              " faces or points in " + std::to_string(bytes.size()) +
                                              " bytes, more than any mesh compresses to");
  }
  return Status::success();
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
  if (Status s = check_claimed_counts(bytes, limits); !s) return s.error();
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok() || !decoded.value()) {
    return invalid("draco_decode_failed", "the Draco mesh data could not be decoded");
  }
  const draco::Mesh& dm = *decoded.value();
  const draco::PointAttribute* position =
      ids.position >= 0 ? dm.GetAttributeByUniqueId(static_cast<std::uint32_t>(ids.position))
                        : dm.GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!position || position->num_components() < 3 || !numeric(*position)) {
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
