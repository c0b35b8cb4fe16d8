// Benchmark of core/geodesic against CGAL's Surface_mesh_shortest_path on the same queries:
//   1. full single-source propagation (bunny_hr; the dragon with --dragon), by the front method
//      (the default for it) and by the windows method,
//   2. the layout's real use: from ~100 vertices to ~6 nearby vertices each, with early stop
//      (CGAL has no early stop: it always builds the full sequence tree, so it runs on a sample of
//      the queries and its per-query time is reported; --cgal-queries N changes the sample).
// Prints times, the ratio CGAL / ours, windows created and peak RSS. Usage:
//   bench_geodesic [--dragon] [--cgal-dragon] [--no-cgal] [--queries N] [--cgal-queries N]
// Times are CPU seconds of the benchmark thread unless marked wall.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>
#include <sys/resource.h>
#include <time.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/clean.h"
#include "core/geodesic.h"
#include "core/mesh_io.h"

namespace {

using namespace pdemesh;
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using Traits = CGAL::Surface_mesh_shortest_path_traits<Kernel, CgalMesh>;
using ShortestPath = CGAL::Surface_mesh_shortest_path<Traits>;

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
// CPU time of this thread: the machine is shared, so wall time mostly measures the load.
double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

bool load(const std::string& relative, TriangleMesh& out) {
  const std::filesystem::path path = std::filesystem::path(PDEMESH_SHARED_DATA_DEFAULT) / relative;
  auto read = read_mesh_file(path.string());
  if (!read) {
    std::printf("%s: cannot read (%s), skipped\n", relative.c_str(), read.error().code.c_str());
    return false;
  }
  auto clean = clean_mesh(read->mesh);
  if (!clean) {
    std::printf("%s: cannot clean (%s), skipped\n", relative.c_str(), clean.error().code.c_str());
    return false;
  }
  out = std::move(clean->mesh);
  return true;
}

CgalMesh to_cgal(const TriangleMesh& m) {
  CgalMesh cm;
  for (const Vec3& p : m.positions) cm.add_vertex(Kernel::Point_3(p.x, p.y, p.z));
  for (const Triangle& f : m.faces)
    cm.add_face(CgalMesh::Vertex_index(f[0]), CgalMesh::Vertex_index(f[1]), CgalMesh::Vertex_index(f[2]));
  return cm;
}

// Vertices `rings` edge-steps from v (breadth-first), at most `count` of them, spread out.
std::vector<VertexId> ring_vertices(const std::vector<std::vector<VertexId>>& nb, VertexId v, int rings,
                                    std::size_t count) {
  std::vector<int> depth(nb.size(), -1);
  std::vector<VertexId> frontier{v};
  depth[v] = 0;
  for (int r = 0; r < rings && !frontier.empty(); ++r) {
    std::vector<VertexId> next;
    for (VertexId x : frontier)
      for (VertexId y : nb[x])
        if (depth[y] < 0) depth[y] = r + 1, next.push_back(y);
    frontier = std::move(next);
  }
  std::vector<VertexId> out;
  if (frontier.empty()) return out;
  for (std::size_t i = 0; i < count && i < frontier.size(); ++i)
    out.push_back(frontier[i * frontier.size() / std::min(count, frontier.size())]);
  return out;
}

void bench_mesh(const std::string& name, const TriangleMesh& m, bool run_cgal_full, int queries,
                int cgal_queries) {
  std::printf("\n== %s: %zu vertices, %zu faces\n", name.c_str(), m.positions.size(), m.faces.size());
  double t = now();
  GeodesicSolver solver(m);
  std::printf("ours: precomputation %.3f s, %zu edges, %zu saddles, %zu pseudo-source candidates\n",
              now() - t, solver.edge_count(), solver.saddle_vertex_count(),
              solver.pseudo_source_vertex_count());

  // 1. Full propagation.
  const VertexId full_source = static_cast<VertexId>(m.positions.size() / 3);
  double c = cpu_now();
  auto full = solver.propagate(full_source);
  const double full_cpu = cpu_now() - c;
  if (!full) {
    std::printf("ours: error %s\n", full.error().code.c_str());
    return;
  }
  std::printf(
      "ours: full propagation (%s method) from %u: %.3f s (cpu %.3f s), %zu windows created, %zu propagated, "
      "peak %zu alive, "
      "%zu pseudo-sources, %zu edges retired (%zu fallbacks); peak RSS %.0f MB\n",
      full->method.c_str(), full_source, full->seconds, full_cpu, full->windows_created,
      full->windows_propagated, full->windows_peak, full->pseudo_sources, full->edges_retired,
      full->retire_fallbacks, peak_rss_mb());
  // Again on the same solver: the window memory is now warm, as in the layout's many queries.
  c = cpu_now();
  auto again = solver.propagate(full_source);
  const double warm_cpu = cpu_now() - c;
  if (again)
    std::printf("ours: same propagation again (warm memory): cpu %.3f s, %.0f ns per window\n", warm_cpu,
                1e9 * warm_cpu / static_cast<double>(again->windows_created));
  // The windows method on the same query (what the early-stopping queries below use).
  GeodesicOptions windows_method;
  windows_method.method = GeodesicMethod::windows;
  c = cpu_now();
  auto mmp = solver.propagate(full_source, windows_method);
  const double mmp_cpu = cpu_now() - c;
  if (!mmp) {
    std::printf("ours (windows method): error %s\n", mmp.error().code.c_str());
    return;
  }
  double methods_worst = 0;
  for (VertexId v = 0; v < m.positions.size(); ++v) {
    const double a = full->distance[v], b = mmp->distance[v];
    if (a > 0 && std::isfinite(a)) methods_worst = std::max(methods_worst, std::abs(a - b) / a);
  }
  std::printf(
      "ours (windows method): full propagation: cpu %.3f s, %zu windows created, peak %zu alive, %zu edges "
      "retired (%zu fallbacks); worst relative difference to the front method %.2e\n",
      mmp_cpu, mmp->windows_created, mmp->windows_peak, mmp->edges_retired, mmp->retire_fallbacks,
      methods_worst);
  CgalMesh cm;
  if (run_cgal_full || cgal_queries > 0) cm = to_cgal(m);
  if (run_cgal_full) {
    c = cpu_now();
    ShortestPath sp(cm);
    sp.add_source_point(CgalMesh::Vertex_index(full_source));
    sp.build_sequence_tree();
    const double cgal_s = cpu_now() - c;
    double worst = 0, worst_mmp = 0;
    for (VertexId v = 0; v < m.positions.size(); ++v) {
      const double theirs = sp.shortest_distance_to_source_points(CgalMesh::Vertex_index(v)).first;
      if (theirs > 0) {
        worst = std::max(worst, std::abs(full->distance[v] - theirs) / theirs);
        worst_mmp = std::max(worst_mmp, std::abs(mmp->distance[v] - theirs) / theirs);
      }
    }
    std::printf(
        "CGAL: full propagation: cpu %.3f s; ratio CGAL/ours (cpu) %.2f (windows method %.2f); worst "
        "relative "
        "difference %.2e (windows method %.2e); peak RSS %.0f MB\n",
        cgal_s, cgal_s / full_cpu, cgal_s / mmp_cpu, worst, worst_mmp, peak_rss_mb());
  }

  // 2. ~100 sources, ~6 targets each about 15 rings away (a 200-face base mesh's edge length).
  std::vector<std::vector<VertexId>> nb(m.positions.size());
  for (const Triangle& f : m.faces)
    for (int i = 0; i < 3; ++i) nb[f[i]].push_back(f[(i + 1) % 3]), nb[f[(i + 1) % 3]].push_back(f[i]);
  const int rings = std::max(3, static_cast<int>(std::sqrt(m.positions.size() / 100.0) / 1.5));
  std::mt19937 rng(3);
  std::uniform_int_distribution<VertexId> pick(0, static_cast<VertexId>(m.positions.size() - 1));
  std::vector<std::pair<VertexId, std::vector<VertexId>>> qs;
  while (static_cast<int>(qs.size()) < queries) {
    const VertexId s = pick(rng);
    auto targets = ring_vertices(nb, s, rings, 6);
    if (targets.size() == 6) qs.push_back({s, targets});
  }
  double ours_total = 0;
  std::size_t windows = 0, paths = 0;
  t = now();
  c = cpu_now();
  for (const auto& [s, targets] : qs) {
    GeodesicOptions o;
    o.targets = targets;
    o.dense_distance = false;  // as the layout queries: cost proportional to what is touched
    o.targets_only = true;     // and only the paths to the targets are read
    auto r = solver.propagate(s, o);
    if (!r) continue;
    windows += r->windows_created;
    for (VertexId v : targets)
      if (solver.trace_path(v)) ++paths;
  }
  ours_total = cpu_now() - c;
  const double ours_wall = now() - t;
  std::printf(
      "ours: %zu queries x 6 targets (%d rings away), early stop + paths: %.3f s wall, cpu %.3f s, %.2f "
      "ms/query cpu, "
      "%.0f windows/query, %zu/%zu paths traced; peak RSS %.0f MB\n",
      qs.size(), rings, ours_wall, ours_total, 1e3 * ours_total / qs.size(), double(windows) / qs.size(),
      paths, qs.size() * 6, peak_rss_mb());
  if (cgal_queries > 0) {
    c = cpu_now();
    const int n = std::min<int>(cgal_queries, static_cast<int>(qs.size()));
    for (int i = 0; i < n; ++i) {
      ShortestPath sp(cm);
      sp.add_source_point(CgalMesh::Vertex_index(qs[i].first));
      sp.build_sequence_tree();
      for (VertexId v : qs[i].second) {
        std::vector<Kernel::Point_3> pts;
        sp.shortest_path_points_to_source_points(CgalMesh::Vertex_index(v), std::back_inserter(pts));
      }
    }
    const double per = (cpu_now() - c) / n;
    std::printf(
        "CGAL: same queries (first %d, no early stop in CGAL): %.2f ms/query cpu; ratio CGAL/ours %.2f\n", n,
        1e3 * per, per / (ours_total / qs.size()));
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool dragon = false, cgal_dragon = false;
  int queries = 100, cgal_queries = 5;
  bool cgal = true;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--dragon"))
      dragon = true;
    else if (!std::strcmp(argv[i], "--cgal-dragon"))
      cgal_dragon = dragon = true;
    else if (!std::strcmp(argv[i], "--no-cgal"))
      cgal = false;
    else if (!std::strcmp(argv[i], "--queries") && i + 1 < argc)
      queries = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--cgal-queries") && i + 1 < argc)
      cgal_queries = std::atoi(argv[++i]);
  }
  TriangleMesh m;
  if (load("original/stanford-bunny/bunny_hr.obj", m))
    bench_mesh("bunny_hr", m, cgal, queries, cgal ? cgal_queries : 0);
  if (dragon && load("converted/dragon_vrip.glb", m))
    bench_mesh("dragon_vrip", m, cgal_dragon, queries, cgal_dragon ? cgal_queries : 0);
  if (!dragon) std::printf("\n(dragon skipped: pass --dragon, and --cgal-dragon for CGAL on it)\n");
  return 0;
}
