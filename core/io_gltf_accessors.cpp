// glTF buffers, bufferViews and accessors (core/io_gltf_internal.h): every index is checked and every
// byte range computed with overflow checks before a byte is read.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/io_formats.h"
#include "core/io_gltf_internal.h"

namespace pdemesh::io::gltf_detail {
namespace {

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

// Bytes per component of a glTF component type; 0 for anything else.
std::size_t component_size(int ct) {
  switch (ct) {
    case kByte:
    case kUnsignedByte: return 1;
    case kShort:
    case kUnsignedShort: return 2;
    case kUnsignedInt:
    case kFloat: return 4;
    default: return 0;
  }
}

// `n` elements of `components` components each, `stride` bytes apart, into out[n * components]
// (glTF 2.0 3.11 for the normalized ones). The caller has checked every byte range.
void decode(const std::uint8_t* base, std::uint64_t n, std::uint64_t stride, int ct, bool normalized,
            int components, double* out) {
  const std::size_t size = component_size(ct);
  for (std::uint64_t i = 0; i < n; ++i) {
    const std::uint8_t* e = base + i * stride;
    for (int c = 0; c < components; ++c) {
      const std::uint8_t* p = e + static_cast<std::size_t>(c) * size;
      double v = 0;
      switch (ct) {
        case kByte: {
          std::int8_t x;
          std::memcpy(&x, p, 1);
          v = normalized ? std::max(x / 127.0, -1.0) : x;
          break;
        }
        case kUnsignedByte: v = normalized ? p[0] / 255.0 : p[0]; break;
        case kShort: {
          std::int16_t x;
          std::memcpy(&x, p, 2);
          v = normalized ? std::max(x / 32767.0, -1.0) : x;
          break;
        }
        case kUnsignedShort: {
          std::uint16_t x;
          std::memcpy(&x, p, 2);
          v = normalized ? x / 65535.0 : x;
          break;
        }
        case kUnsignedInt: {
          std::uint32_t x;
          std::memcpy(&x, p, 4);
          v = x;
          break;
        }
        case kFloat: {
          float x;
          std::memcpy(&x, p, 4);
          v = x;
          break;
        }
        default: break;
      }
      out[i * static_cast<std::uint64_t>(components) + static_cast<std::uint64_t>(c)] = v;
    }
  }
}

// glTF 2.0 3.7.2.1's table of component types per attribute, and the ones KHR_mesh_quantization
// adds when the file declares it. Float is never normalized (checked before).
bool attribute_format_allowed(std::string_view semantic, int ct, bool normalized, bool quantized) {
  if (ct == kFloat) return true;
  const bool texcoord = semantic.rfind("TEXCOORD_", 0) == 0;
  const bool color = semantic.rfind("COLOR_", 0) == 0;
  const bool unsigned_small = ct == kUnsignedByte || ct == kUnsignedShort;
  const bool signed_small = ct == kByte || ct == kShort;
  if ((texcoord || color) && normalized && unsigned_small) return true;
  if (!quantized) return false;
  if (semantic == "POSITION") return unsigned_small || signed_small;
  if (semantic == "NORMAL" || semantic == "TANGENT") return signed_small && normalized;
  if (texcoord) return signed_small || unsigned_small;
  return false;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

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
      if (d >= 18446744073709551615.0)
        return invalid("count_overflow", std::string("glTF: '") + key + "' is too large");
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

Status GltfReader::count_decoded(std::uint64_t bytes) {
  if (!checked_add(decoded_bytes_, bytes, decoded_bytes_) ||
      decoded_bytes_ > options_.limits.max_decoded_bytes) {
    return too_large("decoded_too_large", "glTF: the decoded data exceeds the configured limit");
  }
  return Status::success();
}

Result<Bytes> GltfReader::buffer(std::uint64_t index) {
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
    if (index != 0 || !bin_)
      return invalid("gltf_buffer_missing", "glTF: a buffer has no uri and no GLB binary chunk");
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
Result<std::vector<std::uint8_t>> GltfReader::load_uri(const std::string& uri, const char* what) {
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
    return invalid("gltf_external_uri_denied",
                   std::string("glTF: external ") + what + " URIs are not allowed for this input");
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
  if (path.find('\0') != std::string::npos || path.empty())
    return invalid("gltf_bad_uri", "glTF: a URI is empty or has a NUL byte");
  const std::size_t colon = path.find(':');
  const std::size_t slash = path.find('/');
  if (colon != std::string::npos && (slash == std::string::npos || colon < slash)) {
    return invalid("gltf_external_uri_denied",
                   "glTF: URIs with a scheme (file:, http:, ...) are not allowed");
  }
  Resource r = read_resource(options_.resource_dir, path, options_.limits.max_input_bytes);
  const std::string w = what;
  switch (r.problem) {
    case ResourceProblem::none: return std::move(r.bytes);
    case ResourceProblem::denied:
      return invalid("gltf_external_uri_denied",
                     "glTF: external " + w + " URIs are not allowed for this input");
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

Result<GltfReader::View> GltfReader::buffer_view(std::uint64_t index, const char* bad_code) {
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
  view.index = index;
  view.offset = off;
  view.has_stride = stride->has_value();
  view.stride = stride->value_or(0);
  if (view.has_stride) {
    // glTF 2.0 3.6.7 and the bufferView schema: 4..252 bytes, a multiple of 4, at most the view.
    if (view.stride < 4 || view.stride > 252 || view.stride % 4 != 0) {
      return invalid("buffer_view_bad_stride", "glTF: a byteStride must be a multiple of 4 from 4 to 252");
    }
    if (view.stride > **length) {
      return invalid("buffer_view_stride_too_long", "glTF: a byteStride is larger than its bufferView");
    }
  }
  Result<std::optional<std::uint64_t>> target = get_uint(*v, "target");
  if (!target) return target.error();
  view.target = target->value_or(0);
  return view;
}

// Components per element of an accessor's type (0 when it is none of SCALAR, VEC2, VEC3, VEC4).
int GltfReader::accessor_components(std::uint64_t index) const {
  const json* a = array_item(root_, "accessors", index);
  if (!a) return 0;
  auto type = a->find("type");
  if (type == a->end() || !type->is_string()) return 0;
  const std::string t = type->get<std::string>();
  return t == "SCALAR" ? 1 : t == "VEC2" ? 2 : t == "VEC3" ? 3 : t == "VEC4" ? 4 : 0;
}

// Reads an accessor into doubles, `components` per element (3 for positions, 1 for indices,
// 2..4 for the other vertex attributes, named `what` in messages). glTF 2.0's rules on accessors
// (3.6.2) are checked on the way; the layout rules only for geometry (see Use).
Result<std::vector<double>> GltfReader::accessor(std::uint64_t index, int components, Use use,
                                                 const char* what) {
  const bool want_indices = use == Use::indices;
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
  if (!*count || type == a->end() || !type->is_string() || component == a->end() ||
      !component->is_number_integer()) {
    return structure("an accessor needs count, type and componentType");
  }
  const std::string type_name = type->get<std::string>();
  const int expected_components = type_name == "SCALAR" ? 1
                                  : type_name == "VEC2" ? 2
                                  : type_name == "VEC3" ? 3
                                  : type_name == "VEC4" ? 4
                                                        : -1;
  if (expected_components != components) {
    static constexpr const char* kTypes[5] = {"", "SCALAR", "VEC2", "VEC3", "VEC4"};
    return invalid("accessor_bad_type", want_indices
                                            ? std::string("glTF: indices must be a SCALAR accessor")
                                            : std::string("glTF: ") + what + " must be a " +
                                                  kTypes[std::clamp(components, 0, 4)] + " accessor");
  }
  const int ct = component->get<int>();
  const std::size_t size = component_size(ct);
  if (size == 0) return invalid("accessor_bad_type", "glTF: an accessor has an unknown componentType");
  bool normalized = false;
  if (auto it = a->find("normalized"); it != a->end()) {
    if (!it->is_boolean()) return structure("an accessor's normalized must be true or false");
    normalized = it->get<bool>();
  }
  // glTF 2.0 3.6.2.1: only (unsigned) byte and short data can be normalized.
  if (normalized && (ct == kFloat || ct == kUnsignedInt)) {
    return invalid("accessor_normalized_invalid", "glTF: only byte and short accessors may be normalized");
  }
  if (want_indices) {
    if ((ct != kUnsignedByte && ct != kUnsignedShort && ct != kUnsignedInt) || normalized) {
      return invalid("accessor_bad_type", "glTF: indices must be unsigned integers, not normalized");
    }
  } else if (!attribute_format_allowed(what, ct, normalized, quantized_)) {
    return invalid("attribute_bad_component_type",
                   std::string("glTF: ") + what + " may not use this component type" +
                       (quantized_ || std::string_view(what).rfind("COLOR_", 0) == 0
                            ? ""
                            : " (integer types need KHR_mesh_quantization in extensionsRequired)"));
  }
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
  const std::uint64_t element = size * static_cast<std::uint64_t>(components);
  // No bufferView: all zeros (glTF 2.0 3.6.2.3), which a sparse accessor then overrides.
  if (*view_index) {
    Result<View> view = buffer_view(**view_index, "accessor_out_of_range");
    if (!view) return view.error();
    const std::uint64_t off = offset->value_or(0);
    if (use != Use::attribute) {
      s = check_layout(*view, off, size, use == Use::indices ? "indices" : what);
      if (!s) return s.error();
      // glTF 2.0 3.6.7: byteStride is for vertex attributes only; indices are tightly packed.
      if (use == Use::indices && view->has_stride) {
        return invalid("buffer_view_stride_not_allowed",
                       "glTF: the bufferView of indices may not have a byteStride");
      }
      // glTF 2.0 3.6.2.4: every element of a vertex attribute starts on a 4-byte boundary.
      if (use == Use::position && (off % 4 != 0 || (element % 4 != 0 && !view->has_stride))) {
        return invalid("attribute_misaligned",
                       std::string("glTF: ") + what +
                           " elements must start on 4-byte boundaries (byteOffset and "
                           "byteStride multiples of 4)");
      }
      s = use_view(*view, use == Use::indices ? ViewUse::index : ViewUse::vertex, index);
      if (!s) return s.error();
    }
    const std::uint64_t stride = view->has_stride ? view->stride : element;
    if (stride < element)
      return invalid("accessor_out_of_range", "glTF: a byteStride is smaller than an element");
    // Last byte read: offset + (n - 1) * stride + element, all overflow-checked.
    std::uint64_t span = 0, end = 0;
    if (n > 0 && (!checked_mul(n - 1, stride, span) || !checked_add(span, element, span))) {
      return invalid("count_overflow", "glTF: an accessor's byte range overflows");
    }
    if (!checked_add(off, span, end) || end > view->data.size()) {
      return invalid("accessor_out_of_range", "glTF: an accessor reaches past the end of its bufferView");
    }
    decode(view->data.data() + off, n, stride, ct, normalized, components, out.data());
  }
  if (auto sparse = a->find("sparse"); sparse != a->end()) {
    s = apply_sparse(*sparse, n, ct, normalized, components, use, what, out);
    if (!s) return s.error();
  }
  if (want_indices) {
    // glTF 2.0 3.7.2.1: the largest value of the type restarts a strip in some graphics APIs.
    const double restart = ct == kUnsignedByte ? 255.0 : ct == kUnsignedShort ? 65535.0 : 4294967295.0;
    if (std::find(out.begin(), out.end(), restart) != out.end()) {
      return invalid(
          "index_primitive_restart",
          "glTF: an index has the largest value of its type (primitive restart), which glTF forbids");
    }
  }
  return out;
}

// glTF 2.0 3.6.2.3: `sparse` overrides some elements: `count` strictly increasing element indices
// below the accessor's count, and as many tightly packed values of the accessor's type.
Status GltfReader::apply_sparse(const json& sparse, std::uint64_t count, int ct, bool normalized,
                                int components, Use use, const char* what, std::vector<double>& out) {
  const Error bad =
      invalid("accessor_sparse_bad_structure",
              std::string("glTF: the sparse part of ") + what +
                  " needs count, indices (bufferView, unsigned componentType) and values (bufferView)");
  if (!sparse.is_object()) return bad;
  auto indices = sparse.find("indices");
  auto values = sparse.find("values");
  if (indices == sparse.end() || !indices->is_object() || values == sparse.end() || !values->is_object())
    return bad;
  Result<std::optional<std::uint64_t>> k = get_uint(sparse, "count");
  Result<std::optional<std::uint64_t>> index_view = get_uint(*indices, "bufferView");
  Result<std::optional<std::uint64_t>> index_offset = get_uint(*indices, "byteOffset");
  Result<std::optional<std::uint64_t>> index_type = get_uint(*indices, "componentType");
  Result<std::optional<std::uint64_t>> value_view = get_uint(*values, "bufferView");
  Result<std::optional<std::uint64_t>> value_offset = get_uint(*values, "byteOffset");
  for (auto* r : {&k, &index_view, &index_offset, &index_type, &value_view, &value_offset}) {
    if (!*r) return r->error();
  }
  if (!*k || !*index_view || !*index_type || !*value_view) return bad;
  const std::uint64_t it = **index_type;
  if (it != kUnsignedByte && it != kUnsignedShort && it != kUnsignedInt) return bad;
  const std::uint64_t m = **k;
  if (m == 0 || m > count) {
    return invalid("accessor_sparse_count_out_of_range",
                   std::string("glTF: the sparse part of ") + what +
                       " must override at least one and at most count elements");
  }
  const std::size_t index_size = component_size(static_cast<int>(it));
  const std::size_t size = component_size(ct);
  const std::uint64_t element = size * static_cast<std::uint64_t>(components);
  Result<View> iv = buffer_view(**index_view, "accessor_out_of_range");
  if (!iv) return iv.error();
  Result<View> vv = buffer_view(**value_view, "accessor_out_of_range");
  if (!vv) return vv.error();
  const std::uint64_t ioff = index_offset->value_or(0), voff = value_offset->value_or(0);
  if (use != Use::attribute) {
    for (auto [view, off, sz] : {std::tuple{&*iv, ioff, index_size}, std::tuple{&*vv, voff, size}}) {
      // glTF 2.0 3.6.7: byteStride is for vertex attributes only.
      if (view->has_stride) {
        return invalid("buffer_view_stride_not_allowed",
                       "glTF: a bufferView of sparse indices or values may not have a byteStride");
      }
      Status s = check_layout(*view, off, sz, "sparse data");
      if (!s) return s;
      s = use_view(*view, ViewUse::other, 0);
      if (!s) return s;
    }
  }
  std::uint64_t ibytes = 0, vbytes = 0, iend = 0, vend = 0;
  if (!checked_mul(m, index_size, ibytes) || !checked_add(ioff, ibytes, iend) || iend > iv->data.size() ||
      !checked_mul(m, element, vbytes) || !checked_add(voff, vbytes, vend) || vend > vv->data.size()) {
    return invalid("accessor_out_of_range",
                   "glTF: sparse indices or values reach past the end of their bufferView");
  }
  std::vector<double> at(static_cast<std::size_t>(m));
  decode(iv->data.data() + ioff, m, index_size, static_cast<int>(it), false, 1, at.data());
  for (std::size_t j = 0; j < at.size(); ++j) {
    if (at[j] >= static_cast<double>(count)) {
      return invalid("accessor_sparse_index_out_of_range",
                     std::string("glTF: a sparse index of ") + what + " is not below the accessor's count");
    }
    if (j > 0 && at[j] <= at[j - 1]) {
      return invalid("accessor_sparse_not_increasing",
                     std::string("glTF: the sparse indices of ") + what + " are not strictly increasing");
    }
  }
  const std::size_t c = static_cast<std::size_t>(components);
  std::vector<double> replaced(static_cast<std::size_t>(m) * c);
  decode(vv->data.data() + voff, m, element, ct, normalized, components, replaced.data());
  for (std::size_t j = 0; j < at.size(); ++j) {
    std::copy_n(replaced.begin() + static_cast<std::ptrdiff_t>(j * c), c,
                out.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(at[j]) * c));
  }
  return Status::success();
}

// glTF 2.0 3.6.2.4: an accessor's offset into its bufferView and into the buffer are multiples of
// its component size.
Status GltfReader::check_layout(const View& view, std::uint64_t offset, std::size_t size, const char* what) {
  if (offset % size != 0) {
    return invalid("accessor_offset_misaligned", std::string("glTF: the byteOffset of ") + what +
                                                     " is not a multiple of its component size");
  }
  if ((view.offset + offset) % size != 0) {
    return invalid("accessor_total_offset_misaligned",
                   std::string("glTF: ") + what +
                       " does not start at a multiple of its component size in the buffer (accessor plus "
                       "bufferView byteOffset)");
  }
  return Status::success();
}

// glTF 2.0 3.6.7: a bufferView holds one kind of data (vertex attributes, indices, or other), as its
// target says when it has one, and one vertex accessor unless byteStride says how they interleave.
Status GltfReader::use_view(const View& view, ViewUse use, std::uint64_t accessor) {
  constexpr std::uint64_t kArrayBuffer = 34962, kElementArrayBuffer = 34963;
  const Error mixed = invalid("buffer_view_mixed_use",
                              "glTF: a bufferView is used for more than one kind of data (vertex attributes, "
                              "indices, other) or against its target");
  if ((view.target == kArrayBuffer && use != ViewUse::vertex) ||
      (view.target == kElementArrayBuffer && use != ViewUse::index)) {
    return mixed;
  }
  if (view_use_.size() <= view.index) {
    view_use_.resize(static_cast<std::size_t>(view.index) + 1, ViewUse::none);
    view_vertex_accessor_.resize(static_cast<std::size_t>(view.index) + 1, kNoAccessor);
  }
  ViewUse& known = view_use_[static_cast<std::size_t>(view.index)];
  if (known != ViewUse::none && known != use) return mixed;
  known = use;
  if (use == ViewUse::vertex) {
    std::uint64_t& first = view_vertex_accessor_[static_cast<std::size_t>(view.index)];
    if (first != kNoAccessor && first != accessor && !view.has_stride) {
      return invalid("buffer_view_shared_without_stride",
                     "glTF: two vertex accessors share a bufferView that has no byteStride");
    }
    if (first == kNoAccessor) first = accessor;
  }
  return Status::success();
}

}  // namespace pdemesh::io::gltf_detail
