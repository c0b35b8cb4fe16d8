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
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/appearance.h"
#include "core/image_io.h"
#include "core/io_formats.h"

namespace pdemesh::io {
namespace {

using json = nlohmann::json;

constexpr std::uint32_t kGlbMagic = 0x46546C67;      // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;     // "JSON"
constexpr std::uint32_t kChunkBin = 0x004E4942;      // "BIN\0"
constexpr std::size_t kMaxNodeDepth = 1024;          // node hierarchy; deeper is a cycle or an attack

// glTF component types.
constexpr int kByte = 5120, kUnsignedByte = 5121, kShort = 5122, kUnsignedShort = 5123,
              kUnsignedInt = 5125, kFloat = 5126;

Error structure(const std::string& what) { return invalid("gltf_bad_structure", "glTF: " + what); }
Error reference(const std::string& what) { return invalid("gltf_bad_reference", "glTF: " + what); }

std::uint32_t le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 |
         std::uint32_t{p[3]} << 24;
}

bool checked_mul(std::uint64_t a, std::uint64_t b, std::uint64_t& out) {
  return !__builtin_mul_overflow(a, b, &out);
}
bool checked_add(std::uint64_t a, std::uint64_t b, std::uint64_t& out) {
  return !__builtin_add_overflow(a, b, &out);
}

// Maximum nesting of arrays/objects, counted outside strings, without building anything.
std::size_t json_depth(std::string_view text, std::size_t stop_after) {
  std::size_t depth = 0, max_depth = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      max_depth = std::max(max_depth, ++depth);
      if (max_depth > stop_after) return max_depth;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return max_depth;
}

// Optional unsigned integer member: nullopt when absent, error when present but not a
// non-negative integer.
Result<std::optional<std::uint64_t>> get_uint(const json& object, const char* key) {
  auto it = object.find(key);
  if (it == object.end()) return std::optional<std::uint64_t>{};
  if (it->is_number_unsigned()) return std::optional<std::uint64_t>{it->get<std::uint64_t>()};
  if (it->is_number_integer() && it->get<std::int64_t>() >= 0) {
    return std::optional<std::uint64_t>{static_cast<std::uint64_t>(it->get<std::int64_t>())};
  }
  if (it->is_number_float()) {
    const double d = it->get<double>();
    if (d >= 0 && d == std::floor(d)) {
      // Integers too large for 64 bits arrive as floats: a count that cannot be real.
      if (d >= 18446744073709551615.0) return invalid("count_overflow", std::string("glTF: '") + key + "' is too large");
      return std::optional<std::uint64_t>{static_cast<std::uint64_t>(d)};
    }
  }
  return structure(std::string("'") + key + "' must be a non-negative integer");
}

const json* array_item(const json& root, const char* array, std::uint64_t index) {
  auto it = root.find(array);
  if (it == root.end() || !it->is_array() || index >= it->size()) return nullptr;
  const json& item = (*it)[static_cast<std::size_t>(index)];
  return item.is_object() ? &item : nullptr;
}

int base64_value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+' || c == '-') return 62;
  if (c == '/' || c == '_') return 63;
  return -1;
}

Result<std::vector<std::uint8_t>> decode_base64(std::string_view s) {
  std::vector<std::uint8_t> out;
  out.reserve(s.size() / 4 * 3 + 3);
  std::uint32_t acc = 0;
  int bits = 0;
  for (char c : s) {
    if (c == '=') break;
    const int v = base64_value(c);
    if (v < 0) return invalid("gltf_bad_data_uri", "glTF: a data: URI is not valid base64");
    acc = (acc << 6) | static_cast<std::uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<std::uint8_t>((acc >> bits) & 0xFF));
    }
  }
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::array<double, 16> identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

// Column-major 4x4 product a * b, as glTF stores matrices.
std::array<double, 16> multiply(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  std::array<double, 16> r{};
  for (int c = 0; c < 4; ++c) {
    for (int row = 0; row < 4; ++row) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[static_cast<std::size_t>(k * 4 + row)] * b[static_cast<std::size_t>(c * 4 + k)];
      r[static_cast<std::size_t>(c * 4 + row)] = s;
    }
  }
  return r;
}

class GltfReader {
 public:
  GltfReader(const json& root, std::optional<Bytes> bin, const ReadOptions& options)
      : root_(root), bin_(bin), options_(options) {
    auto materials = root_.find("materials");
    if (materials != root_.end() && materials->is_array()) material_count_ = materials->size();
  }

