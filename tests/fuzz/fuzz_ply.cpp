// libFuzzer target: PLY, ASCII and both binary byte orders, with or without vertex colours.
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::ply, data, size);
  return 0;
}
