// glTF 2.0 conformance (issue 17): one generated case per requirement of the specification that the
// reader enforces, each a valid triangle GLB (one the Khronos validator passes with no errors and
// no warnings) changed in one way, with the code the reader must give; valid variants that must
// still read; sparse accessors read value for value. Each case also names the Khronos validator's
// issue code for it, and where the two verdicts differ on purpose, why (`exception`).
//
// With PDEMESH_GLTF_CONFORMANCE_DIR set, GltfConformance.CorpusIsWritten writes every case and a
// manifest.json there: tests/js/gltf_conformance.test.mjs runs the validator and `pdemesh info` on
// them and checks that they agree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "core/mesh_io.h"

namespace pdemesh {
namespace {

using json = nlohmann::json;
using Bytes = std::vector<std::uint8_t>;

constexpr int kByte = 5120, kUnsignedByte = 5121, kShort = 5122, kUnsignedShort = 5123, kUnsignedInt = 5125,
              kFloat = 5126;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;
constexpr std::uint32_t kChunkJson = 0x4E4F534A, kChunkBin = 0x004E4942, kChunkOther = 0x41525458;  // "XTRA"

template <class T>
Bytes bytes_of(const std::vector<T>& values) {
  Bytes out(values.size() * sizeof(T));
  std::memcpy(out.data(), values.data(), out.size());
  return out;
}
Bytes floats(const std::vector<float>& v) { return bytes_of(v); }
Bytes u16s(const std::vector<std::uint16_t>& v) { return bytes_of(v); }
Bytes u8s(const std::vector<std::uint8_t>& v) { return v; }

void put32(Bytes& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}

struct Chunk {
  std::uint32_t type;
  Bytes data;  // written as is: the caller pads (or, on purpose, does not)
};

// A GLB of `chunks`; the header declares the real length plus `declared_extra`.
Bytes glb_of(const std::vector<Chunk>& chunks, std::int64_t declared_extra = 0) {
  Bytes body;
  for (const Chunk& c : chunks) {
    put32(body, static_cast<std::uint32_t>(c.data.size()));
    put32(body, c.type);
    body.insert(body.end(), c.data.begin(), c.data.end());
  }
  Bytes out;
  put32(out, 0x46546C67);
  put32(out, 2);
  put32(out, static_cast<std::uint32_t>(static_cast<std::int64_t>(12 + body.size()) + declared_extra));
  out.insert(out.end(), body.begin(), body.end());
  return out;
}

// The JSON chunk's bytes, padded with spaces to `modulo` 4 == `remainder` (0: the valid padding).
Bytes json_text(const json& doc, std::size_t remainder = 0) {
  std::string text = doc.dump();
  while (text.size() % 4 != remainder) text.push_back(' ');
  return Bytes(text.begin(), text.end());
}

// One accessor with its own bufferView: the bytes, the accessor's fields (bufferView is added) and
// fields for the bufferView beyond buffer, byteOffset and byteLength.
struct Part {
  Bytes data;
  json accessor;
  json view = json::object();
};

// A document with one mesh of one primitive, in node 0 of scene 0, and its binary buffer.
struct Gltf {
  json doc = json::parse(R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
                             "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {}}]}],
                             "accessors": [], "bufferViews": []})");
  Bytes bin;

  int view(const Bytes& data) {
    while (bin.size() % 4) bin.push_back(0);
    doc["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", data.size()}});
    bin.insert(bin.end(), data.begin(), data.end());
    return static_cast<int>(doc["bufferViews"].size()) - 1;
  }
  int add(const Part& p) {
    const int v = view(p.data);
    doc["bufferViews"][static_cast<std::size_t>(v)].update(p.view);
    json a = p.accessor;
    a["bufferView"] = v;
    doc["accessors"].push_back(a);
    return static_cast<int>(doc["accessors"].size()) - 1;
  }
  json& primitive() { return doc["meshes"][0]["primitives"][0]; }
  json& accessor(int i) { return doc["accessors"][static_cast<std::size_t>(i)]; }
  json& buffer_view(int i) { return doc["bufferViews"][static_cast<std::size_t>(i)]; }

  // The document with its buffer declared, and the BIN chunk's bytes (zero-padded).
  json finished() const {
    json d = doc;
    d["buffers"] = json::array({{{"byteLength", bin.size()}}});
    return d;
  }
  Bytes padded_bin() const {
    Bytes b = bin;
    while (b.size() % 4) b.push_back(0);
    return b;
  }
  Bytes glb() const { return glb_of({{kChunkJson, json_text(finished())}, {kChunkBin, padded_bin()}}); }
};

const std::vector<float> kTriangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};

