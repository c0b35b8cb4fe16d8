// Our glTF reader (core/io_gltf.cpp) against an independent one: tinygltf loads the same file, this
// file merges the default scene's triangle primitives in world space by the glTF 2.0 spec (written
// again here on Eigen, not shared with the reader), and both results must agree vertex by vertex
// and triangle by triangle. Real files from ../shared/data plus one hand-built GLB that holds what
// those lack (TRS nodes, a mirroring matrix, strips, fans, non-indexed and 8-bit indices, a
// quantized POSITION, a non-zero default scene).
//
// tinygltf is compiled here and nowhere else (DEPENDENCIES.md, "four traps"): Debian's
// libtinygltf.so is not linked, and libdraco.so, linked through pdemesh_core, exports its own older
// tinygltf:: symbols under the same names; the Linkage test proves this file's copy is the one
// called. Only trusted local files go through tinygltf here, so its default file callbacks are fine.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cassert>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <dlfcn.h>
#include <link.h>

// No pixels are needed (images are neither decoded nor, when external, even read); stb is not
// installed, so its includes are switched off as well.
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_INCLUDE_STB_IMAGE
#define TINYGLTF_NO_INCLUDE_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
// Hidden, or the executable exports these tinygltf:: names (libdraco.so refers to the same ones)
// and libdraco's calls into its own older copy land in this newer one, whose structs may differ.
// Every header tiny_gltf.h includes is included above, so only tinygltf's own names are hidden.
#pragma GCC visibility push(hidden)
#include <tiny_gltf.h>
#pragma GCC visibility pop

#include "core/mesh_io.h"
#include "test_support.h"

namespace pdemesh {
namespace {

// Both readers convert float32 to double and apply the same transforms in double: they differ by
// rounding only (~1e-16 relative); 1e-6 of the bbox diagonal catches any real disagreement.
constexpr double kRelativeTolerance = 1e-6;
// The node hierarchy is a tree; deeper than this is a cycle (the file would be invalid).
constexpr int kMaxNodeDepth = 1024;

using Matrix4 = Eigen::Matrix4d;

// tinygltf's merge of the default scene: every triangle primitive's whole POSITION accessor is
// appended (world space) and its triangles re-indexed past the vertices already there.
struct Reference {
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::array<std::uint32_t, 3>> faces;
  // Appearance (issue 16): TEXCOORD_0 per merged vertex ((0, 0) where a primitive has none) and
  // the glTF material index per merged face (-1: none).
  std::vector<Eigen::Vector2d> uv0;
  bool has_uv0 = false;
  std::vector<int> face_material;
  std::size_t primitives = 0;
  std::string error;  // non-empty: the file uses something this reference does not handle
};

bool no_images(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
               void*) {
  return true;
}

// One accessor as doubles, `components` per element; normalized integers per glTF 2.0 §3.11.
// tinygltf does not check accessor ranges (DEPENDENCIES.md), so this does.
bool read_accessor(const tinygltf::Model& model, int index, int components, std::vector<double>& out,
                   std::string& error) {
  if (index < 0 || static_cast<std::size_t>(index) >= model.accessors.size()) {
    error = "accessor index out of range";
    return false;
  }
  const tinygltf::Accessor& a = model.accessors[static_cast<std::size_t>(index)];
  if (a.sparse.isSparse) {
    error = "sparse accessor";
    return false;
  }
  if (tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(a.type)) != components) {
    error = "accessor type";
    return false;
  }
  out.assign(a.count * static_cast<std::size_t>(components), 0.0);
  if (a.bufferView < 0) return true;  // all zeros (§3.6.2.3)
  const tinygltf::BufferView& view = model.bufferViews.at(static_cast<std::size_t>(a.bufferView));
  const tinygltf::Buffer& buffer = model.buffers.at(static_cast<std::size_t>(view.buffer));
  const int size = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(a.componentType));
  const int stride = a.ByteStride(view);
  if (size <= 0 || stride <= 0) {
    error = "accessor component type or stride";
    return false;
  }
  const std::size_t element = static_cast<std::size_t>(size) * static_cast<std::size_t>(components);
  const std::size_t begin = view.byteOffset + a.byteOffset;
  const std::size_t end =
      a.count == 0 ? begin : begin + (a.count - 1) * static_cast<std::size_t>(stride) + element;
  if (end > view.byteOffset + view.byteLength || end > buffer.data.size()) {
    error = "accessor reaches past its bufferView";
    return false;
  }
  for (std::size_t i = 0; i < a.count; ++i) {
    for (int c = 0; c < components; ++c) {
      const unsigned char* p = buffer.data.data() + begin + i * static_cast<std::size_t>(stride) +
                               static_cast<std::size_t>(c) * static_cast<std::size_t>(size);
      double v = 0;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
          std::int8_t x;
          std::memcpy(&x, p, 1);
          v = a.normalized ? std::max(x / 127.0, -1.0) : x;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: v = a.normalized ? p[0] / 255.0 : p[0]; break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          std::int16_t x;
          std::memcpy(&x, p, 2);
          v = a.normalized ? std::max(x / 32767.0, -1.0) : x;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          std::uint16_t x;
          std::memcpy(&x, p, 2);
          v = a.normalized ? x / 65535.0 : x;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
          std::uint32_t x;
          std::memcpy(&x, p, 4);
          v = x;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
          float x;
          std::memcpy(&x, p, 4);
          v = x;
          break;
        }
        default: error = "accessor component type"; return false;
      }
      out[i * static_cast<std::size_t>(components) + static_cast<std::size_t>(c)] = v;
    }
  }
  return true;
}

