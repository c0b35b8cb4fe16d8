// Whole-pipeline benchmark (issue 6): bunny_hr levels 0..5 with 200 base faces (both fits) and
// the dragon levels 0..4, printing per-stage seconds, the finest level's figures, and peak memory.
// Usage: bench_pipeline [--no-dragon]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/pipeline.h"

namespace {

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

std::string shared(const std::string& rel) {
  const char* env = std::getenv("PDEMESH_SHARED_DATA");
  const std::filesystem::path p = std::filesystem::path(env && *env ? env : PDEMESH_SHARED_DATA_DEFAULT) / rel;
  return std::filesystem::exists(p) ? p.string() : std::string();
}

void run(const char* name, const std::string& path, int levels, int base_faces, pdemesh::Fit fit) {
  if (path.empty()) {
    std::printf("%s: mesh absent (../shared/data), skipped\n", name);
    return;
  }
  auto read = pdemesh::read_mesh_file(path);
  if (!read) {
    std::printf("%s: read failed [%s]\n", name, read.error().code.c_str());
    return;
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
    return;
  }
  const auto report = nlohmann::json::parse(result->report.to_json());
  std::printf("%s (fit %s, levels 0..%d, %d base faces requested): %.3f s wall, %.3f s CPU, peak RSS %.0f MB\n",
              name, pdemesh::to_string(fit), levels, base_faces, wall, cpu, peak_rss_mb());
  std::printf("  stages:");
  for (const auto& s : report["stages"]) std::printf(" %s %.3f", s["name"].get<std::string>().c_str(), s["seconds"].get<double>());
  std::printf("\n  base faces %zu, geodesic paths %zu / %zu\n", report["decimation"]["base_faces"].get<std::size_t>(),
              report["layout"]["geodesic_paths"].get<std::size_t>(), report["layout"]["paths"].get<std::size_t>());
  const pdemesh::LevelArtifact& finest = result->levels.back();
  std::printf("  level %d: %zu faces, Hausdorff %.4f %%, RMS %.5f %%, min Q %.3f, mean Q %.3f, %zu bytes\n",
              finest.level, finest.faces, finest.hausdorff_percent, finest.rms_percent, finest.min_quality,
              finest.mean_quality, finest.bytes.size());
}

}  // namespace

int main(int argc, char** argv) {
  const bool dragon = !(argc > 1 && std::strcmp(argv[1], "--no-dragon") == 0);
  const std::string bunny = shared("original/stanford-bunny/bunny_hr.obj");
  run("bunny_hr", bunny, 5, 200, pdemesh::Fit::surface);
  run("bunny_hr", bunny, 5, 200, pdemesh::Fit::pde);
  if (dragon) run("dragon", shared("converted/dragon_vrip.glb"), 4, 2000, pdemesh::Fit::surface);
  return 0;
}
