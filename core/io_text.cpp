// Readers for the simple interchange formats: OBJ, OFF, PLY (ASCII, binary little/big endian) and
// STL (ASCII, binary). Written for untrusted input: every count is checked against the bytes that
// are actually there before anything is reserved, indices are range-checked, polygons are
// fan-triangulated, and nothing is welded (clean.h does that, so counts stay "as indexed").
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "core/io_formats.h"

namespace pdemesh::io {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
bool is_blank(char c) { return is_space(c) || c == '\n'; }

// A forward-only view over text with the few token operations the formats need.
struct Text {
  const char* p;
  const char* end;

  bool done() const { return p >= end; }
  void skip_spaces() {
    while (p < end && is_space(*p)) ++p;
  }
  void skip_blanks() {
    while (p < end && is_blank(*p)) ++p;
  }
  // Skips blanks and '#' comments up to the next token.
  void skip_blanks_and_comments() {
    for (;;) {
      skip_blanks();
      if (p < end && *p == '#') {
        while (p < end && *p != '\n') ++p;
        continue;
      }
      return;
    }
  }
  void skip_line() {
    while (p < end && *p != '\n') ++p;
    if (p < end) ++p;
  }
  std::string_view token() {
    const char* start = p;
    while (p < end && !is_blank(*p)) ++p;
    return {start, static_cast<std::size_t>(p - start)};
  }
  bool read_double(double& out) {
    if (p < end && *p == '+') ++p;
    const auto r = std::from_chars(p, end, out);
    if (r.ec == std::errc::result_out_of_range) {
      // Finite text too large for a double is as unusable as "inf".
      out = HUGE_VAL;
      p = r.ptr;
      return true;
    }
    if (r.ec != std::errc()) return false;
    p = r.ptr;
    return true;
  }
  bool read_int(std::int64_t& out) {
    if (p < end && *p == '+') ++p;
    const auto r = std::from_chars(p, end, out);
    if (r.ec != std::errc()) return false;
    p = r.ptr;
    return true;
  }
};

Text text_of(Bytes bytes) {
  const char* b = reinterpret_cast<const char*>(bytes.data());
  return {b, b + bytes.size()};
}

Error non_finite() { return invalid("non_finite_position", "a vertex coordinate is NaN or infinite"); }
Error too_many_vertices() {
  return too_large("too_many_vertices", "the mesh has more vertices than the configured limit");
}
Error too_many_faces() {
  return too_large("too_many_faces", "the mesh has more triangles than the configured limit");
}

bool finite(const Vec3& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }

// Appends the fan triangulation of a polygon; the caller has range-checked the indices.
Status add_polygon(const std::vector<VertexId>& polygon, std::vector<Triangle>& faces,
                   const ReadLimits& limits) {
  for (std::size_t i = 1; i + 1 < polygon.size(); ++i) {
    if (faces.size() >= limits.max_faces) return too_many_faces();
    faces.push_back({polygon[0], polygon[i], polygon[i + 1]});
  }
  return Status::success();
}

ReadResult single(TriangleMesh mesh, MeshFormat format) {
  ReadResult r;
  r.mesh = std::move(mesh);
  r.format = format;
  r.primitives = 1;
  return r;
}

}  // namespace

Status check_mesh(const TriangleMesh& mesh, const ReadLimits& limits) {
  if (mesh.positions.size() > limits.max_vertices) return too_many_vertices();
  if (mesh.faces.size() > limits.max_faces) return too_many_faces();
  for (const Vec3& p : mesh.positions) {
    if (!finite(p)) return non_finite();
  }
  for (const Triangle& t : mesh.faces) {
    for (VertexId v : t) {
      if (v >= mesh.positions.size()) {
        return invalid("index_out_of_range", "a face refers to a vertex index past the vertex list");
      }
    }
  }
  if (mesh.faces.empty()) return invalid("no_triangles", "the input contains no triangles");
  return Status::success();
}

// ---- OBJ ---------------------------------------------------------------------------------------

