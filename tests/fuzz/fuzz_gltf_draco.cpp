// libFuzzer target: glTF's KHR_draco_mesh_compression path. The fuzz input is the Draco buffer;
// it is wrapped in a fixed GLB whose primitive names it with two common attribute-id layouts (ids
// in encoder order, and the glTF-Sample-Models one where NORMAL comes first), so the input is
// spent on the Draco bytes and on how the reader maps, checks and merges what the decoder returns
// (attribute ids that name an attribute of the wrong type or size included).
#include <cstring>
#include <string>
#include <vector>

#include "tests/fuzz/fuzz_support.h"

namespace {

void put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}

std::vector<std::uint8_t> wrap(const std::uint8_t* data, std::size_t size, const char* draco_attributes) {
  const std::string n = std::to_string(size);
  std::string doc =
      std::string(R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)") +
      R"("nodes":[{"mesh":0}],"meshes":[{"primitives":[{"attributes":{"POSITION":0},)" +
      R"("mode":4,"material":0,"extensions":{"KHR_draco_mesh_compression":{"bufferView":0,)" +
      R"("attributes":)" + draco_attributes + "}}}]}]," +
      R"("materials":[{"pbrMetallicRoughness":{"baseColorFactor":[1,1,1,1]}}],)" +
      R"("accessors":[{"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}],)" +
      R"("bufferViews":[{"buffer":0,"byteLength":)" + n + "}]," + R"("buffers":[{"byteLength":)" + n + "}]," +
      R"("extensionsUsed":["KHR_draco_mesh_compression"],"extensionsRequired":["KHR_draco_mesh_compression"]})";
  while (doc.size() % 4) doc.push_back(' ');
  const std::size_t bin = (size + 3) / 4 * 4;
  std::vector<std::uint8_t> out;
  out.reserve(28 + doc.size() + bin);
  put32(out, 0x46546C67);  // "glTF"
  put32(out, 2);
  put32(out, static_cast<std::uint32_t>(12 + 8 + doc.size() + 8 + bin));
  put32(out, static_cast<std::uint32_t>(doc.size()));
  put32(out, 0x4E4F534A);  // JSON
  out.insert(out.end(), doc.begin(), doc.end());
  put32(out, static_cast<std::uint32_t>(bin));
  put32(out, 0x004E4942);  // BIN
  out.insert(out.end(), data, data + size);
  out.resize(out.size() + (bin - size), 0);
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;  // a bufferView may not be empty
  for (const char* ids :
       {R"({"POSITION":0,"NORMAL":1,"TEXCOORD_0":2,"COLOR_0":3,"TANGENT":4,"TEXCOORD_1":5})",
        R"({"POSITION":1,"NORMAL":0,"TEXCOORD_0":2,"COLOR_0":3})"}) {
    const std::vector<std::uint8_t> glb = wrap(data, size, ids);
    pdemesh::fuzz::read_as(pdemesh::MeshFormat::glb, glb.data(), glb.size());
  }
  return 0;
}
