// glTF 2.0 / GLB reader for untrusted input, on nlohmann::json + draco::Decoder.
//
// Our own container reader instead of tinygltf (DEPENDENCIES.md): Debian's tinygltf has no Draco,
// refuses spec-valid Draco index accessors without a bufferView, opens any file a URI names, and
// overflows the stack on deeply nested JSON. Here: the JSON depth is pre-scanned before parsing;
// every index into buffers/bufferViews/accessors/meshes/nodes is checked; every byte range is
// computed with overflow checks; URIs are only data: URIs unless the caller names a resource folder,
// and then only relative paths that stay inside it.
//
// Appearance (issue 16) is read after the geometry, and a problem there never fails a file whose
// geometry is fine: a bad material, texture or attribute is a warning (Appearance::warnings, with
// the code in brackets) and falls back to the default; only limits (an image over ReadLimits::image,
// all images over max_image_bytes, decoded data over max_decoded_bytes) are errors.
//
// glTF 2.0's requirements on what is read (issue 17) each fail the read with their own code: the
// GLB framing, asset versions, the node forest and transforms, accessor and bufferView layout,
// component types, index counts per mode; the rules, their codes, the Khronos validator's codes and
// where we deliberately differ from it are in docs/decisions/gltf_conformance.md. The mesh
// instances are budgeted against ReadLimits before any accessor is decoded.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/appearance.h"
#include "core/io_formats.h"
#include "core/io_gltf_internal.h"
#include "core/vec3.h"

