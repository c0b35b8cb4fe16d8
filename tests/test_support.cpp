#include "tests/test_support.h"

#include <cstdlib>
#include <filesystem>

namespace pdemesh::test {

std::string shared_data_dir() {
  const char* env = std::getenv("PDEMESH_SHARED_DATA");
  std::filesystem::path dir = env && *env ? env : PDEMESH_SHARED_DATA_DEFAULT;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return {};
  return dir.string();
}

std::string shared_data(const std::string& relative_path) {
  const std::string dir = shared_data_dir();
  if (dir.empty()) return {};
  std::filesystem::path p = std::filesystem::path(dir) / relative_path;
  std::error_code ec;
  return std::filesystem::exists(p, ec) ? p.string() : std::string();
}

std::string sample_model() { return (std::filesystem::path(PDEMESH_SOURCE_DIR) / "tests/data/torus.glb").string(); }
std::string source_dir() { return PDEMESH_SOURCE_DIR; }
std::string binary_dir() { return PDEMESH_BINARY_DIR; }

}  // namespace pdemesh::test
