// Benchmark of the patch layout + mean-value parameterization (issue 5): bunny_hr with 200 base
// faces (target < 0.3 s) and the welded dragon with 2,000 base faces (target < 6 s). Decimation is
// run first and not counted. Prints per-step times (geodesics, path tracing and cut, patch
// extraction, parameterization), the layout counters, the same layout with edge paths only, and
// (up to 250k faces) the pipeline's configuration: base-quality decimation, prebuilt solver. Each
// measurement also prints the largest patch, the slowest patch's parameterization and the peak RSS
// of that measurement (VmHWM, reset before it).
// --relax decimates the dragon with relax_bounds_when_stuck (exactly 2,000 base faces; the strict
// bounds stop at 14,320), --no-bunny skips bunny_hr.
// Usage: bench_layout [SHARED_DATA_DIR] [--no-dragon] [--no-bunny] [--edge-only] [--relax]
#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include "bench/bench_support.h"
#include "core/clean.h"
#include "core/decimate.h"
#include "core/geodesic.h"
#include "core/layout.h"
#include "core/mesh_io.h"
#include "core/parallel.h"
#include "core/parameterize.h"

namespace {

using namespace pdemesh::bench;

// A /proc/self/status figure in MB ("VmHWM:": peak resident set size since the last
// reset_peak_rss(); "VmRSS:": current); -1 when unavailable.
double status_mb(const char* key) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(std::string(key).size())) / 1024.0;
  return -1;
}
void reset_peak_rss() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
}

bool g_edge_only = false;
bool g_relax = false;

