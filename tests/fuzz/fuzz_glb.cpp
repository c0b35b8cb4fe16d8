// libFuzzer target: GLB: the chunk container, its JSON and BIN chunks, and whatever the JSON points into.
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::glb, data, size);
  return 0;
}