Result<ReadResult> read_obj(Bytes bytes, const ReadLimits& limits) {
  Text t = text_of(bytes);
  TriangleMesh mesh;
  std::vector<VertexId> polygon;
  std::size_t line = 0;
  auto parse_error = [&](const char* what) {
    return invalid("obj_parse_error", std::string("OBJ line ") + std::to_string(line) + ": " + what);
  };
  while (!t.done()) {
    ++line;
    t.skip_spaces();
    if (t.done()) break;
    const char c = *t.p;
    if (c == 'v' && t.p + 1 < t.end && is_space(t.p[1])) {
      ++t.p;
      Vec3 v;
      for (int k = 0; k < 3; ++k) {
        t.skip_spaces();
        if (!t.read_double(v[k])) return parse_error("a vertex needs three numbers");
      }
      if (!finite(v)) return non_finite();
      if (mesh.positions.size() >= limits.max_vertices) return too_many_vertices();
      mesh.positions.push_back(v);
    } else if (c == 'f' && t.p + 1 < t.end && is_space(t.p[1])) {
      ++t.p;
      polygon.clear();
      for (;;) {
        t.skip_spaces();
        if (t.done() || *t.p == '\n' || *t.p == '#') break;
        std::int64_t index = 0;
        if (!t.read_int(index)) return parse_error("a face corner is not an integer index");
        // v/vt/vn: only the position index matters here.
        while (!t.done() && !is_blank(*t.p)) ++t.p;
        const std::int64_t count = static_cast<std::int64_t>(mesh.positions.size());
        std::int64_t resolved = index > 0 ? index - 1 : count + index;
        if (index == 0 || resolved < 0 || resolved >= static_cast<std::int64_t>(kInvalidId)) {
          return invalid("index_out_of_range", "OBJ line " + std::to_string(line) +
                                                   ": a face index is zero or out of range");
        }
        polygon.push_back(static_cast<VertexId>(resolved));
      }
      if (polygon.size() < 3) return parse_error("a face needs at least three corners");
      Status s = add_polygon(polygon, mesh.faces, limits);
      if (!s) return s.error();
    }
    t.skip_line();
  }
  for (const Triangle& f : mesh.faces) {
    for (VertexId v : f) {
      if (v >= mesh.positions.size()) {
        return invalid("index_out_of_range", "an OBJ face refers to a vertex that is never defined");
      }
    }
  }
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  return single(std::move(mesh), MeshFormat::obj);
}

// ---- OFF ---------------------------------------------------------------------------------------

Result<ReadResult> read_off(Bytes bytes, const ReadLimits& limits) {
  Text t = text_of(bytes);
  t.skip_blanks_and_comments();
  const std::string_view magic = t.token();
  if (magic.size() < 3 || magic.substr(magic.size() - 3) != "OFF") {
    return invalid("off_bad_header", "an OFF file must start with OFF");
  }
  if (magic.find('4') != std::string_view::npos || magic.find('n') != std::string_view::npos) {
    return unsupported("off_unsupported_variant", "only 3D OFF files are supported");
  }
  std::int64_t nv = 0, nf = 0, ne = 0;
  t.skip_blanks_and_comments();
  if (!t.read_int(nv)) return invalid("off_bad_header", "the OFF header needs vertex and face counts");
  t.skip_blanks_and_comments();
  if (!t.read_int(nf)) return invalid("off_bad_header", "the OFF header needs vertex and face counts");
  t.skip_spaces();
  if (!t.done() && *t.p != '\n') t.read_int(ne);
  if (nv < 0 || nf < 0) return invalid("off_bad_header", "the OFF header has a negative count");
  if (static_cast<std::uint64_t>(nv) > limits.max_vertices) return too_many_vertices();
  if (static_cast<std::uint64_t>(nf) > limits.max_faces) return too_many_faces();
  // Each vertex needs at least 6 characters ("0 0 0\n"); reject impossible counts before reserving.
  const auto remaining = static_cast<std::uint64_t>(t.end - t.p);
  if (static_cast<std::uint64_t>(nv) > remaining / 6 + 1 || static_cast<std::uint64_t>(nf) > remaining / 8 + 1) {
    return invalid("off_truncated", "the OFF counts promise more data than the file holds");
  }
  TriangleMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(nv));
  t.skip_line();
  for (std::int64_t i = 0; i < nv; ++i) {
    Vec3 v;
    for (int k = 0; k < 3; ++k) {
      t.skip_blanks_and_comments();
      if (!t.read_double(v[k])) return invalid("off_truncated", "an OFF vertex has fewer than 3 numbers");
    }
    if (!finite(v)) return non_finite();
    mesh.positions.push_back(v);
    t.skip_line();  // colours or normals after the coordinates
  }
  std::vector<VertexId> polygon;
  for (std::int64_t i = 0; i < nf; ++i) {
    std::int64_t n = 0;
    t.skip_blanks_and_comments();
    if (!t.read_int(n)) return invalid("off_truncated", "an OFF face is missing");
    if (n < 3 || static_cast<std::uint64_t>(n) > remaining) {
      return invalid("off_parse_error", "an OFF face has fewer than 3 corners or an impossible count");
    }
    polygon.clear();
    for (std::int64_t k = 0; k < n; ++k) {
      std::int64_t index = 0;
      t.skip_spaces();
      if (!t.read_int(index)) return invalid("off_truncated", "an OFF face has missing indices");
      if (index < 0 || index >= nv) {
        return invalid("index_out_of_range", "an OFF face index is outside the vertex list");
      }
      polygon.push_back(static_cast<VertexId>(index));
    }
    Status s = add_polygon(polygon, mesh.faces, limits);
    if (!s) return s.error();
    t.skip_line();
  }
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  return single(std::move(mesh), MeshFormat::off);
}