  Result<ReadResult> read() {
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

 private:
  Status check_extensions() {
    auto it = root_.find("extensionsRequired");
    if (it == root_.end()) return Status::success();
    if (!it->is_array()) return structure("extensionsRequired must be an array");
    for (const json& e : *it) {
      if (!e.is_string()) return structure("extensionsRequired must hold strings");
      const std::string name = e.get<std::string>();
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

  Status walk_scene() {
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
      for (std::uint64_t n : roots) {
        Status s = visit_node(n, identity(), 0);
        if (!s) return s;
      }
      return Status::success();
    }
    // No scene: every mesh once, untransformed (the spec leaves this to the application).
    auto meshes = root_.find("meshes");
    if (meshes == root_.end() || !meshes->is_array()) return Status::success();
    for (std::uint64_t m = 0; m < meshes->size(); ++m) {
      Status s = add_mesh(m, identity());
      if (!s) return s;
    }
    return Status::success();
  }

  // glTF 2.0 (3.5.3 "Nodes and Hierarchy"): the hierarchy is a set of disjoint strict trees (at
  // most one parent per node, no cycles) and a scene lists each root node once. A graph whose nodes
  // share children instead expands exponentially when walked: a few hundred bytes of JSON that
  // instance a mesh millions of times. Checked in one pass over the children arrays, before any
  // walk; with it, the walk visits every node at most once. (Malformed entries are left to the walk,
  // which names them.)
  Status check_node_forest(const std::vector<std::uint64_t>& roots) {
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
          return invalid("gltf_node_not_a_forest", "glTF: node " + std::to_string(child) +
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
        return invalid("gltf_scene_node_repeated", "glTF: the scene lists node " + std::to_string(r) + " twice");
      }
      listed[r] = 1;
    }
    return Status::success();
  }

  Result<std::array<double, 16>> local_matrix(const json& node) {
    std::array<double, 16> m = identity();
    auto numbers = [&](const char* key, std::size_t n, double* out) -> Status {
      auto it = node.find(key);
      if (it == node.end()) return Status::success();
      if (!it->is_array() || it->size() != n) return structure(std::string("node ") + key + " has the wrong size");
      for (std::size_t i = 0; i < n; ++i) {
        if (!(*it)[i].is_number()) return structure(std::string("node ") + key + " must hold numbers");
        out[i] = (*it)[i].get<double>();
        if (!std::isfinite(out[i])) return invalid("non_finite_position", "glTF: a node transform is not finite");
      }
      return Status::success();
    };
    if (node.contains("matrix")) {
      Status s = numbers("matrix", 16, m.data());
      if (!s) return s.error();
      return m;
    }
    double t[3] = {0, 0, 0}, r[4] = {0, 0, 0, 1}, sc[3] = {1, 1, 1};
    for (auto [key, n, out] : {std::tuple{"translation", 3, t}, std::tuple{"rotation", 4, r},
                               std::tuple{"scale", 3, sc}}) {
      Status s = numbers(key, static_cast<std::size_t>(n), out);
      if (!s) return s.error();
    }
    const double x = r[0], y = r[1], z = r[2], w = r[3];
    const double rot[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
                           2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                           2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)};
    for (int c = 0; c < 3; ++c) {
      for (int row = 0; row < 3; ++row) m[static_cast<std::size_t>(c * 4 + row)] = rot[c * 3 + row] * sc[c];
    }
    m[12] = t[0];
    m[13] = t[1];
    m[14] = t[2];
    return m;
  }