class ReferenceMerge {
 public:
  explicit ReferenceMerge(const tinygltf::Model& model) : model_(model) {}

  Reference run() {
    // No "scene": scene 0, or with no scenes every mesh once untransformed (the spec leaves the
    // choice to the application; this is what core/io_gltf.cpp documents).
    const int scene = model_.defaultScene >= 0 ? model_.defaultScene : (model_.scenes.empty() ? -1 : 0);
    if (scene < 0) {
      for (std::size_t m = 0; m < model_.meshes.size() && out_.error.empty(); ++m) {
        add_mesh(static_cast<int>(m), Matrix4::Identity());
      }
    } else {
      for (int n : model_.scenes.at(static_cast<std::size_t>(scene)).nodes) {
        if (out_.error.empty()) visit(n, Matrix4::Identity(), 0);
      }
    }
    return std::move(out_);
  }

 private:
  static Matrix4 local_transform(const tinygltf::Node& node) {
    if (node.matrix.size() == 16) return Eigen::Map<const Matrix4>(node.matrix.data());  // column-major
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    if (node.translation.size() == 3) {
      t.translate(Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]));
    }
    if (node.rotation.size() == 4) {  // glTF (x, y, z, w); Eigen's constructor takes w first
      t.rotate(Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]));
    }
    if (node.scale.size() == 3) t.scale(Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]));
    return t.matrix();  // T * R * S
  }

  void visit(int index, const Matrix4& parent, int depth) {
    if (depth > kMaxNodeDepth || index < 0 || static_cast<std::size_t>(index) >= model_.nodes.size()) {
      out_.error = "node hierarchy";
      return;
    }
    const tinygltf::Node& node = model_.nodes[static_cast<std::size_t>(index)];
    const Matrix4 world = parent * local_transform(node);
    if (node.mesh >= 0) add_mesh(node.mesh, world);
    for (int child : node.children) {
      if (out_.error.empty()) visit(child, world, depth + 1);
    }
  }

  void add_mesh(int index, const Matrix4& world) {
    for (const tinygltf::Primitive& p : model_.meshes.at(static_cast<std::size_t>(index)).primitives) {
      if (out_.error.empty()) add_primitive(p, world);
    }
  }

  void add_primitive(const tinygltf::Primitive& p, const Matrix4& world) {
    if (p.mode < TINYGLTF_MODE_TRIANGLES) return;  // points and lines hold no triangles
    if (p.mode > TINYGLTF_MODE_TRIANGLE_FAN || p.extensions.count("KHR_draco_mesh_compression")) {
      out_.error = "primitive mode or Draco";
      return;
    }
    auto position = p.attributes.find("POSITION");
    std::vector<double> xyz;
    if (position == p.attributes.end() || !read_accessor(model_, position->second, 3, xyz, out_.error)) {
      if (out_.error.empty()) out_.error = "no POSITION";
      return;
    }
    const std::size_t vertices = xyz.size() / 3;
    std::vector<std::uint32_t> v;  // the primitive's vertex sequence, before assembly
    if (p.indices >= 0) {
      std::vector<double> idx;
      if (!read_accessor(model_, p.indices, 1, idx, out_.error)) return;
      for (double i : idx) {
        if (i >= static_cast<double>(vertices)) {
          out_.error = "index past POSITION";
          return;
        }
        v.push_back(static_cast<std::uint32_t>(i));
      }
    } else {
      for (std::size_t i = 0; i < vertices; ++i) v.push_back(static_cast<std::uint32_t>(i));
    }
    // Positive determinant: counter-clockwise; negative: clockwise (§3.7.2.1), so flip to keep
    // every merged triangle counter-clockwise.
    const bool mirrored = world.topLeftCorner<3, 3>().determinant() < 0;
    const std::uint32_t offset = static_cast<std::uint32_t>(out_.positions.size());
    auto emit = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
      if (mirrored) std::swap(b, c);
      out_.faces.push_back({a + offset, b + offset, c + offset});
    };
    // Triangle assembly as written in §3.7.2.1 (strip: p_i = {v_i, v_{i+1+i%2}, v_{i+2-i%2}};
    // fan: p_i = {v_{i+1}, v_{i+2}, v_0}).
    const std::size_t n = v.size();
    if (p.mode == TINYGLTF_MODE_TRIANGLES) {
      for (std::size_t i = 0; i + 2 < n; i += 3) emit(v[i], v[i + 1], v[i + 2]);
    } else if (p.mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (std::size_t i = 0; i + 2 < n; ++i) emit(v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]);
    } else {
      for (std::size_t i = 0; i + 2 < n; ++i) emit(v[i + 1], v[i + 2], v[0]);
    }
    for (std::size_t i = 0; i < vertices; ++i) {
      const Eigen::Vector4d local(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2], 1.0);
      out_.positions.push_back((world * local).head<3>());
    }
    out_.face_material.resize(out_.faces.size(), p.material);
    std::vector<double> uv(vertices * 2, 0.0);
    auto texcoord = p.attributes.find("TEXCOORD_0");
    if (texcoord != p.attributes.end()) {
      if (!read_accessor(model_, texcoord->second, 2, uv, out_.error)) return;
      out_.has_uv0 = true;
    }
    for (std::size_t i = 0; i < vertices; ++i) out_.uv0.emplace_back(uv[2 * i], uv[2 * i + 1]);
    ++out_.primitives;
  }

  const tinygltf::Model& model_;
  Reference out_;
};