// ---- PLY ---------------------------------------------------------------------------------------

namespace {

enum class PlyType { none, i8, u8, i16, u16, i32, u32, f32, f64 };

PlyType ply_type(std::string_view s) {
  if (s == "char" || s == "int8") return PlyType::i8;
  if (s == "uchar" || s == "uint8") return PlyType::u8;
  if (s == "short" || s == "int16") return PlyType::i16;
  if (s == "ushort" || s == "uint16") return PlyType::u16;
  if (s == "int" || s == "int32") return PlyType::i32;
  if (s == "uint" || s == "uint32") return PlyType::u32;
  if (s == "float" || s == "float32") return PlyType::f32;
  if (s == "double" || s == "float64") return PlyType::f64;
  return PlyType::none;
}

std::size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::i8: case PlyType::u8: return 1;
    case PlyType::i16: case PlyType::u16: return 2;
    case PlyType::i32: case PlyType::u32: case PlyType::f32: return 4;
    case PlyType::f64: return 8;
    case PlyType::none: return 0;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::none;       // scalar type, or list item type
  PlyType count_type = PlyType::none;  // set for lists
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { ascii, little, big };

// Reads one binary value as double (exact for every integer type the format has).
double read_binary(const std::uint8_t* p, PlyType type, bool swap) {
  std::uint8_t b[8];
  const std::size_t n = ply_size(type);
  std::memcpy(b, p, n);
  if (swap) std::reverse(b, b + n);
  switch (type) {
    case PlyType::i8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::u8: return b[0];
    case PlyType::i16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::u16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::i32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::u32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::f32: { float v; std::memcpy(&v, b, 4); return v; }
    case PlyType::f64: { double v; std::memcpy(&v, b, 8); return v; }
    case PlyType::none: return 0;
  }
  return 0;
}

}  // namespace