  Status visit_node(std::uint64_t index, const std::array<double, 16>& parent, std::size_t depth) {
    if (depth > kMaxNodeDepth) return invalid("gltf_node_cycle", "glTF: the node hierarchy has a cycle or is too deep");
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

  Status add_mesh(std::uint64_t index, const std::array<double, 16>& world) {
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

  // ---- buffers ---------------------------------------------------------------------------------

  Status count_decoded(std::uint64_t bytes) {
    if (!checked_add(decoded_bytes_, bytes, decoded_bytes_) || decoded_bytes_ > options_.limits.max_decoded_bytes) {
      return too_large("decoded_too_large", "glTF: the decoded data exceeds the configured limit");
    }
    return Status::success();
  }

  Result<Bytes> buffer(std::uint64_t index) {
    const json* b = array_item(root_, "buffers", index);
    if (!b) return reference("a bufferView refers to a buffer that does not exist");
    Result<std::optional<std::uint64_t>> length = get_uint(*b, "byteLength");
    if (!length) return length.error();
    if (!*length) return structure("a buffer needs a byteLength");
    if (loaded_.size() <= index) loaded_.resize(static_cast<std::size_t>(index) + 1);
    std::optional<std::vector<std::uint8_t>>& slot = loaded_[static_cast<std::size_t>(index)];
    Bytes data;
    auto uri = b->find("uri");
    if (uri == b->end()) {
      if (index != 0 || !bin_) return invalid("gltf_buffer_missing", "glTF: a buffer has no uri and no GLB binary chunk");
      data = *bin_;
    } else {
      if (!uri->is_string()) return structure("a buffer uri must be a string");
      if (!slot) {
        Result<std::vector<std::uint8_t>> bytes = load_uri(uri->get<std::string>(), "buffer");
        if (!bytes) return bytes.error();
        slot = std::move(*bytes);
      }
      data = Bytes(slot->data(), slot->size());
    }
    if (**length > data.size()) {
      return invalid("buffer_out_of_range", "glTF: a buffer is shorter than its byteLength");
    }
    return data.first(static_cast<std::size_t>(**length));
  }

  // `what` names the referrer in messages ("buffer" or "image").
  Result<std::vector<std::uint8_t>> load_uri(const std::string& uri, const char* what) {
    if (uri.rfind("data:", 0) == 0) {
      const std::size_t comma = uri.find(',');
      if (comma == std::string::npos || uri.substr(0, comma).find(";base64") == std::string::npos) {
        return invalid("gltf_bad_data_uri", "glTF: only base64 data: URIs are supported");
      }
      if ((uri.size() - comma) / 4 * 3 > options_.limits.max_input_bytes) {
        return too_large("input_too_large", "glTF: a data: URI is larger than the input limit");
      }
      return decode_base64(std::string_view(uri).substr(comma + 1));
    }
    if (options_.resource_dir.empty()) {
      return invalid("gltf_external_uri_denied", std::string("glTF: external ") + what + " URIs are not allowed for this input");
    }
    // Percent-decode first, so "%2e%2e" is seen as ".." below.
    std::string path;
    for (std::size_t i = 0; i < uri.size(); ++i) {
      if (uri[i] == '%') {
        const int hi = i + 2 < uri.size() ? hex_value(uri[i + 1]) : -1;
        const int lo = i + 2 < uri.size() ? hex_value(uri[i + 2]) : -1;
        if (hi < 0 || lo < 0) return invalid("gltf_bad_uri", "glTF: a URI has a bad percent escape");
        path.push_back(static_cast<char>(hi * 16 + lo));
        i += 2;
      } else {
        path.push_back(uri[i]);
      }
    }
    if (path.find('\0') != std::string::npos || path.empty()) return invalid("gltf_bad_uri", "glTF: a URI is empty or has a NUL byte");
    const std::size_t colon = path.find(':');
    const std::size_t slash = path.find('/');
    if (colon != std::string::npos && (slash == std::string::npos || colon < slash)) {
      return invalid("gltf_external_uri_denied", "glTF: URIs with a scheme (file:, http:, ...) are not allowed");
    }
    Resource r = read_resource(options_.resource_dir, path, options_.limits.max_input_bytes);
    const std::string w = what;
    switch (r.problem) {
      case ResourceProblem::none: return std::move(r.bytes);
      case ResourceProblem::denied:
        return invalid("gltf_external_uri_denied", "glTF: external " + w + " URIs are not allowed for this input");
      case ResourceProblem::bad_path: return invalid("gltf_bad_uri", "glTF: a URI is empty or has a NUL byte");
      case ResourceProblem::outside_folder:
        return invalid("gltf_uri_outside_folder", "glTF: a " + w + " URI leaves the file's folder");
      case ResourceProblem::too_large:
        return too_large("input_too_large", "glTF: an external " + w + " is larger than the input limit");
      case ResourceProblem::missing: break;
    }
    return invalid(w == "image" ? "gltf_image_missing" : "gltf_buffer_missing",
                   "glTF: an external " + w + " file does not exist or cannot be read");
  }

  struct View {
    Bytes data;                // exactly the view's bytes
    std::uint64_t stride = 0;  // 0 = tightly packed
  };

  Result<View> buffer_view(std::uint64_t index, const char* bad_code) {
    const json* v = array_item(root_, "bufferViews", index);
    if (!v) return invalid(bad_code, "glTF: a reference names a bufferView that does not exist");
    Result<std::optional<std::uint64_t>> buf = get_uint(*v, "buffer");
    Result<std::optional<std::uint64_t>> offset = get_uint(*v, "byteOffset");
    Result<std::optional<std::uint64_t>> length = get_uint(*v, "byteLength");
    Result<std::optional<std::uint64_t>> stride = get_uint(*v, "byteStride");
    for (auto* r : {&buf, &offset, &length, &stride}) {
      if (!*r) return r->error();
    }
    if (!*buf || !*length) return structure("a bufferView needs buffer and byteLength");
    Result<Bytes> data = buffer(**buf);
    if (!data) return data.error();
    std::uint64_t end = 0;
    const std::uint64_t off = offset->value_or(0);
    if (!checked_add(off, **length, end) || end > data->size()) {
      return invalid("buffer_view_out_of_range", "glTF: a bufferView reaches past the end of its buffer");
    }
    View view;
    view.data = data->subspan(static_cast<std::size_t>(off), static_cast<std::size_t>(**length));
    view.stride = stride->value_or(0);
    return view;
  }

  // Components per element of an accessor's type (0 when it is none of SCALAR, VEC2, VEC3, VEC4).
  int accessor_components(std::uint64_t index) const {
    const json* a = array_item(root_, "accessors", index);
    if (!a) return 0;
    auto type = a->find("type");
    if (type == a->end() || !type->is_string()) return 0;
    const std::string t = type->get<std::string>();
    return t == "SCALAR" ? 1 : t == "VEC2" ? 2 : t == "VEC3" ? 3 : t == "VEC4" ? 4 : 0;
  }

  // Reads an accessor into doubles, `components` per element (3 for positions, 1 for indices,
  // 2..4 for the other vertex attributes, named `what` in messages).
  Result<std::vector<double>> accessor(std::uint64_t index, int components, bool want_indices,
                                       const char* what = "POSITION") {
    const json* a = array_item(root_, "accessors", index);
    if (!a) return reference("a primitive refers to an accessor that does not exist");
    Result<std::optional<std::uint64_t>> count = get_uint(*a, "count");
    Result<std::optional<std::uint64_t>> offset = get_uint(*a, "byteOffset");
    Result<std::optional<std::uint64_t>> view_index = get_uint(*a, "bufferView");
    for (auto* r : {&count, &offset, &view_index}) {
      if (!*r) return r->error();
    }
    auto type = a->find("type");
    auto component = a->find("componentType");
    if (!*count || type == a->end() || !type->is_string() || component == a->end() || !component->is_number_integer()) {
      return structure("an accessor needs count, type and componentType");
    }
    const std::string type_name = type->get<std::string>();
    const int expected_components = type_name == "SCALAR" ? 1 : type_name == "VEC2" ? 2 : type_name == "VEC3" ? 3
                                    : type_name == "VEC4" ? 4 : -1;
    if (expected_components != components) {
      static constexpr const char* kTypes[5] = {"", "SCALAR", "VEC2", "VEC3", "VEC4"};
      return invalid("accessor_bad_type", want_indices ? std::string("glTF: indices must be a SCALAR accessor")
                                                      : std::string("glTF: ") + what + " must be a " +
                                                            kTypes[std::clamp(components, 0, 4)] + " accessor");
    }
    const int ct = component->get<int>();
    std::size_t size = 0;
    switch (ct) {
      case kByte: case kUnsignedByte: size = 1; break;
      case kShort: case kUnsignedShort: size = 2; break;
      case kUnsignedInt: case kFloat: size = 4; break;
      default: return invalid("accessor_bad_type", "glTF: an accessor has an unknown componentType");
    }
    if (want_indices && ct != kUnsignedByte && ct != kUnsignedShort && ct != kUnsignedInt) {
      return invalid("accessor_bad_type", "glTF: indices must be unsigned integers");
    }
    if (a->contains("sparse")) {
      return unsupported("gltf_sparse_unsupported", "glTF: sparse accessors are not supported");
    }
    const bool normalized = a->contains("normalized") && (*a)["normalized"].is_boolean() && (*a)["normalized"].get<bool>();
    const std::uint64_t n = **count;
    std::uint64_t values = 0, bytes = 0;
    if (!checked_mul(n, static_cast<std::uint64_t>(components), values) || !checked_mul(values, 8, bytes)) {
      return invalid("count_overflow", "glTF: an accessor count overflows");
    }
    const std::uint64_t limit = want_indices ? options_.limits.max_faces * 3 : options_.limits.max_vertices;
    if (n > limit) {
      return too_large(want_indices ? "too_many_faces" : "too_many_vertices",
                       "glTF: an accessor has more elements than the configured limit");
    }
    Status s = count_decoded(bytes);
    if (!s) return s.error();
    std::vector<double> out(static_cast<std::size_t>(values), 0.0);
    if (!*view_index) return out;  // no bufferView: all zeros (glTF 2.0 §3.6.2.3)
    Result<View> view = buffer_view(**view_index, "accessor_out_of_range");
    if (!view) return view.error();
    const std::uint64_t element = size * static_cast<std::uint64_t>(components);
    const std::uint64_t stride = view->stride ? view->stride : element;
    if (stride < element) return invalid("accessor_out_of_range", "glTF: a byteStride is smaller than an element");
    // Last byte read: offset + (n - 1) * stride + element, all overflow-checked.
    std::uint64_t span = 0, end = 0;
    if (n > 0 && (!checked_mul(n - 1, stride, span) || !checked_add(span, element, span))) {
      return invalid("count_overflow", "glTF: an accessor's byte range overflows");
    }
    if (!checked_add(offset->value_or(0), span, end) || end > view->data.size()) {
      return invalid("accessor_out_of_range", "glTF: an accessor reaches past the end of its bufferView");
    }
    const std::uint8_t* base = view->data.data() + offset->value_or(0);
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::uint8_t* e = base + i * stride;
      for (int c = 0; c < components; ++c) {
        const std::uint8_t* p = e + static_cast<std::size_t>(c) * size;
        double v = 0;
        switch (ct) {
          case kByte: { std::int8_t x; std::memcpy(&x, p, 1); v = normalized ? std::max(x / 127.0, -1.0) : x; break; }
          case kUnsignedByte: v = normalized ? p[0] / 255.0 : p[0]; break;
          case kShort: { std::int16_t x; std::memcpy(&x, p, 2); v = normalized ? std::max(x / 32767.0, -1.0) : x; break; }
          case kUnsignedShort: { std::uint16_t x; std::memcpy(&x, p, 2); v = normalized ? x / 65535.0 : x; break; }
          case kUnsignedInt: { std::uint32_t x; std::memcpy(&x, p, 4); v = x; break; }
          case kFloat: { float x; std::memcpy(&x, p, 4); v = x; break; }
          default: break;
        }
        out[static_cast<std::size_t>(i * static_cast<std::uint64_t>(components) + static_cast<std::uint64_t>(c))] = v;
      }
    }
    return out;
  }

  // ---- primitives ------------------------------------------------------------------------------

  Status add_primitive(const json& p, const std::array<double, 16>& world, const std::string& where) {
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
        if (!d->is_object()) return invalid("draco_bad_extension", "glTF: the Draco extension must be an object");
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
        for (auto [name, field] : {std::pair{"NORMAL", &ids.normal}, std::pair{"TANGENT", &ids.tangent},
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
      s = count_decoded(decoded->mesh.positions.size() * sizeof(Vec3) + decoded->mesh.faces.size() * sizeof(Triangle));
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

  Status read_geometry(const json& p, std::vector<Vec3>& positions, std::vector<Triangle>& faces, std::uint64_t m) {
    auto attrs = p.find("attributes");
    if (attrs == p.end() || !attrs->is_object()) return structure("a primitive needs attributes");
    Result<std::optional<std::uint64_t>> position_index = get_uint(*attrs, "POSITION");
    if (!position_index) return position_index.error();
    if (!*position_index) return structure("a primitive has no POSITION attribute");
    Result<std::vector<double>> xyz = accessor(**position_index, 3, false);
    if (!xyz) return xyz.error();
    positions.resize(xyz->size() / 3);
    for (std::size_t i = 0; i < positions.size(); ++i) {
      positions[i] = Vec3{(*xyz)[3 * i], (*xyz)[3 * i + 1], (*xyz)[3 * i + 2]};
    }
    std::vector<std::uint64_t> indices;
    Result<std::optional<std::uint64_t>> index_accessor = get_uint(p, "indices");
    if (!index_accessor) return index_accessor.error();
    if (*index_accessor) {
      Result<std::vector<double>> idx = accessor(**index_accessor, 1, true);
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
    auto tri = [&](std::size_t a, std::size_t b, std::size_t c) {
      faces.push_back({static_cast<VertexId>(indices[a]), static_cast<VertexId>(indices[b]),
                       static_cast<VertexId>(indices[c])});
    };
    if (m == 4) {
      for (std::size_t i = 0; i + 2 < n; i += 3) tri(i, i + 1, i + 2);
    } else if (m == 5) {
      for (std::size_t i = 0; i + 2 < n; ++i) {
        if (i % 2 == 0) tri(i, i + 1, i + 2);
        else tri(i + 1, i, i + 2);
      }
    } else {
      for (std::size_t i = 1; i + 1 < n; ++i) tri(0, i, i + 1);
    }
    return Status::success();
  }

  // TEXCOORD_0/1, COLOR_0, NORMAL, TANGENT from accessors, `count` elements each (the primitive's
  // POSITION count). Those in `draco` come from the Draco data instead. An unusable one is left
  // out with a warning; only limits are errors.
  Status read_attributes(const json& p, const std::string& where, std::size_t count, const DracoAttributeIds* draco,
                         VertexAttributes& out) {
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
      Result<std::vector<double>> values = accessor(**index, components, false, w.name);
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
          for (std::size_t i = 0; i < count; ++i) uv[i] = Vec2{finite_or(v[2 * i], 0), finite_or(v[2 * i + 1], 0)};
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

  // Appends one attribute of a primitive of `n` vertices at `offset`: primitives without it get
  // `fallback`, so every vector is either empty or one entry per merged vertex.
  template <class T>
  static void merge(std::vector<T>& all, const std::vector<T>& part, std::size_t offset, std::size_t n,
                    const T& fallback) {
    if (part.size() != n) {
      if (!all.empty()) all.resize(offset + n, fallback);
      return;
    }
    if (all.empty()) all.resize(offset, fallback);
    all.insert(all.end(), part.begin(), part.end());
  }

  void append(const std::vector<Vec3>& positions, const std::vector<Triangle>& faces,
              const std::array<double, 16>& m, VertexAttributes& attributes, std::uint32_t material) {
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
      if (flip) mesh_.faces.push_back({t[0] + offset, t[2] + offset, t[1] + offset});
      else mesh_.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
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

  // ---- materials, textures, images ----------------------------------------------------------------

  void warn(std::string text) {
    if (appearance_.warnings.size() < kMaxWarnings) {
      appearance_.warnings.push_back(std::move(text));
    } else {
      ++warnings_left_off_;
    }
  }

  // Every material of the file in its own index (so "material 3" means the same here and in the
  // file), then default_material() once if some primitive has none.
  Status read_materials() {
    appearance_.materials.reserve(material_count_ + 1);
    for (std::uint64_t i = 0; i < material_count_; ++i) {
      Result<Material> material = read_material(i);
      if (!material) return material.error();
      appearance_.materials.push_back(std::move(*material));
    }
    const std::uint32_t fallback = static_cast<std::uint32_t>(material_count_);
    bool need_default = false;
    for (std::uint32_t& f : face_material_) {
      if (f == kInvalidId) {
        f = fallback;
        need_default = true;
      }
    }
    if (need_default) appearance_.materials.push_back(default_material());
    appearance_.face_material = std::move(face_material_);
    if (warnings_left_off_ > 0) {
      appearance_.warnings.push_back(std::to_string(warnings_left_off_) + " more warnings left off [warnings_truncated]");
    }
    return Status::success();
  }

  // An optional number member in [lo, hi]; anything else is a warning and keeps `out`.
  void number(const json& o, const char* key, double lo, double hi, double& out, const std::string& where) {
    auto it = o.find(key);
    if (it == o.end()) return;
    const double v = it->is_number() ? it->get<double>() : std::nan("");
    if (!(v >= lo && v <= hi)) {
      warn(where + ": " + key + " is not a number in range [gltf_bad_material]");
      return;
    }
    out = v;
  }
  template <std::size_t N>
  void numbers(const json& o, const char* key, double lo, double hi, std::array<double, N>& out,
               const std::string& where) {
    auto it = o.find(key);
    if (it == o.end()) return;
    std::array<double, N> v{};
    bool ok = it->is_array() && it->size() == N;
    for (std::size_t i = 0; ok && i < N; ++i) {
      ok = (*it)[i].is_number() && (*it)[i].get<double>() >= lo && (*it)[i].get<double>() <= hi;
      if (ok) v[i] = (*it)[i].get<double>();
    }
    if (!ok) {
      warn(where + ": " + key + " is not " + std::to_string(N) + " numbers in range [gltf_bad_material]");
      return;
    }
    out = v;
  }

  Result<Material> read_material(std::uint64_t index) {
    const std::string where = "material " + std::to_string(index);
    const json* mat = array_item(root_, "materials", index);
    if (!mat) {
      warn(where + ": not an object [gltf_bad_material]");
      return default_material();
    }
    Material m;  // glTF's defaults: a material that says nothing is white, metallic 1, roughness 1
    auto name = mat->find("name");
    if (name != mat->end() && name->is_string()) m.name = printable(name->get<std::string>());
    constexpr double kInf = std::numeric_limits<double>::infinity();
    auto pbr = mat->find("pbrMetallicRoughness");
    if (pbr != mat->end() && pbr->is_object()) {
      numbers(*pbr, "baseColorFactor", 0, 1, m.base_color_factor, where);
      number(*pbr, "metallicFactor", 0, 1, m.metallic_factor, where);
      number(*pbr, "roughnessFactor", 0, 1, m.roughness_factor, where);
      for (auto [key, ref] : {std::pair{"baseColorTexture", &m.base_color_texture},
                              std::pair{"metallicRoughnessTexture", &m.metallic_roughness_texture}}) {
        Status s = texture(*pbr, key, *ref, where);
        if (!s) return s.error();
      }
    } else if (pbr != mat->end()) {
      warn(where + ": pbrMetallicRoughness is not an object [gltf_bad_material]");
    }
    for (auto [key, ref] : {std::pair{"normalTexture", &m.normal_texture},
                            std::pair{"occlusionTexture", &m.occlusion_texture},
                            std::pair{"emissiveTexture", &m.emissive_texture}}) {
      Status s = texture(*mat, key, *ref, where);
      if (!s) return s.error();
    }
    auto normal = mat->find("normalTexture");
    if (normal != mat->end() && normal->is_object()) number(*normal, "scale", -kInf, kInf, m.normal_scale, where);
    auto occlusion = mat->find("occlusionTexture");
    if (occlusion != mat->end() && occlusion->is_object()) {
      number(*occlusion, "strength", 0, 1, m.occlusion_strength, where);
    }
    numbers(*mat, "emissiveFactor", 0, 1, m.emissive_factor, where);
    auto alpha = mat->find("alphaMode");
    if (alpha != mat->end()) {
      const std::string mode = alpha->is_string() ? alpha->get<std::string>() : "";
      if (mode == "OPAQUE") m.alpha_mode = AlphaMode::opaque;
      else if (mode == "MASK") m.alpha_mode = AlphaMode::mask;
      else if (mode == "BLEND") m.alpha_mode = AlphaMode::blend;
      else warn(where + ": alphaMode is not OPAQUE, MASK or BLEND [gltf_bad_material]");
    }
    number(*mat, "alphaCutoff", 0, kInf, m.alpha_cutoff, where);
    auto sided = mat->find("doubleSided");
    if (sided != mat->end()) {
      if (sided->is_boolean()) m.double_sided = sided->get<bool>();
      else warn(where + ": doubleSided is not a boolean [gltf_bad_material]");
    }
    auto ext = mat->find("extensions");
    if (ext != mat->end() && ext->is_object()) {
      auto strength = ext->find("KHR_materials_emissive_strength");
      if (strength != ext->end() && strength->is_object()) {
        number(*strength, "emissiveStrength", 0, kInf, m.emissive_strength, where);
      }
    }
    return m;
  }

  // A textureInfo: the texture, its sampler and image, the UV set and KHR_texture_transform. Any
  // problem leaves `out` without an image and says why; only limits are errors.
  Status texture(const json& parent, const char* key, TextureRef& out, const std::string& where) {
    auto it = parent.find(key);
    if (it == parent.end()) return Status::success();
    const std::string slot = std::string(key) + " of " + where;
    if (!it->is_object()) {
      warn(slot + ": not an object [gltf_bad_material]");
      return Status::success();
    }
    Result<std::optional<std::uint64_t>> index = get_uint(*it, "index");
    if (!index || !*index) {
      warn(slot + ": no texture index [gltf_bad_material]");
      return Status::success();
    }
    TextureRef t;
    Result<std::optional<std::uint64_t>> texcoord = get_uint(*it, "texCoord");
    std::uint64_t set = texcoord ? texcoord->value_or(0) : 0;
    if (!texcoord) warn(slot + ": texCoord is not an index [gltf_bad_material]");
    auto ext = it->find("extensions");
    if (ext != it->end() && ext->is_object()) {
      auto tt = ext->find("KHR_texture_transform");
      if (tt != ext->end() && tt->is_object()) {
        constexpr double kInf = std::numeric_limits<double>::infinity();
        std::array<double, 2> offset{0, 0}, scale{1, 1};
        numbers(*tt, "offset", -kInf, kInf, offset, slot);
        numbers(*tt, "scale", -kInf, kInf, scale, slot);
        number(*tt, "rotation", -kInf, kInf, t.rotation, slot);
        t.offset = Vec2{offset[0], offset[1]};
        t.scale = Vec2{scale[0], scale[1]};
        Result<std::optional<std::uint64_t>> override_set = get_uint(*tt, "texCoord");
        if (!override_set) warn(slot + ": KHR_texture_transform texCoord is not an index [gltf_bad_material]");
        else if (*override_set) set = **override_set;
      }
    }
    if (set > 1) {
      warn(slot + ": TEXCOORD_" + std::to_string(set) + " is not read [gltf_texcoord_unsupported]");
      return Status::success();
    }
    t.texcoord = static_cast<int>(set);
    const json* tex = array_item(root_, "textures", **index);
    if (!tex) {
      warn(slot + ": texture " + std::to_string(**index) + " does not exist [gltf_bad_reference]");
      return Status::success();
    }
    sampler(*tex, t, slot);
    Result<std::optional<std::uint64_t>> source = get_uint(*tex, "source");
    if (!source || !*source) {
      // KHR_texture_basisu, EXT_texture_webp and the like give the image in an extension only.
      auto text = tex->find("extensions");
      const bool elsewhere = text != tex->end() && text->is_object() && !text->empty();
      warn(slot + ": texture " + std::to_string(**index) +
           (elsewhere ? " has its image only in an extension [image_format_unsupported]"
                      : " has no image [gltf_bad_reference]"));
      return Status::success();
    }
    Result<LoadedImage> image = load_image(**source);
    if (!image) return image.error();
    if (image->index < 0) {
      warn(slot + ": image " + std::to_string(**source) + " [" + image->code + "]");
      return Status::success();
    }
    t.image = image->index;
    out = t;
    return Status::success();
  }

  void sampler(const json& tex, TextureRef& t, const std::string& slot) {
    Result<std::optional<std::uint64_t>> index = get_uint(tex, "sampler");
    if (!index || !*index) {
      if (!index) warn(slot + ": sampler is not an index [gltf_bad_reference]");
      return;  // no sampler: repeat and linear (auto) filtering
    }
    const json* s = array_item(root_, "samplers", **index);
    if (!s) {
      warn(slot + ": sampler " + std::to_string(**index) + " does not exist [gltf_bad_reference]");
      return;
    }
    auto wrap = [&](const char* key, TextureWrap& out) {
      Result<std::optional<std::uint64_t>> v = get_uint(*s, key);
      if (v && !*v) return;
      const std::uint64_t x = v ? **v : 0;
      if (x == 10497) out = TextureWrap::repeat;
      else if (x == 33071) out = TextureWrap::clamp_to_edge;
      else if (x == 33648) out = TextureWrap::mirrored_repeat;
      else warn(slot + ": sampler " + key + " is not a wrap mode [gltf_bad_sampler]");
    };
    // The mipmap filters' first word is the filter within a level (NEAREST_MIPMAP_LINEAR: nearest).
    auto filter = [&](const char* key, TextureFilter& out, bool minifying) {
      Result<std::optional<std::uint64_t>> v = get_uint(*s, key);
      if (v && !*v) return;
      const std::uint64_t x = v ? **v : 0;
      if (x == 9728 || (minifying && (x == 9984 || x == 9986))) out = TextureFilter::nearest;
      else if (x == 9729 || (minifying && (x == 9985 || x == 9987))) out = TextureFilter::linear;
      else warn(slot + ": sampler " + key + " is not a filter [gltf_bad_sampler]");
    };
    wrap("wrapS", t.wrap_s);
    wrap("wrapT", t.wrap_t);
    filter("magFilter", t.mag_filter, false);
    filter("minFilter", t.min_filter, true);
  }

  struct LoadedImage {
    int index = -1;    // into Appearance::images; -1: not usable
    std::string code;  // why not
  };

  // glTF image `index`, decoded once however many textures use it. A missing, unreadable or
  // undecodable image is an outcome (index -1, a code); one over the limits is an error.
  Result<LoadedImage> load_image(std::uint64_t index) {
    const json* img = array_item(root_, "images", index);
    if (!img) return LoadedImage{-1, "gltf_bad_reference"};
    if (image_slots_.size() <= index) image_slots_.resize(static_cast<std::size_t>(index) + 1);
    std::optional<LoadedImage>& slot = image_slots_[static_cast<std::size_t>(index)];
    if (slot) return *slot;
    Result<LoadedImage> loaded = decode_gltf_image(*img);
    if (loaded) slot = *loaded;
    return loaded;
  }

  Result<LoadedImage> decode_gltf_image(const json& img) {
    auto usable = [](const Error& e) -> Result<LoadedImage> {
      if (e.kind == ErrorKind::too_large) return e;
      return LoadedImage{-1, e.code};
    };
    std::vector<std::uint8_t> owned;
    Bytes bytes;
    Result<std::optional<std::uint64_t>> view_index = get_uint(img, "bufferView");
    auto uri = img.find("uri");
    if (!view_index) return LoadedImage{-1, view_index.error().code};
    if (*view_index) {
      Result<View> view = buffer_view(**view_index, "buffer_view_out_of_range");
      if (!view) return usable(view.error());
      bytes = view->data;
    } else if (uri != img.end() && uri->is_string()) {
      Result<std::vector<std::uint8_t>> loaded = load_uri(uri->get<std::string>(), "image");
      if (!loaded) return usable(loaded.error());
      owned = std::move(*loaded);
      bytes = Bytes(owned.data(), owned.size());
    } else {
      return LoadedImage{-1, "gltf_bad_structure"};
    }
    // The MIME type is not consulted: the bytes say what they are (image_io.h).
    Result<ImageInfo> info = read_image_info(bytes);
    if (!info) return usable(info.error());
    Status s = check_image_limits(*info, options_.limits.image);
    if (!s) return s.error();
    if (!checked_add(image_bytes_, info->decoded_bytes(), image_bytes_) ||
        image_bytes_ > options_.limits.max_image_bytes) {
      return too_large("images_too_large", "glTF: the decoded images together exceed the configured limit");
    }
    Result<Image> image = decode_image(bytes, options_.limits.image);
    if (!image) return usable(image.error());
    appearance_.images.push_back(std::move(*image));
    return LoadedImage{static_cast<int>(appearance_.images.size()) - 1, {}};
  }

  // More than this many warnings say nothing new (a file with 10,000 broken primitives).
  static constexpr std::size_t kMaxWarnings = 100;

  const json& root_;
  std::optional<Bytes> bin_;
  const ReadOptions& options_;
  std::vector<std::optional<std::vector<std::uint8_t>>> loaded_;
  TriangleMesh mesh_;
  std::size_t primitives_ = 0;
  std::size_t skipped_non_triangle_ = 0;
  std::uint64_t decoded_bytes_ = 0;
  std::uint64_t material_count_ = 0;
  Appearance appearance_;
  std::vector<std::uint32_t> face_material_;  // per merged face: glTF material, kInvalidId = none
  std::vector<std::optional<LoadedImage>> image_slots_;
  std::uint64_t image_bytes_ = 0;
  std::size_t warnings_left_off_ = 0;
};

}  // namespace

Result<ReadResult> read_gltf(Bytes bytes, bool binary, const ReadOptions& options) {
  std::string_view text;
  std::optional<Bytes> bin;
  if (binary) {
    if (bytes.size() < 12) return invalid("glb_truncated", "GLB: the file is shorter than its header");
    if (le32(bytes.data()) != kGlbMagic) return invalid("glb_bad_magic", "GLB: the file does not start with 'glTF'");
    if (le32(bytes.data() + 4) != 2) return unsupported("glb_bad_version", "GLB: only container version 2 is supported");
    const std::uint32_t total = le32(bytes.data() + 8);
    if (total > bytes.size()) return invalid("glb_truncated", "GLB: the file is shorter than its header says");
    if (total < 20) return invalid("glb_chunk_length", "GLB: the declared length leaves no room for a chunk");
    std::size_t pos = 12;
    bool first = true;
    while (pos < total) {
      if (total - pos < 8) return invalid("glb_chunk_length", "GLB: a chunk header is cut off");
      const std::uint32_t length = le32(bytes.data() + pos);
      const std::uint32_t type = le32(bytes.data() + pos + 4);
      if (length > total - pos - 8) return invalid("glb_chunk_length", "GLB: a chunk is longer than the file");
      const Bytes chunk = bytes.subspan(pos + 8, length);
      if (first) {
        if (type != kChunkJson) return invalid("glb_no_json", "GLB: the first chunk is not JSON");
        text = std::string_view(reinterpret_cast<const char*>(chunk.data()), chunk.size());
        first = false;
      } else if (type == kChunkBin && !bin) {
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