Part positions(const std::vector<float>& xyz = kTriangle) {
  std::vector<float> lo(3, 1e30f), hi(3, -1e30f);
  for (std::size_t i = 0; i < xyz.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], xyz[i]);
    hi[i % 3] = std::max(hi[i % 3], xyz[i]);
  }
  return {floats(xyz),
          {{"componentType", kFloat}, {"count", xyz.size() / 3}, {"type", "VEC3"}, {"min", lo}, {"max", hi}},
          {{"target", kArrayBuffer}}};
}
Part indices(const std::vector<std::uint16_t>& i = {0, 1, 2}) {
  return {u16s(i),
          {{"componentType", kUnsignedShort}, {"count", i.size()}, {"type", "SCALAR"}},
          {{"target", kElementArrayBuffer}}};
}

// Accessor 0 (bufferView 0) is POSITION, accessor 1 (bufferView 1) the indices.
Gltf triangle(const Part& p = positions(), const Part& i = indices()) {
  Gltf g;
  g.primitive()["attributes"]["POSITION"] = g.add(p);
  g.primitive()["indices"] = g.add(i);
  return g;
}

// Quantized positions (KHR_mesh_quantization): unsigned shorts, padded to `stride` bytes when given.
Part ushort_positions(int stride) {
  std::vector<std::uint16_t> v;
  for (std::size_t k = 0; k < 3; ++k) {
    v.insert(v.end(), {static_cast<std::uint16_t>(k == 1), static_cast<std::uint16_t>(k == 2), 0});
    if (stride == 8) v.push_back(0);
  }
  Part p{u16s(v),
         {{"componentType", kUnsignedShort},
          {"count", 3},
          {"type", "VEC3"},
          {"min", {0, 0, 0}},
          {"max", {1, 1, 0}}},
         {{"target", kArrayBuffer}}};
  if (stride) p.view["byteStride"] = stride;
  return p;
}

struct Case {
  std::string name;  // file name without .glb
  Bytes bytes;
  std::string code;       // ours: empty = must read
  std::string validator;  // the validator's issue code for this rule (empty: it has none)
  std::string exception;  // why our verdict and the validator's differ on purpose (empty: they agree)
  std::string warning;    // a read case's one expected appearance warning code
};