Reference load_reference(const std::string& path, const std::vector<std::uint8_t>* glb_bytes = nullptr) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(no_images, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  bool ok = false;
  if (glb_bytes) {
    ok = loader.LoadBinaryFromMemory(&model, &err, &warn, glb_bytes->data(),
                                     static_cast<unsigned int>(glb_bytes->size()));
  } else if (std::filesystem::path(path).extension() == ".glb") {
    ok = loader.LoadBinaryFromFile(&model, &err, &warn, path);
  } else {
    ok = loader.LoadASCIIFromFile(&model, &err, &warn, path);
  }
  if (!ok) {
    Reference failed;
    failed.error = "tinygltf: " + err;
    return failed;
  }
  return ReferenceMerge(model).run();
}

struct Agreement {
  std::size_t vertices = 0, triangles = 0, primitives = 0;
  double max_vertex_difference = 0;    // absolute, world units
  double max_triangle_difference = 0;  // corner positions, best cyclic rotation
  double diagonal = 0;
};

// Both readers keep primitive and vertex order, so vertex i and triangle f must be the same in
// both. Triangles are compared through their corner positions up to a cyclic rotation (the spec's
// strip and fan corners start elsewhere than ours; the winding must match).
Agreement compare(const ReadResult& ours, const Reference& ref) {
  Agreement a;
  a.vertices = ref.positions.size();
  a.triangles = ref.faces.size();
  a.primitives = ref.primitives;
  EXPECT_EQ(ours.primitives, ref.primitives);
  EXPECT_EQ(ours.mesh.positions.size(), ref.positions.size());
  EXPECT_EQ(ours.mesh.faces.size(), ref.faces.size());
  if (ours.mesh.positions.size() != ref.positions.size() || ours.mesh.faces.size() != ref.faces.size())
    return a;
  if (ref.positions.empty()) return a;
  Eigen::Vector3d lo = ref.positions[0], hi = ref.positions[0];
  for (const Eigen::Vector3d& p : ref.positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  a.diagonal = (hi - lo).norm();
  auto our_position = [&](std::uint32_t v) {
    const Vec3& p = ours.mesh.positions[v];
    return Eigen::Vector3d(p.x, p.y, p.z);
  };
  for (std::size_t i = 0; i < ref.positions.size(); ++i) {
    a.max_vertex_difference = std::max(
        a.max_vertex_difference, (our_position(static_cast<std::uint32_t>(i)) - ref.positions[i]).norm());
  }
  std::size_t index_mismatches = 0;
  for (std::size_t f = 0; f < ref.faces.size(); ++f) {
    const Triangle& o = ours.mesh.faces[f];
    const std::array<std::uint32_t, 3>& r = ref.faces[f];
    double best = std::numeric_limits<double>::infinity();
    bool same_indices = false;
    for (int rot = 0; rot < 3; ++rot) {
      double worst = 0;
      bool equal = true;
      for (int k = 0; k < 3; ++k) {
        const std::uint32_t rv = r[static_cast<std::size_t>((k + rot) % 3)];
        worst = std::max(worst, (our_position(o[static_cast<std::size_t>(k)]) - ref.positions[rv]).norm());
        equal = equal && o[static_cast<std::size_t>(k)] == rv;
      }
      best = std::min(best, worst);
      same_indices = same_indices || equal;
    }
    a.max_triangle_difference = std::max(a.max_triangle_difference, best);
    if (!same_indices) ++index_mismatches;
  }
  const double tolerance = kRelativeTolerance * a.diagonal;
  EXPECT_LE(a.max_vertex_difference, tolerance);
  EXPECT_LE(a.max_triangle_difference, tolerance);
  EXPECT_EQ(index_mismatches, 0u) << "triangles whose vertex indices differ (up to rotation)";
  return a;
}

struct Totals {
  std::size_t inputs = 0, triangles = 0, vertices = 0;
  double max_difference = 0, max_relative_difference = 0;
};
Totals& totals() {
  static Totals t;
  return t;
}

// The numbers for the report, once for the whole run (each ctest case runs alone and prints its own).
class PrintTotals : public ::testing::Environment {
 public:
  void TearDown() override {
    const Totals& t = totals();
    if (t.inputs == 0) return;
    std::cout << "[crosscheck] " << t.inputs << " inputs, " << t.vertices << " vertices, " << t.triangles
              << " triangles agree; max position difference " << t.max_difference << " ("
              << t.max_relative_difference << " of the bbox diagonal)\n";
  }
};
[[maybe_unused]] const auto* const kPrintTotals = ::testing::AddGlobalTestEnvironment(new PrintTotals);

void record(const std::string& name, const Agreement& a) {
  const double diff = std::max(a.max_vertex_difference, a.max_triangle_difference);
  const double rel = a.diagonal > 0 ? diff / a.diagonal : 0;
  std::cout << "[crosscheck] " << name << ": " << a.primitives << " primitives, " << a.vertices
            << " vertices, " << a.triangles << " triangles, max difference " << diff << " (" << rel
            << " of the diagonal)\n";
  Totals& t = totals();
  ++t.inputs;
  t.vertices += a.vertices;
  t.triangles += a.triangles;
  t.max_difference = std::max(t.max_difference, diff);
  t.max_relative_difference = std::max(t.max_relative_difference, rel);
}

// ---- real files ------------------------------------------------------------------------------

// Every non-Draco glTF in ../shared/data, by name, so a missing file shows as a skipped test;
// ConvertedFolderHasNoOthers catches a new file that this list does not name.
const char* const kConvertedModels[] = {"3holes",
                                        "beetle",
                                        "bun_zipper",
                                        "bunny",
                                        "bunny_hr",
                                        "camelhead",
                                        "cube",
                                        "dragon_vrip",
                                        "dragon_vrip_res2",
                                        "fandisk",
                                        "non_manifold_wrap",
                                        "rocker-arm",
                                        "suzanne",
                                        "teapot",
                                        "test_nm",
                                        "test_sphere",
                                        "torus",
                                        "truck"};
const char* const kKhronosSamples[] = {"gltf/Box/glTF-Binary/Box.glb",
                                       "gltf/Box/glTF/Box.gltf",
                                       "gltf/BoxTextured/glTF-Embedded/BoxTextured.gltf",
                                       "gltf/Duck/glTF-Binary/Duck.glb",
                                       "gltf/Duck/glTF/Duck.gltf",
                                       "gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb"};

std::vector<std::string> shared_files() {
  std::vector<std::string> files;
  for (const char* m : kConvertedModels) files.push_back(std::string("converted/") + m + ".glb");
  for (const char* s : kKhronosSamples) files.push_back(s);
  return files;
}

class SharedFile : public ::testing::TestWithParam<std::string> {};

TEST_P(SharedFile, ReadersAgree) {
  PDEMESH_SHARED_OR_SKIP(path, GetParam());
  const Reference ref = load_reference(path);
  ASSERT_TRUE(ref.error.empty()) << ref.error;
  Result<ReadResult> ours = read_mesh_file(path);
  ASSERT_TRUE(ours) << ours.error().code << ": " << ours.error().message;
  const Agreement a = compare(*ours, ref);
  if (!HasFailure()) record(GetParam(), a);
}

INSTANTIATE_TEST_SUITE_P(Data, SharedFile, ::testing::ValuesIn(shared_files()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string name = std::filesystem::path(info.param).stem().string();
                           if (info.param.find("/glTF-Binary/") != std::string::npos) name += "_glb";
                           if (info.param.find("/glTF-Embedded/") != std::string::npos) name += "_embedded";
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

TEST(SharedFiles, ConvertedFolderHasNoOthers) {
  const std::string dir = test::shared_data_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/data is absent (set PDEMESH_SHARED_DATA): skipping";
  const std::vector<std::string> listed = shared_files();
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(dir) / "converted")) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".glb" || name.find(".draco") != std::string::npos) continue;
    EXPECT_NE(std::find(listed.begin(), listed.end(), "converted/" + name), listed.end())
        << name << " is not cross-checked: add it to kConvertedModels";
  }
}

