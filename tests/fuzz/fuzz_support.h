// Shared by the libFuzzer targets (tests/fuzz/fuzz_*.cpp): a reader is run on the fuzz input the
// way the server runs it (ReadOptions{} with no resource folder, so no file is ever opened), and
// what it returns must keep the promises of core/mesh_io.h. A reader that hands on an inconsistent
// mesh or appearance would make a later stage index out of bounds, so a broken promise aborts
// here, where the input that broke it is known.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>

#include "core/mesh_io.h"

namespace pdemesh::fuzz {

[[noreturn]] inline void fail(const char* what, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: fuzz invariant broken: %s\n", file, line, what);
  std::abort();
}

}  // namespace pdemesh::fuzz

#define PDEMESH_FUZZ_CHECK(cond) ((cond) ? (void)0 : ::pdemesh::fuzz::fail(#cond, __FILE__, __LINE__))

namespace pdemesh::fuzz {

inline std::span<const std::uint8_t> bytes(const std::uint8_t* data, std::size_t size) {
  return {data, size};
}

// Stable codes are snake_case ASCII; messages are printable (never a path, a library's string or
// a control character copied from the input).
inline void check_error(const Error& e) {
  PDEMESH_FUZZ_CHECK(!e.code.empty() && e.code.size() <= 64);
  for (char c : e.code) PDEMESH_FUZZ_CHECK((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_');
  PDEMESH_FUZZ_CHECK(!e.message.empty());
  for (char c : e.message) PDEMESH_FUZZ_CHECK(static_cast<unsigned char>(c) >= 0x20 || c == '\n');
}

// A reader refuses bad bytes as the user's problem, never as ours (HTTP 500).
inline void check_read_error(const Error& e) {
  check_error(e);
  PDEMESH_FUZZ_CHECK(e.kind == ErrorKind::invalid_input || e.kind == ErrorKind::unsupported ||
                     e.kind == ErrorKind::too_large);
}

template <class V>
bool empty_or(const V& v, std::size_t n) {
  return v.empty() || v.size() == n;
}

inline void check_texture(const TextureRef& t, const Appearance& a) {
  PDEMESH_FUZZ_CHECK(t.image >= -1 && t.image < static_cast<int>(a.images.size()));
  PDEMESH_FUZZ_CHECK(t.texcoord == 0 || t.texcoord == 1);
}

inline void check_read(const ReadResult& r, const ReadLimits& limits) {
  const TriangleMesh& m = r.mesh;
  const std::size_t nv = m.positions.size();
  PDEMESH_FUZZ_CHECK(!m.faces.empty());
  PDEMESH_FUZZ_CHECK(nv <= limits.max_vertices && m.faces.size() <= limits.max_faces);
  for (const Triangle& f : m.faces) {
    for (VertexId v : f) PDEMESH_FUZZ_CHECK(v < nv);
  }
  for (const Vec3& p : m.positions)
    PDEMESH_FUZZ_CHECK(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
  PDEMESH_FUZZ_CHECK(empty_or(m.normals, nv));

  const Appearance& a = r.appearance;
  const VertexAttributes& va = a.attributes;
  PDEMESH_FUZZ_CHECK(empty_or(va.uv0, nv) && empty_or(va.uv1, nv) && empty_or(va.color0, nv));
  PDEMESH_FUZZ_CHECK(empty_or(va.normals, nv) && empty_or(va.tangents, nv));
  PDEMESH_FUZZ_CHECK(empty_or(a.face_material, m.faces.size()));
  for (std::uint32_t fm : a.face_material) PDEMESH_FUZZ_CHECK(a.materials.empty() || fm < a.materials.size());
  std::uint64_t pixels = 0;
  for (const Image& im : a.images) {
    if (im.empty()) continue;
    PDEMESH_FUZZ_CHECK(im.channels >= 1 && im.channels <= 4);
    PDEMESH_FUZZ_CHECK(im.pixels.size() == static_cast<std::size_t>(im.width) *
                                               static_cast<std::size_t>(im.height) *
                                               static_cast<std::size_t>(im.channels));
    pixels += im.pixels.size();
  }
  PDEMESH_FUZZ_CHECK(pixels <= limits.max_image_bytes);
  for (const Material& mat : a.materials) {
    check_texture(mat.base_color_texture, a);
    check_texture(mat.metallic_roughness_texture, a);
    check_texture(mat.normal_texture, a);
    check_texture(mat.occlusion_texture, a);
    check_texture(mat.emissive_texture, a);
  }
  PDEMESH_FUZZ_CHECK(a.warnings.size() <= 101);
  for (const std::string& w : a.warnings) {
    PDEMESH_FUZZ_CHECK(w.size() <= 1024);
    for (char c : w) PDEMESH_FUZZ_CHECK(static_cast<unsigned char>(c) >= 0x20);
  }
}

// read_mesh as the server calls it, with the format forced so each target stays in its reader.
inline void read_as(MeshFormat format, const std::uint8_t* data, std::size_t size) {
  ReadOptions options;
  options.format = format;
  Result<ReadResult> r = read_mesh(bytes(data, size), options);
  if (r) {
    PDEMESH_FUZZ_CHECK(r->format == format);
    check_read(*r, options.limits);
  } else {
    check_read_error(r.error());
  }
}

}  // namespace pdemesh::fuzz