Result<ReadResult> read_ply(Bytes bytes, const ReadLimits& limits) {
  Text t = text_of(bytes);
  auto bad_header = [](const std::string& what) { return invalid("ply_bad_header", "PLY header: " + what); };
  if (t.token() != "ply") return bad_header("the file must start with 'ply'");
  t.skip_line();
  PlyEncoding encoding = PlyEncoding::ascii;
  bool have_format = false;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (!t.done() && !ended) {
    t.skip_spaces();
    const std::string_view key = t.token();
    t.skip_spaces();
    if (key == "format") {
      const std::string_view f = t.token();
      if (f == "ascii") encoding = PlyEncoding::ascii;
      else if (f == "binary_little_endian") encoding = PlyEncoding::little;
      else if (f == "binary_big_endian") encoding = PlyEncoding::big;
      else return bad_header("unknown format");
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      e.name = std::string(t.token());
      t.skip_spaces();
      std::int64_t count = 0;
      if (!t.read_int(count) || count < 0) return bad_header("an element needs a count");
      e.count = static_cast<std::uint64_t>(count);
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) return bad_header("a property before any element");
      PlyProperty prop;
      std::string_view type = t.token();
      if (type == "list") {
        t.skip_spaces();
        prop.count_type = ply_type(t.token());
        t.skip_spaces();
        prop.type = ply_type(t.token());
        if (prop.count_type == PlyType::none || prop.type == PlyType::none ||
            prop.count_type == PlyType::f32 || prop.count_type == PlyType::f64) {
          return bad_header("a list property has an unknown type");
        }
      } else {
        prop.type = ply_type(type);
        if (prop.type == PlyType::none) return bad_header("a property has an unknown type");
      }
      t.skip_spaces();
      prop.name = std::string(t.token());
      elements.back().properties.push_back(std::move(prop));
    } else if (key == "end_header") {
      ended = true;
    } else if (key != "comment" && key != "obj_info" && !key.empty()) {
      return bad_header("unknown header line");
    }
    t.skip_line();
  }
  if (!ended) return bad_header("no end_header line");
  if (!have_format) return bad_header("no format line");

  TriangleMesh mesh;
  const bool swap = (encoding == PlyEncoding::little) != (std::endian::native == std::endian::little);
  const std::uint8_t* bin = reinterpret_cast<const std::uint8_t*>(t.p);
  const std::uint8_t* bin_end = reinterpret_cast<const std::uint8_t*>(t.end);
  std::vector<VertexId> polygon;
  bool have_vertices = false;
  std::uint64_t vertex_count = 0;
  auto truncated = [] { return invalid("ply_truncated", "the PLY body ends before its header says"); };

  for (const PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    int xyz[3] = {-1, -1, -1};
    int index_list = -1;
    for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
      const PlyProperty& p = e.properties[static_cast<std::size_t>(i)];
      if (p.count_type == PlyType::none) {
        if (p.name == "x") xyz[0] = i;
        if (p.name == "y") xyz[1] = i;
        if (p.name == "z") xyz[2] = i;
      } else if (p.name == "vertex_indices" || p.name == "vertex_index" ||
                 (index_list < 0 && is_face)) {
        index_list = i;
      }
    }
    if (is_vertex) {
      if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0) return bad_header("vertex element lacks x, y or z");
      if (e.count > limits.max_vertices) return too_many_vertices();
      have_vertices = true;
      vertex_count = e.count;
    }
    if (is_face) {
      if (index_list < 0) return bad_header("face element lacks a vertex index list");
      if (e.count > limits.max_faces) return too_many_faces();
    }
    // Every instance takes at least one byte: counts larger than the remaining bytes are lies.
    const std::uint64_t remaining = encoding == PlyEncoding::ascii
                                        ? static_cast<std::uint64_t>(t.end - t.p)
                                        : static_cast<std::uint64_t>(bin_end - bin);
    if (!e.properties.empty() && e.count > remaining) return truncated();
    if (is_vertex) mesh.positions.reserve(static_cast<std::size_t>(e.count));
    double values[3] = {0, 0, 0};
    for (std::uint64_t n = 0; n < e.count; ++n) {
      polygon.clear();
      for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
        const PlyProperty& p = e.properties[static_cast<std::size_t>(i)];
        const bool is_list = p.count_type != PlyType::none;
        const bool wanted_list = is_face && i == index_list;
        std::uint64_t items = 1;
        if (is_list) {
          double c = 0;
          if (encoding == PlyEncoding::ascii) {
            t.skip_blanks();
            std::int64_t ci = 0;
            if (!t.read_int(ci)) return truncated();
            c = static_cast<double>(ci);
          } else {
            const std::size_t sz = ply_size(p.count_type);
            if (static_cast<std::size_t>(bin_end - bin) < sz) return truncated();
            c = read_binary(bin, p.count_type, swap);
            bin += sz;
          }
          if (c < 0) return invalid("ply_parse_error", "a PLY list has a negative length");
          items = static_cast<std::uint64_t>(c);
          if (wanted_list && items < 3) {
            return invalid("ply_parse_error", "a PLY face has fewer than 3 corners");
          }
        }
        for (std::uint64_t k = 0; k < items; ++k) {
          double value = 0;
          if (encoding == PlyEncoding::ascii) {
            t.skip_blanks();
            if (!t.read_double(value)) return truncated();
          } else {
            const std::size_t sz = ply_size(p.type);
            if (static_cast<std::size_t>(bin_end - bin) < sz) return truncated();
            value = read_binary(bin, p.type, swap);
            bin += sz;
          }
          if (is_vertex) {
            for (int a = 0; a < 3; ++a) {
              if (xyz[a] == i) values[a] = value;
            }
          } else if (wanted_list) {
            if (!(value >= 0) || value >= static_cast<double>(vertex_count) || !have_vertices) {
              return invalid("index_out_of_range", "a PLY face index is outside the vertex list");
            }
            polygon.push_back(static_cast<VertexId>(value));
          }
        }
      }
      if (is_vertex) {
        const Vec3 v{values[0], values[1], values[2]};
        if (!finite(v)) return non_finite();
        mesh.positions.push_back(v);
      } else if (is_face) {
        Status s = add_polygon(polygon, mesh.faces, limits);
        if (!s) return s.error();
      }
    }
  }
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  return single(std::move(mesh), MeshFormat::ply);
}