// ---- appearance: UVs and materials of the textured samples -------------------------------------

tinygltf::Model load_model(const std::string& path) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(no_images, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = std::filesystem::path(path).extension() == ".glb"
                      ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                      : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  EXPECT_TRUE(ok) << err;
  return model;
}

class AppearanceFile : public ::testing::TestWithParam<std::string> {};

TEST_P(AppearanceFile, UvsAndMaterialsAgree) {
  PDEMESH_SHARED_OR_SKIP(path, GetParam());
  const Reference ref = load_reference(path);
  ASSERT_TRUE(ref.error.empty()) << ref.error;
  Result<ReadResult> ours = read_mesh_file(path);
  ASSERT_TRUE(ours) << ours.error().code;
  const Appearance& a = ours->appearance;
  EXPECT_TRUE(a.warnings.empty());
  // TEXCOORD_0, vertex by vertex (both readers keep the merge order).
  ASSERT_EQ(a.attributes.uv0.empty(), !ref.has_uv0);
  if (ref.has_uv0) {
    ASSERT_EQ(a.attributes.uv0.size(), ref.uv0.size());
    double worst = 0;
    for (std::size_t i = 0; i < ref.uv0.size(); ++i) {
      worst = std::max(worst,
                       (Eigen::Vector2d(a.attributes.uv0[i].x, a.attributes.uv0[i].y) - ref.uv0[i]).norm());
    }
    EXPECT_EQ(worst, 0) << "float32 UVs read into doubles must be the same numbers";
  }
  // Per-face material: the file's index, or our appended default where the file has none.
  const tinygltf::Model model = load_model(path);
  ASSERT_EQ(a.face_material.size(), ref.face_material.size());
  for (std::size_t f = 0; f < ref.face_material.size(); ++f) {
    const int expected =
        ref.face_material[f] >= 0 ? ref.face_material[f] : static_cast<int>(model.materials.size());
    ASSERT_EQ(static_cast<int>(a.face_material[f]), expected) << "face " << f;
  }
  ASSERT_GE(a.materials.size(), model.materials.size());
  for (std::size_t m = 0; m < model.materials.size(); ++m) {
    const tinygltf::Material& theirs = model.materials[m];
    const Material& mine = a.materials[m];
    EXPECT_EQ(mine.name, theirs.name);
    for (std::size_t k = 0; k < 4; ++k) {
      EXPECT_EQ(mine.base_color_factor[k], theirs.pbrMetallicRoughness.baseColorFactor[k]) << m;
    }
    for (std::size_t k = 0; k < 3; ++k) EXPECT_EQ(mine.emissive_factor[k], theirs.emissiveFactor[k]) << m;
    EXPECT_EQ(mine.metallic_factor, theirs.pbrMetallicRoughness.metallicFactor) << m;
    EXPECT_EQ(mine.roughness_factor, theirs.pbrMetallicRoughness.roughnessFactor) << m;
    EXPECT_EQ(mine.double_sided, theirs.doubleSided) << m;
    const char* mode = mine.alpha_mode == AlphaMode::opaque ? "OPAQUE"
                       : mine.alpha_mode == AlphaMode::mask ? "MASK"
                                                            : "BLEND";
    EXPECT_EQ(mode, theirs.alphaMode) << m;
    EXPECT_EQ(mine.alpha_cutoff, theirs.alphaCutoff) << m;
    // These samples' images all decode: a texture in the file is a texture here, same UV set.
    const tinygltf::TextureInfo& base = theirs.pbrMetallicRoughness.baseColorTexture;
    EXPECT_EQ(mine.base_color_texture.valid(), base.index >= 0) << m;
    if (base.index >= 0) {
      EXPECT_EQ(mine.base_color_texture.texcoord, base.texCoord);
    }
    EXPECT_EQ(mine.normal_texture.valid(), theirs.normalTexture.index >= 0) << m;
    EXPECT_EQ(mine.emissive_texture.valid(), theirs.emissiveTexture.index >= 0) << m;
  }
  if (!HasFailure()) {
    std::cout << "[crosscheck] " << GetParam() << ": " << a.materials.size() << " materials, "
              << a.attributes.uv0.size() << " UVs agree\n";
  }
}

