#include "tests/test_support.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <queue>
#include <utility>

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

std::string sample_model() {
  return (std::filesystem::path(PDEMESH_SOURCE_DIR) / "tests/data/torus.glb").string();
}
std::string source_dir() { return PDEMESH_SOURCE_DIR; }
std::string binary_dir() { return PDEMESH_BINARY_DIR; }

std::vector<double> edge_graph_distances(const TriangleMesh& m, VertexId source) {
  std::vector<std::vector<VertexId>> nb(m.positions.size());
  for (const Triangle& f : m.faces)
    for (int i = 0; i < 3; ++i) nb[f[i]].push_back(f[(i + 1) % 3]), nb[f[(i + 1) % 3]].push_back(f[i]);
  std::vector<double> d(m.positions.size(), std::numeric_limits<double>::infinity());
  using Item = std::pair<double, VertexId>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> q;
  d[source] = 0;
  q.push({0, source});
  while (!q.empty()) {
    auto [dv, v] = q.top();
    q.pop();
    if (dv > d[v]) continue;
    for (VertexId n : nb[v]) {
      const double dn = dv + distance(m.positions[v], m.positions[n]);
      if (dn < d[n]) d[n] = dn, q.push({dn, n});
    }
  }
  return d;
}

TriangleMesh icosphere(int levels) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  m.positions = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  m.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (Vec3& p : m.positions) p = normalized(p);
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<VertexId, VertexId>, VertexId> mid;
    auto midpoint = [&](VertexId a, VertexId b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const auto id = static_cast<VertexId>(m.positions.size());
      m.positions.push_back(normalized(m.positions[a] + m.positions[b]));
      mid.emplace(key, id);
      return id;
    };
    std::vector<Triangle> faces;
    faces.reserve(m.faces.size() * 4);
    for (const Triangle& f : m.faces) {
      const VertexId ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
      faces.push_back({f[0], ab, ca});
      faces.push_back({f[1], bc, ab});
      faces.push_back({f[2], ca, bc});
      faces.push_back({ab, bc, ca});
    }
    m.faces = std::move(faces);
  }
  return m;
}

}  // namespace pdemesh::test
