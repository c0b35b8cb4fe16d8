// Benchmark of the level metrics (prints figures; never run by the tests): bunny_hr (60k faces)
// as the reference against a ~240k-face candidate standing in for a level-5 output (bunny_hr
// split 1-to-4 at edge midpoints, vertices pushed off the surface by up to 0.05 % of the diagonal,
// so distances are non-zero as for a real level).
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include "core/metrics.h"
#include "tests/disk_patches.h"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

pdemesh::TriangleMesh split_and_perturb(const pdemesh::TriangleMesh& m, double amplitude) {
  using namespace pdemesh;
  TriangleMesh out;
  out.positions = m.positions;
  std::map<std::pair<VertexId, VertexId>, VertexId> mid;
  auto midpoint = [&](VertexId a, VertexId b) {
    const auto key = std::minmax(a, b);
    const auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    const auto id = static_cast<VertexId>(out.positions.size());
    out.positions.push_back((m.positions[a] + m.positions[b]) * 0.5);
    mid.emplace(key, id);
    return id;
  };
  for (const Triangle& f : m.faces) {
    const VertexId ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
    out.faces.push_back({f[0], ab, ca});
    out.faces.push_back({f[1], bc, ab});
    out.faces.push_back({f[2], ca, bc});
    out.faces.push_back({ab, bc, ca});
  }
  const auto normals = compute_vertex_normals(out);
  for (std::size_t v = 0; v < out.positions.size(); ++v) {
    const double s = std::sin(static_cast<double>(v) * 12.9898) * amplitude;
    out.positions[v] += normals[v] * s;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace pdemesh;
  const std::string path = argc > 1 ? argv[1]
                                    : std::string(PDEMESH_SHARED_DATA_DEFAULT) +
                                          "/original/stanford-bunny/bunny_hr.obj";
  if (!std::filesystem::exists(path)) {
    std::printf("bench_metrics: %s is absent, skipping\n", path.c_str());
    return 0;
  }
  auto mesh = test::load_clean_mesh(path);
  if (!mesh.ok()) {
    std::printf("bench_metrics: cannot load: %s\n", mesh.error().code.c_str());
    return 1;
  }
  auto t0 = Clock::now();
  const SurfaceDistance reference(*mesh);
  const double build_s = seconds_since(t0);
  const TriangleMesh level = split_and_perturb(*mesh, 5e-4 * reference.reference_diagonal());
  std::printf("reference %zu faces (tree built in %.4f s), candidate %zu faces / %zu vertices\n",
              mesh->faces.size(), build_s, level.faces.size(), level.positions.size());

  constexpr int kRepeats = 5;  // best of 5: the machine is shared
  const int variants = argc > 2 ? std::atoi(argv[2]) : 4;
  for (int variant = 0; variant < variants; ++variant) {
    MetricsOptions options;
    const char* name = "defaults (2 threads)";
    if (variant == 1) {
      options.threads = 1;
      name = "1 thread";
    } else if (variant == 2) {
      options.normals = false;
      name = "2 threads, no normals";
    } else if (variant == 3) {
      options.samples_per_side = 1000000;
      name = "2 threads, 1M samples per side";
    }
    double best = 1e300, best_cpu = 1e300;
    LevelMetrics last;
    for (int rep = 0; rep < kRepeats; ++rep) {
      const std::clock_t cpu0 = std::clock();
      auto r = reference.measure(level, options);
      best_cpu = std::min(best_cpu, static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC);
      if (!r.ok()) {
        std::printf("measure failed: %s\n", r.error().code.c_str());
        return 1;
      }
      best = std::min(best, r->seconds);
      last = *r;
    }
    std::printf("%-32s %.4f s wall, %.4f s cpu: Hausdorff %.5f %% RMS %.6f %% (samples %zu + %zu, vertices %zu + %zu), Q min %.4f mean "
                "%.4f, normals mean %.3f max %.2f deg\n",
                name, best, best_cpu, last.distance.hausdorff_percent, last.distance.rms_percent,
                last.distance.forward_samples, last.distance.backward_samples,
                last.distance.forward_vertices, last.distance.backward_vertices,
                last.quality.min_quality, last.quality.mean_quality, last.normals.mean_degrees,
                last.normals.max_degrees);
  }
  return 0;
}