INSTANTIATE_TEST_SUITE_P(Samples, AppearanceFile,
                         ::testing::Values("gltf/Duck/glTF-Binary/Duck.glb", "gltf/Duck/glTF/Duck.gltf",
                                           "gltf/BoxTextured/glTF-Embedded/BoxTextured.gltf",
                                           "gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb",
                                           "converted/suzanne.glb"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string name = std::filesystem::path(info.param).stem().string();
                           if (info.param.find("/glTF-Binary/") != std::string::npos) name += "_glb";
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

// ---- a hand-built GLB with what the real files lack --------------------------------------------

using json = nlohmann::json;

struct GlbBuilder {
  std::vector<std::uint8_t> bin;
  json accessors = json::array(), views = json::array();

  template <class T>
  int view(const std::vector<T>& values, int stride = 0) {
    while (bin.size() % 4) bin.push_back(0);
    json v = {{"buffer", 0}, {"byteOffset", bin.size()}};
    const std::size_t element = stride ? static_cast<std::size_t>(stride) : sizeof(T);
    for (const T& x : values) {
      const auto* p = reinterpret_cast<const std::uint8_t*>(&x);
      bin.insert(bin.end(), p, p + sizeof(T));
      bin.insert(bin.end(), element - sizeof(T), 0xEE);  // padding inside an interleaved view
    }
    v["byteLength"] = values.size() * element;
    if (stride) v["byteStride"] = stride;
    views.push_back(v);
    return static_cast<int>(views.size()) - 1;
  }
  int accessor(int view_index, int component, std::size_t count, const char* type, bool normalized = false) {
    json a = {{"bufferView", view_index}, {"componentType", component}, {"count", count}, {"type", type}};
    if (normalized) a["normalized"] = true;
    accessors.push_back(a);
    return static_cast<int>(accessors.size()) - 1;
  }
  int positions(const std::vector<std::array<float, 3>>& p, int stride = 0) {
    return accessor(view(p, stride), TINYGLTF_COMPONENT_TYPE_FLOAT, p.size(), "VEC3");
  }
  template <class T>
  int indices(const std::vector<T>& i, int component) {
    return accessor(view(i), component, i.size(), "SCALAR");
  }

  std::vector<std::uint8_t> glb(json doc) const {
    doc["asset"] = {{"version", "2.0"}};
    doc["buffers"] = json::array({{{"byteLength", bin.size()}}});
    doc["bufferViews"] = views;
    doc["accessors"] = accessors;
    std::string text = doc.dump();
    while (text.size() % 4) text.push_back(' ');
    std::vector<std::uint8_t> data = bin;
    while (data.size() % 4) data.push_back(0);
    std::vector<std::uint8_t> out;
    auto u32 = [&](std::size_t v) {
      for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
    };
    u32(0x46546C67);  // "glTF"
    u32(2);
    u32(12 + 8 + text.size() + 8 + data.size());
    u32(text.size());
    u32(0x4E4F534A);  // "JSON"
    out.insert(out.end(), text.begin(), text.end());
    u32(data.size());
    u32(0x004E4942);  // "BIN\0"
    out.insert(out.end(), data.begin(), data.end());
    return out;
  }
};

std::vector<std::array<float, 3>> wavy_points(int n, float seed) {
  std::vector<std::array<float, 3>> p;
  for (int i = 0; i < n; ++i) {
    const float t = seed + 0.7f * static_cast<float>(i);
    p.push_back(
        {std::cos(t) * (1 + 0.1f * i), std::sin(1.3f * t), 0.25f * static_cast<float>(i % 3) - t * 0.05f});
  }
  return p;
}

// `edit` changes the JSON before it is written (e.g. drops the default scene).
std::vector<std::uint8_t> hand_built_glb(const std::function<void(json&)>& edit = {}) {
  GlbBuilder b;
  const int pos_a = b.positions(wavy_points(6, 0.1f));
  const int idx_u8 =
      b.indices(std::vector<std::uint8_t>{0, 1, 2, 2, 1, 3, 3, 4, 5}, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
  const int pos_strip = b.positions(wavy_points(7, 1.7f), 16);  // interleaved: 12 bytes + 4 padding
  const int idx_u16 =
      b.indices(std::vector<std::uint16_t>{6, 0, 5, 1, 4, 2, 3}, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
  const int pos_fan = b.positions(wavy_points(6, 3.1f));
  const int pos_soup = b.positions(wavy_points(6, 4.4f));
  const int pos_line = b.positions(wavy_points(4, 5.0f));
  // KHR_mesh_quantization: normalized int16 positions, 32-bit indices.
  std::vector<std::array<std::int16_t, 4>> quantized;  // VEC3 padded to 8 bytes, as the extension requires
  for (int i = 0; i < 5; ++i) {
    quantized.push_back({static_cast<std::int16_t>(-32768 + 9000 * i),
                         static_cast<std::int16_t>(32767 - 7000 * i),
                         static_cast<std::int16_t>(1234 * i - 4000), 0});
  }
  const int pos_q =
      b.accessor(b.view(quantized, 8), TINYGLTF_COMPONENT_TYPE_SHORT, quantized.size(), "VEC3", true);
  const int idx_u32 =
      b.indices(std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3, 0, 3, 4}, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);

  json doc;
  doc["extensionsUsed"] = {"KHR_mesh_quantization"};
  doc["extensionsRequired"] = {"KHR_mesh_quantization"};
  doc["meshes"] = json::array({
      {{"primitives", json::array({
                          {{"attributes", {{"POSITION", pos_a}}}, {"indices", idx_u8}},
                          {{"attributes", {{"POSITION", pos_strip}}},
                           {"indices", idx_u16},
                           {"mode", TINYGLTF_MODE_TRIANGLE_STRIP}},
                          {{"attributes", {{"POSITION", pos_fan}}}, {"mode", TINYGLTF_MODE_TRIANGLE_FAN}},
                          {{"attributes", {{"POSITION", pos_line}}}, {"mode", TINYGLTF_MODE_LINE_STRIP}},
                          {{"attributes", {{"POSITION", pos_soup}}}, {"mode", TINYGLTF_MODE_TRIANGLES}},
                      })}},
      {{"primitives", json::array({{{"attributes", {{"POSITION", pos_q}}}, {"indices", idx_u32}}})}},
  });
  // A rotation without round numbers, so the two readers' arithmetic is really compared.
  const Eigen::Quaterniond q = Eigen::Quaterniond(0.83, -0.21, 0.37, 0.11).normalized();
  doc["nodes"] = json::array({
      // 0: TRS parent of 1 and 2
      {{"translation", {1.5, -2.0, 0.25}},
       {"rotation", {q.x(), q.y(), q.z(), q.w()}},
       {"scale", {2.0, 0.5, 1.25}},
       {"children", {1, 2}}},
      // 1: a mirroring matrix (x -> -x, with shear and translation), column-major
      {{"matrix", {-1, 0, 0, 0, 0.2, 1, 0, 0, 0, 0.3, 1, 0, 4, 5, 6, 1}}, {"mesh", 0}},
      // 2: rotation only, quantized mesh
      {{"rotation", {0.5, 0.5, 0.5, 0.5}}, {"mesh", 1}},
      // 3: the same mesh again, untransformed
      {{"mesh", 0}},
      // 4: only in scene 0, which is not the default
      {{"mesh", 1}, {"translation", {100, 100, 100}}},
  });
  doc["scenes"] = json::array({{{"nodes", {4}}}, {{"nodes", {0, 3}}}});
  doc["scene"] = 1;
  if (edit) edit(doc);
  return b.glb(doc);
}

// Both readers on `glb`; the reference's primitive and triangle counts must be the expected ones.
void check_hand_built(const std::string& name, const std::vector<std::uint8_t>& glb, std::size_t primitives,
                      std::size_t triangles) {
  const Reference ref = load_reference(name, &glb);
  ASSERT_TRUE(ref.error.empty()) << ref.error;
  EXPECT_EQ(ref.primitives, primitives);
  EXPECT_EQ(ref.faces.size(), triangles);
  Result<ReadResult> ours = read_mesh(glb);
  ASSERT_TRUE(ours) << ours.error().code << ": " << ours.error().message;
  const Agreement a = compare(*ours, ref);
  if (!::testing::Test::HasFailure()) record(name, a);
}

// Per instance of mesh 0: u8 list 3 + strip 5 + fan 4 + soup 2 triangles in four primitives (the
// line strip is not merged); mesh 1: 3 triangles in one.
constexpr std::size_t kMesh0Triangles = 3 + 5 + 4 + 2, kMesh1Triangles = 3;

TEST(HandBuilt, EveryModeTransformAndIndexType) {
  // Scene 1: mesh 0 twice (once mirrored), mesh 1 once.
  check_hand_built("hand-built", hand_built_glb(), 2 * 4 + 1, 2 * kMesh0Triangles + kMesh1Triangles);
}

TEST(HandBuilt, NoDefaultSceneMeansSceneZero) {
  const std::vector<std::uint8_t> glb = hand_built_glb([](json& doc) { doc.erase("scene"); });
  check_hand_built("hand-built, no scene", glb, 1, kMesh1Triangles);
}

TEST(HandBuilt, NoScenesMeansEveryMeshOnce) {
  const std::vector<std::uint8_t> glb = hand_built_glb([](json& doc) {
    doc.erase("scene");
    doc.erase("scenes");
  });
  check_hand_built("hand-built, no scenes", glb, 4 + 1, kMesh0Triangles + kMesh1Triangles);
}

// ---- linkage ---------------------------------------------------------------------------------

// Address of a non-virtual member function (Itanium ABI: the pointer-to-member's first word).
template <class Pmf>
void* member_address(Pmf pmf) {
  void* p = nullptr;
  static_assert(sizeof(pmf) >= sizeof(p));
  std::memcpy(&p, &pmf, sizeof(p));
  return p;
}

std::string object_of(void* address) {
  Dl_info info{};
  if (dladdr(address, &info) == 0 || !info.dli_fname) return "?";
  return info.dli_fname;
}

std::string loaded_draco() {
  std::string found;
  dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void* out) {
        if (info->dlpi_name && std::strstr(info->dlpi_name, "libdraco")) {
          *static_cast<std::string*>(out) = info->dlpi_name;
        }
        return 0;
      },
      &found);
  return found;
}

TEST(Linkage, OurTinygltfRunsNotDracosCopy) {
  const std::string self = object_of(reinterpret_cast<void*>(&no_images));
  ASSERT_NE(self, "?");
  // Everything this file calls in tinygltf, entry points and helpers, resolves inside this executable.
  const std::vector<std::pair<const char*, void*>> called = {
      {"TinyGLTF::LoadBinaryFromFile", member_address(&tinygltf::TinyGLTF::LoadBinaryFromFile)},
      {"TinyGLTF::LoadBinaryFromMemory", member_address(&tinygltf::TinyGLTF::LoadBinaryFromMemory)},
      {"TinyGLTF::LoadASCIIFromFile", member_address(&tinygltf::TinyGLTF::LoadASCIIFromFile)},
      {"TinyGLTF::SetImageLoader", member_address(&tinygltf::TinyGLTF::SetImageLoader)},
      {"Accessor::ByteStride", member_address(&tinygltf::Accessor::ByteStride)},
      {"IsDataURI", reinterpret_cast<void*>(&tinygltf::IsDataURI)},
      {"DecodeDataURI", reinterpret_cast<void*>(&tinygltf::DecodeDataURI)},
      {"ReadWholeFile", reinterpret_cast<void*>(&tinygltf::ReadWholeFile)},
  };
  for (const auto& [name, address] : called) {
    const std::string object = object_of(address);
    EXPECT_EQ(object, self) << name;
    EXPECT_EQ(object.find("libdraco"), std::string::npos) << name;
  }
  // The test means something only while Draco is loaded and carries a copy of its own.
  const std::string draco = loaded_draco();
  if (draco.empty()) GTEST_SKIP() << "libdraco is not loaded (static Draco?): no second copy to tell apart";
  void* handle = dlopen(draco.c_str(), RTLD_LAZY | RTLD_NOLOAD);
  ASSERT_NE(handle, nullptr);
  void* theirs =
      dlsym(handle, "_ZN8tinygltf9IsDataURIERKNSt7__cxx1112basic_stringIcSt11char_traitsIcESaIcEEE");
  if (theirs) {
    EXPECT_NE(theirs, reinterpret_cast<void*>(&tinygltf::IsDataURI));
    EXPECT_EQ(object_of(theirs), draco);
  }
  // And the other way round: libdraco's own calls still find its copy, not this file's.
  void* global =
      dlsym(RTLD_DEFAULT, "_ZN8tinygltf9IsDataURIERKNSt7__cxx1112basic_stringIcSt11char_traitsIcESaIcEEE");
  if (theirs) {
    EXPECT_EQ(global, theirs) << "this executable exports its tinygltf:: symbols";
  }
  std::cout << "[crosscheck] tinygltf from " << self << "; " << draco
            << (theirs ? " carries its own tinygltf::IsDataURI" : " has no tinygltf::IsDataURI") << "\n";
  dlclose(handle);
}

}  // namespace
}  // namespace pdemesh
