// Benchmark of the base-mesh decimation (issue 3): bunny_hr -> 200 faces and the welded dragon ->
// 2,000 faces, against OpenMesh's Decimater with ModQuadric on the same cleaned input in the same
// run. Prints times, the ratio, base triangle quality and peak RSS (fandisk and rocker-arm for the
// quality only). Inputs from DecimateOptions::split_min_faces up (the dragon) are decimated in two
// halves on two threads; --whole decimates them in one piece on one thread, as below that size.
// Usage: bench_decimate [--no-peer] [--strict] [--whole] [--level-flips] [--moves] [--only NAME]
// [SHARED_DATA_DIR]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <string>

#include "bench/bench_support.h"
#include "core/clean.h"
#include "core/decimate.h"
#include "core/mesh_io.h"

#ifdef PDEMESH_HAVE_OPENMESH
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>
#endif

namespace {

using namespace pdemesh::bench;

long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

struct PeerTimes {
  double build = 0, decimate = 0, decimate_cpu = 0;
  std::size_t faces = 0;
};

#ifdef PDEMESH_HAVE_OPENMESH
using OMesh = OpenMesh::TriMesh_ArrayKernelT<>;

PeerTimes run_openmesh(const pdemesh::TriangleMesh& m, std::size_t target_faces) {
  PeerTimes t;
  auto t0 = Clock::now();
  OMesh mesh;
  std::vector<OMesh::VertexHandle> vh;
  vh.reserve(m.positions.size());
  for (const pdemesh::Vec3& p : m.positions) {
    vh.push_back(mesh.add_vertex(
        OMesh::Point(static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z))));
  }
  for (const pdemesh::Triangle& f : m.faces) mesh.add_face(vh[f[0]], vh[f[1]], vh[f[2]]);
  t.build = seconds_since(t0);
  t0 = Clock::now();
  const double c0 = cpu_seconds();
  OpenMesh::Decimater::DecimaterT<OMesh> decimater(mesh);
  OpenMesh::Decimater::ModQuadricT<OMesh>::Handle quadric;
  decimater.add(quadric);
  decimater.initialize();
  decimater.decimate_to_faces(0, target_faces);
  mesh.garbage_collection();
  t.decimate = seconds_since(t0);
  t.decimate_cpu = cpu_seconds() - c0;
  t.faces = mesh.n_faces();
  return t;
}
#endif

struct Flags {
  bool peer = true;          // --no-peer skips OpenMesh
  bool relax = true;         // --strict: the default options (no staged bounds)
  std::string only;          // --only NAME: one case
  bool level_flips = false;  // --level-flips: flips between the freezing levels
  bool moves = false;        // --moves: tree moves of base vertices
  bool whole = false;        // --whole: never split (one thread)
};

// FNV-1a over the base (positions bit for bit, faces, base_to_original, collapsed_into): equal
// digests before and after a speed change mean the same base and forest.
std::uint64_t base_digest(const pdemesh::DecimateResult& r) {
  std::uint64_t h = 1469598103934665603ull;
  auto bytes = [&](const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ c[i]) * 1099511628211ull;
  };
  bytes(r.base_mesh.positions.data(), r.base_mesh.positions.size() * sizeof(pdemesh::Vec3));
  bytes(r.base_mesh.faces.data(), r.base_mesh.faces.size() * sizeof(pdemesh::Triangle));
  bytes(r.base_to_original.data(), r.base_to_original.size() * sizeof(pdemesh::VertexId));
  bytes(r.collapsed_into.data(), r.collapsed_into.size() * sizeof(pdemesh::VertexId));
  return h;
}

void quality_stats(const pdemesh::TriangleMesh& m, double& mean_q, double& min_q) {
  mean_q = 0;
  min_q = 1;
  for (const pdemesh::Triangle& t : m.faces) {
    const double q = pdemesh::triangle_quality(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]);
    mean_q += q;
    min_q = std::min(min_q, q);
  }
  if (!m.faces.empty()) mean_q /= static_cast<double>(m.faces.size());
}

