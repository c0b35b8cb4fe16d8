// Draco decoding for raw .drc files and for glTF's KHR_draco_mesh_compression. Only
// draco::Decoder touches the bytes (the Draco authors' hardened entry point); we check what it
// returns (attribute present, at least 3 components, point and face counts within our limits) and
// never pass its error strings on.
#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include "core/io_formats.h"

namespace pdemesh::io {

Result<TriangleMesh> decode_draco(Bytes bytes, int position_id, const ReadLimits& limits) {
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
      position_id >= 0 ? dm.GetAttributeByUniqueId(static_cast<std::uint32_t>(position_id))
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
  TriangleMesh mesh;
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
  return mesh;
}

Result<ReadResult> read_drc(Bytes bytes, const ReadLimits& limits) {
  Result<TriangleMesh> mesh = decode_draco(bytes, -1, limits);
  if (!mesh) return mesh.error();
  Status s = check_mesh(*mesh, limits);
  if (!s) return s.error();
  ReadResult r;
  r.mesh = std::move(*mesh);
  r.format = MeshFormat::drc;
  r.primitives = 1;
  return r;
}

}  // namespace pdemesh::io
