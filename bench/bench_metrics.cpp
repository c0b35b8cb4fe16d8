// Benchmark of the level metrics (prints figures; never run by the tests) on REAL pipeline levels:
// the reference is cleaned like the pipeline does, the levels are either read from a folder of
// level_<k>.glb files (e.g. written by `pdemesh remesh ... --compression none`) or made here by
// run_pipeline (metrics off, no compression). Every level is measured with the pipeline's sampling
// (pipeline_level_metrics_options) and against a dense estimate (1M samples per side), printing
// CPU and wall seconds and how far the pipeline's figures are from the dense ones.
// Usage: bench_metrics [REFERENCE [LEVELS_DIR [FINEST_LEVEL [BASE_FACES]]]]
//        (defaults: bunny_hr, levels made here, 5, 200)

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "bench/bench_support.h"
#include "core/clean.h"
#include "core/mesh_io.h"
#include "core/metrics.h"
#include "core/pipeline.h"

namespace {

using namespace pdemesh::bench;

struct Timed {
  pdemesh::LevelMetrics m;
  double cpu = 0, wall = 0;
};

Timed measure(const pdemesh::SurfaceDistance& ref, const pdemesh::TriangleMesh& level,
              const pdemesh::MetricsOptions& options, int repeats) {
  Timed best;
  best.cpu = best.wall = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const double c0 = cpu_seconds();
    const auto t0 = Clock::now();
    auto m = ref.measure(level, options);
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    const double cpu = cpu_seconds() - c0;
    if (!m) {
      std::printf("measure failed: %s\n", m.error().code.c_str());
      std::exit(1);
    }
    best.m = *m;
    best.cpu = std::min(best.cpu, cpu);
    best.wall = std::min(best.wall, wall);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace pdemesh;
  const std::string path = argc > 1 && *argv[1] ? argv[1]
                                                : std::string(PDEMESH_SHARED_DATA_DEFAULT) +
                                                      "/original/stanford-bunny/bunny_hr.obj";
  const std::string dir = argc > 2 ? argv[2] : "";
  const int finest = argc > 3 ? std::atoi(argv[3]) : 5;
  const int base_faces = argc > 4 ? std::atoi(argv[4]) : 200;
  if (!std::filesystem::exists(path)) {
    std::printf("bench_metrics: %s is absent, skipping\n", path.c_str());
    return 0;
  }
  auto raw = read_mesh_file(path);
  if (!raw) {
    std::printf("bench_metrics: cannot read %s: %s\n", path.c_str(), raw.error().code.c_str());
    return 1;
  }
  std::vector<TriangleMesh> levels;
  if (!dir.empty()) {
    for (int k = 0; k <= finest; ++k) {
      auto level = read_mesh_file(dir + "/level_" + std::to_string(k) + ".glb");
      if (!level) {
        std::printf("bench_metrics: cannot read level %d in %s\n", k, dir.c_str());
        return 1;
      }
      levels.push_back(std::move(level->mesh));
    }
  } else {
    PipelineOptions options;
    options.levels = finest;
    options.base_faces = base_faces;
    options.compute_metrics = false;
    options.output.glb.compression = Compression::none;
    PipelineContext context;
    auto run = run_pipeline(raw->mesh, options, context);
    if (!run) {
      std::printf("bench_metrics: pipeline failed: %s\n", run.error().code.c_str());
      return 1;
    }
    for (const LevelArtifact& a : run->levels) {
      auto level = read_mesh(a.bytes);
      if (!level) return 1;
      levels.push_back(std::move(level->mesh));
    }
  }
  auto cleaned = clean_mesh(raw->mesh);
  if (!cleaned) return 1;
  const TriangleMesh& original = cleaned->mesh;
  double c0 = cpu_seconds();
  auto t0 = Clock::now();
  const SurfaceDistance ref(original);
  std::printf("reference %zu faces, tree %.3f s wall %.3f s cpu; levels 0..%d\n", original.faces.size(),
              std::chrono::duration<double>(Clock::now() - t0).count(), cpu_seconds() - c0, finest);

  const bool dense = std::getenv("BENCH_METRICS_NO_DENSE") == nullptr;
  double total_cpu = 0, total_wall = 0;
  for (int k = 0; k <= finest; ++k) {
    const TriangleMesh& level = levels[static_cast<std::size_t>(k)];
    MetricsOptions options = pipeline_level_metrics_options(level.faces.size(), k == finest, 2);
    // Experiments: BENCH_METRICS_SAMPLES=N overrides the samples per side of every level.
    if (const char* n = std::getenv("BENCH_METRICS_SAMPLES"))
      options.samples_per_side = std::strtoull(n, nullptr, 10);
    // Best of 3 for the small levels (the machine is shared); the large ones once.
    const Timed p = measure(ref, level, options, level.faces.size() < 500000 ? 3 : 1);
    total_cpu += p.cpu;
    total_wall += p.wall;
    std::printf(
        "level %d (%zu faces): %.4f s wall %.4f s cpu, samples %zu+%zu vertices %zu+%zu normals %zu: "
        "H %.4f %% (fwd %.4f bwd %.4f) RMS %.5f %% normals mean %.3f max %.2f deg\n",
        k, level.faces.size(), p.wall, p.cpu, p.m.distance.forward_samples, p.m.distance.backward_samples,
        p.m.distance.forward_vertices, p.m.distance.backward_vertices, p.m.normals.faces_measured,
        p.m.distance.hausdorff_percent, 100 * p.m.distance.forward_max / p.m.reference_diagonal,
        100 * p.m.distance.backward_max / p.m.reference_diagonal, p.m.distance.rms_percent,
        p.m.normals.mean_degrees, p.m.normals.max_degrees);
    if (!dense) continue;
    MetricsOptions no_refine = options;
    no_refine.refine_maxima = 0;
    const Timed n = measure(ref, level, no_refine, 1);
    MetricsOptions big = options;
    big.samples_per_side = 1000000;
    big.max_normal_faces = 0;
    big.normals = true;
    const Timed d = measure(ref, level, big, 1);
    const double rms_rel = p.m.distance.rms / d.m.distance.rms - 1;
    std::printf(
        "        dense 1M (%.2f s cpu): H %.4f %% (fwd %.4f bwd %.4f) RMS %.5f %% normals mean %.3f max "
        "%.2f; "
        "pipeline H / dense H = %.4f (without local search %.4f), RMS rel. diff %+.2f %%\n",
        d.cpu, d.m.distance.hausdorff_percent, 100 * d.m.distance.forward_max / d.m.reference_diagonal,
        100 * d.m.distance.backward_max / d.m.reference_diagonal, d.m.distance.rms_percent,
        d.m.normals.mean_degrees, d.m.normals.max_degrees, p.m.distance.hausdorff / d.m.distance.hausdorff,
        n.m.distance.hausdorff / d.m.distance.hausdorff, 100 * rms_rel);
  }
  std::printf("all levels with the pipeline's sampling: %.3f s wall, %.3f s cpu\n", total_wall, total_cpu);
  return 0;
}
