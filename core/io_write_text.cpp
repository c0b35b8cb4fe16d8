// OBJ and PLY writers (core/mesh_io.h): the formats learning pipelines that consume semi-regular
// meshes read (SubdivNet and Neural Subdivision read OBJ). Both keep the vertex and face order.
#include <bit>
#include <charconv>
#include <cstring>
#include <string>

#include "core/io_formats.h"

namespace pdemesh {
namespace {

void append(std::vector<std::uint8_t>& out, std::string_view text) {
  out.insert(out.end(), text.begin(), text.end());
}

// Shortest decimal text that reads back to the same float32: the precision GLB stores, without
// the 17 digits a double would print.
void append_float(std::vector<std::uint8_t>& out, double value) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, static_cast<float>(value));
  out.insert(out.end(), buf, r.ptr);
}

void append_uint(std::vector<std::uint8_t>& out, std::uint64_t value) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof buf, value);
  out.insert(out.end(), buf, r.ptr);
}

// Header comments must stay one line each whatever the caller passes.
std::string one_line(const std::string& text) {
  std::string s = text;
  for (char& c : s) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return s;
}

Status check_writable(const TriangleMesh& mesh) {
  if (!mesh.normals.empty() && mesh.normals.size() != mesh.positions.size()) {
    return make_error(ErrorKind::internal, "write_bad_normals",
                      "the mesh has a normal count unlike its vertex count");
  }
  for (const Triangle& t : mesh.faces) {
    for (VertexId v : t) {
      if (v >= mesh.positions.size()) {
        return make_error(ErrorKind::internal, "write_bad_index",
                          "a face names a vertex the mesh does not have");
      }
    }
  }
  return Status::success();
}

template <class T>
void append_le(std::vector<std::uint8_t>& out, T value) {
  static_assert(std::endian::native == std::endian::little, "PLY writer assumes a little-endian host");
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  out.insert(out.end(), b, b + sizeof(T));
}

}  // namespace

Result<std::vector<std::uint8_t>> write_obj(const TriangleMesh& mesh, const std::string& comment) {
  if (Status s = check_writable(mesh); !s) return s.error();
  const bool normals = !mesh.normals.empty();
  std::vector<std::uint8_t> out;
  // ~30 bytes a vertex (+30 with normals), ~25 a face.
  out.reserve(mesh.positions.size() * (normals ? 60 : 30) + mesh.faces.size() * (normals ? 40 : 25) + 64);
  if (!comment.empty()) {
    append(out, "# ");
    append(out, one_line(comment));
    append(out, "\n");
  }
  for (const Vec3& p : mesh.positions) {
    append(out, "v ");
    append_float(out, p.x);
    append(out, " ");
    append_float(out, p.y);
    append(out, " ");
    append_float(out, p.z);
    append(out, "\n");
  }
  for (const Vec3& n : mesh.normals) {
    append(out, "vn ");
    append_float(out, n.x);
    append(out, " ");
    append_float(out, n.y);
    append(out, " ");
    append_float(out, n.z);
    append(out, "\n");
  }
  for (const Triangle& t : mesh.faces) {
    append(out, "f");
    for (VertexId v : t) {
      append(out, " ");
      append_uint(out, std::uint64_t{v} + 1);
      if (normals) {
        append(out, "//");
        append_uint(out, std::uint64_t{v} + 1);
      }
    }
    append(out, "\n");
  }
  return out;
}

Result<std::vector<std::uint8_t>> write_ply(const TriangleMesh& mesh, const std::string& comment) {
  if (Status s = check_writable(mesh); !s) return s.error();
  if (mesh.positions.size() > 0x7FFFFFFFu) {
    return make_error(ErrorKind::too_large, "write_too_many_vertices",
                      "PLY int indices hold at most 2^31 - 1 vertices");
  }
  const bool normals = !mesh.normals.empty();
  std::string header = "ply\nformat binary_little_endian 1.0\n";
  if (!comment.empty()) header += "comment " + one_line(comment) + "\n";
  header += "element vertex " + std::to_string(mesh.positions.size()) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (normals) header += "property float nx\nproperty float ny\nproperty float nz\n";
  header += "element face " + std::to_string(mesh.faces.size()) + "\n";
  header += "property list uchar int vertex_indices\nend_header\n";
  std::vector<std::uint8_t> out;
  out.reserve(header.size() + mesh.positions.size() * (normals ? 24 : 12) + mesh.faces.size() * 13);
  append(out, header);
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const Vec3& p = mesh.positions[i];
    append_le(out, static_cast<float>(p.x));
    append_le(out, static_cast<float>(p.y));
    append_le(out, static_cast<float>(p.z));
    if (normals) {
      const Vec3& n = mesh.normals[i];
      append_le(out, static_cast<float>(n.x));
      append_le(out, static_cast<float>(n.y));
      append_le(out, static_cast<float>(n.z));
    }
  }
  for (const Triangle& t : mesh.faces) {
    out.push_back(3);
    for (VertexId v : t) append_le(out, static_cast<std::int32_t>(v));
  }
  return out;
}

}  // namespace pdemesh
