// glTF 2.0 / GLB reader for untrusted input, on nlohmann::json + draco::Decoder.
//
// Our own container reader instead of tinygltf (DEPENDENCIES.md): Debian's tinygltf has no Draco,
// refuses spec-valid Draco index accessors without a bufferView, opens any file a URI names, and
// overflows the stack on deeply nested JSON. Here: the JSON depth is pre-scanned before parsing;
// every index into buffers/bufferViews/accessors/meshes/nodes is checked; every byte range is
// computed with overflow checks; URIs are only data: URIs unless the caller names a resource folder,
// and then only relative paths that stay inside it; images are never looked at.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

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
      : root_(root), bin_(bin), options_(options) {}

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
    ReadResult r;
    r.mesh = std::move(mesh_);
    r.primitives = primitives_;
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
    for (const json& p : *prims) {
      if (!p.is_object()) return structure("a primitive must be an object");
      Status s = add_primitive(p, world);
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
        Result<std::vector<std::uint8_t>> bytes = load_uri(uri->get<std::string>());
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

  Result<std::vector<std::uint8_t>> load_uri(const std::string& uri) {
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
      return invalid("gltf_external_uri_denied", "glTF: external buffer URIs are not allowed for this input");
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
    const std::filesystem::path relative(path);
    if (relative.is_absolute() || path[0] == '/' || path[0] == '\\' || path.find('\\') != std::string::npos) {
      return invalid("gltf_uri_outside_folder", "glTF: a buffer URI is an absolute path");
    }
    for (const auto& part : relative) {
      if (part == "..") return invalid("gltf_uri_outside_folder", "glTF: a buffer URI leaves the file's folder");
    }
    std::error_code ec;
    const std::filesystem::path base = std::filesystem::weakly_canonical(options_.resource_dir, ec);
    if (ec) return invalid("gltf_buffer_missing", "glTF: the resource folder cannot be resolved");
    const std::filesystem::path full = std::filesystem::weakly_canonical(base / relative, ec);
    if (ec) return invalid("gltf_buffer_missing", "glTF: an external buffer cannot be found");
    // Symbolic links may still point outside: compare the resolved paths component by component.
    auto b = base.begin(), f = full.begin();
    for (; b != base.end(); ++b, ++f) {
      if (f == full.end() || *b != *f) {
        return invalid("gltf_uri_outside_folder", "glTF: a buffer URI resolves outside the file's folder");
      }
    }
    if (!std::filesystem::is_regular_file(full, ec)) {
      return invalid("gltf_buffer_missing", "glTF: an external buffer file does not exist");
    }
    const std::uintmax_t size = std::filesystem::file_size(full, ec);
    if (ec || size > options_.limits.max_input_bytes) {
      return too_large("input_too_large", "glTF: an external buffer is larger than the input limit");
    }
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
    std::ifstream in(full, std::ios::binary);
    if (!in || (size > 0 && !in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size)))) {
      return invalid("gltf_buffer_missing", "glTF: an external buffer cannot be read");
    }
    return bytes;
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

  // Reads an accessor into doubles, `components` per element (3 for positions, 1 for indices).
  Result<std::vector<double>> accessor(std::uint64_t index, int components, bool want_indices) {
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
    const int expected_components = type_name == "SCALAR" ? 1 : type_name == "VEC3" ? 3 : -1;
    if (expected_components != components) {
      return invalid("accessor_bad_type", want_indices ? "glTF: indices must be a SCALAR accessor"
                                                      : "glTF: POSITION must be a VEC3 accessor");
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

  Status add_primitive(const json& p, const std::array<double, 16>& world) {
    Result<std::optional<std::uint64_t>> mode = get_uint(p, "mode");
    if (!mode) return mode.error();
    const std::uint64_t m = mode->value_or(4);
    if (m < 4) {
      ++skipped_non_triangle_;
      return Status::success();
    }
    if (m > 6) return invalid("gltf_unsupported_mode", "glTF: a primitive has an unknown mode");

    std::vector<Vec3> positions;
    std::vector<std::uint64_t> indices;
    bool have_indices = false;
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
      Result<View> view = buffer_view(**view_index, "draco_bad_buffer_view");
      if (!view) return view.error();
      Status s = count_decoded(view->data.size());
      if (!s) return s;
      Result<TriangleMesh> decoded = decode_draco(view->data, static_cast<int>(**position_id), options_.limits);
      if (!decoded) return decoded.error();
      s = count_decoded(decoded->positions.size() * sizeof(Vec3) + decoded->faces.size() * sizeof(Triangle));
      if (!s) return s;
      positions = std::move(decoded->positions);
      append(positions, decoded->faces, world);
      return Status::success();
    }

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
      have_indices = true;
    } else {
      indices.resize(positions.size());
      for (std::size_t i = 0; i < indices.size(); ++i) indices[i] = i;
    }
    (void)have_indices;
    std::vector<Triangle> faces;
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
    append(positions, faces, world);
    return Status::success();
  }

  void append(const std::vector<Vec3>& positions, const std::vector<Triangle>& faces,
              const std::array<double, 16>& m) {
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
  }

  const json& root_;
  std::optional<Bytes> bin_;
  const ReadOptions& options_;
  std::vector<std::optional<std::vector<std::uint8_t>>> loaded_;
  TriangleMesh mesh_;
  std::size_t primitives_ = 0;
  std::size_t skipped_non_triangle_ = 0;
  std::uint64_t decoded_bytes_ = 0;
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
