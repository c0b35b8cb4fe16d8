// libFuzzer target: STL, ASCII or binary (the reader tells them apart by the size rule).
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::stl, data, size);
  return 0;
}