std::vector<Case> conformance_cases() {
  std::vector<Case> c;
  auto edited = [](auto edit) {
    Gltf g = triangle();
    edit(g);
    return g.glb();
  };
  const Gltf base = triangle();
  c.push_back({"valid_triangle", base.glb(), "", "", "", ""});

  // ---- GLB container (glTF 2.0 4.4) ----
  const Chunk json_chunk{kChunkJson, json_text(base.finished())};
  const Chunk bin_chunk{kChunkBin, base.padded_bin()};
  const Chunk other_chunk{kChunkOther, Bytes(4, 0)};
  c.push_back({"glb_json_chunk_unaligned", glb_of({{kChunkJson, json_text(base.finished(), 2)}, bin_chunk}),
               "glb_chunk_unaligned", "GLB_CHUNK_LENGTH_UNALIGNED", "", ""});
  c.push_back({"glb_bin_chunk_third", glb_of({json_chunk, other_chunk, bin_chunk}), "glb_bin_chunk_misplaced",
               "GLB_UNEXPECTED_BIN_CHUNK", "", ""});
  c.push_back({"glb_two_bin_chunks", glb_of({json_chunk, bin_chunk, bin_chunk}), "glb_duplicate_chunk",
               "GLB_DUPLICATE_CHUNK", "", ""});
  c.push_back({"glb_two_json_chunks", glb_of({json_chunk, bin_chunk, json_chunk}), "glb_duplicate_chunk",
               "GLB_DUPLICATE_CHUNK", "", ""});
  c.push_back({"glb_first_chunk_bin", glb_of({bin_chunk, json_chunk}), "glb_no_json",
               "GLB_UNEXPECTED_FIRST_CHUNK", "", ""});
  c.push_back({"glb_declared_longer", glb_of({json_chunk, bin_chunk}, 8), "glb_truncated",
               "GLB_LENGTH_MISMATCH", "", ""});
  {
    Bytes b = glb_of({json_chunk, bin_chunk});
    b.insert(b.end(), 4, 0);
    c.push_back(
        {"glb_bytes_after_declared_end", b, "glb_length_mismatch", "GLB_EXTRA_DATA",
         "the validator only warns about bytes after the declared end; the declared length is the GLB's "
         "only framing, so a file that disagrees with it is refused",
         ""});
  }
  c.push_back({"glb_unknown_chunk_after_bin", glb_of({json_chunk, bin_chunk, other_chunk}), "",
               "GLB_UNKNOWN_CHUNK_TYPE", "", ""});

  // ---- asset (3.2) ----
  c.push_back({"version_three_parts", edited([](Gltf& g) { g.doc["asset"]["version"] = "2.0.1"; }),
               "gltf_version_syntax", "PATTERN_MISMATCH", "", ""});
  c.push_back(
      {"version_leading_zero", edited([](Gltf& g) { g.doc["asset"]["version"] = "2.00"; }),
       "gltf_version_syntax", "",
       "glTF 2.0 3.2 forbids leading zeros in a version component; the validator's pattern allows them", ""});
  c.push_back({"version_3", edited([](Gltf& g) { g.doc["asset"]["version"] = "3.0"; }), "gltf_bad_version",
               "UNKNOWN_ASSET_MAJOR_VERSION", "", ""});
  c.push_back({"min_version_above_version", edited([](Gltf& g) { g.doc["asset"]["minVersion"] = "2.1"; }),
               "gltf_min_version_above_version", "ASSET_MIN_VERSION_GREATER_THAN_VERSION", "", ""});
  c.push_back(
      {"min_version_2_1", edited([](Gltf& g) {
         g.doc["asset"]["version"] = "2.1";
         g.doc["asset"]["minVersion"] = "2.1";
       }),
       "gltf_min_version_unsupported", "UNKNOWN_ASSET_MINOR_VERSION",
       "the validator only warns about minor version 1; glTF 2.0 3.2 says a client must support minVersion "
       "to load the file, and this reader knows 2.0 only",
       ""});
  c.push_back({"version_2_1_min_version_2_0", edited([](Gltf& g) {
                 g.doc["asset"]["version"] = "2.1";
                 g.doc["asset"]["minVersion"] = "2.0";
               }),
               "", "UNKNOWN_ASSET_MINOR_VERSION", "", ""});

  // ---- accessors and bufferViews (3.6) ----
  {
    Part p = positions();
    p.data.insert(p.data.begin(), 2, 0);
    p.accessor["byteOffset"] = 2;
    c.push_back({"accessor_offset_not_component_multiple", triangle(p).glb(), "accessor_offset_misaligned",
                 "ACCESSOR_OFFSET_ALIGNMENT", "", ""});
  }
  {
    Gltf g;
    g.bin = {0, 0};  // bufferView 0 starts 2 bytes into the buffer
    g.primitive()["attributes"]["POSITION"] = g.add(positions());
    g.primitive()["indices"] = g.add(indices());
    g.buffer_view(0)["byteOffset"] = 2;
    c.push_back({"accessor_total_offset_not_component_multiple", g.glb(), "accessor_total_offset_misaligned",
                 "ACCESSOR_TOTAL_OFFSET_ALIGNMENT", "", ""});
  }
  // KHR_mesh_quantization "must be specified in extensionsRequired": only then are integers legal.
  auto quantized = [](const Part& p, bool used, bool required) {
    Gltf g = triangle(p);
    if (used) g.doc["extensionsUsed"] = {"KHR_mesh_quantization"};
    if (required) g.doc["extensionsRequired"] = {"KHR_mesh_quantization"};
    return g.glb();
  };
  c.push_back({"position_ushort_tightly_packed", quantized(ushort_positions(0), true, true),
               "attribute_misaligned", "MESH_PRIMITIVE_ACCESSOR_UNALIGNED", "", ""});
  c.push_back({"position_ushort_quantized", quantized(ushort_positions(8), true, true), "", "", "", ""});
  c.push_back({"position_ushort_without_quantization", quantized(ushort_positions(8), false, false),
               "attribute_bad_component_type", "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT", "", ""});
  c.push_back({"position_ushort_quantization_not_required", quantized(ushort_positions(8), true, false),
               "attribute_bad_component_type", "NON_REQUIRED_EXTENSION", "", ""});
  c.push_back(
      {"position_without_min_max", edited([](Gltf& g) {
         g.accessor(0).erase("min");
         g.accessor(0).erase("max");
       }),
       "", "MESH_PRIMITIVE_POSITION_ACCESSOR_WITHOUT_BOUNDS",
       "POSITION's min and max are not needed to read (the bounds are computed from the data), and files "
       "without them read before issue 17, including the project's own tests' GLBs",
       ""});
  c.push_back({"position_normalized_float", edited([](Gltf& g) { g.accessor(0)["normalized"] = true; }),
               "accessor_normalized_invalid", "ACCESSOR_NORMALIZED_INVALID", "", ""});
  c.push_back({"indices_normalized", edited([](Gltf& g) { g.accessor(1)["normalized"] = true; }),
               "accessor_bad_type", "MESH_PRIMITIVE_INDICES_ACCESSOR_INVALID_FORMAT", "", ""});
  c.push_back({"indices_signed_short", edited([](Gltf& g) { g.accessor(1)["componentType"] = kShort; }),
               "accessor_bad_type", "MESH_PRIMITIVE_INDICES_ACCESSOR_INVALID_FORMAT", "", ""});
  for (auto [name, stride, code, issue] :
       {std::tuple{"stride_not_multiple_of_4", 14, "buffer_view_bad_stride", "VALUE_MULTIPLE_OF"},
        std::tuple{"stride_below_4", 2, "buffer_view_bad_stride", "VALUE_NOT_IN_RANGE"},
        std::tuple{"stride_above_252", 256, "buffer_view_bad_stride", "VALUE_NOT_IN_RANGE"},
        std::tuple{"stride_longer_than_view", 40, "buffer_view_stride_too_long",
                   "BUFFER_VIEW_TOO_BIG_BYTE_STRIDE"},
        std::tuple{"stride_shorter_than_element", 8, "accessor_out_of_range", "ACCESSOR_SMALL_BYTESTRIDE"}}) {
    c.push_back({name, edited([stride = stride](Gltf& g) { g.buffer_view(0)["byteStride"] = stride; }), code,
                 issue, "", ""});
  }
  c.push_back({"indices_view_with_stride", edited([](Gltf& g) { g.buffer_view(1)["byteStride"] = 4; }),
               "buffer_view_stride_not_allowed", "MESH_PRIMITIVE_INDICES_ACCESSOR_WITH_BYTESTRIDE", "", ""});
  {
    // Two primitives, each with its own POSITION accessor, in one bufferView without byteStride.
    Gltf g = triangle(positions({0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 0, 1, 1}));
    g.accessor(0)["count"] = 3;
    g.accessor(0)["max"] = {1, 1, 0};
    json second = g.accessor(0);
    second["byteOffset"] = 36;
    second["min"] = {0, 0, 1};
    second["max"] = {1, 1, 1};
    g.doc["accessors"].push_back(second);
    g.doc["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 2}}}, {"indices", 1}});
    c.push_back({"two_position_accessors_share_view_without_stride", g.glb(),
                 "buffer_view_shared_without_stride", "MESH_PRIMITIVE_ACCESSOR_WITHOUT_BYTESTRIDE", "", ""});
    g.buffer_view(0)["byteStride"] = 12;
    c.push_back({"two_position_accessors_share_view_with_stride", g.glb(), "", "", "", ""});
  }
  {
    // The indices in the positions' bufferView, after the positions.
    Part p = positions();
    const Bytes idx = u16s({0, 1, 2});
    p.data.insert(p.data.end(), idx.begin(), idx.end());
    p.view = json::object();
    Gltf g = triangle(p);
    g.accessor(1)["bufferView"] = 0;
    g.accessor(1)["byteOffset"] = 36;
    c.push_back({"indices_and_positions_share_view", g.glb(), "buffer_view_mixed_use",
                 "BUFFER_VIEW_TARGET_OVERRIDE", "", ""});
  }
  c.push_back({"indices_view_targets_vertices",
               edited([](Gltf& g) { g.buffer_view(1)["target"] = kArrayBuffer; }), "buffer_view_mixed_use",
               "BUFFER_VIEW_TARGET_OVERRIDE", "", ""});
  {
    Part i{u8s({0, 1, 255}),
           {{"componentType", kUnsignedByte}, {"count", 3}, {"type", "SCALAR"}},
           {{"target", kElementArrayBuffer}}};
    c.push_back({"index_primitive_restart", triangle(positions(), i).glb(), "index_primitive_restart",
                 "ACCESSOR_INDEX_PRIMITIVE_RESTART", "", ""});
  }
  c.push_back({"index_past_positions", triangle(positions(), indices({0, 1, 7})).glb(), "index_out_of_range",
               "ACCESSOR_INDEX_OOB", "", ""});

  // ---- primitives (3.7.2) ----
  c.push_back(
      {"triangles_with_4_indices", triangle(positions(), indices({0, 1, 2, 0})).glb(),
       "primitive_count_mode_mismatch", "MESH_PRIMITIVE_INCOMPATIBLE_MODE",
       "the validator only warns; glTF 2.0 3.7.2.1 says the count MUST fit the mode, and a dangling index "
       "is a broken file, not a triangle",
       ""});
  c.push_back({"strip_with_2_indices",
               [&] {
                 Gltf g = triangle(positions(), indices({0, 1}));
                 g.primitive()["mode"] = 5;
                 return g.glb();
               }(),
               "primitive_count_mode_mismatch", "MESH_PRIMITIVE_INCOMPATIBLE_MODE",
               "the validator only warns; glTF 2.0 3.7.2.1 says a strip MUST have 3 or more", ""});
  c.push_back({"fan_with_3_indices", edited([](Gltf& g) { g.primitive()["mode"] = 6; }), "", "", "", ""});
  c.push_back({"indices_count_0", edited([](Gltf& g) { g.accessor(1)["count"] = 0; }),
               "primitive_count_mode_mismatch", "VALUE_NOT_IN_RANGE", "", ""});
  {
    // Appearance attributes keep issue 16's contract: the geometry reads, the attribute is dropped.
    Gltf g = triangle();
    g.primitive()["attributes"]["NORMAL"] =
        g.add({floats({0, 0, 1, 0, 0, 1}),
               {{"componentType", kFloat}, {"count", 2}, {"type", "VEC3"}},
               {{"target", kArrayBuffer}}});
    c.push_back(
        {"normal_count_differs", g.glb(), "", "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT",
         "a vertex attribute other than POSITION is read for the appearance only: it is dropped with a "
         "warning and the geometry reads (issue 16's contract)",
         "gltf_attribute_count"});
  }
  {
    Gltf g = triangle();
    g.primitive()["attributes"]["NORMAL"] =
        g.add({u8s({0, 0, 255, 0, 0, 0, 255, 0, 0, 0, 255, 0}),
               {{"componentType", kUnsignedByte}, {"normalized", true}, {"count", 3}, {"type", "VEC3"}},
               {{"target", kArrayBuffer}, {"byteStride", 4}}});
    c.push_back(
        {"normal_ubyte", g.glb(), "", "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT",
         "a NORMAL of a component type glTF does not allow is dropped with a warning; the geometry reads",
         "attribute_bad_component_type"});
  }
  {
    Gltf g = triangle();
    g.primitive()["attributes"]["COLOR_0"] =
        g.add({u8s({255, 0, 0, 0, 255, 0, 0, 0, 255}),
               {{"componentType", kUnsignedByte}, {"normalized", true}, {"count", 3}, {"type", "VEC3"}},
               {{"target", kArrayBuffer}}});
    c.push_back(
        {"color_ubyte_tightly_packed", g.glb(), "", "MESH_PRIMITIVE_ACCESSOR_UNALIGNED",
         "the 4-byte layout rules are applied to geometry only: an unaligned colour is read byte by byte "
         "(it is never uploaded to a GPU as is), as issue 16's tests require",
         ""});
  }

  // ---- nodes (3.5) ----
  auto node = [&](const json& fields) { return edited([&](Gltf& g) { g.doc["nodes"][0].update(fields); }); };
  c.push_back({"rotation_not_unit", node({{"rotation", {0, 0, 0, 0.9}}}), "node_rotation_not_unit",
               "ROTATION_NON_UNIT", "", ""});
  c.push_back({"rotation_component_above_1", node({{"rotation", {0, 0, 0, 1.005}}}), "node_rotation_not_unit",
               "VALUE_NOT_IN_RANGE", "", ""});
  c.push_back({"rotation_within_tolerance", node({{"rotation", {0.712, 0, 0, 0.712}}}), "", "", "", ""});
  c.push_back({"matrix_and_scale",
               node({{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 5, 0, 0, 1}}, {"scale", {2, 2, 2}}}),
               "node_matrix_and_trs", "NODE_MATRIX_TRS", "", ""});
  c.push_back({"matrix_projective", node({{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0.5, 0, 0, 0, 1}}}),
               "node_matrix_not_trs", "NODE_MATRIX_NON_TRS", "", ""});
  c.push_back({"matrix_zero_scale", node({{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1}}}),
               "node_matrix_not_trs", "NODE_MATRIX_NON_TRS", "", ""});
  c.push_back(
      {"matrix_shear", node({{"matrix", {1, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}}}), "",
       "NODE_MATRIX_NON_TRS",
       "a shear is applied as written: it maps a surface to a surface, and the tinygltf cross-check reads "
       "such a file on purpose (tests/gltf_crosscheck_test.cpp)",
       ""});
  c.push_back({"node_two_parents", edited([](Gltf& g) {
                 g.doc["nodes"] = json::parse(R"([{"children": [2]}, {"children": [2]}, {"mesh": 0}])");
                 g.doc["scenes"][0]["nodes"] = {0, 1};
               }),
               "gltf_node_not_a_forest", "NODE_PARENT_OVERRIDE", "", ""});
  c.push_back({"node_cycle", edited([](Gltf& g) {
                 g.doc["nodes"] = json::parse(R"([{"mesh": 0, "children": [1]}, {"children": [0]}])");
               }),
               "gltf_node_cycle", "NODE_LOOP", "", ""});
  c.push_back({"scene_lists_child", edited([](Gltf& g) {
                 g.doc["nodes"] = json::parse(R"([{"children": [1]}, {"mesh": 0}])");
                 g.doc["scenes"][0]["nodes"] = {0, 1};
               }),
               "gltf_scene_node_not_root", "SCENE_NON_ROOT_NODE", "", ""});
  c.push_back({"scene_lists_root_twice", edited([](Gltf& g) {
                 g.doc["scenes"][0]["nodes"] = {0, 0};
               }),
               "gltf_scene_node_repeated", "DUPLICATE_ELEMENTS", "", ""});

  // ---- no surface ----
  c.push_back(
      {"all_triangles_collinear", triangle(positions({0, 0, 0, 1, 0, 0, 2, 0, 0})).glb(), "no_triangles", "",
       "a remesher needs a surface: a scene of zero-area triangles is refused, which the validator has no "
       "rule for",
       ""});
  c.push_back(
      {"all_triangles_repeat_an_index", triangle(positions(), indices({0, 0, 1})).glb(), "no_triangles",
       "ACCESSOR_INDEX_TRIANGLE_DEGENERATE",
       "the validator only informs about degenerate triangles; a scene of nothing else is refused (no "
       "surface to remesh)",
       ""});

  // ---- sparse accessors (3.6.2.3) ----
  auto sparse = [](const Gltf& g0, std::vector<std::uint8_t> at, const std::vector<float>& values, int count,
                   bool base_view, int index_stride) {
    Gltf g = g0;
    if (index_stride) at.resize(at.size() * static_cast<std::size_t>(index_stride), 0);
    const int iv = g.view(u8s(at));
    if (index_stride) g.buffer_view(iv)["byteStride"] = index_stride;
    const int vv = g.view(floats(values));
    json& a = g.accessor(0);
    if (!base_view) a.erase("bufferView");
    a["sparse"] = {{"count", count},
                   {"indices", {{"bufferView", iv}, {"componentType", kUnsignedByte}}},
                   {"values", {{"bufferView", vv}}}};
    return g;
  };
  {
    Gltf g = sparse(triangle(), {2}, {0, 2, 0}, 1, true, 0);
    g.accessor(0)["max"] = {1, 2, 0};
    c.push_back({"sparse_position_override", g.glb(), "", "", "", ""});
  }
  {
    // No bufferView: the base is all zeros, and sparse gives every vertex.
    Gltf g;
    g.doc["accessors"].push_back(positions().accessor);
    g.primitive()["attributes"]["POSITION"] = 0;
    g.primitive()["indices"] = g.add(indices());
    c.push_back(
        {"sparse_position_without_base", sparse(g, {0, 1, 2}, kTriangle, 3, false, 0).glb(), "", "", "", ""});
  }
  {
    // TEXCOORD_0 all zeros but vertex 1's, which sparse sets.
    Gltf g = triangle();
    g.doc["accessors"].push_back({{"componentType", kFloat}, {"count", 3}, {"type", "VEC2"}});
    g.primitive()["attributes"]["TEXCOORD_0"] = 2;
    const int iv = g.view(u8s({1}));
    const int vv = g.view(floats({1, 0.5f}));
    g.accessor(2)["sparse"] = {{"count", 1},
                               {"indices", {{"bufferView", iv}, {"componentType", kUnsignedByte}}},
                               {"values", {{"bufferView", vv}}}};
    c.push_back({"sparse_texcoord", g.glb(), "", "", "", ""});
  }
  c.push_back({"sparse_indices_not_increasing",
               sparse(triangle(), {2, 1}, {0, 2, 0, 2, 0, 0}, 2, true, 0).glb(),
               "accessor_sparse_not_increasing", "ACCESSOR_SPARSE_INDICES_NON_INCREASING", "", ""});
  c.push_back({"sparse_index_past_count", sparse(triangle(), {0, 5}, {0, 2, 0, 2, 0, 0}, 2, true, 0).glb(),
               "accessor_sparse_index_out_of_range", "ACCESSOR_SPARSE_INDEX_OOB", "", ""});
  c.push_back({"sparse_count_above_count",
               sparse(triangle(), {0, 1, 2, 3}, std::vector<float>(12, 0), 4, true, 0).glb(),
               "accessor_sparse_count_out_of_range", "ACCESSOR_SPARSE_COUNT_OUT_OF_RANGE", "", ""});
  {
    Gltf g = sparse(triangle(), {2}, {0, 2, 0}, 1, true, 0);
    g.accessor(0)["sparse"]["values"].erase("bufferView");
    c.push_back({"sparse_values_without_view", g.glb(), "accessor_sparse_bad_structure", "UNDEFINED_PROPERTY",
                 "", ""});
  }
  c.push_back({"sparse_indices_view_with_stride", sparse(triangle(), {2}, {0, 2, 0}, 1, true, 4).glb(),
               "buffer_view_stride_not_allowed", "BUFFER_VIEW_INVALID_BYTE_STRIDE", "", ""});
  return c;
}

