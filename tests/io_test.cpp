// Mesh readers and the GLB writer: exact results on hand-built inputs of every format, SOURCES.md's
// counts on every model of ../shared/data, Draco vs plain agreement, write -> read round trips, and
// a corpus of malformed inputs generated here, each of which must give its own error code.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include "core/clean.h"
#include "core/mesh_io.h"
#include "core/normals.h"
#include "core/topology.h"
#include "test_support.h"

namespace pdemesh {
namespace {

using json = nlohmann::json;
using Bytes = std::vector<std::uint8_t>;

Bytes bytes_of(const std::string& s) { return Bytes(s.begin(), s.end()); }

void put32(Bytes& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
template <class T>
void put(Bytes& out, T v) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.insert(out.end(), b, b + sizeof(T));
}

Bytes make_glb(const json& doc, const Bytes& bin) {
  std::string text = doc.dump();
  while (text.size() % 4) text.push_back(' ');
  Bytes b = bin;
  while (b.size() % 4) b.push_back(0);
  Bytes out;
  put32(out, 0x46546C67);
  put32(out, 2);
  put32(out, static_cast<std::uint32_t>(12 + 8 + text.size() + (b.empty() ? 0 : 8 + b.size())));
  put32(out, static_cast<std::uint32_t>(text.size()));
  put32(out, 0x4E4F534A);
  out.insert(out.end(), text.begin(), text.end());
  if (!b.empty()) {
    put32(out, static_cast<std::uint32_t>(b.size()));
    put32(out, 0x004E4942);
    out.insert(out.end(), b.begin(), b.end());
  }
  return out;
}

// Splits a GLB we wrote ourselves into its JSON and BIN chunk.
void split_glb(const Bytes& glb, json& doc, Bytes& bin) {
  std::uint32_t json_len = 0, bin_len = 0;
  std::memcpy(&json_len, glb.data() + 12, 4);
  doc = json::parse(glb.begin() + 20, glb.begin() + 20 + json_len);
  std::memcpy(&bin_len, glb.data() + 20 + json_len, 4);
  bin.assign(glb.begin() + 28 + json_len, glb.begin() + 28 + json_len + bin_len);
}

std::string base64(const Bytes& data) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < data.size(); i += 3) {
    const std::uint32_t v = data[i] << 16 | data[i + 1] << 8 | data[i + 2];
    for (int k = 3; k >= 0; --k) out.push_back(abc[(v >> (6 * k)) & 63]);
  }
  if (i + 1 == data.size()) {
    const std::uint32_t v = data[i] << 16;
    out += {abc[v >> 18], abc[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == data.size()) {
    const std::uint32_t v = data[i] << 16 | data[i + 1] << 8;
    out += {abc[v >> 18], abc[(v >> 12) & 63], abc[(v >> 6) & 63], '='};
  }
  return out;
}

// One triangle (0,0,0) (1,0,0) (0,1,0): 36 bytes of float positions, then 3 uint16 indices.
Bytes triangle_bin(float x0 = 0) {
  Bytes bin;
  for (float v : {x0, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(bin, v);
  for (std::uint16_t i : {0, 1, 2}) put(bin, i);
  put(bin, std::uint16_t{0});
  return bin;
}

json triangle_doc() {
  return json::parse(R"({
    "asset": {"version": "2.0"},
    "scene": 0,
    "scenes": [{"nodes": [0]}],
    "nodes": [{"mesh": 0}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
    "accessors": [
      {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
      {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    "bufferViews": [
      {"buffer": 0, "byteOffset": 0, "byteLength": 36},
      {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
    "buffers": [{"byteLength": 44}]
  })");
}

Result<ReadResult> read(const Bytes& b, ReadOptions options = {}) {
  return read_mesh(std::span<const std::uint8_t>(b.data(), b.size()), options);
}

std::string code_of(const Result<ReadResult>& r) { return r ? std::string("ok") : r.error().code; }

// ---- hand-built inputs of each format ------------------------------------------------------------

TEST(ReadObj, QuadsNegativeIndicesAndCornerAttributes) {
  const auto r =
      read(bytes_of("# comment\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\n"
                    "f 1/1 2/1 3/1 4/1\nf -4 -2 -1\n"));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->format, MeshFormat::obj);
  ASSERT_EQ(r->mesh.positions.size(), 4u);
  ASSERT_EQ(r->mesh.faces.size(), 3u);  // quad fan: 2 triangles, plus 1
  EXPECT_EQ(r->mesh.faces[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(r->mesh.faces[1], (Triangle{0, 2, 3}));
  EXPECT_EQ(r->mesh.faces[2], (Triangle{0, 2, 3}));
  EXPECT_EQ(r->mesh.positions[2], (Vec3{1, 1, 0}));
}

TEST(ReadOff, HeaderCommentsAndPolygon) {
  const auto r = read(bytes_of("OFF\n# c\n4 1 0\n0 0 0\n2 0 0\n2 2 0\n0 2 0\n4 0 1 2 3\n"));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->format, MeshFormat::off);
  ASSERT_EQ(r->mesh.faces.size(), 2u);
  EXPECT_EQ(r->mesh.faces[1], (Triangle{0, 2, 3}));
  EXPECT_EQ(r->mesh.positions[1], (Vec3{2, 0, 0}));
}

Bytes ply_binary(bool big_endian) {
  std::string header =
      std::string("ply\nformat ") + (big_endian ? "binary_big_endian" : "binary_little_endian") +
      " 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  Bytes out = bytes_of(header);
  auto put_be = [&](auto v) {
    Bytes tmp;
    put(tmp, v);
    if (big_endian) std::reverse(tmp.begin(), tmp.end());
    out.insert(out.end(), tmp.begin(), tmp.end());
  };
  const float xyz[3][3] = {{0, 0, 0}, {1.5f, 0, 0}, {0, -2, 0.25f}};
  for (const auto& p : xyz) {
    for (float v : p) put_be(v);
    out.push_back(200);
  }
  out.push_back(3);
  for (std::int32_t i : {2, 1, 0}) put_be(i);
  return out;
}

TEST(ReadPly, AsciiAndBothBinaryByteOrdersAgree) {
  const auto ascii =
      read(bytes_of("ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\n"
                    "property float y\nproperty float z\nproperty uchar red\nelement face 1\n"
                    "property list uchar int vertex_indices\nend_header\n"
                    "0 0 0 200\n1.5 0 0 200\n0 -2 0.25 200\n3 2 1 0\n"));
  ASSERT_TRUE(ascii) << ascii.error().code;
  for (bool be : {false, true}) {
    const auto bin = read(ply_binary(be));
    ASSERT_TRUE(bin) << bin.error().code;
    EXPECT_EQ(bin->mesh.positions, ascii->mesh.positions);
    EXPECT_EQ(bin->mesh.faces, ascii->mesh.faces);
  }
  EXPECT_EQ(ascii->mesh.faces[0], (Triangle{2, 1, 0}));
  EXPECT_EQ(ascii->mesh.positions[2], (Vec3{0, -2, 0.25}));
}

// Line ends: LF, CRLF and CR alone read alike in every text format and header (issue 17: a Rhinoceros
// 6 binary PLY has CR-only header lines).
std::string with_line_ends(std::string text, const std::string& eol) {
  std::string out;
  for (char c : text) {
    if (c == '\n')
      out += eol;
    else
      out += c;
  }
  return out;
}

TEST(ReadText, CrLfAndCrAloneReadLikeLf) {
  const std::vector<std::string> texts = {
      "# a comment\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
      "OFF\n# comment\n3 1 0\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n",
      "ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1.5 0 0\n0 -2 0.25\n3 2 1 0\n",
      "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\n"
      "endfacet\nendsolid t\n"};
  for (const std::string& text : texts) {
    const auto lf = read(bytes_of(text));
    ASSERT_TRUE(lf) << lf.error().code << "\n" << text;
    for (const std::string eol : {"\r\n", "\r"}) {
      const auto other = read(bytes_of(with_line_ends(text, eol)));
      ASSERT_TRUE(other) << other.error().code << " with " << (eol.size() == 2 ? "CRLF" : "CR") << "\n"
                         << text;
      EXPECT_EQ(other->format, lf->format);
      EXPECT_EQ(other->mesh.positions, lf->mesh.positions);
      EXPECT_EQ(other->mesh.faces, lf->mesh.faces);
      EXPECT_EQ(other->appearance.attributes.uv0.size(), lf->appearance.attributes.uv0.size());
      EXPECT_EQ(other->appearance.attributes.color0.size(), lf->appearance.attributes.color0.size());
    }
  }
  // A binary PLY whose CR-only header is followed by a body starting with the byte 0x0A ('\n'):
  // exactly one CR ends the header.
  for (const std::string eol : {"\n", "\r\n", "\r"}) {
    Bytes b =
        bytes_of(with_line_ends("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                                "property float y\nproperty float z\nelement face 1\n"
                                "property list uchar int vertex_indices\nend_header\n",
                                eol));
    const std::uint32_t bits = 0x3F80000Au;  // little-endian bytes 0A 00 80 3F
    float first;
    std::memcpy(&first, &bits, 4);
    for (float v : {first, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(b, v);
    b.push_back(3);
    for (std::int32_t i : {0, 1, 2}) put(b, i);
    const auto r = read(b);
    ASSERT_TRUE(r) << r.error().code << " with " << eol.size() << "-byte line ends";
    ASSERT_EQ(r->mesh.positions.size(), 3u);
    EXPECT_EQ(r->mesh.positions[0][0], static_cast<double>(first));
    EXPECT_EQ(r->mesh.faces[0], (Triangle{0, 1, 2}));
  }
}

TEST(ReadStl, AsciiAndBinaryGiveTheSameSoup) {
  const auto ascii =
      read(bytes_of("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                    "vertex 0 1 0\nendloop\nendfacet\nendsolid t\n"));
  ASSERT_TRUE(ascii) << ascii.error().code;
  Bytes bin(80, ' ');
  put32(bin, 1);
  for (float v : {0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(bin, v);
  put(bin, std::uint16_t{0});
  const auto binary = read(bin);
  ASSERT_TRUE(binary) << binary.error().code;
  EXPECT_EQ(binary->format, MeshFormat::stl);
  EXPECT_EQ(binary->mesh.positions, ascii->mesh.positions);
  EXPECT_EQ(binary->mesh.faces, ascii->mesh.faces);
  EXPECT_EQ(ascii->mesh.positions.size(), 3u);
}

TEST(ReadGltf, GlbAndEmbeddedGltfGiveTheTriangle) {
  const auto glb = read(make_glb(triangle_doc(), triangle_bin()));
  ASSERT_TRUE(glb) << glb.error().code;
  EXPECT_EQ(glb->format, MeshFormat::glb);
  ASSERT_EQ(glb->mesh.faces.size(), 1u);
  EXPECT_EQ(glb->mesh.faces[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(glb->mesh.positions[1], (Vec3{1, 0, 0}));

  json doc = triangle_doc();
  doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(triangle_bin());
  const auto gltf = read(bytes_of(doc.dump()));
  ASSERT_TRUE(gltf) << gltf.error().code;
  EXPECT_EQ(gltf->format, MeshFormat::gltf);
  EXPECT_EQ(gltf->mesh.positions, glb->mesh.positions);
}

TEST(ReadGltf, NodeTransformsAndMirrorFlipWinding) {
  json doc = triangle_doc();
  // Root translates by (10, 0, 0); its child mirrors x. World x = 10 - x.
  doc["nodes"] = json::parse(R"([{"translation": [10, 0, 0], "children": [1]},
                                 {"scale": [-1, 1, 1], "mesh": 0}])");
  const auto r = read(make_glb(doc, triangle_bin()));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->mesh.positions[1], (Vec3{9, 0, 0}));
  EXPECT_EQ(r->mesh.faces[0], (Triangle{0, 2, 1}));
  const Vec3 n =
      triangle_normal_unnormalized(r->mesh.positions[0], r->mesh.positions[2], r->mesh.positions[1]);
  EXPECT_GT(n.z, 0) << "mirroring must keep the normal pointing the same way";
}

TEST(ReadGltf, StripAndFanAreTriangulated) {
  Bytes bin;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f, 1.f, 1.f, 0.f}) put(bin, v);
  json doc = triangle_doc();
  doc["accessors"] = json::parse(R"([{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"}])");
  doc["bufferViews"] = json::parse(R"([{"buffer": 0, "byteLength": 48}])");
  doc["buffers"][0]["byteLength"] = 48;
  doc["meshes"][0]["primitives"] = json::parse(R"([{"attributes": {"POSITION": 0}, "mode": 5},
                                                   {"attributes": {"POSITION": 0}, "mode": 6}])");
  const auto r = read(make_glb(doc, bin));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->primitives, 2u);
  ASSERT_EQ(r->mesh.faces.size(), 4u);
  EXPECT_EQ(r->mesh.faces[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(r->mesh.faces[1], (Triangle{2, 1, 3}));  // odd strip triangle keeps the winding
  EXPECT_EQ(r->mesh.faces[2], (Triangle{4, 5, 6}));
  EXPECT_EQ(r->mesh.faces[3], (Triangle{4, 6, 7}));
}

TEST(ReadGltf, ExternalBufferInsideFolderOnly) {
  const auto dir = std::filesystem::temp_directory_path() / ("pdemesh_io_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir / "sub");
  const Bytes bin = triangle_bin();
  std::ofstream(dir / "sub" / "tri.bin", std::ios::binary)
      .write(reinterpret_cast<const char*>(bin.data()), 44);
  json doc = triangle_doc();
  doc["buffers"][0]["uri"] = "sub/tri.bin";
  std::ofstream(dir / "ok.gltf") << doc.dump();
  doc["buffers"][0]["uri"] = "sub/%2e%2e/sub/tri.bin";
  std::ofstream(dir / "dotdot.gltf") << doc.dump();
  const auto ok = read_mesh_file((dir / "ok.gltf").string());
  EXPECT_TRUE(ok) << code_of(ok);
  EXPECT_EQ(code_of(read_mesh_file((dir / "dotdot.gltf").string())), "gltf_uri_outside_folder");
  // The same bytes without a folder (the server's case) may not touch the filesystem at all.
  doc["buffers"][0]["uri"] = "sub/tri.bin";
  EXPECT_EQ(code_of(read(bytes_of(doc.dump()))), "gltf_external_uri_denied");
  std::filesystem::remove_all(dir);
}

// ---- the malformed corpus --------------------------------------------------------------------------

struct BadInput {
  std::string name;
  Bytes bytes;
  std::string code;
  ReadOptions options = {};
};

std::vector<BadInput> malformed_corpus() {
  std::vector<BadInput> c;
  const Bytes good = make_glb(triangle_doc(), triangle_bin());
  auto glb_with = [&](auto edit) {
    json doc = triangle_doc();
    Bytes bin = triangle_bin();
    edit(doc, bin);
    return make_glb(doc, bin);
  };
  auto gltf_with = [&](auto edit) {
    json doc = triangle_doc();
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(triangle_bin());
    edit(doc);
    return bytes_of(doc.dump());
  };
  ReadOptions in_folder;
  in_folder.resource_dir = std::filesystem::temp_directory_path().string();
  ReadOptions as_glb;
  as_glb.format = MeshFormat::glb;

  c.push_back({"zero bytes", {}, "empty_input"});
  {
    std::mt19937 rng(12345);
    Bytes noise(4096);
    for (auto& b : noise) b = static_cast<std::uint8_t>((rng() & 0x7F) | 0x80);
    c.push_back({"random bytes", noise, "unknown_format"});
  }
  c.push_back({"gzip", Bytes{0x1f, 0x8b, 8, 0, 0, 0}, "gzip_unsupported"});
  c.push_back({"glb shorter than header", bytes_of("glTF\x02"), "glb_truncated"});
  {
    Bytes b = good;
    b[0] = 'X';
    c.push_back({"glb bad magic", b, "glb_bad_magic", as_glb});
  }
  {
    Bytes b = good;
    b[4] = 1;
    c.push_back({"glb version 1", b, "glb_bad_version"});
  }
  c.push_back(
      {"glb truncated in half", Bytes(good.begin(), good.begin() + good.size() / 2), "glb_truncated"});
  {
    Bytes b = good;
    b[12] = 0xFF;
    b[13] = 0xFF;  // JSON chunk longer than the file
    c.push_back({"glb chunk length too big", b, "glb_chunk_length"});
  }
  {
    Bytes b = good;
    b.resize(good.size() - 2);  // declared total still says full size
    const std::uint32_t total = static_cast<std::uint32_t>(b.size());
    std::memcpy(b.data() + 8, &total, 4);  // now the BIN chunk overruns the declared length
    c.push_back({"glb bin chunk cut", b, "glb_chunk_length"});
  }
  {
    Bytes b = good;
    b[16] = 'B';
    b[17] = 'I';
    b[18] = 'N';
    b[19] = 0;
    c.push_back({"glb first chunk not json", b, "glb_no_json"});
  }
  c.push_back({"json syntax", bytes_of("{\"asset\": {\"version\": \"2.0\"}, "), "gltf_json_invalid"});
  c.push_back({"json top-level array", bytes_of("{}") /*placeholder replaced below*/, "gltf_bad_structure"});
  c.push_back({"20000-deep json",
               bytes_of("{\"a\":" + std::string(20000, '[') + std::string(20000, ']') + "}"),
               "gltf_json_too_deep"});
  c.push_back(
      {"asset version 1.0", gltf_with([](json& d) { d["asset"]["version"] = "1.0"; }), "gltf_bad_version"});
  c.push_back({"accessor past bufferView",
               glb_with([](json& d, Bytes&) { d["accessors"][0]["count"] = 1000; }),
               "accessor_out_of_range"});
  c.push_back({"accessor byteOffset huge",
               glb_with([](json& d, Bytes&) { d["accessors"][0]["byteOffset"] = std::uint64_t{1} << 63; }),
               "accessor_out_of_range"});
  c.push_back({"accessor count overflows bytes",
               glb_with([](json& d, Bytes&) { d["accessors"][0]["count"] = std::uint64_t{1} << 62; }),
               "count_overflow"});
  c.push_back({"accessor count 4e9 on 36 bytes",
               glb_with([](json& d, Bytes&) { d["accessors"][0]["count"] = 4000000000u; }),
               "too_many_vertices"});
  c.push_back({"accessor count negative", glb_with([](json& d, Bytes&) { d["accessors"][0]["count"] = -3; }),
               "gltf_bad_structure"});
  c.push_back({"bufferView past buffer",
               glb_with([](json& d, Bytes&) { d["bufferViews"][0]["byteLength"] = 1000; }),
               "buffer_view_out_of_range"});
  c.push_back({"buffer longer than bin chunk",
               glb_with([](json& d, Bytes&) { d["buffers"][0]["byteLength"] = 4000; }),
               "buffer_out_of_range"});
  c.push_back({"index out of range", glb_with([](json&, Bytes& b) { b[40] = 7; }), "index_out_of_range"});
  c.push_back({"POSITION accessor missing", glb_with([](json& d, Bytes&) {
                 d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99;
               }),
               "gltf_bad_reference"});
  c.push_back({"node names missing mesh", glb_with([](json& d, Bytes&) { d["nodes"][0]["mesh"] = 5; }),
               "gltf_bad_reference"});
  c.push_back({"node cycle", glb_with([](json& d, Bytes&) { d["nodes"][0]["children"] = json::array({0}); }),
               "gltf_node_cycle"});
  c.push_back({"two-node cycle", glb_with([](json& d, Bytes&) {
                 d["nodes"][0]["children"] = json::array({1});
                 d["nodes"].push_back({{"children", json::array({0})}});
               }),
               "gltf_node_cycle"});
  // glTF 2.0 3.5.3: disjoint strict trees. A shared child is the instancing bomb's building block.
  c.push_back({"shared child", glb_with([](json& d, Bytes&) {
                 d["nodes"].push_back({{"children", json::array({2, 2})}});
                 d["nodes"].push_back({{"mesh", 0}});
                 d["scenes"][0]["nodes"] = json::array({0, 1});
               }),
               "gltf_node_not_a_forest"});
  // 2^40 mesh instances from 81 nodes: pairs (2k+1, 2k+2) that both list the next pair as children.
  c.push_back({"instancing bomb", glb_with([](json& d, Bytes&) {
                 d["nodes"][0]["children"] = json::array({1, 2});
                 for (int k = 0; k < 40; ++k) {
                   const json next = k + 1 < 40 ? json::array({2 * k + 3, 2 * k + 4}) : json::array();
                   d["nodes"].push_back({{"mesh", 0}, {"children", next}});
                   d["nodes"].push_back({{"mesh", 0}, {"children", next}});
                 }
               }),
               "gltf_node_not_a_forest"});
  c.push_back({"scene lists a child", glb_with([](json& d, Bytes&) {
                 d["nodes"][0]["children"] = json::array({1});
                 d["nodes"].push_back({{"mesh", 0}});
                 d["scenes"][0]["nodes"] = json::array({0, 1});
               }),
               "gltf_scene_node_not_root"});
  c.push_back({"scene lists a root twice", glb_with([](json& d, Bytes&) {
                 d["scenes"][0]["nodes"] = json::array({0, 0});
               }),
               "gltf_scene_node_repeated"});
  c.push_back({"POSITION is VEC2", glb_with([](json& d, Bytes&) { d["accessors"][0]["type"] = "VEC2"; }),
               "accessor_bad_type"});
  c.push_back({"float indices", glb_with([](json& d, Bytes&) { d["accessors"][1]["componentType"] = 5126; }),
               "accessor_bad_type"});
  c.push_back({"sparse accessor without indices and values", glb_with([](json& d, Bytes&) {
                 d["accessors"][0]["sparse"] = json::object({{"count", 1}});
               }),
               "accessor_sparse_bad_structure"});
  c.push_back({"points only", glb_with([](json& d, Bytes&) { d["meshes"][0]["primitives"][0]["mode"] = 0; }),
               "gltf_unsupported_mode"});
  c.push_back({"unknown required extension", glb_with([](json& d, Bytes&) {
                 d["extensionsRequired"] = json::array({"EXT_meshopt_compression"});
               }),
               "gltf_unsupported_extension"});
  c.push_back({"NaN coordinate", glb_with([](json&, Bytes& b) {
                 const float nan = std::numeric_limits<float>::quiet_NaN();
                 std::memcpy(b.data() + 4, &nan, 4);
               }),
               "non_finite_position"});
  c.push_back({"uri ../../etc/passwd, bytes only",
               gltf_with([](json& d) { d["buffers"][0]["uri"] = "../../etc/passwd"; }),
               "gltf_external_uri_denied"});
  c.push_back({"uri ../../etc/passwd, in folder",
               gltf_with([](json& d) { d["buffers"][0]["uri"] = "../../etc/passwd"; }),
               "gltf_uri_outside_folder", in_folder});
  c.push_back({"uri %2e%2e/%2e%2e/etc/passwd",
               gltf_with([](json& d) { d["buffers"][0]["uri"] = "%2e%2e/%2e%2e/etc/passwd"; }),
               "gltf_uri_outside_folder", in_folder});
  c.push_back({"uri file:///etc/passwd",
               gltf_with([](json& d) { d["buffers"][0]["uri"] = "file:///etc/passwd"; }),
               "gltf_external_uri_denied", in_folder});
  c.push_back({"uri absolute /etc/passwd", gltf_with([](json& d) { d["buffers"][0]["uri"] = "/etc/passwd"; }),
               "gltf_uri_outside_folder", in_folder});
  c.push_back({"uri http", gltf_with([](json& d) { d["buffers"][0]["uri"] = "http://example.com/a.bin"; }),
               "gltf_external_uri_denied"});
  c.push_back({"data uri not base64", gltf_with([](json& d) {
                 d["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@@";
               }),
               "gltf_bad_data_uri"});
  c.push_back({"OBJ NaN", bytes_of("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "non_finite_position"});
  // fuzz_pipeline: finite as a double, but beyond what float32 outputs and Draco's bounding box hold.
  c.push_back({"OBJ coordinate past 1e38", bytes_of("v 11e38 0 0\nv -1 0 0\nv 0 1 0\nf 1 2 3\n"),
               "position_out_of_range"});
  c.push_back(
      {"OBJ index past vertices", bytes_of("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "index_out_of_range"});
  c.push_back({"OBJ two-corner face", bytes_of("v 0 0 0\nv 1 0 0\nf 1 2\n"), "obj_parse_error"});
  c.push_back({"OBJ without faces", bytes_of("v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "no_triangles"});
  c.push_back({"PLY no end_header", bytes_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"),
               "ply_bad_header"});
  {
    Bytes b = ply_binary(false);
    b.resize(b.size() - 5);
    c.push_back({"PLY binary truncated", b, "ply_truncated"});
  }
  c.push_back({"PLY count larger than body",
               bytes_of("ply\nformat binary_little_endian 1.0\nelement vertex 5000000\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n\x01\x02"),
               "ply_truncated"});
  c.push_back({"OFF counts larger than body", bytes_of("OFF\n100000 100000 0\n0 0 0\n"), "off_truncated"});
  c.push_back({"STL ascii vertex missing numbers",
               bytes_of("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n"), "stl_parse_error"});
  c.push_back({"raw Draco garbage", bytes_of("DRACO\x02\x02\x01\x01garbage-garbage"), "draco_decode_failed"});
  {
    ReadOptions tiny;
    tiny.limits.max_input_bytes = 16;
    c.push_back({"input over byte limit", good, "input_too_large", tiny});
  }
  {
    ReadOptions few;
    few.limits.max_faces = 1;
    c.push_back({"faces over limit", bytes_of("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n"),
                 "too_many_faces", few});
  }
  // Draco extension cases start from a valid Draco GLB written by write_glb.
  {
    TriangleMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    m.faces = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
    WriteOptions w;
    w.compression = Compression::draco;
    const auto glb = write_glb(std::span<const TriangleMesh>(&m, 1), w);
    json doc;
    Bytes bin;
    split_glb(*glb, doc, bin);
    auto draco_with = [&](auto edit) {
      json d = doc;
      Bytes b = bin;
      edit(d["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"], b);
      return make_glb(d, b);
    };
    c.push_back({"draco bufferView missing", draco_with([](json& e, Bytes&) { e["bufferView"] = 42; }),
                 "draco_bad_buffer_view"});
    c.push_back({"draco bufferView not a number",
                 draco_with([](json& e, Bytes&) { e["bufferView"] = "zero"; }), "draco_bad_buffer_view"});
    c.push_back({"draco without attributes", draco_with([](json& e, Bytes&) { e.erase("attributes"); }),
                 "draco_bad_extension"});
    c.push_back({"draco bytes garbled", draco_with([](json&, Bytes& b) {
                   for (std::size_t i = 8; i < b.size(); ++i) b[i] = static_cast<std::uint8_t>(i * 37);
                 }),
                 "draco_decode_failed"});
    c.push_back({"draco POSITION id not in data",
                 draco_with([](json& e, Bytes&) { e["attributes"]["POSITION"] = 77; }),
                 "draco_missing_position"});
  }
  // The placeholder above: a top-level JSON value that is valid but not a glTF object.
  for (BadInput& b : c) {
    if (b.name == "json top-level array") {
      b.bytes = bytes_of("{\"asset\": 3}");
    }
  }
  return c;
}

TEST(MalformedInput, EachGivesItsOwnCodeAndNoPathEcho) {
  const std::vector<BadInput> corpus = malformed_corpus();
  ASSERT_GE(corpus.size(), 30u);
  for (const BadInput& b : corpus) {
    SCOPED_TRACE(b.name);
    const auto r = read(b.bytes, b.options);
    ASSERT_FALSE(r) << "accepted malformed input";
    EXPECT_EQ(r.error().code, b.code) << r.error().message;
    EXPECT_FALSE(r.error().message.empty());
    EXPECT_EQ(r.error().message.find("passwd"), std::string::npos) << "messages must not echo URIs or paths";
    EXPECT_EQ(r.error().message.find("/tmp"), std::string::npos);
  }
}

TEST(MalformedInput, TruncationsOfAValidGlbNeverCrash) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  for (Compression c : {Compression::none, Compression::draco}) {
    WriteOptions w;
    w.compression = c;
    const auto glb = write_glb(std::span<const TriangleMesh>(&m, 1), w);
    ASSERT_TRUE(glb);
    for (std::size_t n = 0; n < glb->size(); n += 3) {
      const Bytes cut(glb->begin(), glb->begin() + static_cast<std::ptrdiff_t>(n));
      EXPECT_FALSE(read(cut)) << "a GLB cut at " << n << " bytes was accepted";
    }
  }
}

// fuzz_drc / fuzz_gltf_draco: Draco sized its corner table by the face count in the header before
// reading any data, so 40 bytes (a version 1.1 Edgebreaker header claiming 1.18 billion faces and
// vertices) made it allocate 4.7 GB. The claims are checked before Draco runs: against the limits,
// and against what the bytes can hold (64 faces or points per byte; real files carry <= 0.8).
TEST(ReadDrc, HeaderClaimsAreCheckedBeforeDecoding) {
  auto header = [](int major, int minor, int method) {
    Bytes b = bytes_of("DRACO");
    for (int v : {major, minor, 1, method, 0, 0}) b.push_back(static_cast<std::uint8_t>(v));
    return b;
  };
  Bytes found = header(1, 1, 1);  // the fuzzer's input, cut after the symbol counts
  found.push_back(0);             // standard traversal
  put32(found, 0);                // new vertices (before 2.2)
  put32(found, 0x46460008);       // encoded vertices
  put32(found, 0x46464646);       // faces
  found.insert(found.end(), 18, 0x46);
  EXPECT_EQ(read(found).error().code, "too_many_vertices");

  auto varint = [](Bytes& b, std::uint32_t v) {
    for (; v >= 0x80; v >>= 7) b.push_back(static_cast<std::uint8_t>(v | 0x80));
    b.push_back(static_cast<std::uint8_t>(v));
  };
  Bytes dense = header(2, 2, 1);  // under the limits, but 10 million faces in 40 bytes
  dense.push_back(0);
  varint(dense, 5'000'000);
  varint(dense, 10'000'000);
  dense.insert(dense.end(), 24, 0);
  EXPECT_EQ(read(dense).error().code, "draco_decode_failed");
  ReadOptions small;
  small.limits.max_faces = 1000;
  EXPECT_EQ(read(dense, small).error().code, "too_many_faces");

  // Sequential connectivity, and a header with metadata (skipped the way Draco reads it).
  Bytes sequential = header(2, 2, 0);
  varint(sequential, 1'000);
  varint(sequential, 30'000'000);
  sequential.insert(sequential.end(), 24, 0);
  EXPECT_EQ(read(sequential).error().code, "too_many_vertices");
  Bytes with_metadata = header(2, 2, 1);
  with_metadata[10] = 0x80;  // flags: metadata
  // One attribute block (id 7, entry "id" = 42), then the geometry's block with one sub-metadata "sub".
  for (int v : {1, 7, 1, 2, 0x69, 0x64, 1, 42, 0, 0, 1, 3, 0x73, 0x75, 0x62, 0, 0})
    with_metadata.push_back(static_cast<std::uint8_t>(v));
  with_metadata.push_back(0);
  varint(with_metadata, 5'000'000);
  varint(with_metadata, 10'000'000);
  with_metadata.insert(with_metadata.end(), 24, 0);
  EXPECT_EQ(read(with_metadata, small).error().code, "too_many_faces");  // only this check says so
}

// fuzz_drc: Draco converts a DT_BOOL attribute by loading its bytes as C++ bool, undefined for a
// byte other than 0 or 1 (UBSan: "load of value 95"). This version 1.1 file (minimized) has such a
// normal attribute; it is not read now (a warning), whatever its bytes.
TEST(ReadDrc, BooleanAttributesAreNotConverted) {
  const std::string hex =
      "445241434f0101010100000000000000080000000c000000020b000000000000002a00000003000000000000005f4b15"
      "0100000000000000015506000000f3d4537e51505506000000f3d453006e50000000000000000003ff00000101010100"
      "000000090300000002010000000309028000000201000000010b030000090001010000000060800002acfe0000000080"
      "3f0e0101020300000055250108ad120600000000000000cceeb256064500000000ff3f0000010100ffff5f60000056de"
      "1155110c00000000000000580630000000a0840000000000000000000000000000000000000000000000000000ffffff"
      "2b2a3a3b2d2a182d3a2a2c3a2d2c3c3f402f413e302f20563f2f3000fe03ff030000ff011100";
  Bytes drc;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2)
    drc.push_back(static_cast<std::uint8_t>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  ASSERT_EQ(drc.size(), 278u);
  const auto r = read(drc);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(r->appearance.attributes.normals.empty());
  ASSERT_EQ(r->appearance.warnings.size(), 1u);
  EXPECT_EQ(r->appearance.warnings[0], "Draco NORMAL: attribute cannot be read [draco_bad_attribute]");
}

// fuzz_ply: an element with no properties takes no bytes, so its count was never checked against
// the body, and "element x 888888888888888" alone looped 8.9e14 times doing nothing.
TEST(ReadPly, ElementWithoutPropertiesIsSkippedWhateverItsCount) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement junk 888888888888888\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
      "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  const auto r = read(bytes_of(ply));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->mesh.faces.size(), 1u);
}

// ---- write -> read ---------------------------------------------------------------------------------

TriangleMesh grid_mesh(int n) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) m.positions.push_back({i * 0.1, j * 0.1, std::sin(i * 0.3) * 0.05});
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const VertexId a = static_cast<VertexId>(j * (n + 1) + i), b = a + 1,
                     c = a + static_cast<VertexId>(n + 1), d = c + 1;
      m.faces.push_back({a, b, d});
      m.faces.push_back({a, d, c});
    }
  }
  return m;
}

TEST(WriteGlb, PlainRoundTripIsExactInFloat) {
  TriangleMesh m = grid_mesh(6);
  m.normals = compute_vertex_normals(m);
  WriteOptions w;
  w.compression = Compression::none;
  const auto glb = write_glb(std::span<const TriangleMesh>(&m, 1), w);
  ASSERT_TRUE(glb);
  EXPECT_EQ(glb->size() % 4, 0u);
  const auto r = read(*glb);
  ASSERT_TRUE(r) << r.error().code;
  ASSERT_EQ(r->mesh.positions.size(), m.positions.size());
  EXPECT_EQ(r->mesh.faces, m.faces);
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(r->mesh.positions[i][k], static_cast<double>(static_cast<float>(m.positions[i][k])));
  }
}

TEST(WriteGlb, DracoPreserveOrderKeepsOrderWithinQuantization) {
  const TriangleMesh m = grid_mesh(8);
  WriteOptions w;
  w.compression = Compression::draco;
  w.preserve_order = true;
  w.position_quantization_bits = 16;
  const auto glb = write_glb(std::span<const TriangleMesh>(&m, 1), w);
  ASSERT_TRUE(glb);
  const auto r = read(*glb);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->mesh.faces, m.faces);
  ASSERT_EQ(r->mesh.positions.size(), m.positions.size());
  // 16 bits over the largest bbox side (0.8): one step is 0.8 / 65535; allow one step.
  constexpr double kStep = 0.8 / 65535;
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    EXPECT_LE(distance(r->mesh.positions[i], m.positions[i]), 2 * kStep) << i;
  }
}

TEST(WriteGlb, SeveralLevelsBecomeSeveralPrimitivesAndEdgebreakerKeepsTopology) {
  const TriangleMesh a = grid_mesh(2), b = grid_mesh(5);
  const std::vector<TriangleMesh> levels = {a, b};
  const auto glb = write_glb(levels);
  ASSERT_TRUE(glb);
  const auto r = read(*glb);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->primitives, 2u);
  EXPECT_EQ(r->mesh.faces.size(), a.faces.size() + b.faces.size());
  EXPECT_EQ(r->mesh.positions.size(), a.positions.size() + b.positions.size());
  json doc;
  Bytes bin;
  split_glb(*glb, doc, bin);
  EXPECT_EQ(doc["nodes"][1]["name"], "level_1");
  const MeshTopology t = analyze_topology(r->mesh);
  EXPECT_EQ(t.components, 2u);
  EXPECT_EQ(t.boundary_loops, 2u);
  EXPECT_EQ(t.genus, 0);
}

TEST(WriteGlb, RejectsBadOptionsAndMeshes) {
  TriangleMesh m = grid_mesh(2);
  WriteOptions w;
  w.position_quantization_bits = 40;
  EXPECT_EQ(write_glb(std::span<const TriangleMesh>(&m, 1), w).error().code, "invalid_option");
  m.faces.push_back({0, 1, 99});
  EXPECT_EQ(write_glb(std::span<const TriangleMesh>(&m, 1)).error().code, "index_out_of_range");
}

TEST(WriteGlb, SampleModelRoundTripsWithSameTopology) {
  const auto r = read_mesh_file(test::sample_model());
  ASSERT_TRUE(r) << r.error().code;
  const auto cleaned = clean_mesh(r->mesh);
  ASSERT_TRUE(cleaned);
  for (Compression c : {Compression::none, Compression::draco}) {
    WriteOptions w;
    w.compression = c;
    const auto glb = write_glb(std::span<const TriangleMesh>(&cleaned->mesh, 1), w);
    ASSERT_TRUE(glb);
    const auto back = read(*glb);
    ASSERT_TRUE(back);
    const auto again = clean_mesh(back->mesh);
    ASSERT_TRUE(again);
    EXPECT_EQ(again->topology.vertices, cleaned->topology.vertices);
    EXPECT_EQ(again->topology.faces, cleaned->topology.faces);
    EXPECT_EQ(again->topology.genus, cleaned->topology.genus);
    EXPECT_EQ(again->topology.boundary_loops, cleaned->topology.boundary_loops);
  }
}

// ---- every model of ../shared/data against SOURCES.md ---------------------------------------------

struct Expected {
  const char* path;
  std::size_t vertices;  // welded
  std::size_t faces;     // as indexed, without repeated-index triangles
  std::size_t components;
  std::size_t boundary_loops;
  int genus;  // -1: n/a (non-manifold)
  std::size_t non_manifold_edges;
  std::size_t non_manifold_vertices;
};

// The "welded" columns of ../shared/data/SOURCES.md (the .ply.gz originals are not read: gzip is
// out of scope; their GLB conversions are).
const Expected kSources[] = {
    {"original/3holes/3holes.off", 3596, 7200, 1, 0, 3, 0, 0},
    {"original/camelhead/camelhead.off", 11381, 22704, 1, 1, 0, 0, 0},
    {"original/cube/cube.obj", 8, 12, 1, 0, 0, 0, 0},
    {"original/fandisk/fandisk.obj", 6475, 12946, 1, 0, 0, 0, 0},
    {"original/rocker-arm/rocker-arm.obj", 10044, 20088, 1, 0, 1, 0, 0},
    {"original/stanford-bunny/bun_zipper.ply", 34834, 69451, 1, 5, 0, 0, 0},
    {"original/stanford-bunny/bunny.off", 3485, 6966, 1, 0, 0, 0, 0},
    {"original/stanford-bunny/bunny_hr.obj", 29834, 59664, 1, 0, 0, 0, 0},
    {"original/suzanne/suzanne.obj", 505, 968, 1, 4, -1, 1, 2},
    {"original/test-sphere/test_sphere.obj", 114, 224, 1, 0, 0, 0, 0},
    {"original/torus/torus.obj", 2304, 4608, 1, 0, 1, 0, 0},
    {"dirty/beetle.obj", 1148, 2053, 2, 23, -1, 47, 0},
    {"dirty/deg_faces.obj", 5, 3, 1, 1, 0, 0, 0},
    {"dirty/extra_vertex.obj", 9, 3, 3, 3, 0, 0, 0},
    {"dirty/multiple_isolated_triangles.obj", 15, 5, 5, 5, 0, 0, 0},
    {"dirty/multiple_tetrahedrons.obj", 20, 20, 5, 0, 0, 0, 0},
    {"dirty/non_manifold_wrap.obj", 10, 12, 1, 2, -1, 1, 0},
    {"dirty/teapot.obj", 3241, 6320, 3, 6, -1, 0, 1},
    {"dirty/test_nm.obj", 97, 170, 1, 3, -1, 0, 2},
    {"dirty/truck.obj", 2956, 4770, 50, 144, -1, 54, 55},
    {"drc/bunny_gltf.drc", 34834, 69451, 1, 5, 0, 0, 0},
    {"drc/car.drc", 920, 1744, 9, 10, -1, 0, 2},
    {"drc/cube_att.drc", 8, 12, 1, 0, 0, 0, 0},
    {"drc/test_nm.obj.edgebreaker.cl10.2.2.drc", 97, 170, 1, 3, -1, 0, 2},
    {"drc/test_nm.obj.sequential.cl3.2.2.drc", 97, 170, 1, 3, -1, 0, 2},
    {"gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb", 60041, 110342, 86, 948, -1, 0, 678},
    {"gltf/2CylinderEngine/glTF-Draco/2CylinderEngine.gltf", 57384, 110336, 132, 704, -1, 0, 80},
    {"gltf/Box/glTF-Binary/Box.glb", 8, 12, 1, 0, 0, 0, 0},
    {"gltf/Box/glTF-Draco-Binary/Box_Draco.glb", 8, 12, 1, 0, 0, 0, 0},
    {"gltf/Box/glTF/Box.gltf", 8, 12, 1, 0, 0, 0, 0},
    {"gltf/BoxTextured/glTF-Embedded/BoxTextured.gltf", 8, 12, 1, 0, 0, 0, 0},
    {"gltf/Duck/glTF-Binary/Duck.glb", 2108, 4212, 1, 0, 0, 0, 0},
    {"gltf/Duck/glTF/Duck.gltf", 2108, 4212, 1, 0, 0, 0, 0},
    {"converted/3holes.glb", 3596, 7200, 1, 0, 3, 0, 0},
    {"converted/3holes.draco.glb", 3596, 7200, 1, 0, 3, 0, 0},
    {"converted/beetle.glb", 1148, 2053, 2, 23, -1, 47, 0},
    {"converted/beetle.draco.glb", 1148, 2053, 2, 23, -1, 47, 0},
    {"converted/bun_zipper.glb", 34834, 69451, 1, 5, 0, 0, 0},
    {"converted/bun_zipper.draco.glb", 34834, 69451, 1, 5, 0, 0, 0},
    {"converted/bunny.glb", 3485, 6966, 1, 0, 0, 0, 0},
    {"converted/bunny.draco.glb", 3485, 6966, 1, 0, 0, 0, 0},
    {"converted/bunny_hr.glb", 29834, 59664, 1, 0, 0, 0, 0},
    {"converted/bunny_hr.draco.glb", 29834, 59664, 1, 0, 0, 0, 0},
    {"converted/camelhead.glb", 11381, 22704, 1, 1, 0, 0, 0},
    {"converted/camelhead.draco.glb", 11381, 22704, 1, 1, 0, 0, 0},
    {"converted/cube.glb", 8, 12, 1, 0, 0, 0, 0},
    {"converted/cube.draco.glb", 8, 12, 1, 0, 0, 0, 0},
    {"converted/dragon_vrip.glb", 435545, 871414, 1, 0, 55, 0, 0},
    {"converted/dragon_vrip.draco.glb", 426083, 871306, 1, 0, -1, 51, 1},
    {"converted/dragon_vrip_res2.glb", 100207, 202520, 7, 0, -1, 2534, 16},
    {"converted/dragon_vrip_res2.draco.glb", 100207, 202520, 7, 0, -1, 2534, 16},
    {"converted/fandisk.glb", 6475, 12946, 1, 0, 0, 0, 0},
    {"converted/fandisk.draco.glb", 6475, 12946, 1, 0, 0, 0, 0},
    {"converted/non_manifold_wrap.glb", 10, 12, 1, 2, -1, 1, 0},
    {"converted/non_manifold_wrap.draco.glb", 10, 12, 1, 2, -1, 1, 0},
    {"converted/rocker-arm.glb", 10044, 20088, 1, 0, 1, 0, 0},
    {"converted/rocker-arm.draco.glb", 10044, 20088, 1, 0, 1, 0, 0},
    {"converted/suzanne.glb", 505, 968, 1, 4, -1, 0, 2},
    {"converted/suzanne.draco.glb", 505, 968, 1, 4, -1, 0, 2},
    {"converted/teapot.glb", 3241, 6320, 3, 6, -1, 0, 1},
    {"converted/teapot.draco.glb", 3241, 6320, 3, 6, -1, 0, 1},
    {"converted/test_nm.glb", 97, 170, 1, 3, -1, 0, 2},
    {"converted/test_nm.draco.glb", 97, 170, 1, 3, -1, 0, 2},
    {"converted/test_sphere.glb", 114, 224, 1, 0, 0, 0, 0},
    {"converted/test_sphere.draco.glb", 114, 224, 1, 0, 0, 0, 0},
    {"converted/torus.glb", 2304, 4608, 1, 0, 1, 0, 0},
    {"converted/torus.draco.glb", 2304, 4608, 1, 0, 1, 0, 0},
    {"converted/truck.glb", 2956, 4770, 50, 144, -1, 54, 55},
    {"converted/truck.draco.glb", 2924, 4770, 50, 146, -1, 56, 49},
};

class SharedModel : public ::testing::TestWithParam<Expected> {};

TEST_P(SharedModel, CountsAgreeWithSourcesAndCleanedMeshIsManifold) {
  const Expected& e = GetParam();
  PDEMESH_SHARED_OR_SKIP(path, e.path);
  const auto r = read_mesh_file(path);
  ASSERT_TRUE(r) << r.error().code << ": " << r.error().message;
  const auto c = clean_mesh(r->mesh);
  ASSERT_TRUE(c) << c.error().code << ": " << c.error().message;
  const MeshTopology& t = c->input_topology;
  EXPECT_EQ(t.vertices, e.vertices);
  EXPECT_EQ(c->report.raw_faces - c->report.raw_repeated_index_faces, e.faces);
  EXPECT_EQ(t.components, e.components);
  EXPECT_EQ(t.boundary_loops, e.boundary_loops);
  EXPECT_EQ(t.genus.value_or(-1), e.genus);
  EXPECT_EQ(t.non_manifold_edges, e.non_manifold_edges);
  EXPECT_EQ(t.non_manifold_vertices, e.non_manifold_vertices);
  // What later stages rely on.
  const MeshTopology& out = c->topology;
  EXPECT_EQ(out.non_manifold_edges, 0u);
  EXPECT_EQ(out.non_manifold_vertices, 0u);
  EXPECT_EQ(out.orientation_conflict_edges, 0u);
  EXPECT_TRUE(out.genus.has_value());
  EXPECT_EQ(out.vertices, c->mesh.positions.size()) << "no unreferenced vertex may remain";
  if (e.genus >= 0 && e.non_manifold_edges == 0 && e.non_manifold_vertices == 0) {
    EXPECT_EQ(out.genus, e.genus) << "cleaning a manifold mesh must keep its genus";
    EXPECT_EQ(out.boundary_loops, e.boundary_loops);
    EXPECT_EQ(out.components, e.components);
  }
}

INSTANTIATE_TEST_SUITE_P(Sources, SharedModel, ::testing::ValuesIn(kSources),
                         [](const ::testing::TestParamInfo<Expected>& info) {
                           std::string name = info.param.path;
                           for (char& ch : name) {
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           }
                           return name;
                         });

TEST(SharedModels, DracoAndPlainVariantsHaveTheSameTopology) {
  for (const char* name :
       {"torus", "3holes", "bunny", "camelhead", "fandisk", "rocker-arm", "test_sphere", "cube"}) {
    PDEMESH_SHARED_OR_SKIP(plain, std::string("converted/") + name + ".glb");
    PDEMESH_SHARED_OR_SKIP(draco, std::string("converted/") + name + ".draco.glb");
    SCOPED_TRACE(name);
    const auto a = read_mesh_file(plain), b = read_mesh_file(draco);
    ASSERT_TRUE(a && b);
    const auto ca = clean_mesh(a->mesh), cb = clean_mesh(b->mesh);
    ASSERT_TRUE(ca && cb);
    EXPECT_EQ(ca->topology.vertices, cb->topology.vertices);
    EXPECT_EQ(ca->topology.faces, cb->topology.faces);
    EXPECT_EQ(ca->topology.components, cb->topology.components);
    EXPECT_EQ(ca->topology.boundary_loops, cb->topology.boundary_loops);
    EXPECT_EQ(ca->topology.genus, cb->topology.genus);
    // Same shape: 14-bit quantization moves points by < 1e-3 of the diagonal.
    EXPECT_NEAR(ca->topology.bbox_diagonal, cb->topology.bbox_diagonal, 1e-3 * ca->topology.bbox_diagonal);
  }
  PDEMESH_SHARED_OR_SKIP(box, "gltf/Box/glTF-Binary/Box.glb");
  PDEMESH_SHARED_OR_SKIP(box_draco, "gltf/Box/glTF-Draco-Binary/Box_Draco.glb");
  const auto a = read_mesh_file(box), b = read_mesh_file(box_draco);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->mesh.faces.size(), b->mesh.faces.size());
  EXPECT_EQ(a->mesh.positions.size(), b->mesh.positions.size());
}

}  // namespace
}  // namespace pdemesh