void run(const std::string& path, std::size_t base_faces, double target_seconds, bool relax) {
  std::printf("== %s, %zu base faces (target: layout + parameterization < %.1f s)\n", path.c_str(),
              base_faces, target_seconds);
  auto t0 = Clock::now();
  pdemesh::Result<pdemesh::ReadResult> read = pdemesh::read_mesh_file(path);
  if (!read) {
    std::printf("   read failed: %s\n", read.error().message.c_str());
    return;
  }
  pdemesh::Result<pdemesh::CleanResult> clean = pdemesh::clean_mesh(read->mesh);
  if (!clean) {
    std::printf("   clean failed: %s\n", clean.error().message.c_str());
    return;
  }
  pdemesh::DecimateOptions dopt;
  dopt.target_faces = base_faces;
  dopt.relax_bounds_when_stuck = relax;
  pdemesh::Result<pdemesh::DecimateResult> dec = pdemesh::decimate(clean->mesh, dopt);
  if (!dec) {
    std::printf("   decimate failed: %s\n", dec.error().message.c_str());
    return;
  }
  std::printf("   input %zu faces; read+clean+decimate %.2f s (not counted) -> %zu base faces (%s bounds)\n",
              clean->mesh.face_count(), seconds_since(t0), dec->base_mesh.face_count(),
              relax ? "relaxed when stuck" : "strict");
  auto layout_input = [&](const pdemesh::DecimateResult& d) {
    pdemesh::LayoutInput in;
    in.original = &clean->mesh;
    for (const pdemesh::Triangle& f : d.base_mesh.faces)
      in.base_faces.push_back({d.base_to_original[f[0]], d.base_to_original[f[1]], d.base_to_original[f[2]]});
    in.collapsed_into = d.collapsed_into;
    return in;
  };
  auto measure = [&](const pdemesh::LayoutInput& in, const pdemesh::LayoutOptions& lopt, const char* label) {
    reset_peak_rss();
    const double rss_before = status_mb("VmRSS:");
    const double c0 = cpu_seconds();
    auto t1 = Clock::now();
    pdemesh::Result<pdemesh::PatchLayout> layout = pdemesh::build_layout(in, lopt);
    const double layout_s = seconds_since(t1);
    const double layout_cpu = cpu_seconds() - c0;
    if (!layout) {
      std::printf("   layout (%s) failed: %s: %s\n", label, layout.error().code.c_str(),
                  layout.error().message.c_str());
      return;
    }
    const pdemesh::LayoutStats& s = layout->stats;
    std::printf(
        "   layout (%s): %.3f s wall, %.3f s cpu = geodesics %.3f + paths/cut %.3f + re-cuts %.3f + patches "
        "%.3f\n",
        label, layout_s, layout_cpu, s.geodesic_seconds,
        s.seconds - s.geodesic_seconds - s.recut_seconds - s.extract_seconds, s.recut_seconds,
        s.extract_seconds);
    std::printf(
        "     paths %zu: geodesic %zu, fallback %zu (forest-restricted %zu, re-cut %zu), boundary %zu; "
        "refused: "
        "cut %zu, sector %zu, topology %zu, unavailable %zu\n",
        s.paths, s.geodesic_paths, s.fallback_paths, s.forest_restricted_paths, s.recut_paths,
        s.boundary_paths, s.geodesic_refused_cut, s.geodesic_refused_sector, s.geodesic_refused_topology,
        s.geodesic_unavailable);
    std::printf(
        "     re-cut attempts solved ahead in parallel %zu; paths taken out and re-traced around stuck edges "
        "%zu\n",
        s.recut_presolved, s.ripped_paths);
    std::printf("     geodesic windows %zu\n", s.geodesic_windows);
    std::printf(
        "     points inserted %zu (refinement splits %zu), topology checks %zu, deferred %zu, "
        "non-disk %zu, area error %.2e\n",
        s.points_inserted, s.refinement_splits, s.topology_checks, s.deferred_edges, s.non_disk_patches,
        s.area_relative_error);

    t1 = Clock::now();
    const double c1 = cpu_seconds();
    std::atomic<std::size_t> failed{0}, inverted{0}, degenerate{0};
    const auto& patches = layout->patches;
    std::vector<double> patch_seconds(patches.size(), 0.0);
    std::vector<std::size_t> patch_unknowns(patches.size(), 0);
    pdemesh::parallel_for(patches.size(), 0, [&](std::size_t k) {
      const auto tp = Clock::now();
      pdemesh::Result<pdemesh::PatchParameterization> p = pdemesh::parameterize_patch(patches[k]);
      patch_seconds[k] = seconds_since(tp);
      if (!p) {
        ++failed;
      } else {
        inverted += p->inverted_triangles;
        degenerate += p->degenerate_triangles;
        patch_unknowns[k] = p->interior_vertices;
      }
    });
    const double param_s = seconds_since(t1);
    std::printf(
        "   parameterization (all cores): %.3f s wall, %.3f s cpu; failed %zu, inverted %zu, degenerate "
        "%zu\n",
        param_s, cpu_seconds() - c1, failed.load(), inverted.load(), degenerate.load());
    std::size_t largest = 0, slowest = 0, total_faces = 0;
    for (std::size_t k = 0; k < patches.size(); ++k) {
      total_faces += patches[k].faces.size();
      if (patches[k].faces.size() > patches[largest].faces.size()) largest = k;
      if (patch_seconds[k] > patch_seconds[slowest]) slowest = k;
    }
    if (!patches.empty()) {
      std::printf(
          "     largest patch %zu: %zu faces (%.1f %% of the cut mesh, mean %.0f), param %.3f s; slowest "
          "patch %zu: "
          "%zu faces, %zu unknowns, param %.3f s\n",
          largest, patches[largest].faces.size(),
          100.0 * static_cast<double>(patches[largest].faces.size()) / static_cast<double>(total_faces),
          static_cast<double>(total_faces) / static_cast<double>(patches.size()), patch_seconds[largest],
          slowest, patches[slowest].faces.size(), patch_unknowns[slowest], patch_seconds[slowest]);
    }
    std::printf("     peak RSS of this measurement %.0f MB (%.0f MB resident before it)\n",
                status_mb("VmHWM:"), rss_before);
    std::printf("   TOTAL layout + parameterization: %.3f s (target %.1f s: %s)\n", layout_s + param_s,
                target_seconds, layout_s + param_s < target_seconds ? "met" : "NOT met");
  };

  const pdemesh::LayoutInput in = layout_input(*dec);
  for (bool geodesics : {true, false}) {
    if (geodesics && g_edge_only) continue;
    pdemesh::LayoutOptions lopt;
    lopt.use_geodesics = geodesics;
    // Above the pipeline's geodesic face limit (PipelineOptions::geodesic_face_limit, 250k) the
    // edge-path layout is what the pipeline runs.
    measure(in, lopt,
            geodesics ? "geodesics first"
                      : (clean->mesh.face_count() > 250000 ? "edge paths only = the pipeline's configuration"
                                                           : "edge paths only"));
  }

  // What the pipeline runs up to its geodesic face limit (250k): the base-quality decimation
  // options (PipelineOptions::improve_base) and a geodesic solver built on the second core while
  // the base is decimated (LayoutInput::geodesic_solver), so its construction is not in the layout.
  if (g_edge_only || clean->mesh.face_count() > 250000) return;
  dopt.flip_between_levels = true;
  dopt.move_within_trees = true;
  t0 = Clock::now();
  pdemesh::Result<pdemesh::DecimateResult> improved = pdemesh::decimate(clean->mesh, dopt);
  const double improved_s = seconds_since(t0);
  t0 = Clock::now();
  pdemesh::GeodesicSolver solver(clean->mesh);
  const double solver_s = seconds_since(t0);
  if (!improved) {
    std::printf("   decimate (base-quality options) failed: %s\n", improved.error().message.c_str());
    return;
  }
  std::printf(
      "   pipeline configuration: base-quality decimation %.3f s, geodesic solver built %.3f s "
      "(both not counted: the pipeline builds the solver during the decimation)\n",
      improved_s, solver_s);
  pdemesh::LayoutInput pin = layout_input(*improved);
  pin.geodesic_solver = &solver;
  measure(pin, pdemesh::LayoutOptions{}, "pipeline: improved base, prebuilt solver");
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = PDEMESH_SHARED_DATA_DEFAULT;
  bool dragon = true, bunny = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-dragon")
      dragon = false;
    else if (a == "--edge-only")
      g_edge_only = true;
    else if (a == "--relax")
      g_relax = true;
    else if (a == "--no-bunny")
      bunny = false;
    else
      dir = a;
  }
  if (bunny) run(dir + "/original/stanford-bunny/bunny_hr.obj", 200, 0.3, false);
  if (dragon) run(dir + "/converted/dragon_vrip.glb", 2000, 6.0, g_relax);
  return 0;
}