bool run_case(const std::string& name, const std::string& path, std::size_t target, const Flags& flags) {
  if (!flags.only.empty() && flags.only != name) return true;
  auto read = pdemesh::read_mesh_file(path);
  if (!read.ok()) {
    std::printf("%s: cannot read (%s)\n", name.c_str(), read.error().code.c_str());
    return false;
  }
  auto cleaned = pdemesh::clean_mesh(read->mesh);
  if (!cleaned.ok()) {
    std::printf("%s: cannot clean (%s)\n", name.c_str(), cleaned.error().code.c_str());
    return false;
  }
  const pdemesh::TriangleMesh& mesh = cleaned->mesh;
  std::printf("%s: %zu vertices, %zu faces -> target %zu (peak RSS after load+clean %.0f MB)\n", name.c_str(),
              mesh.vertex_count(), mesh.face_count(), target, peak_rss_mb());

  pdemesh::DecimateOptions options;
  options.relax_bounds_when_stuck = flags.relax;  // the target: the dragon down to 2,000 faces
  options.target_faces = target;
  options.flip_between_levels = flags.level_flips;
  options.move_within_trees = flags.moves;
  if (flags.whole) options.split_min_faces = 0;
  const long f0 = minor_faults();
  const auto t0 = Clock::now();
  const double c0 = cpu_seconds();
  auto result = pdemesh::decimate(mesh, options);
  const double ours = seconds_since(t0);
  const double ours_cpu = cpu_seconds() - c0;
  const long faults = minor_faults() - f0;
  if (!result.ok()) {
    std::printf("  pdemesh: error %s\n", result.error().code.c_str());
    return false;
  }
  std::printf(
      "  pdemesh decimate: %.3f s wall, %.3f s CPU -> %zu faces, %d levels, %s, peak RSS %.0f MB, %ld page "
      "faults\n",
      ours, ours_cpu, result->base_mesh.face_count(), result->freezing_levels, result->stop_reason.c_str(),
      peak_rss_mb(), faults);
  const auto& r = result->refusals;
  std::printf("  refusals: link %zu, quality %zu, normal %zu, boundary %zu, valence %zu, topology %zu\n",
              r.link, r.quality, r.normal, r.boundary, r.valence, r.topology_minimum);
  double mean_q = 0, min_q = 0;
  quality_stats(result->base_mesh, mean_q, min_q);
  std::printf("  base Q: mean %.4f, min %.4f; flips: %zu between levels, %zu on the base; %zu tree moves\n",
              mean_q, min_q, result->level_flips, result->quality_flips, result->tree_moves);
  std::printf("  base digest: %016llx\n", static_cast<unsigned long long>(base_digest(*result)));
  if (result->halves > 1) {
    std::printf("  split in %zu halves: %zu seam vertices, final pass from %zu faces\n", result->halves,
                result->seam_vertices, result->seam_pass_faces);
  } else {
    std::printf("  decimated in one piece (one thread)\n");
  }
  std::printf(
      "  staged bounds: %zu collapses relaxed, quality floor %.2f, normal bound %.0f deg, original-normal "
      "bound %.0f deg\n",
      result->relaxed_collapses, result->quality_floor_used, result->normal_bound_used_deg,
      result->original_normal_bound_used_deg);
#ifdef PDEMESH_HAVE_OPENMESH
  if (!flags.peer) return true;
  const PeerTimes peer = run_openmesh(mesh, target);
  std::printf(
      "  OpenMesh Decimater<ModQuadricT>: build %.3f s + decimate %.3f s wall (%.3f s CPU) -> %zu faces\n",
      peer.build, peer.decimate, peer.decimate_cpu, peer.faces);
  std::printf(
      "  ratio (OpenMesh decimate / ours): %.1fx wall, %.1fx CPU; incl. OpenMesh mesh build: %.1fx wall\n",
      peer.decimate / ours, peer.decimate_cpu / ours_cpu, (peer.build + peer.decimate) / ours);
#else
  std::printf("  OpenMesh not found: no peer figures\n");
#endif
  std::printf("  peak RSS of the process: %.0f MB\n", peak_rss_mb());
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::filesystem::path data = PDEMESH_SHARED_DATA_DEFAULT;
  Flags flags;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-peer") {
      flags.peer = false;
    } else if (a == "--moves") {
      flags.moves = true;
    } else if (a == "--level-flips") {
      flags.level_flips = true;
    } else if (a == "--whole") {
      flags.whole = true;
    } else if (a == "--strict") {
      flags.relax = false;
    } else if (a == "--only" && i + 1 < argc) {
      flags.only = argv[++i];
    } else {
      data = a;
    }
  }
  bool ok = run_case("bunny_hr", (data / "original/stanford-bunny/bunny_hr.obj").string(), 200, flags);
  ok = run_case("fandisk", (data / "original/fandisk/fandisk.obj").string(), 200, flags) && ok;
  ok = run_case("rocker-arm", (data / "original/rocker-arm/rocker-arm.obj").string(), 200, flags) && ok;
  ok = run_case("dragon", (data / "converted/dragon_vrip.glb").string(), 2000, flags) && ok;
  return ok ? 0 : 1;
}
