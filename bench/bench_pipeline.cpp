// Whole-pipeline benchmark (issues 6, 19): bunny_hr levels 0..5 with 200 base faces (both fits) and
// the dragon levels 0..4, printing per-stage seconds, the finest level's figures, and peak memory.
// With PDEMESH_NAIVE_SEMIREGULAR set to the referee's naive_semiregular binary
// (../shared/tools/meshjudge, built outside the repository), the naive route (QEM base, 1-to-4
// splits, closest-point projection) runs on the same mesh in the same run, interleaved with ours,
// and the speed ratio is printed (issue 19's target: >= 5x on bunny_hr levels 0-5).
// Usage: bench_pipeline [--no-dragon] [--repeat N]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/bench_support.h"
#include "core/pipeline.h"

namespace {

using namespace pdemesh::bench;

// Wall seconds of one run of the naive route, or a negative value when it is not available.
double run_naive(const std::string& path, int levels, int base_faces) {
  const char* exe = std::getenv("PDEMESH_NAIVE_SEMIREGULAR");
  if (!exe || !*exe || path.empty()) return -1;
  const std::string out = (std::filesystem::temp_directory_path() / "pdemesh_bench_naive").string();
  const std::string cmd = std::string("'") + exe + "' '" + path + "' '" + out + "' --base-faces " +
                          std::to_string(base_faces) + " --levels " + std::to_string(levels) +
                          " >/dev/null 2>&1";
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = std::system(cmd.c_str());
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rc == 0 ? wall : -1;
}

double run(const char* name, const std::string& path, int levels, int base_faces, pdemesh::Fit fit) {
  if (path.empty()) {
    std::printf("%s: mesh absent (../shared/data), skipped\n", name);
    return -1;
  }
  auto read = pdemesh::read_mesh_file(path);
  if (!read) {
    std::printf("%s: read failed [%s]\n", name, read.error().code.c_str());
    return -1;
  }
  pdemesh::PipelineOptions options;
  options.levels = levels;
  options.base_faces = base_faces;
  options.fit = fit;
  pdemesh::PipelineContext context;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = cpu_seconds();
  auto result = pdemesh::run_pipeline(read->mesh, options, context);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_seconds() - c0;
  if (!result) {
    std::printf("%s: failed [%s] %s\n", name, result.error().code.c_str(), result.error().message.c_str());
    return -1;
  }
  const auto report = nlohmann::json::parse(result->report.to_json());
  std::printf(
      "%s (fit %s, levels 0..%d, %d base faces requested): %.3f s wall, %.3f s CPU, peak RSS %.0f MB\n", name,
      pdemesh::to_string(fit), levels, base_faces, wall, cpu, peak_rss_mb());
  std::printf("  stages:");
  for (const auto& s : report["stages"])
    std::printf(" %s %.3f", s["name"].get<std::string>().c_str(), s["seconds"].get<double>());
  std::printf(
      "\n  base faces %zu, geodesic paths %zu / %zu\n", report["decimation"]["base_faces"].get<std::size_t>(),
      report["layout"]["geodesic_paths"].get<std::size_t>(), report["layout"]["paths"].get<std::size_t>());
  const pdemesh::LevelArtifact& finest = result->levels.back();
  std::printf("  level %d: %zu faces, Hausdorff %.4f %%, RMS %.5f %%, min Q %.3f, mean Q %.3f, %zu bytes\n",
              finest.level, finest.faces, finest.hausdorff_percent, finest.rms_percent, finest.min_quality,
              finest.mean_quality, finest.bytes.size());
  return wall;
}

}  // namespace

int main(int argc, char** argv) {
  bool dragon = true;
  int repeat = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--no-dragon") == 0)
      dragon = false;
    else if (std::strcmp(argv[i], "--repeat") == 0 && i + 1 < argc)
      repeat = std::max(1, std::atoi(argv[++i]));
  }
  const std::string bunny = shared("original/stanford-bunny/bunny_hr.obj");
  std::vector<double> ours, naive;
  for (int r = 0; r < repeat; ++r) {
    ours.push_back(run("bunny_hr", bunny, 5, 200, pdemesh::Fit::surface));
    const double n = run_naive(bunny, 5, 200);
    if (n > 0) naive.push_back(n);
  }
  if (!naive.empty() && ours.front() > 0) {
    std::sort(ours.begin(), ours.end());
    std::sort(naive.begin(), naive.end());
    const double o = ours[ours.size() / 2], n = naive[naive.size() / 2];
    std::printf(
        "naive route (QEM + 1-to-4 + projection), bunny_hr levels 0..5, 200 base faces: median %.3f s wall "
        "over %zu runs; ours median %.3f s: %.2fx\n",
        n, naive.size(), o, n / o);
  }
  run("bunny_hr", bunny, 5, 200, pdemesh::Fit::pde);
  if (dragon) run("dragon", shared("converted/dragon_vrip.glb"), 4, 2000, pdemesh::Fit::surface);
  return 0;
}