namespace pdemesh::io {
namespace gltf_detail {
namespace {

constexpr std::uint32_t kGlbMagic = 0x46546C67;   // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr std::uint32_t kChunkBin = 0x004E4942;   // "BIN\0"
constexpr std::size_t kMaxNodeDepth = 1024;       // node hierarchy; deeper is a cycle or an attack

std::uint32_t le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 |
         std::uint32_t{p[3]} << 24;
}

// Maximum nesting of arrays/objects, counted outside strings, without building anything.
std::size_t json_depth(std::string_view text, std::size_t stop_after) {
  std::size_t depth = 0, max_depth = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped)
        escaped = false;
      else if (c == '\\')
        escaped = true;
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"')
      in_string = true;
    else if (c == '[' || c == '{') {
      max_depth = std::max(max_depth, ++depth);
      if (max_depth > stop_after) return max_depth;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return max_depth;
}

std::array<double, 16> identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

// Column-major 4x4 product a * b, as glTF stores matrices.
std::array<double, 16> multiply(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  std::array<double, 16> r{};
  for (int c = 0; c < 4; ++c) {
    for (int row = 0; row < 4; ++row) {
      double s = 0;
      for (int k = 0; k < 4; ++k)
        s += a[static_cast<std::size_t>(k * 4 + row)] * b[static_cast<std::size_t>(c * 4 + k)];
      r[static_cast<std::size_t>(c * 4 + row)] = s;
    }
  }
  return r;
}

// glTF 2.0 3.2: "major.minor", each 0 or a number without a leading zero of at most 9 digits.
std::optional<std::pair<std::uint64_t, std::uint64_t>> parse_version(const std::string& v) {
  const std::size_t dot = v.find('.');
  if (dot == std::string::npos) return std::nullopt;
  std::uint64_t parts[2] = {0, 0};
  const std::string_view all(v);
  const std::string_view pieces[2] = {all.substr(0, dot), all.substr(dot + 1)};
  for (int i = 0; i < 2; ++i) {
    const std::string_view p = pieces[i];
    if (p.empty() || p.size() > 9 || (p.size() > 1 && p[0] == '0')) return std::nullopt;
    for (char c : p) {
      if (c < '0' || c > '9') return std::nullopt;
      parts[i] = parts[i] * 10 + static_cast<std::uint64_t>(c - '0');
    }
  }
  return std::pair{parts[0], parts[1]};
}

// asset.version (a 2.x already) and asset.minVersion: the syntax, minVersion <= version, and a
// minVersion this reader supports. glTF 2.0 is all it knows, so anything that needs 2.1 or later
// to load is refused rather than misread.
Status check_versions(const json& asset) {
  const auto version = parse_version(asset["version"].get<std::string>());
  const Error syntax =
      invalid("gltf_version_syntax", "glTF: asset.version or asset.minVersion is not \"major.minor\"");
  if (!version) return syntax;
  auto min_version = asset.find("minVersion");
  if (min_version == asset.end()) return Status::success();
  if (!min_version->is_string()) return syntax;
  const auto minimum = parse_version(min_version->get<std::string>());
  if (!minimum) return syntax;
  if (*minimum > *version) {
    return invalid("gltf_min_version_above_version", "glTF: asset.minVersion is greater than asset.version");
  }
  if (*minimum > std::pair<std::uint64_t, std::uint64_t>{2, 0}) {
    return unsupported("gltf_min_version_unsupported",
                       "glTF: the file needs a glTF version newer than 2.0 to load");
  }
  return Status::success();
}

}  // namespace

Result<ReadResult> GltfReader::read() {
  Status s = check_extensions();
  if (!s) return s.error();
  s = walk_scene();
  if (!s) return s.error();
  if (mesh_.faces.empty()) {
    if (skipped_non_triangle_ > 0) {
      return unsupported("gltf_unsupported_mode",
                         "glTF: the scene has only point or line primitives, no triangles");
    }
    return invalid("no_triangles", "glTF: the default scene contains no triangles");
  }
  s = check_mesh(mesh_, options_.limits);
  if (!s) return s.error();
  s = check_some_area();
  if (!s) return s.error();
  if (options_.appearance) {
    s = read_materials();
    if (!s) return s.error();
  }
  ReadResult r;
  r.mesh = std::move(mesh_);
  r.primitives = primitives_;
  r.appearance = std::move(appearance_);
  return r;
}

// A mesh whose every triangle is degenerate (repeated index) or collinear has no surface to
// remesh: refused here with clean_mesh's code for "nothing left", rather than deep in the pipeline.
// Zero area is SOURCES.md's (and core/clean.cpp's) definition: below (1e-9 bbox diagonal)^2 / 2.
Status GltfReader::check_some_area() const {
  constexpr double kZeroAreaRelative = 1e-9;
  Vec3 lo = mesh_.positions[0], hi = lo;
  for (const Vec3& p : mesh_.positions) {
    lo = Vec3{std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = Vec3{std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  const double d = kZeroAreaRelative * norm(hi - lo);
  const double zero_area = 0.5 * d * d;
  for (const Triangle& t : mesh_.faces) {
    if (triangle_area(mesh_.positions[t[0]], mesh_.positions[t[1]], mesh_.positions[t[2]]) > zero_area) {
      return Status::success();
    }
  }
  return invalid("no_triangles", "glTF: every triangle of the scene is degenerate or collinear (zero area)");
}

Status GltfReader::check_extensions() {
  auto it = root_.find("extensionsRequired");
  if (it == root_.end()) return Status::success();
  if (!it->is_array()) return structure("extensionsRequired must be an array");
  for (const json& e : *it) {
    if (!e.is_string()) return structure("extensionsRequired must hold strings");
    const std::string name = e.get<std::string>();
    // KHR_mesh_quantization widens the component types of vertex attributes (glTF 2.0 3.7.2.1). The
    // extension "is not optional": a file that uses it lists it here, and only then are integer
    // positions legal (the validator refuses it in extensionsUsed alone: NON_REQUIRED_EXTENSION).
    if (name == "KHR_mesh_quantization") quantized_ = true;
    // Extensions that change where geometry comes from must be understood; the rest only touch
    // materials, textures or lights, which a remesher ignores.
    const bool geometry_ok = name == "KHR_draco_mesh_compression" || name == "KHR_mesh_quantization";
    const bool appearance = name.rfind("KHR_materials_", 0) == 0 || name.rfind("KHR_texture_", 0) == 0 ||
                            name == "KHR_lights_punctual" || name == "EXT_texture_webp";
    if (!geometry_ok && !appearance) {
      return unsupported("gltf_unsupported_extension", "glTF: a required extension is not supported");
    }
    // Read: KHR_texture_transform and KHR_materials_emissive_strength. The others are ignored,
    // and since the file says it needs them, the levels may look different: say so.
    const bool read = name == "KHR_texture_transform" || name == "KHR_materials_emissive_strength";
    if (appearance && !read && options_.appearance) {
      appearance_.warnings.push_back("required extension " + printable(name) +
                                     " is ignored [gltf_extension_ignored]");
    }
  }
  return Status::success();
}

Status GltfReader::walk_scene() {
  auto scenes = root_.find("scenes");
  std::vector<std::uint64_t> roots;
  if (scenes != root_.end() && scenes->is_array() && !scenes->empty()) {
    Result<std::optional<std::uint64_t>> scene_index = get_uint(root_, "scene");
    if (!scene_index) return scene_index.error();
    const std::uint64_t index = scene_index->value_or(0);
    const json* scene = array_item(root_, "scenes", index);
    if (!scene) return reference("the default scene does not exist");
    auto nodes = scene->find("nodes");
    if (nodes != scene->end()) {
      if (!nodes->is_array()) return structure("scene nodes must be an array");
      for (const json& n : *nodes) {
        if (!n.is_number_unsigned()) return structure("scene nodes must be node indices");
        roots.push_back(n.get<std::uint64_t>());
      }
    }
    if (Status forest = check_node_forest(roots); !forest) return forest;
    if (Status budget = check_instance_budget(&roots); !budget) return budget;
    for (std::uint64_t n : roots) {
      Status s = visit_node(n, identity(), 0);
      if (!s) return s;
    }
    return Status::success();
  }
  // No scene: every mesh once, untransformed (the spec leaves this to the application).
  auto meshes = root_.find("meshes");
  if (meshes == root_.end() || !meshes->is_array()) return Status::success();
  if (Status budget = check_instance_budget(nullptr); !budget) return budget;
  for (std::uint64_t m = 0; m < meshes->size(); ++m) {
    Status s = add_mesh(m, identity());
    if (!s) return s;
  }
  return Status::success();
}

// The budget of issue 17: the vertices and triangles the scene will have once every mesh instance
// is expanded, from the accessor counts the JSON declares, against ReadLimits before a byte is
// decoded. A forest expands linearly, but 100,000 nodes that each instance a mesh of 10,000
// triangles are still a billion triangles from a few megabytes of JSON. Without `roots` (a file
// with no scene), every mesh counts once. Malformed entries count nothing, nor does an accessor
// over the limit alone: the walk names them with their own codes.
Status GltfReader::check_instance_budget(const std::vector<std::uint64_t>* roots) {
  auto count_of = [&](const json& object, const char* key, std::uint64_t limit) -> std::uint64_t {
    Result<std::optional<std::uint64_t>> index = get_uint(object, key);
    if (!index || !*index) return 0;
    const json* a = array_item(root_, "accessors", **index);
    if (!a) return 0;
    Result<std::optional<std::uint64_t>> n = get_uint(*a, "count");
    return n && *n && **n <= limit ? **n : 0;
  };
  const std::uint64_t max_vertices = options_.limits.max_vertices;
  std::uint64_t max_corners = 0;
  if (!checked_mul(options_.limits.max_faces, 3, max_corners)) max_corners = ~std::uint64_t{0};
  auto saturating_add = [](std::uint64_t a, std::uint64_t b) {
    std::uint64_t r = 0;
    return checked_add(a, b, r) ? r : ~std::uint64_t{0};
  };
  auto saturating_mul = [](std::uint64_t a, std::uint64_t b) {
    std::uint64_t r = 0;
    return checked_mul(a, b, r) ? r : ~std::uint64_t{0};
  };
  // Per mesh: {vertices, triangles}, from its triangle primitives.
  std::vector<std::optional<std::pair<std::uint64_t, std::uint64_t>>> sizes;
  auto mesh_size = [&](std::uint64_t index) -> std::pair<std::uint64_t, std::uint64_t> {
    if (sizes.size() <= index) sizes.resize(static_cast<std::size_t>(index) + 1);
    std::optional<std::pair<std::uint64_t, std::uint64_t>>& slot = sizes[static_cast<std::size_t>(index)];
    if (slot) return *slot;
    std::pair<std::uint64_t, std::uint64_t> size{0, 0};
    const json* mesh = array_item(root_, "meshes", index);
    auto prims = mesh ? mesh->find("primitives") : root_.end();
    if (mesh && prims != mesh->end() && prims->is_array()) {
      for (const json& p : *prims) {
        if (!p.is_object()) continue;
        Result<std::optional<std::uint64_t>> mode = get_uint(p, "mode");
        const std::uint64_t m = mode ? mode->value_or(4) : 0;
        if (m < 4 || m > 6) continue;
        auto attrs = p.find("attributes");
        const std::uint64_t vertices =
            attrs != p.end() && attrs->is_object() ? count_of(*attrs, "POSITION", max_vertices) : 0;
        const std::uint64_t corners = p.contains("indices") ? count_of(p, "indices", max_corners) : vertices;
        size.first = saturating_add(size.first, vertices);
        size.second = saturating_add(size.second, m == 4 ? corners / 3 : corners >= 2 ? corners - 2 : 0);
      }
    }
    slot = size;
    return size;
  };
  std::uint64_t vertices = 0, triangles = 0;
  auto add = [&](std::uint64_t mesh, std::uint64_t times) {
    const auto [v, t] = mesh_size(mesh);
    vertices = saturating_add(vertices, saturating_mul(v, times));
    triangles = saturating_add(triangles, saturating_mul(t, times));
  };
  auto meshes = root_.find("meshes");
  auto nodes = root_.find("nodes");
  if (!roots) {
    if (meshes != root_.end() && meshes->is_array()) {
      for (std::uint64_t m = 0; m < meshes->size(); ++m) add(m, 1);
    }
  } else if (nodes != root_.end() && nodes->is_array()) {
    // The forest is checked: every node below the roots is met once; the bound on steps is a guard.
    std::vector<std::uint64_t> stack(roots->rbegin(), roots->rend());
    for (std::size_t steps = 0; !stack.empty() && steps <= nodes->size(); ++steps) {
      const json* node = array_item(root_, "nodes", stack.back());
      stack.pop_back();
      if (!node) continue;
      Result<std::optional<std::uint64_t>> mesh = get_uint(*node, "mesh");
      if (mesh && *mesh) add(**mesh, 1);
      auto children = node->find("children");
      if (children == node->end() || !children->is_array()) continue;
      for (const json& c : *children) {
        if (c.is_number_unsigned()) stack.push_back(c.get<std::uint64_t>());
      }
    }
  }
  if (triangles > options_.limits.max_faces) {
    return too_large("too_many_faces",
                     "glTF: the scene's mesh instances have more triangles than the configured limit");
  }
  if (vertices > options_.limits.max_vertices) {
    return too_large("too_many_vertices",
                     "glTF: the scene's mesh instances have more vertices than the configured limit");
  }
  return Status::success();
}

// glTF 2.0 (3.5.3 "Nodes and Hierarchy"): the hierarchy is a set of disjoint strict trees (at
// most one parent per node, no cycles) and a scene lists each root node once. A graph whose nodes
// share children instead expands exponentially when walked: a few hundred bytes of JSON that
// instance a mesh millions of times. Checked in one pass over the children arrays, before any
// walk; with it, the walk visits every node at most once. (Malformed entries are left to the walk,
// which names them.)
Status GltfReader::check_node_forest(const std::vector<std::uint64_t>& roots) {
  auto nodes = root_.find("nodes");
  const std::size_t count = nodes != root_.end() && nodes->is_array() ? nodes->size() : 0;
  constexpr std::size_t kNone = static_cast<std::size_t>(-1);
  std::vector<std::size_t> parent(count, kNone);
  std::vector<std::uint8_t> listed(count, 0);
  const Error cycle = invalid("gltf_node_cycle", "glTF: the node hierarchy has a cycle or is too deep");
  for (std::size_t i = 0; i < count; ++i) {
    const json& node = (*nodes)[i];
    if (!node.is_object()) continue;
    auto children = node.find("children");
    if (children == node.end() || !children->is_array()) continue;
    for (const json& c : *children) {
      if (!c.is_number_unsigned() || c.get<std::uint64_t>() >= count) continue;
      const std::size_t child = c.get<std::size_t>();
      if (child == i) return cycle;
      if (parent[child] != kNone) {
        return invalid("gltf_node_not_a_forest",
                       "glTF: node " + std::to_string(child) +
                           " has more than one parent (the node hierarchy must be a "
                           "set of disjoint trees)");
      }
      parent[child] = i;
    }
  }
  for (std::uint64_t r : roots) {
    if (r >= count) continue;
    if (parent[r] != kNone) {
      // With one parent each, the way up from r either returns to r (a cycle) or ends at a root.
      std::size_t up = parent[r];
      for (std::size_t steps = 0; up != kNone && up != r && steps < count; ++steps) up = parent[up];
      if (up == r) return cycle;
      return invalid("gltf_scene_node_not_root",
                     "glTF: the scene lists node " + std::to_string(r) + ", which is another node's child");
    }
    if (listed[r]) {
      return invalid("gltf_scene_node_repeated",
                     "glTF: the scene lists node " + std::to_string(r) + " twice");
    }
    listed[r] = 1;
  }
  return Status::success();
}

namespace {

// glTF 2.0 3.5.3: a node matrix must decompose into TRS. Refused here are the two ways it cannot
// that would be misread: a last row other than (0, 0, 0, 1), which the affine transform below would
// silently drop, and a zero determinant (no scale undoes it). A shear is applied as written: the
// Khronos validator refuses it too (NODE_MATRIX_NON_TRS), but it maps a surface to a surface.
Status check_trs_matrix(const std::array<double, 16>& m) {
  const double det = m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
                     m[8] * (m[1] * m[6] - m[5] * m[2]);
  if (m[3] != 0 || m[7] != 0 || m[11] != 0 || m[15] != 1 || det == 0) {
    return invalid(
        "node_matrix_not_trs",
        "glTF: a node matrix is not a translation, rotation and scale (its last row is not 0 0 0 1, "
        "or it has no inverse)");
  }
  return Status::success();
}

}  // namespace

Result<std::array<double, 16>> GltfReader::local_matrix(const json& node) {
  std::array<double, 16> m = identity();
  auto numbers = [&](const char* key, std::size_t n, double* out) -> Status {
    auto it = node.find(key);
    if (it == node.end()) return Status::success();
    if (!it->is_array() || it->size() != n)
      return structure(std::string("node ") + key + " has the wrong size");
    for (std::size_t i = 0; i < n; ++i) {
      if (!(*it)[i].is_number()) return structure(std::string("node ") + key + " must hold numbers");
      out[i] = (*it)[i].get<double>();
      if (!std::isfinite(out[i]))
        return invalid("non_finite_position", "glTF: a node transform is not finite");
    }
    return Status::success();
  };
  // glTF 2.0 3.5.3: a node has a matrix or translation/rotation/scale, never both.
  if (node.contains("matrix")) {
    if (node.contains("translation") || node.contains("rotation") || node.contains("scale")) {
      return invalid("node_matrix_and_trs",
                     "glTF: a node has both a matrix and translation, rotation or scale");
    }
    Status s = numbers("matrix", 16, m.data());
    if (!s) return s.error();
    s = check_trs_matrix(m);
    if (!s) return s.error();
    return m;
  }
  double t[3] = {0, 0, 0}, r[4] = {0, 0, 0, 1}, sc[3] = {1, 1, 1};
  for (auto [key, n, out] :
       {std::tuple{"translation", 3, t}, std::tuple{"rotation", 4, r}, std::tuple{"scale", 3, sc}}) {
    Status s = numbers(key, static_cast<std::size_t>(n), out);
    if (!s) return s.error();
  }
  // glTF 2.0 3.5.3: rotation is a unit quaternion. The tolerance is the Khronos validator's
  // (0.00769 on the length; its schema also bounds each component to [-1, 1]), so a file it passes
  // reads here. The quaternion is used as written, not renormalised, as before issue 17.
  constexpr double kUnitQuaternionTolerance = 0.00769;
  const double length = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
  if (std::abs(length - 1) > kUnitQuaternionTolerance ||
      std::any_of(r, r + 4, [](double q) { return q < -1 || q > 1; })) {
    return invalid("node_rotation_not_unit", "glTF: a node rotation is not a unit quaternion");
  }
  const double x = r[0], y = r[1], z = r[2], w = r[3];
  const double rot[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                         2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                         2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
  for (int c = 0; c < 3; ++c) {
    for (int row = 0; row < 3; ++row) m[static_cast<std::size_t>(c * 4 + row)] = rot[c * 3 + row] * sc[c];
  }
  m[12] = t[0];
  m[13] = t[1];
  m[14] = t[2];
  return m;
}

Status GltfReader::visit_node(std::uint64_t index, const std::array<double, 16>& parent, std::size_t depth) {
  if (depth > kMaxNodeDepth)
    return invalid("gltf_node_cycle", "glTF: the node hierarchy has a cycle or is too deep");
  const json* node = array_item(root_, "nodes", index);
  if (!node) return reference("a scene refers to a node that does not exist");
  Result<std::array<double, 16>> local = local_matrix(*node);
  if (!local) return local.error();
  const std::array<double, 16> world = multiply(parent, *local);
  Result<std::optional<std::uint64_t>> mesh = get_uint(*node, "mesh");
  if (!mesh) return mesh.error();
  if (*mesh) {
    Status s = add_mesh(**mesh, world);
    if (!s) return s;
  }
  auto children = node->find("children");
  if (children != node->end()) {
    if (!children->is_array()) return structure("node children must be an array");
    for (const json& c : *children) {
      if (!c.is_number_unsigned()) return structure("node children must be node indices");
      Status s = visit_node(c.get<std::uint64_t>(), world, depth + 1);
      if (!s) return s;
    }
  }
  return Status::success();
}

Status GltfReader::add_mesh(std::uint64_t index, const std::array<double, 16>& world) {
  const json* mesh = array_item(root_, "meshes", index);
  if (!mesh) return reference("a node refers to a mesh that does not exist");
  auto prims = mesh->find("primitives");
  if (prims == mesh->end() || !prims->is_array()) return structure("a mesh needs a primitives array");
  for (std::size_t i = 0; i < prims->size(); ++i) {
    const json& p = (*prims)[i];
    if (!p.is_object()) return structure("a primitive must be an object");
    Status s = add_primitive(p, world, "mesh " + std::to_string(index) + " primitive " + std::to_string(i));
    if (!s) return s;
  }
  return Status::success();
}

Status GltfReader::add_primitive(const json& p, const std::array<double, 16>& world,
                                 const std::string& where) {
  Result<std::optional<std::uint64_t>> mode = get_uint(p, "mode");
  if (!mode) return mode.error();
  const std::uint64_t m = mode->value_or(4);
  if (m < 4) {
    ++skipped_non_triangle_;
    return Status::success();
  }
  if (m > 6) return invalid("gltf_unsupported_mode", "glTF: a primitive has an unknown mode");

  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
  VertexAttributes attributes;
  const json* draco = nullptr;
  auto ext = p.find("extensions");
  if (ext != p.end() && ext->is_object()) {
    auto d = ext->find("KHR_draco_mesh_compression");
    if (d != ext->end()) {
      if (!d->is_object())
        return invalid("draco_bad_extension", "glTF: the Draco extension must be an object");
      draco = &*d;
    }
  }
  if (draco) {
    Result<std::optional<std::uint64_t>> view_index = get_uint(*draco, "bufferView");
    if (!view_index || !*view_index) {
      return invalid("draco_bad_buffer_view", "glTF: the Draco extension needs a valid bufferView");
    }
    auto attrs = draco->find("attributes");
    if (attrs == draco->end() || !attrs->is_object()) {
      return invalid("draco_bad_extension", "glTF: the Draco extension needs an attributes object");
    }
    Result<std::optional<std::uint64_t>> position_id = get_uint(*attrs, "POSITION");
    if (!position_id || !*position_id || **position_id > 0x7FFFFFFF) {
      return invalid("draco_bad_extension", "glTF: the Draco extension needs a POSITION attribute id");
    }
    DracoAttributeIds ids;
    ids.position = static_cast<int>(**position_id);
    if (options_.appearance) {
      for (auto [name, field] :
           {std::pair{"NORMAL", &ids.normal}, std::pair{"TANGENT", &ids.tangent},
            std::pair{"TEXCOORD_0", &ids.texcoord0}, std::pair{"TEXCOORD_1", &ids.texcoord1},
            std::pair{"COLOR_0", &ids.color0}}) {
        Result<std::optional<std::uint64_t>> id = get_uint(*attrs, name);
        if (!id || (*id && **id > 0x7FFFFFFF)) {
          warn(where + ": Draco " + name + " is not an attribute id [draco_bad_extension]");
        } else if (*id) {
          *field = static_cast<int>(**id);
        }
      }
    }
    Result<View> view = buffer_view(**view_index, "draco_bad_buffer_view");
    if (!view) return view.error();
    Status s = count_decoded(view->data.size());
    if (!s) return s;
    Result<DracoMesh> decoded = decode_draco(view->data, ids, false, options_.limits, options_.appearance);
    if (!decoded) return decoded.error();
    s = count_decoded(decoded->mesh.positions.size() * sizeof(Vec3) +
                      decoded->mesh.faces.size() * sizeof(Triangle));
    if (!s) return s;
    positions = std::move(decoded->mesh.positions);
    faces = std::move(decoded->mesh.faces);
    attributes = std::move(decoded->attributes);
    for (const std::string& w : decoded->warnings) warn(where + ": " + w);
    if (options_.appearance) {
      // Attributes the extension does not list are stored uncompressed, in Draco's point order.
      s = read_attributes(p, where, positions.size(), &ids, attributes);
      if (!s) return s;
    }
  } else {
    Status s = read_geometry(p, positions, faces, m);
    if (!s) return s;
    if (options_.appearance) {
      s = read_attributes(p, where, positions.size(), nullptr, attributes);
      if (!s) return s;
    }
  }
  std::uint32_t material = kInvalidId;
  if (options_.appearance) {
    Result<std::optional<std::uint64_t>> index = get_uint(p, "material");
    if (!index) {
      warn(where + ": material is not an index [gltf_bad_material]");
    } else if (*index && **index >= material_count_) {
      warn(where + ": material " + std::to_string(**index) + " does not exist [gltf_bad_reference]");
    } else if (*index) {
      material = static_cast<std::uint32_t>(**index);
    }
  }
  append(positions, faces, world, attributes, material);
  return Status::success();
}

Status GltfReader::read_geometry(const json& p, std::vector<Vec3>& positions, std::vector<Triangle>& faces,
                                 std::uint64_t m) {
  auto attrs = p.find("attributes");
  if (attrs == p.end() || !attrs->is_object()) return structure("a primitive needs attributes");
  Result<std::optional<std::uint64_t>> position_index = get_uint(*attrs, "POSITION");
  if (!position_index) return position_index.error();
  if (!*position_index) return structure("a primitive has no POSITION attribute");
  Result<std::vector<double>> xyz = accessor(**position_index, 3, Use::position, "POSITION");
  if (!xyz) return xyz.error();
  positions.resize(xyz->size() / 3);
  for (std::size_t i = 0; i < positions.size(); ++i) {
    positions[i] = Vec3{(*xyz)[3 * i], (*xyz)[3 * i + 1], (*xyz)[3 * i + 2]};
  }
  std::vector<std::uint64_t> indices;
  Result<std::optional<std::uint64_t>> index_accessor = get_uint(p, "indices");
  if (!index_accessor) return index_accessor.error();
  if (*index_accessor) {
    Result<std::vector<double>> idx = accessor(**index_accessor, 1, Use::indices, "indices");
    if (!idx) return idx.error();
    indices.reserve(idx->size());
    for (double v : *idx) {
      if (v >= static_cast<double>(positions.size())) {
        return invalid("index_out_of_range", "glTF: an index is past the end of the POSITION accessor");
      }
      indices.push_back(static_cast<std::uint64_t>(v));
    }
  } else {
    indices.resize(positions.size());
    for (std::size_t i = 0; i < indices.size(); ++i) indices[i] = i;
  }
  const std::size_t n = indices.size();
  // glTF 2.0 3.7.2.1: triangles need a non-zero multiple of 3 vertices, strips and fans at least 3.
  if ((m == 4 && (n == 0 || n % 3 != 0)) || (m != 4 && n < 3)) {
    return invalid("primitive_count_mode_mismatch", "glTF: a primitive's index (or vertex) count of " +
                                                        std::to_string(n) + " does not fit its " +
                                                        (m == 4   ? "triangles"
                                                         : m == 5 ? "triangle strip"
                                                                  : "triangle fan") +
                                                        " mode");
  }
  auto tri = [&](std::size_t a, std::size_t b, std::size_t c) {
    faces.push_back({static_cast<VertexId>(indices[a]), static_cast<VertexId>(indices[b]),
                     static_cast<VertexId>(indices[c])});
  };
  if (m == 4) {
    for (std::size_t i = 0; i + 2 < n; i += 3) tri(i, i + 1, i + 2);
  } else if (m == 5) {
    for (std::size_t i = 0; i + 2 < n; ++i) {
      if (i % 2 == 0)
        tri(i, i + 1, i + 2);
      else
        tri(i + 1, i, i + 2);
    }
  } else {
    for (std::size_t i = 1; i + 1 < n; ++i) tri(0, i, i + 1);
  }
  return Status::success();
}

// TEXCOORD_0/1, COLOR_0, NORMAL, TANGENT from accessors, `count` elements each (the primitive's
// POSITION count). Those in `draco` come from the Draco data instead. An unusable one is left
// out with a warning; only limits are errors.
Status GltfReader::read_attributes(const json& p, const std::string& where, std::size_t count,
                                   const DracoAttributeIds* draco, VertexAttributes& out) {
  auto attrs = p.find("attributes");
  if (attrs == p.end() || !attrs->is_object()) return Status::success();
  enum Kind { uv0, uv1, color, normal, tangent };
  struct Wanted {
    const char* name;
    Kind kind;
    int components;  // 0: VEC3 or VEC4, as the accessor says
    int draco_id;
    bool have;
  };
  const Wanted wanted[] = {
      {"TEXCOORD_0", uv0, 2, draco ? draco->texcoord0 : -1, !out.uv0.empty()},
      {"TEXCOORD_1", uv1, 2, draco ? draco->texcoord1 : -1, !out.uv1.empty()},
      {"COLOR_0", color, 0, draco ? draco->color0 : -1, !out.color0.empty()},
      {"NORMAL", normal, 3, draco ? draco->normal : -1, !out.normals.empty()},
      {"TANGENT", tangent, 4, draco ? draco->tangent : -1, !out.tangents.empty()},
  };
  for (const Wanted& w : wanted) {
    if (w.have || w.draco_id >= 0) continue;
    Result<std::optional<std::uint64_t>> index = get_uint(*attrs, w.name);
    if (!index) {
      warn(where + ": " + w.name + " is not an accessor index [gltf_bad_structure]");
      continue;
    }
    if (!*index) continue;
    int components = w.components;
    if (components == 0) {
      components = accessor_components(**index);
      if (components != 3 && components != 4) {
        warn(where + ": " + w.name + " must be a VEC3 or VEC4 accessor [accessor_bad_type]");
        continue;
      }
    }
    Result<std::vector<double>> values = accessor(**index, components, Use::attribute, w.name);
    if (!values) {
      if (values.error().kind == ErrorKind::too_large) return values.error();
      warn(where + ": " + w.name + " [" + values.error().code + "]");
      continue;
    }
    const std::vector<double>& v = *values;
    if (v.size() != count * static_cast<std::size_t>(components)) {
      warn(where + ": " + w.name + " has another count than POSITION [gltf_attribute_count]");
      continue;
    }
    const std::size_t c = static_cast<std::size_t>(components);
    auto finite_or = [](double x, double fallback) { return std::isfinite(x) ? x : fallback; };
    switch (w.kind) {
      case uv0:
      case uv1: {
        std::vector<Vec2>& uv = w.kind == uv0 ? out.uv0 : out.uv1;
        uv.resize(count);
        for (std::size_t i = 0; i < count; ++i)
          uv[i] = Vec2{finite_or(v[2 * i], 0), finite_or(v[2 * i + 1], 0)};
        break;
      }
      case color:
        out.color0.resize(count);
        for (std::size_t i = 0; i < count; ++i) {
          for (std::size_t k = 0; k < 4; ++k) {
            out.color0[i][k] = static_cast<float>(k < c ? finite_or(v[c * i + k], 1) : 1.0);
          }
        }
        break;
      case normal:
        out.normals.resize(count);
        for (std::size_t i = 0; i < count; ++i) out.normals[i] = Vec3{v[3 * i], v[3 * i + 1], v[3 * i + 2]};
        break;
      case tangent:
        out.tangents.resize(count);
        for (std::size_t i = 0; i < count; ++i) {
          for (std::size_t k = 0; k < 4; ++k) out.tangents[i][k] = static_cast<float>(v[4 * i + k]);
        }
        break;
    }
  }
  return Status::success();
}

template <class T>
void GltfReader::merge(std::vector<T>& all, const std::vector<T>& part, std::size_t offset, std::size_t n,
                       const T& fallback) {
  if (part.size() != n) {
    if (!all.empty()) all.resize(offset + n, fallback);
    return;
  }
  if (all.empty()) all.resize(offset, fallback);
  all.insert(all.end(), part.begin(), part.end());
}

void GltfReader::append(const std::vector<Vec3>& positions, const std::vector<Triangle>& faces,
                        const std::array<double, 16>& m, VertexAttributes& attributes,
                        std::uint32_t material) {
  const VertexId offset = static_cast<VertexId>(mesh_.positions.size());
  for (const Vec3& p : positions) {
    mesh_.positions.push_back({m[0] * p.x + m[4] * p.y + m[8] * p.z + m[12],
                               m[1] * p.x + m[5] * p.y + m[9] * p.z + m[13],
                               m[2] * p.x + m[6] * p.y + m[10] * p.z + m[14]});
  }
  const double det = m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
                     m[8] * (m[1] * m[6] - m[5] * m[2]);
  // A mirroring transform turns counter-clockwise into clockwise: flip to keep outward normals.
  const bool flip = det < 0;
  for (const Triangle& t : faces) {
    if (flip)
      mesh_.faces.push_back({t[0] + offset, t[2] + offset, t[1] + offset});
    else
      mesh_.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  }
  ++primitives_;
  if (!options_.appearance) return;

  // Directions: tangents transform with the matrix, normals with its inverse transpose, whose
  // columns are the cross products of M's columns over det (the sign of det keeps them outward;
  // the scale goes with the normalisation). A mirror also turns the bitangent: w flips.
  const Vec3 a{m[0], m[1], m[2]}, b{m[4], m[5], m[6]}, c{m[8], m[9], m[10]};
  const double sign = det < 0 ? -1.0 : 1.0;
  const Vec3 bc = cross(b, c) * sign, ca = cross(c, a) * sign, ab = cross(a, b) * sign;
  auto unit = [](const Vec3& v) {
    const double len = norm(v);
    return len > 0 && std::isfinite(len) ? v * (1.0 / len) : Vec3{0, 0, 0};
  };
  for (Vec3& n : attributes.normals) n = unit(bc * n.x + ca * n.y + ab * n.z);
  for (std::array<float, 4>& t : attributes.tangents) {
    const Vec3 d = unit(a * t[0] + b * t[1] + c * t[2]);
    const float w = (t[3] < 0 ? -1.0f : 1.0f) * (flip ? -1.0f : 1.0f);
    t = {static_cast<float>(d.x), static_cast<float>(d.y), static_cast<float>(d.z), w};
  }
  for (std::array<float, 4>& col : attributes.color0) {
    for (float& x : col) x = std::isfinite(x) ? std::clamp(x, 0.0f, 1.0f) : 1.0f;
  }
  VertexAttributes& all = appearance_.attributes;
  const std::size_t n = positions.size();
  merge(all.uv0, attributes.uv0, offset, n, Vec2{0, 0});
  merge(all.uv1, attributes.uv1, offset, n, Vec2{0, 0});
  merge(all.color0, attributes.color0, offset, n, std::array<float, 4>{1, 1, 1, 1});
  merge(all.normals, attributes.normals, offset, n, Vec3{0, 0, 0});
  merge(all.tangents, attributes.tangents, offset, n, std::array<float, 4>{0, 0, 0, 1});
  face_material_.insert(face_material_.end(), faces.size(), material);
}

}  // namespace gltf_detail

Result<ReadResult> read_gltf(Bytes bytes, bool binary, const ReadOptions& options) {
  using namespace gltf_detail;
  std::string_view text;
  std::optional<Bytes> bin;
  if (binary) {
    if (bytes.size() < 12) return invalid("glb_truncated", "GLB: the file is shorter than its header");
    if (le32(bytes.data()) != kGlbMagic)
      return invalid("glb_bad_magic", "GLB: the file does not start with 'glTF'");
    if (le32(bytes.data() + 4) != 2)
      return unsupported("glb_bad_version", "GLB: only container version 2 is supported");
    const std::uint32_t total = le32(bytes.data() + 8);
    if (total > bytes.size())
      return invalid("glb_truncated", "GLB: the file is shorter than its header says");
    if (total < bytes.size()) {
      return invalid("glb_length_mismatch", "GLB: the file is longer than the length its header declares");
    }
    if (total < 20) return invalid("glb_chunk_length", "GLB: the declared length leaves no room for a chunk");
    // glTF 2.0 4.4: chunks 4-byte aligned; JSON first, then at most one BIN, which must be the second
    // chunk; chunks of other types are skipped.
    std::size_t pos = 12;
    bool first = true;
    for (std::size_t index = 0; pos < total; ++index) {
      if (total - pos < 8) return invalid("glb_chunk_length", "GLB: a chunk header is cut off");
      const std::uint32_t length = le32(bytes.data() + pos);
      const std::uint32_t type = le32(bytes.data() + pos + 4);
      if (length > total - pos - 8)
        return invalid("glb_chunk_length", "GLB: a chunk is longer than the file");
      if (length % 4 != 0)
        return invalid("glb_chunk_unaligned", "GLB: a chunk length is not a multiple of 4");
      const Bytes chunk = bytes.subspan(pos + 8, length);
      if (first) {
        if (type != kChunkJson) return invalid("glb_no_json", "GLB: the first chunk is not JSON");
        text = std::string_view(reinterpret_cast<const char*>(chunk.data()), chunk.size());
        first = false;
      } else if (type == kChunkJson || (type == kChunkBin && bin)) {
        return invalid("glb_duplicate_chunk", "GLB: a JSON or BIN chunk appears twice");
      } else if (type == kChunkBin) {
        if (index != 1)
          return invalid("glb_bin_chunk_misplaced", "GLB: the BIN chunk is not the second chunk");
        bin = chunk;
      }
      pos += 8 + static_cast<std::size_t>(length);
    }
    if (first) return invalid("glb_no_json", "GLB: there is no JSON chunk");
  } else {
    text = std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  }
  if (json_depth(text, static_cast<std::size_t>(std::max(options.limits.max_json_depth, 1))) >
      static_cast<std::size_t>(options.limits.max_json_depth)) {
    return invalid("gltf_json_too_deep", "glTF: the JSON is nested deeper than the configured limit");
  }
  try {
    const json root = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
    if (root.is_discarded()) return invalid("gltf_json_invalid", "glTF: the JSON cannot be parsed");
    if (!root.is_object()) return invalid("gltf_json_invalid", "glTF: the JSON is not an object");
    auto asset = root.find("asset");
    if (asset == root.end() || !asset->is_object()) return structure("the asset object is missing");
    auto version = asset->find("version");
    if (version == asset->end() || !version->is_string() || version->get<std::string>().rfind("2.", 0) != 0) {
      return unsupported("gltf_bad_version", "glTF: only glTF 2.x is supported");
    }
    Status s = check_versions(*asset);
    if (!s) return s.error();
    GltfReader reader(root, bin, options);
    Result<ReadResult> result = reader.read();
    if (result) result->format = binary ? MeshFormat::glb : MeshFormat::gltf;
    return result;
  } catch (const std::bad_alloc&) {
    return too_large("decoded_too_large", "glTF: not enough memory to read the input");
  } catch (...) {
    // nlohmann throws on type mismatches we did not anticipate: still a malformed file.
    return structure("an element has an unexpected type");
  }
}

}  // namespace pdemesh::io