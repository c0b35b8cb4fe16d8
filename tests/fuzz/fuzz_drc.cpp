// libFuzzer target: raw Draco (.drc) bytes: only draco::Decoder reads them; our checks of what it returns are
// fuzzed.
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pdemesh::fuzz::read_as(pdemesh::MeshFormat::drc, data, size);
  return 0;
}