// ---- STL ---------------------------------------------------------------------------------------

namespace {
constexpr std::size_t kStlHeader = 84;     // 80-byte comment + uint32 triangle count
constexpr std::size_t kStlTriangle = 50;   // normal, 3 corners (float32 x 3 each), 2 attribute bytes
}  // namespace

bool looks_like_binary_stl(Bytes bytes) {
  if (bytes.size() < kStlHeader) return false;
  std::uint32_t n = 0;
  std::memcpy(&n, bytes.data() + 80, 4);
  if constexpr (std::endian::native == std::endian::big) n = __builtin_bswap32(n);
  return kStlHeader + std::uint64_t{n} * kStlTriangle == bytes.size();
}

Result<ReadResult> read_stl(Bytes bytes, const ReadLimits& limits) {
  TriangleMesh mesh;
  if (looks_like_binary_stl(bytes)) {
    std::uint32_t n = 0;
    std::memcpy(&n, bytes.data() + 80, 4);
    if constexpr (std::endian::native == std::endian::big) n = __builtin_bswap32(n);
    if (n > limits.max_faces) return too_many_faces();
    if (std::uint64_t{n} * 3 > limits.max_vertices) return too_many_vertices();
    mesh.positions.reserve(std::size_t{n} * 3);
    mesh.faces.reserve(n);
    for (std::uint32_t f = 0; f < n; ++f) {
      const std::uint8_t* p = bytes.data() + kStlHeader + std::size_t{f} * kStlTriangle + 12;
      Triangle tri;
      for (int c = 0; c < 3; ++c) {
        Vec3 v;
        for (int k = 0; k < 3; ++k) v[k] = read_binary(p + 12 * c + 4 * k, PlyType::f32,
                                                       std::endian::native == std::endian::big);
        if (!finite(v)) return non_finite();
        tri[static_cast<std::size_t>(c)] = static_cast<VertexId>(mesh.positions.size());
        mesh.positions.push_back(v);
      }
      mesh.faces.push_back(tri);
    }
  } else {
    Text t = text_of(bytes);
    t.skip_blanks();
    if (t.token() != "solid") {
      return invalid("stl_truncated", "a binary STL whose size does not match its triangle count");
    }
    int corners = 0;
    while (!t.done()) {
      t.skip_blanks();
      const std::string_view key = t.token();
      if (key == "vertex") {
        Vec3 v;
        for (int k = 0; k < 3; ++k) {
          t.skip_blanks();
          if (!t.read_double(v[k])) return invalid("stl_parse_error", "an STL vertex needs three numbers");
        }
        if (!finite(v)) return non_finite();
        if (mesh.positions.size() >= limits.max_vertices) return too_many_vertices();
        mesh.positions.push_back(v);
        ++corners;
      } else if (key == "endloop" || key == "endfacet") {
        if (key == "endloop") {
          if (corners < 3) return invalid("stl_parse_error", "an STL facet has fewer than 3 vertices");
          const VertexId first = static_cast<VertexId>(mesh.positions.size() - static_cast<std::size_t>(corners));
          std::vector<VertexId> polygon;
          for (int c = 0; c < corners; ++c) polygon.push_back(first + static_cast<VertexId>(c));
          Status s = add_polygon(polygon, mesh.faces, limits);
          if (!s) return s.error();
          corners = 0;
        }
      }
    }
  }
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  return single(std::move(mesh), MeshFormat::stl);
}

}  // namespace pdemesh::io
