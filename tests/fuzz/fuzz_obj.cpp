// libFuzzer target: Wavefront OBJ text (mtllib and map_Kd are refused without a resource folder, as on the
// server).
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::obj, data, size);
  return 0;
}