Result<ReadResult> read(const Bytes& b, const ReadOptions& options = {}) {
  return read_mesh(std::span<const std::uint8_t>(b.data(), b.size()), options);
}

const Case& find_case(const std::vector<Case>& cases, const std::string& name) {
  auto it = std::find_if(cases.begin(), cases.end(), [&](const Case& c) { return c.name == name; });
  if (it == cases.end()) throw std::runtime_error("no case " + name);
  return *it;
}

TEST(GltfConformance, EachCaseGivesItsCode) {
  const std::vector<Case> cases = conformance_cases();
  std::set<std::string> names;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    EXPECT_TRUE(names.insert(c.name).second) << "case names are file names: they must be unique";
    const Result<ReadResult> r = read(c.bytes);
    if (c.code.empty()) {
      ASSERT_TRUE(r) << r.error().code << ": " << r.error().message;
      const std::vector<std::string>& w = r->appearance.warnings;
      if (c.warning.empty()) {
        EXPECT_TRUE(w.empty()) << w.front();
      } else {
        ASSERT_EQ(w.size(), 1u);
        EXPECT_NE(w[0].find("[" + c.warning + "]"), std::string::npos) << w[0];
      }
      continue;
    }
    ASSERT_FALSE(r) << "accepted; expected " << c.code;
    EXPECT_EQ(r.error().code, c.code) << r.error().message;
    EXPECT_FALSE(r.error().message.empty());
    const bool unsupported = c.code == "gltf_bad_version" || c.code == "gltf_min_version_unsupported";
    EXPECT_EQ(r.error().kind, unsupported ? ErrorKind::unsupported : ErrorKind::invalid_input);
  }
}

