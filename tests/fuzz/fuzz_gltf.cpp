// libFuzzer target: glTF JSON text with data: URIs (buffers and images), the whole scene graph and the
// materials.
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::gltf, data, size);
  return 0;
}
