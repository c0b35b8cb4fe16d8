// Readers for the simple interchange formats: OBJ, OFF, PLY (ASCII, binary little/big endian) and
// STL (ASCII, binary). Written for untrusted input: every count is checked against the bytes that
// are actually there before anything is reserved, indices are range-checked, polygons are
// fan-triangulated, and nothing is welded (clean.h does that, so counts stay "as indexed").
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "core/appearance.h"
#include "core/image_io.h"
#include "core/io_formats.h"

namespace pdemesh::io {
namespace {

// Lines end in LF, CRLF or CR alone (classic Mac OS, and some exporters still: a Rhinoceros 6 binary
// PLY has CR-only header lines), so '\r' ends a line rather than being a space.
bool is_space(char c) { return c == ' ' || c == '\t' || c == '\f' || c == '\v'; }
bool is_eol(char c) { return c == '\n' || c == '\r'; }
bool is_blank(char c) { return is_space(c) || is_eol(c); }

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
        while (p < end && !is_eol(*p)) ++p;
        continue;
      }
      return;
    }
  }
  void skip_line() {
    while (p < end && !is_eol(*p)) ++p;
    if (p < end && *p == '\r') ++p;
    if (p < end && *p == '\n') ++p;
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

constexpr double kMaxCoordinate = 1e38;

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
    // Every output stores float32, and Draco quantizes over the bounding box's side in float: past
    // 1e38 that side is infinite and the encoder fails, an internal error after the whole run
    // (fuzz_pipeline: an OBJ vertex at 11e38). No real mesh comes near.
    if (std::max({std::abs(p.x), std::abs(p.y), std::abs(p.z)}) > kMaxCoordinate) {
      return invalid("position_out_of_range", "a vertex coordinate is beyond +-1e38");
    }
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

namespace {

// Colours from text formats (OBJ "v x y z r g b", OFF, PLY) are display values, i.e. sRGB: this
// stores them linear, as glTF's COLOR_0 is. `scale` maps the file's range to 0..1.
std::array<float, 4> linear_color(const double* rgba, int n, double scale) {
  std::array<float, 4> c{1, 1, 1, 1};
  for (int k = 0; k < n && k < 4; ++k) {
    const double x = std::isfinite(rgba[k]) ? std::clamp(rgba[k] * scale, 0.0, 1.0) : 1.0;
    c[static_cast<std::size_t>(k)] = static_cast<float>(k < 3 ? srgb_to_linear(x) : x);
  }
  return c;
}

// One face corner as OBJ indexes it: position and texture coordinate separately.
struct ObjCorner {
  VertexId v = 0;
  std::uint32_t vt = kInvalidId;  // none
};

std::string rest_of_line(Text& t) {
  t.skip_spaces();
  const char* start = t.p;
  while (t.p < t.end && !is_eol(*t.p) && *t.p != '#') ++t.p;
  const char* stop = t.p;
  while (stop > start && is_blank(stop[-1])) --stop;
  return std::string(start, static_cast<std::size_t>(stop - start));
}

// OBJ files written on Windows use backslashes; resources are relative paths with '/'.
std::string portable_path(std::string path) {
  for (char& c : path) {
    if (c == '\\') c = '/';
  }
  return path;
}

std::string folder_of(const std::string& relative) {
  const std::size_t slash = relative.rfind('/');
  return slash == std::string::npos ? std::string() : relative.substr(0, slash + 1);
}

const char* resource_code(ResourceProblem p) {
  switch (p) {
    case ResourceProblem::denied: return "obj_external_denied";
    case ResourceProblem::bad_path: return "obj_bad_file_name";
    case ResourceProblem::outside_folder: return "obj_file_outside_folder";
    case ResourceProblem::too_large: return "input_too_large";
    case ResourceProblem::missing: break;
    case ResourceProblem::none: return "";
  }
  return "obj_file_missing";
}

struct MtlMaterial {
  Material material;
  std::string map_kd;  // relative to the resource folder; empty = none
  Vec2 map_offset{0, 0};
  Vec2 map_scale{1, 1};
  bool map_clamp = false;
};

// A .mtl file: newmtl, Kd (sRGB, as three.js's MTLLoader reads it), d / Tr (alpha), map_Kd with its
// -o / -s / -clamp options. Everything else (Ka, Ks, Ns, illum, other maps) is not carried.
void parse_mtl(Bytes bytes, const std::string& folder, std::vector<MtlMaterial>& out) {
  Text t = text_of(bytes);
  MtlMaterial* current = nullptr;
  while (!t.done()) {
    t.skip_blanks();
    if (t.done()) break;
    const std::string_view key = t.token();
    if (key == "newmtl") {
      out.emplace_back();
      current = &out.back();
      current->material = default_material();
      current->material.name = rest_of_line(t);
    } else if (current && key == "Kd") {
      double rgb[3] = {0.8, 0.8, 0.8};
      bool ok = true;
      for (double& x : rgb) {
        t.skip_spaces();
        ok = ok && t.read_double(x);
      }
      if (ok) {
        const std::array<float, 4> c = linear_color(rgb, 3, 1.0);
        for (std::size_t k = 0; k < 3; ++k) current->material.base_color_factor[k] = c[k];
      }
    } else if (current && (key == "d" || key == "Tr")) {
      double a = 1;
      t.skip_spaces();
      if (t.read_double(a) && std::isfinite(a)) {
        if (key == "Tr") a = 1 - a;
        a = std::clamp(a, 0.0, 1.0);
        current->material.base_color_factor[3] = a;
        current->material.alpha_mode = a < 1 ? AlphaMode::blend : AlphaMode::opaque;
      }
    } else if (current && key == "map_Kd") {
      // Options come first; the file name is the rest of the line (it may contain spaces).
      for (;;) {
        t.skip_spaces();
        if (t.done() || *t.p != '-') break;
        const std::string_view option = t.token();
        auto numbers = [&](int max, double* v) {
          int n = 0;
          for (; n < max; ++n) {
            t.skip_spaces();
            const char* before = t.p;
            if (!t.read_double(v[n])) {
              t.p = before;
              break;
            }
          }
          return n;
        };
        if (option == "-o" || option == "-s" || option == "-t") {
          double v[3] = {option == "-s" ? 1.0 : 0.0, option == "-s" ? 1.0 : 0.0, 0};
          const int n = numbers(3, v);
          if (n >= 1 && option == "-o") current->map_offset = Vec2{v[0], n >= 2 ? v[1] : 0};
          if (n >= 1 && option == "-s") current->map_scale = Vec2{v[0], n >= 2 ? v[1] : 1};
        } else if (option == "-mm") {
          double v[2];
          numbers(2, v);
        } else {
          t.skip_spaces();
          const std::string_view value = t.token();
          if (option == "-clamp") current->map_clamp = value == "on";
        }
      }
      const std::string name = portable_path(rest_of_line(t));
      if (!name.empty()) current->map_kd = folder + name;
    }
    t.skip_line();
  }
}

// Reads the images of the materials (each file once) under the resource rule.
class ObjTextures {
 public:
  ObjTextures(const ReadOptions& options, Appearance& appearance)
      : options_(options), appearance_(appearance) {}

  Status attach(const MtlMaterial& m, Material& material, const std::string& slot) {
    if (m.map_kd.empty()) return Status::success();
    int index = -1;
    std::string code;
    auto cached = cache_.find(m.map_kd);
    if (cached != cache_.end()) {
      index = cached->second.first;
      code = cached->second.second;
    } else {
      Result<int> loaded = load(m.map_kd, code);
      if (!loaded) return loaded.error();
      index = *loaded;
      cache_[m.map_kd] = {index, code};
    }
    if (index < 0) {
      appearance_.warnings.push_back(slot + ": image " + printable(m.map_kd) + " [" + code + "]");
      return Status::success();
    }
    TextureRef& t = material.base_color_texture;
    t.image = index;
    t.texcoord = 0;
    // OBJ's -o / -s act on bottom-up v; with v' = 1 - v that is scale s and offset 1 - s_v - o_v.
    t.scale = m.map_scale;
    t.offset = Vec2{m.map_offset.x, 1 - m.map_scale.y - m.map_offset.y};
    if (m.map_clamp) t.wrap_s = t.wrap_t = TextureWrap::clamp_to_edge;
    return Status::success();
  }

 private:
  Result<int> load(const std::string& path, std::string& code) {
    Resource r = read_resource(options_.resource_dir, path, options_.limits.max_input_bytes);
    if (r.problem == ResourceProblem::too_large) {
      return too_large("input_too_large", "OBJ: a texture file is larger than the input limit");
    }
    if (r.problem != ResourceProblem::none) {
      code = resource_code(r.problem);
      return -1;
    }
    Result<ImageInfo> info = read_image_info(r.bytes);
    if (!info) {
      code = info.error().code;
      return -1;
    }
    Status s = check_image_limits(*info, options_.limits.image);
    if (!s) return s.error();
    image_bytes_ += info->decoded_bytes();
    if (image_bytes_ > options_.limits.max_image_bytes) {
      return too_large("images_too_large", "OBJ: the decoded images together exceed the configured limit");
    }
    Result<Image> image = decode_image(r.bytes, options_.limits.image);
    if (!image) {
      if (image.error().kind == ErrorKind::too_large) return image.error();
      code = image.error().code;
      return -1;
    }
    appearance_.images.push_back(std::move(*image));
    return static_cast<int>(appearance_.images.size()) - 1;
  }

  const ReadOptions& options_;
  Appearance& appearance_;
  std::map<std::string, std::pair<int, std::string>> cache_;
  std::uint64_t image_bytes_ = 0;
};

}  // namespace

Result<ReadResult> read_obj(Bytes bytes, const ReadOptions& options) {
  const ReadLimits& limits = options.limits;
  const bool appearance = options.appearance;
  Text t = text_of(bytes);
  TriangleMesh mesh;
  std::vector<Vec2> texcoords;                // vt, v already flipped
  std::vector<std::array<double, 4>> colors;  // per v: r g b, [3] = 1 when the line had colours
  bool any_color = false;
  double max_color = 0;
  std::vector<std::array<ObjCorner, 3>> corners;  // per triangle
  std::vector<std::uint32_t> face_slot;           // per triangle: index into used_names, kInvalidId = none
  std::vector<std::string> used_names;            // usemtl names in order of first use
  std::map<std::string, std::uint32_t> name_slot;
  std::uint32_t current_slot = kInvalidId;
  std::vector<std::string> mtllibs;
  std::vector<ObjCorner> polygon;
  std::size_t bad_texcoords = 0;
  std::size_t line = 0;
  auto parse_error = [&](const char* what) {
    return invalid("obj_parse_error", std::string("OBJ line ") + std::to_string(line) + ": " + what);
  };
  auto resolve = [&](std::int64_t index, std::size_t count, std::int64_t& out) {
    out = index > 0 ? index - 1 : static_cast<std::int64_t>(count) + index;
    return index != 0 && out >= 0 && out < static_cast<std::int64_t>(kInvalidId);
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
      if (appearance) {
        // "v x y z [w] [r g b]": three extra numbers are a colour, four a weight and a colour.
        double extra[4];
        int n = 0;
        for (; n < 4; ++n) {
          t.skip_spaces();
          if (!t.read_double(extra[n])) break;
        }
        std::array<double, 4> rgb{1, 1, 1, 0};
        if (n == 3 || n == 4) {
          const double* first = extra + (n - 3);
          rgb = {first[0], first[1], first[2], 1};
          any_color = true;
          for (int k = 0; k < 3; ++k)
            max_color = std::max(max_color, std::isfinite(first[k]) ? first[k] : 0.0);
        }
        colors.push_back(rgb);
      }
    } else if (c == 'v' && appearance && t.p + 2 < t.end && t.p[1] == 't' && is_space(t.p[2])) {
      t.p += 2;
      double uv[2] = {0, 0};
      t.skip_spaces();
      if (!t.read_double(uv[0])) return parse_error("a texture coordinate needs a number");
      t.skip_spaces();
      if (!t.read_double(uv[1])) uv[1] = 0;
      if (texcoords.size() >= limits.max_vertices) return too_many_vertices();
      // OBJ's v grows upwards, glTF's downwards.
      texcoords.push_back(Vec2{std::isfinite(uv[0]) ? uv[0] : 0, std::isfinite(uv[1]) ? 1 - uv[1] : 0});
    } else if (c == 'f' && t.p + 1 < t.end && is_space(t.p[1])) {
      ++t.p;
      polygon.clear();
      for (;;) {
        t.skip_spaces();
        if (t.done() || is_eol(*t.p) || *t.p == '#') break;
        std::int64_t index = 0;
        if (!t.read_int(index)) return parse_error("a face corner is not an integer index");
        ObjCorner corner;
        std::int64_t resolved = 0;
        if (!resolve(index, mesh.positions.size(), resolved)) {
          return invalid("index_out_of_range",
                         "OBJ line " + std::to_string(line) + ": a face index is zero or out of range");
        }
        corner.v = static_cast<VertexId>(resolved);
        // v/vt/vn: the texture coordinate when there is one; vn is not read.
        if (appearance && !t.done() && *t.p == '/') {
          ++t.p;
          std::int64_t vt = 0;
          if (!t.done() && *t.p != '/' && t.read_int(vt)) {
            // Before issue 16 vt was not read at all, so a bad one costs the UV, not the file.
            if (resolve(vt, texcoords.size(), resolved) &&
                static_cast<std::size_t>(resolved) < texcoords.size()) {
              corner.vt = static_cast<std::uint32_t>(resolved);
            } else {
              ++bad_texcoords;
            }
          }
        }
        while (!t.done() && !is_blank(*t.p)) ++t.p;
        polygon.push_back(corner);
      }
      if (polygon.size() < 3) return parse_error("a face needs at least three corners");
      for (std::size_t i = 1; i + 1 < polygon.size(); ++i) {
        if (corners.size() >= limits.max_faces) return too_many_faces();
        corners.push_back({polygon[0], polygon[i], polygon[i + 1]});
        face_slot.push_back(current_slot);
      }
    } else if (appearance && (c == 'u' || c == 'm')) {
      const std::string_view key = t.token();
      if (key == "usemtl") {
        const std::string name = rest_of_line(t);
        auto [it, added] = name_slot.emplace(name, static_cast<std::uint32_t>(used_names.size()));
        if (added) used_names.push_back(name);
        current_slot = it->second;
      } else if (key == "mtllib") {
        const std::string name = portable_path(rest_of_line(t));
        if (!name.empty() && mtllibs.size() < 16) mtllibs.push_back(name);
      }
    }
    t.skip_line();
  }
  for (const auto& tri : corners) {
    for (const ObjCorner& k : tri) {
      if (k.v >= mesh.positions.size()) {
        return invalid("index_out_of_range", "an OBJ face refers to a vertex that is never defined");
      }
    }
  }

  // One raw vertex per (v, vt) pair: the first pair seen keeps v's index, the others are appended
  // after all positions as bit-identical copies (cleaning welds them back; see core/mesh_io.h).
  // Corners without vt use v itself.
  const std::size_t positions = mesh.positions.size();
  std::vector<std::uint32_t> claimed(positions,
                                     kInvalidId - 1);  // vt that owns v; kInvalidId - 1 = unclaimed
  std::unordered_map<std::uint64_t, VertexId> copies;
  std::vector<VertexId> copy_of;  // per appended vertex: its position
  std::vector<std::uint32_t> copy_vt;
  mesh.faces.resize(corners.size());
  for (std::size_t f = 0; f < corners.size(); ++f) {
    for (std::size_t k = 0; k < 3; ++k) {
      const ObjCorner& corner = corners[f][k];
      VertexId id = corner.v;
      std::uint32_t& owner = claimed[corner.v];
      // A corner without vt asks for no UV, so any copy of its position serves it: v itself.
      if (corner.vt == kInvalidId) {
        if (owner == kInvalidId - 1) owner = kInvalidId;
      } else if (owner == kInvalidId - 1 || owner == kInvalidId) {
        owner = corner.vt;
      } else if (owner != corner.vt) {
        const std::uint64_t key = std::uint64_t{corner.v} << 32 | corner.vt;
        auto [it, added] = copies.emplace(key, static_cast<VertexId>(positions + copy_of.size()));
        if (added) {
          if (positions + copy_of.size() >= limits.max_vertices) return too_many_vertices();
          copy_of.push_back(corner.v);
          copy_vt.push_back(corner.vt);
        }
        id = it->second;
      }
      mesh.faces[f][k] = id;
    }
  }
  corners = {};
  mesh.positions.reserve(positions + copy_of.size());
  for (VertexId v : copy_of) mesh.positions.push_back(mesh.positions[v]);
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  ReadResult result = single(std::move(mesh), MeshFormat::obj);
  if (!appearance) return result;

  Appearance& app = result.appearance;
  if (bad_texcoords > 0) {
    app.warnings.push_back(std::to_string(bad_texcoords) +
                           " face corners name a vt that does not exist [obj_bad_texcoord]");
  }
  const std::size_t vertices = result.mesh.positions.size();
  if (!texcoords.empty()) {
    app.attributes.uv0.assign(vertices, Vec2{0, 0});
    for (std::size_t v = 0; v < positions; ++v) {
      if (claimed[v] < texcoords.size()) app.attributes.uv0[v] = texcoords[claimed[v]];
    }
    for (std::size_t i = 0; i < copy_of.size(); ++i) {
      if (copy_vt[i] < texcoords.size()) app.attributes.uv0[positions + i] = texcoords[copy_vt[i]];
    }
  }
  if (any_color) {
    // 0..1 is the convention; files that write 0..255 give themselves away by a value above 1.
    const double scale = max_color > 1 ? 1.0 / 255 : 1.0;
    app.attributes.color0.resize(vertices);
    for (std::size_t v = 0; v < vertices; ++v) {
      const std::array<double, 4>& c = colors[v < positions ? v : copy_of[v - positions]];
      app.attributes.color0[v] =
          c[3] > 0 ? linear_color(c.data(), 3, scale) : std::array<float, 4>{1, 1, 1, 1};
    }
  }

  // Materials: those that usemtl names and some mtllib defines, in order of first use, then one
  // default for faces before any usemtl or whose material is defined nowhere (they all look alike).
  if (used_names.empty()) return result;
  std::vector<MtlMaterial> library;
  for (const std::string& name : mtllibs) {
    Resource r = read_resource(options.resource_dir, name, limits.max_input_bytes);
    if (r.problem == ResourceProblem::too_large) {
      return too_large("input_too_large", "OBJ: a material library is larger than the input limit");
    }
    if (r.problem != ResourceProblem::none) {
      app.warnings.push_back("mtllib " + printable(name) + " [" + resource_code(r.problem) + "]");
      continue;
    }
    parse_mtl(r.bytes, folder_of(name), library);
  }
  ObjTextures textures(options, app);
  std::vector<std::uint32_t> slot_material(used_names.size(), kInvalidId);
  for (std::size_t i = 0; i < used_names.size(); ++i) {
    const MtlMaterial* found = nullptr;
    for (const MtlMaterial& m : library) {
      if (m.material.name == used_names[i]) found = &m;  // the last definition wins, as in most readers
    }
    if (!found) {
      if (app.warnings.size() < 100) {
        app.warnings.push_back("usemtl " + printable(used_names[i]) +
                               ": not defined by any mtllib [obj_material_missing]");
      }
      continue;
    }
    slot_material[i] = static_cast<std::uint32_t>(app.materials.size());
    app.materials.push_back(found->material);
    Status st = textures.attach(
        *found, app.materials.back(),
        "map_Kd of material " + std::to_string(slot_material[i]) + " (" + printable(used_names[i]) + ")");
    if (!st) return st.error();
  }
  std::uint32_t fallback = kInvalidId;
  app.face_material.resize(face_slot.size());
  for (std::size_t f = 0; f < face_slot.size(); ++f) {
    std::uint32_t m = face_slot[f] == kInvalidId ? kInvalidId : slot_material[face_slot[f]];
    if (m == kInvalidId) {
      if (fallback == kInvalidId) {
        fallback = static_cast<std::uint32_t>(app.materials.size());
        app.materials.push_back(default_material());
      }
      m = fallback;
    }
    app.face_material[f] = m;
  }
  return result;
}