// Geometry verdicts do not depend on whether the appearance is read.
TEST(GltfConformance, GeometryOnlyReadsGiveTheSameVerdicts) {
  ReadOptions geometry_only;
  geometry_only.appearance = false;
  for (const Case& c : conformance_cases()) {
    SCOPED_TRACE(c.name);
    const Result<ReadResult> r = read(c.bytes, geometry_only);
    EXPECT_EQ(r ? std::string() : r.error().code, c.code);
  }
}

// Every rule has its own code; the ones issue 17 added are all exercised.
TEST(GltfConformance, EveryNewRuleHasACase) {
  std::set<std::string> codes;
  for (const Case& c : conformance_cases()) codes.insert(c.code.empty() ? c.warning : c.code);
  for (const char* code : {"glb_chunk_unaligned",
                           "glb_bin_chunk_misplaced",
                           "glb_duplicate_chunk",
                           "glb_length_mismatch",
                           "gltf_version_syntax",
                           "gltf_min_version_above_version",
                           "gltf_min_version_unsupported",
                           "accessor_offset_misaligned",
                           "accessor_total_offset_misaligned",
                           "attribute_misaligned",
                           "attribute_bad_component_type",
                           "accessor_normalized_invalid",
                           "buffer_view_bad_stride",
                           "buffer_view_stride_too_long",
                           "buffer_view_stride_not_allowed",
                           "buffer_view_shared_without_stride",
                           "buffer_view_mixed_use",
                           "index_primitive_restart",
                           "primitive_count_mode_mismatch",
                           "node_rotation_not_unit",
                           "node_matrix_and_trs",
                           "node_matrix_not_trs",
                           "accessor_sparse_not_increasing",
                           "accessor_sparse_index_out_of_range",
                           "accessor_sparse_count_out_of_range",
                           "accessor_sparse_bad_structure"}) {
    EXPECT_TRUE(codes.count(code)) << code;
  }
}

