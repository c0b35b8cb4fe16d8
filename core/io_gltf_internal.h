// Internals of the glTF 2.0 / GLB reader (read_gltf in core/io_formats.h), shared by its sources and
// nothing else: the container, the asset, the scene walk and the primitives (core/io_gltf.cpp);
// buffers, bufferViews and accessors (core/io_gltf_accessors.cpp); materials, textures and images
// (core/io_gltf_materials.cpp). One GltfReader reads one document; its members are split over the
// three files along those lines.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/appearance.h"
#include "core/io_formats.h"

namespace pdemesh::io::gltf_detail {

using json = nlohmann::json;

// glTF component types.
inline constexpr int kByte = 5120, kUnsignedByte = 5121, kShort = 5122, kUnsignedShort = 5123,
                     kUnsignedInt = 5125, kFloat = 5126;

inline Error structure(const std::string& what) { return invalid("gltf_bad_structure", "glTF: " + what); }
inline Error reference(const std::string& what) { return invalid("gltf_bad_reference", "glTF: " + what); }

inline bool checked_mul(std::uint64_t a, std::uint64_t b, std::uint64_t& out) {
  return !__builtin_mul_overflow(a, b, &out);
}
inline bool checked_add(std::uint64_t a, std::uint64_t b, std::uint64_t& out) {
  return !__builtin_add_overflow(a, b, &out);
}

// Optional unsigned integer member: nullopt when absent, error when present but not a
// non-negative integer.
Result<std::optional<std::uint64_t>> get_uint(const json& object, const char* key);

// Element `index` of the root's array `array` when it exists and is an object, else nullptr.
const json* array_item(const json& root, const char* array, std::uint64_t index);

class GltfReader {
 public:
  GltfReader(const json& root, std::optional<Bytes> bin, const ReadOptions& options)
      : root_(root), bin_(bin), options_(options) {
    auto materials = root_.find("materials");
    if (materials != root_.end() && materials->is_array()) material_count_ = materials->size();
  }

  Result<ReadResult> read();

 private:
  // ---- scene, nodes, primitives (core/io_gltf.cpp) ----------------------------------------------
  Status check_some_area() const;
  Status check_extensions();
  Status walk_scene();
  Status check_node_forest(const std::vector<std::uint64_t>& roots);
  Status check_instance_budget(const std::vector<std::uint64_t>* roots);  // nullptr: no scene
  Result<std::array<double, 16>> local_matrix(const json& node);
  Status visit_node(std::uint64_t index, const std::array<double, 16>& parent, std::size_t depth);
  Status add_mesh(std::uint64_t index, const std::array<double, 16>& world);
  Status add_primitive(const json& p, const std::array<double, 16>& world, const std::string& where);
  Status read_geometry(const json& p, std::vector<Vec3>& positions, std::vector<Triangle>& faces,
                       std::uint64_t m);
  Status read_attributes(const json& p, const std::string& where, std::size_t count,
                         const DracoAttributeIds* draco, VertexAttributes& out);
  template <class T>
  static void merge(std::vector<T>& all, const std::vector<T>& part, std::size_t offset, std::size_t n,
                    const T& fallback);
  void append(const std::vector<Vec3>& positions, const std::vector<Triangle>& faces,
              const std::array<double, 16>& m, VertexAttributes& attributes, std::uint32_t material);

  // ---- buffers, bufferViews, accessors (core/io_gltf_accessors.cpp) -----------------------------
  struct View {
    Bytes data;                // exactly the view's bytes
    std::uint64_t index = 0;   // in bufferViews
    std::uint64_t offset = 0;  // its byteOffset in the buffer
    bool has_stride = false;   // byteStride given (else tightly packed)
    std::uint64_t stride = 0;
    std::uint64_t target = 0;  // 0: none given
  };
  // What an accessor is read for. Geometry (POSITION, indices) gets every rule of glTF 2.0 and a
  // broken one fails the read. The other vertex attributes are read for the appearance only and keep
  // its contract (core/mesh_io.h): the caller turns a problem into a warning and drops the attribute;
  // they get the rules on type, component type and range, but not the layout rules (alignment,
  // bufferView use), which only a GPU upload needs and which files read before issue 17 broke.
  enum class Use { position, indices, attribute };
  enum class ViewUse : std::uint8_t { none, vertex, index, other };
  static constexpr std::uint64_t kNoAccessor = ~std::uint64_t{0};
  Status count_decoded(std::uint64_t bytes);
  Result<Bytes> buffer(std::uint64_t index);
  Result<std::vector<std::uint8_t>> load_uri(const std::string& uri, const char* what);
  Result<View> buffer_view(std::uint64_t index, const char* bad_code);
  int accessor_components(std::uint64_t index) const;
  Result<std::vector<double>> accessor(std::uint64_t index, int components, Use use, const char* what);
  Status apply_sparse(const json& sparse, std::uint64_t count, int ct, bool normalized, int components,
                      Use use, const char* what, std::vector<double>& out);
  Status check_layout(const View& view, std::uint64_t offset, std::size_t size, const char* what);
  Status use_view(const View& view, ViewUse use, std::uint64_t accessor);

  // ---- materials, textures, images (core/io_gltf_materials.cpp) ---------------------------------
  struct LoadedImage {
    int index = -1;    // into Appearance::images; -1: not usable
    std::string code;  // why not
  };
  void warn(std::string text);
  Status read_materials();
  void number(const json& o, const char* key, double lo, double hi, double& out, const std::string& where);
  template <std::size_t N>
  void numbers(const json& o, const char* key, double lo, double hi, std::array<double, N>& out,
               const std::string& where);
  Result<Material> read_material(std::uint64_t index);
  Status texture(const json& parent, const char* key, TextureRef& out, const std::string& where);
  void sampler(const json& tex, TextureRef& t, const std::string& slot);
  Result<LoadedImage> load_image(std::uint64_t index);
  Result<LoadedImage> decode_gltf_image(const json& img);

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
  bool quantized_ = false;                           // KHR_mesh_quantization required
  std::vector<ViewUse> view_use_;                    // per bufferView, as geometry used it so far
  std::vector<std::uint64_t> view_vertex_accessor_;  // per bufferView: first vertex accessor, kNoAccessor
  std::uint64_t material_count_ = 0;
  Appearance appearance_;
  std::vector<std::uint32_t> face_material_;  // per merged face: glTF material, kInvalidId = none
  std::vector<std::optional<LoadedImage>> image_slots_;
  std::uint64_t image_bytes_ = 0;
  std::size_t warnings_left_off_ = 0;
};

}  // namespace pdemesh::io::gltf_detail