// ---- OFF ---------------------------------------------------------------------------------------

Result<ReadResult> read_off(Bytes bytes, const ReadOptions& options) {
  const ReadLimits& limits = options.limits;
  Text t = text_of(bytes);
  t.skip_blanks_and_comments();
  const std::string_view magic = t.token();
  if (magic.size() < 3 || magic.substr(magic.size() - 3) != "OFF") {
    return invalid("off_bad_header", "an OFF file must start with OFF");
  }
  if (magic.find('4') != std::string_view::npos || magic.find('n') != std::string_view::npos) {
    return unsupported("off_unsupported_variant", "only 3D OFF files are supported");
  }
  // Geomview's [ST][C][N]OFF: after x y z a vertex has a normal (N), a colour (C), a texture
  // coordinate (ST), in that order. A plain OFF with 3 or 4 more numbers has a colour too (a common
  // habit of scanners and MeshLab).
  const std::string_view prefix = magic.substr(0, magic.size() - 3);
  const bool has_st = prefix.find("ST") != std::string_view::npos;
  const bool has_c = prefix.find('C') != std::string_view::npos;
  const bool has_n = prefix.find('N') != std::string_view::npos;
  std::int64_t nv = 0, nf = 0, ne = 0;
  t.skip_blanks_and_comments();
  if (!t.read_int(nv)) return invalid("off_bad_header", "the OFF header needs vertex and face counts");
  t.skip_blanks_and_comments();
  if (!t.read_int(nf)) return invalid("off_bad_header", "the OFF header needs vertex and face counts");
  t.skip_spaces();
  if (!t.done() && !is_eol(*t.p)) t.read_int(ne);
  if (nv < 0 || nf < 0) return invalid("off_bad_header", "the OFF header has a negative count");
  if (static_cast<std::uint64_t>(nv) > limits.max_vertices) return too_many_vertices();
  if (static_cast<std::uint64_t>(nf) > limits.max_faces) return too_many_faces();
  // Each vertex needs at least 6 characters ("0 0 0\n"); reject impossible counts before reserving.
  const auto remaining = static_cast<std::uint64_t>(t.end - t.p);
  if (static_cast<std::uint64_t>(nv) > remaining / 6 + 1 ||
      static_cast<std::uint64_t>(nf) > remaining / 8 + 1) {
    return invalid("off_truncated", "the OFF counts promise more data than the file holds");
  }
  TriangleMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(nv));
  // Per vertex r g b a as written; a = -1: no alpha given, a = -2: no colour on that line.
  std::vector<std::array<double, 4>> colors;
  double max_color = 0;
  t.skip_line();
  for (std::int64_t i = 0; i < nv; ++i) {
    Vec3 v;
    for (int k = 0; k < 3; ++k) {
      t.skip_blanks_and_comments();
      if (!t.read_double(v[k])) return invalid("off_truncated", "an OFF vertex has fewer than 3 numbers");
    }
    if (!finite(v)) return non_finite();
    mesh.positions.push_back(v);
    if (options.appearance) {
      double extra[9];
      int n = 0;
      for (; n < 9; ++n) {
        t.skip_spaces();
        if (t.done() || is_eol(*t.p) || *t.p == '#' || !t.read_double(extra[n])) break;
      }
      const int at = has_n ? 3 : 0;
      // One number instead of a colour is a colour-map index: no colour for us.
      const int count = has_c ? n - at - (has_st ? 2 : 0) : (!has_n && !has_st ? n : 0);
      if (count == 3 || count == 4) {
        std::array<double, 4> c{extra[at], extra[at + 1], extra[at + 2], count == 4 ? extra[at + 3] : -1};
        for (int k = 0; k < count; ++k)
          max_color =
              std::max(max_color,
                       std::isfinite(c[static_cast<std::size_t>(k)]) ? c[static_cast<std::size_t>(k)] : 0.0);
        if (colors.empty()) colors.reserve(static_cast<std::size_t>(nv));
        colors.resize(mesh.positions.size() - 1, {1, 1, 1, -2});
        colors.push_back(c);
      }
    }
    t.skip_line();  // what remains after the coordinates (and colour)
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
  ReadResult result = single(std::move(mesh), MeshFormat::off);
  if (!colors.empty()) {
    colors.resize(result.mesh.positions.size(), {1, 1, 1, -2});
    const bool all = std::none_of(colors.begin(), colors.end(), [](const auto& c) { return c[3] == -2; });
    if (all) {
      // Integer colours are 0..255 and float colours 0..1 (Geomview); a value above 1 tells them apart.
      const double scale = max_color > 1 ? 1.0 / 255 : 1.0;
      std::vector<std::array<float, 4>>& out = result.appearance.attributes.color0;
      out.resize(colors.size());
      for (std::size_t v = 0; v < colors.size(); ++v) {
        std::array<double, 4> c = colors[v];
        const int n = c[3] == -1 ? 3 : 4;
        out[v] = linear_color(c.data(), n, scale);
      }
    } else {
      result.appearance.warnings.push_back(
          "OFF colours on only some vertices are not read [off_partial_colors]");
    }
  }
  return result;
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
    case PlyType::i8:
    case PlyType::u8: return 1;
    case PlyType::i16:
    case PlyType::u16: return 2;
    case PlyType::i32:
    case PlyType::u32:
    case PlyType::f32: return 4;
    case PlyType::f64: return 8;
    case PlyType::none: return 0;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::none;        // scalar type, or list item type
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
    case PlyType::i8: {
      std::int8_t v;
      std::memcpy(&v, b, 1);
      return v;
    }
    case PlyType::u8: return b[0];
    case PlyType::i16: {
      std::int16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::u16: {
      std::uint16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case PlyType::i32: {
      std::int32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::u32: {
      std::uint32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::f32: {
      float v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case PlyType::f64: {
      double v;
      std::memcpy(&v, b, 8);
      return v;
    }
    case PlyType::none: return 0;
  }
  return 0;
}

}  // namespace

Result<ReadResult> read_ply(Bytes bytes, const ReadOptions& options) {
  const ReadLimits& limits = options.limits;
  Text t = text_of(bytes);
  auto bad_header = [](const std::string& what) { return invalid("ply_bad_header", "PLY header: " + what); };
  if (t.token() != "ply") return bad_header("the file must start with 'ply'");
  // The line end of the first line is the header's: after end_header exactly that is skipped, as a
  // binary body may begin with a byte that reads as '\n'.
  t.skip_spaces();
  const bool cr_only = t.p < t.end && *t.p == '\r' && (t.p + 1 >= t.end || t.p[1] != '\n');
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
      if (f == "ascii")
        encoding = PlyEncoding::ascii;
      else if (f == "binary_little_endian")
        encoding = PlyEncoding::little;
      else if (f == "binary_big_endian")
        encoding = PlyEncoding::big;
      else
        return bad_header("unknown format");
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
      if (cr_only) {
        while (!t.done() && !is_eol(*t.p)) ++t.p;
        if (!t.done()) ++t.p;
        break;
      }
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
  std::vector<std::array<float, 4>> colors;
  auto truncated = [] { return invalid("ply_truncated", "the PLY body ends before its header says"); };

  for (const PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    int xyz[3] = {-1, -1, -1};
    int rgba[4] = {-1, -1, -1, -1};
    int index_list = -1;
    for (int i = 0; i < static_cast<int>(e.properties.size()); ++i) {
      const PlyProperty& p = e.properties[static_cast<std::size_t>(i)];
      if (p.count_type == PlyType::none) {
        if (p.name == "x") xyz[0] = i;
        if (p.name == "y") xyz[1] = i;
        if (p.name == "z") xyz[2] = i;
        if (p.name == "red" || p.name == "diffuse_red" || p.name == "r") rgba[0] = i;
        if (p.name == "green" || p.name == "diffuse_green" || p.name == "g") rgba[1] = i;
        if (p.name == "blue" || p.name == "diffuse_blue" || p.name == "b") rgba[2] = i;
        if (p.name == "alpha" || p.name == "diffuse_alpha" || p.name == "a") rgba[3] = i;
      } else if (p.name == "vertex_indices" || p.name == "vertex_index" || (index_list < 0 && is_face)) {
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
    // An element without properties takes no bytes at all: nothing to read, however many it claims
    // (fuzz_ply: "element x 888888888888888" alone spun for days).
    if (e.properties.empty()) continue;
    if (e.count > remaining) return truncated();
    if (is_vertex) mesh.positions.reserve(static_cast<std::size_t>(e.count));
    const bool colored = is_vertex && options.appearance && rgba[0] >= 0 && rgba[1] >= 0 && rgba[2] >= 0;
    // Integer colours span their type (uchar 0..255, ushort 0..65535), float colours 0..1.
    double color_scale[4] = {1, 1, 1, 1};
    if (colored) {
      for (int k = 0; k < 4; ++k) {
        if (rgba[k] < 0) continue;
        const PlyType type = e.properties[static_cast<std::size_t>(rgba[k])].type;
        color_scale[k] = type == PlyType::u16 || type == PlyType::i16   ? 1.0 / 65535
                         : type == PlyType::f32 || type == PlyType::f64 ? 1.0
                                                                        : 1.0 / 255;
      }
      colors.reserve(static_cast<std::size_t>(e.count));
    }
    double values[3] = {0, 0, 0};
    double color[4] = {1, 1, 1, 1};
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
            for (int a = 0; a < 4; ++a) {
              if (rgba[a] == i) color[a] = value * color_scale[a];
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
        if (colored) colors.push_back(linear_color(color, 4, 1.0));
      } else if (is_face) {
        Status s = add_polygon(polygon, mesh.faces, limits);
        if (!s) return s.error();
      }
    }
  }
  Status s = check_mesh(mesh, limits);
  if (!s) return s.error();
  ReadResult result = single(std::move(mesh), MeshFormat::ply);
  if (colors.size() == result.mesh.positions.size()) result.appearance.attributes.color0 = std::move(colors);
  return result;
}

// ---- STL ---------------------------------------------------------------------------------------

namespace {
constexpr std::size_t kStlHeader = 84;    // 80-byte comment + uint32 triangle count
constexpr std::size_t kStlTriangle = 50;  // normal, 3 corners (float32 x 3 each), 2 attribute bytes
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
        for (int k = 0; k < 3; ++k)
          v[k] = read_binary(p + 12 * c + 4 * k, PlyType::f32, std::endian::native == std::endian::big);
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
          const VertexId first =
              static_cast<VertexId>(mesh.positions.size() - static_cast<std::size_t>(corners));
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