TEST(GltfConformance, SparseAccessorsReplaceTheirBase) {
  const std::vector<Case> cases = conformance_cases();
  const Result<ReadResult> over = read(find_case(cases, "sparse_position_override").bytes);
  ASSERT_TRUE(over) << over.error().code;
  EXPECT_EQ(over->mesh.positions, (std::vector<Vec3>{{0, 0, 0}, {1, 0, 0}, {0, 2, 0}}));
  const Result<ReadResult> zeros = read(find_case(cases, "sparse_position_without_base").bytes);
  ASSERT_TRUE(zeros) << zeros.error().code;
  EXPECT_EQ(zeros->mesh.positions, (std::vector<Vec3>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}));
  EXPECT_EQ(zeros->mesh.faces, (std::vector<Triangle>{{0, 1, 2}}));
  const Result<ReadResult> uv = read(find_case(cases, "sparse_texcoord").bytes);
  ASSERT_TRUE(uv) << uv.error().code;
  EXPECT_EQ(uv->appearance.attributes.uv0, (std::vector<Vec2>{{0, 0}, {1, 0.5}, {0, 0}}));
  // Sparse indices: the triangle's third index replaced.
  Gltf g = triangle(positions({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  const int iv = g.view(u8s({2}));
  const int vv = g.view(u16s({3}));
  g.accessor(1)["sparse"] = {{"count", 1},
                             {"indices", {{"bufferView", iv}, {"componentType", kUnsignedByte}}},
                             {"values", {{"bufferView", vv}}}};
  const Result<ReadResult> idx = read(g.glb());
  ASSERT_TRUE(idx) << idx.error().code;
  EXPECT_EQ(idx->mesh.faces, (std::vector<Triangle>{{0, 1, 3}}));
}

// The decoded-size limit counts a sparse accessor's base like any other accessor's.
TEST(GltfConformance, SparseAccessorsCountAgainstTheLimits) {
  const std::vector<Case> cases = conformance_cases();
  const Case& c = find_case(cases, "sparse_position_without_base");
  ReadOptions tight;
  tight.limits.max_decoded_bytes = 3 * 3 * 8 - 1;  // the positions as doubles, less one byte
  const Result<ReadResult> r = read(c.bytes, tight);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "decoded_too_large");
  tight.limits.max_vertices = 2;
  tight.limits.max_decoded_bytes = 1 << 20;
  EXPECT_EQ(read(c.bytes, tight).error().code, "too_many_vertices");
}

// The instance budget (issue 17): triangles and vertices of all mesh instances, from the declared
// accessor counts, against the limits before anything is decoded.
TEST(GltfConformance, InstancesAreBudgetedBeforeDecoding) {
  // 3,000 nodes instancing one mesh of 10,000 triangles: 30 million, over the default 20 million.
  std::vector<std::uint16_t> corners;
  for (int k = 0; k < 10000; ++k) corners.insert(corners.end(), {0, 1, 2});
  Gltf g = triangle(positions(), indices(corners));
  json children = json::array();
  for (int k = 1; k <= 3000; ++k) {
    g.doc["nodes"].push_back({{"mesh", 0}});
    children.push_back(k);
  }
  g.doc["nodes"][0] = {{"children", children}};
  // Decoding even one instance in two would pass 100 MB: the budget must refuse first.
  ReadOptions small_decode;
  small_decode.limits.max_decoded_bytes = 100ull << 20;
  const Result<ReadResult> r = read(g.glb(), small_decode);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "too_many_faces");
  EXPECT_EQ(r.error().kind, ErrorKind::too_large);
  // Just at the limit, it reads.
  ReadOptions exact;
  exact.limits.max_faces = 30'000'000 / 1000;
  g.doc["nodes"].erase(g.doc["nodes"].begin() + 4, g.doc["nodes"].end());  // three instances
  g.doc["nodes"][0]["children"] = {1, 2, 3};
  const Result<ReadResult> three = read(g.glb(), exact);
  ASSERT_TRUE(three) << three.error().code;
  EXPECT_EQ(three->mesh.faces.size(), 30'000u);
  exact.limits.max_faces -= 1;
  EXPECT_EQ(read(g.glb(), exact).error().code, "too_many_faces");
  // Vertices the same way, and a file without scenes counts each mesh once.
  ReadOptions few;
  few.limits.max_vertices = 8;
  EXPECT_EQ(read(g.glb(), few).error().code, "too_many_vertices");
  g.doc.erase("scenes");
  g.doc.erase("scene");
  EXPECT_TRUE(read(g.glb(), few));
}

// For tests/js/gltf_conformance.test.mjs: every case as <name>.glb and manifest.json in
// $PDEMESH_GLTF_CONFORMANCE_DIR.
TEST(GltfConformance, CorpusIsWritten) {
  const char* dir = std::getenv("PDEMESH_GLTF_CONFORMANCE_DIR");
  if (!dir || !*dir) GTEST_SKIP() << "PDEMESH_GLTF_CONFORMANCE_DIR is not set: nothing to write";
  const std::filesystem::path folder(dir);
  std::filesystem::create_directories(folder);
  json manifest = json::array();
  for (const Case& c : conformance_cases()) {
    const std::string file = c.name + ".glb";
    std::ofstream(folder / file, std::ios::binary)
        .write(reinterpret_cast<const char*>(c.bytes.data()), static_cast<std::streamsize>(c.bytes.size()));
    manifest.push_back({{"name", c.name},
                        {"file", file},
                        {"code", c.code},
                        {"validator", c.validator},
                        {"exception", c.exception},
                        {"warning", c.warning}});
  }
  std::ofstream(folder / "manifest.json") << manifest.dump(2) << "\n";
  EXPECT_TRUE(std::filesystem::exists(folder / "manifest.json"));
}

}  // namespace
}  // namespace pdemesh
