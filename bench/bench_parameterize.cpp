// Benchmark of the mean value parameterization and its inverse map (prints figures; never run by
// the tests). Disks of ~300 faces grown on bunny_hr stand in for the patches of a 200-face base
// mesh (bunny_hr has 60k faces: 200 patches of ~300 faces).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "core/parameterize.h"
#include "tests/disk_patches.h"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

}  // namespace

int main(int argc, char** argv) {
  using namespace pdemesh;
  const std::string path =
      argc > 1 ? argv[1] : std::string(PDEMESH_SHARED_DATA_DEFAULT) + "/original/stanford-bunny/bunny_hr.obj";
  if (!std::filesystem::exists(path)) {
    std::printf("bench_parameterize: %s is absent, skipping\n", path.c_str());
    return 0;
  }
  auto t0 = Clock::now();
  auto mesh = test::load_clean_mesh(path);
  if (!mesh.ok()) {
    std::printf("bench_parameterize: cannot load: %s\n", mesh.error().code.c_str());
    return 1;
  }
  const double load_s = seconds_since(t0);
  t0 = Clock::now();
  const auto disks = test::grow_disks(*mesh, 200, 300, 42);
  const double grow_s = seconds_since(t0);
  std::size_t faces = 0;
  for (const auto& d : disks) faces += d.faces.size();
  std::printf("mesh %s: %zu faces (load+clean %.3f s); %zu disks, %zu faces total (grown in %.3f s)\n",
              std::filesystem::path(path).filename().c_str(), mesh->faces.size(), load_s, disks.size(), faces,
              grow_s);

  // Each figure is the best of 5 runs: the machine is shared, the minimum is the least disturbed.
  constexpr int kRepeats = 5;
  std::vector<PatchParameterization> params(disks.size());
  auto run_one_thread = [&](const ParameterizeOptions& options, bool keep) {
    std::size_t inverted = 0, degenerate = 0, splits = 0, failed = 0, fell_back = 0;
    double best = 1e300;
    for (int rep = 0; rep < kRepeats; ++rep) {
      inverted = degenerate = splits = failed = fell_back = 0;
      const auto t = Clock::now();
      for (std::size_t i = 0; i < disks.size(); ++i) {
        auto r = parameterize_patch(disks[i], options);
        if (!r.ok()) {
          ++failed;
          continue;
        }
        inverted += r->inverted_triangles;
        degenerate += r->degenerate_triangles;
        splits += r->edges_split + r->faces_split;
        fell_back += r->iterative_fell_back ? 1 : 0;
        if (keep) params[i] = std::move(*r);
      }
      best = std::min(best, seconds_since(t));
    }
    std::printf(
        "  %.4f s (%.0f us/patch); failed %zu, inverted %zu, degenerate %zu, splits %zu, "
        "BiCGSTAB fell back %zu\n",
        best, 1e6 * best / static_cast<double>(disks.size()), failed, inverted, degenerate, splits,
        fell_back);
  };
  std::printf("parameterize, 1 thread, defaults (BiCGSTAB + ILUT):\n");
  run_one_thread(ParameterizeOptions{}, true);
  ParameterizeOptions direct;
  direct.iterative_min_unknowns = 0;
  std::printf("parameterize, 1 thread, SparseLU:\n");
  run_one_thread(direct, false);

  // Two threads, patches interleaved (the pipeline's pattern).
  double two_s = 1e300;
  for (int rep = 0; rep < kRepeats; ++rep) {
    t0 = Clock::now();
    std::vector<std::thread> pool;
    for (int w = 0; w < 2; ++w) {
      pool.emplace_back([&, w] {
        for (std::size_t i = static_cast<std::size_t>(w); i < disks.size(); i += 2) {
          auto r = parameterize_patch(disks[i]);
          (void)r;
        }
      });
    }
    for (auto& t : pool) t.join();
    two_s = std::min(two_s, seconds_since(t0));
  }
  std::printf("parameterize, 2 threads, defaults: %.4f s\n", two_s);

  // Inverse map: the level-5 grid of every patch (561 points each), as resample would query it.
  const int n = 32;
  std::size_t queries = 0, missed = 0;
  double checksum = 0;
  t0 = Clock::now();
  for (const auto& p : params) {
    if (p.faces.empty()) continue;
    for (int i = 0; i <= n; ++i) {
      for (int j = 0; i + j <= n; ++j) {
        const std::array<double, 3> b = {static_cast<double>(n - i - j) / n, static_cast<double>(i) / n,
                                         static_cast<double>(j) / n};
        const auto loc = p.locate(parameter_triangle::from_barycentric(b));
        ++queries;
        if (!loc.found()) ++missed;
        checksum += loc.position.x;
      }
    }
  }
  const double locate_s = seconds_since(t0);
  std::printf("locate: %zu queries in %.4f s (%.3f us each), not found %zu (checksum %.3f)\n", queries,
              locate_s, 1e6 * locate_s / static_cast<double>(queries), missed, checksum);
  return 0;
}
