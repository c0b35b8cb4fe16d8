// Exact geodesics after Surazhsky, Surazhsky, Kirsanov, Gortler, Hoppe, "Fast exact and approximate
// geodesics on meshes", SIGGRAPH 2005 (§3: windows, propagation, trimming, pseudo-sources), itself the
// practical form of Mitchell, Mount, Papadimitriou 1987. Written from the paper's description.
// This file: the public API, a query's checks and reset. The solver is split over
//   core/geodesic_internal.h    its state and members (geodesic::Solver), constants and types
//   core/geodesic_containers.h  the monotone queue, the pools and arrays
//   core/geodesic_kernels.h     trimming two windows and crossing a face (both methods)
//   core/geodesic_mesh.cpp      the mesh precomputation
//   core/geodesic_vertices.cpp  vertex distances and records, pseudo-sources (both methods)
//   core/geodesic_windows.cpp   the windows method
//   core/geodesic_front.cpp     the front method
//   core/geodesic_trace.cpp     path tracing
// The measurements behind its choices: docs/decisions/geodesic.md.
//
// Conventions used throughout these files:
// - An edge e has v[0] < v[1]; its local 2D frame puts v[0] at the origin and v[1] at (length, 0).
// - A window on e covers [b0, b1] (distance along e from v[0]) and propagates into the face
//   e.f[side]. In the frame above that face is at y > 0 and the unfolded source at (sx, -sy),
//   sy >= 0, so the distance at x is sigma + |(x, 0) - (sx, -sy)|. The unfolding is intrinsic
//   (built from 3D lengths), so face orientation is never used.
// - Vertex distances keep a record of how they were reached, so a path is recovered geometrically:
//   walk from the vertex toward the record's unfolded source, unfolding face after face.
#include "core/geodesic.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <new>
#include <vector>

#include "core/geodesic_internal.h"

namespace pdemesh::geodesic {

Result<GeodesicResult> Solver::run(const SurfacePoint& src, const GeodesicOptions& options) {
  const auto t_start = std::chrono::steady_clock::now();
  has_run = false;
  if (!status.ok()) return status.error();
  const std::size_t nv = pos.size(), nf = faces.size();
  if (!options.allowed_faces.empty() && options.allowed_faces.size() != nf)
    return make_error(ErrorKind::invalid_option, "geodesic_bad_face_mask",
                      "the face mask must have one entry per face");
  if (!options.allowed_faces.empty() && !options.allowed_face_list.empty())
    return make_error(ErrorKind::invalid_option, "geodesic_bad_face_mask",
                      "give the face mask either per face or as a list, not both");
  for (FaceId f : options.allowed_face_list)
    if (f >= nf)
      return make_error(ErrorKind::invalid_option, "geodesic_bad_face_mask",
                        "an allowed face does not exist");
  if (std::isnan(options.max_distance) || options.max_distance < 0)
    return make_error(ErrorKind::invalid_option, "geodesic_bad_option",
                      "max_distance must be a non-negative number");
  for (VertexId t : options.targets)
    if (t >= nv)
      return make_error(ErrorKind::invalid_option, "geodesic_bad_target", "a target vertex does not exist");

  // Normalise the source: vertices stay vertices; edge and face points at a corner become it.
  SurfacePoint s = src;
  std::array<double, 3> bary{};
  FaceId sface = kInvalidId;
  std::uint32_t sedge = kInvalidId;
  auto bad_source = [] {
    return make_error(ErrorKind::invalid_option, "geodesic_bad_source",
                      "the source is not a vertex or point of this mesh");
  };
  if (s.kind == SurfacePoint::Kind::edge) {
    if (s.edge_a >= nv || s.edge_b >= nv || !(s.t >= 0 && s.t <= 1)) return bad_source();
    if (s.t <= 0)
      s = SurfacePoint::at_vertex(s.edge_a);
    else if (s.t >= 1)
      s = SurfacePoint::at_vertex(s.edge_b);
    else {
      sedge = find_edge(s.edge_a, s.edge_b);
      if (sedge == kInvalidId) return bad_source();
    }
  } else if (s.kind == SurfacePoint::Kind::face) {
    if (s.face >= nf || !face_ok[s.face]) return bad_source();
    bary = s.barycentric;
    const double sum = bary[0] + bary[1] + bary[2];
    if (!(sum > 0) || bary[0] < 0 || bary[1] < 0 || bary[2] < 0) return bad_source();
    for (double& b : bary) b /= sum;
    sface = s.face;
    for (int k = 0; k < 3; ++k)
      if (bary[k] >= 1) s = SurfacePoint::at_vertex(faces[sface][k]);
  }
  if (s.kind == SurfacePoint::Kind::vertex && s.vertex >= nv) return bad_source();
  const bool whole_from_vertex = s.kind == SurfacePoint::Kind::vertex && options.targets.empty() &&
                                 !std::isfinite(options.max_distance) && options.allowed_faces.empty() &&
                                 options.allowed_face_list.empty();
  if (options.method == GeodesicMethod::front && !whole_from_vertex)
    return make_error(ErrorKind::invalid_option, "geodesic_bad_option",
                      "the front method propagates over the whole mesh from a vertex: no targets, "
                      "max_distance or face mask");
  const bool use_front = options.method == GeodesicMethod::front ||
                         (options.method == GeodesicMethod::automatic && whole_from_vertex);
  source_point = s;

  // Reset the per-query state where the previous query wrote it (touched vertices and edges
  // only, so early-stopped queries cost what they touch, not the mesh size).
  if (dist.size() != nv) {
    dist.assign(nv, kInf);
    rec.assign(nv, Record{});
    event_key.assign(nv, kInf);
    is_target.assign(nv, 0);
    tied.assign(nv, 0);
    pseudo.assign(nv, 0);
    vstamp.assign(nv, 0);
    touched_vertices.clear();
    targets_set.clear();
    query_stamp = 0;
  }
  for (VertexId v : touched_vertices) {
    dist[v] = kInf;
    rec[v] = Record{};
    event_key[v] = kInf;
    tied[v] = 0;
  }
  touched_vertices.clear();
  if (++query_stamp == 0) {
    std::fill(vstamp.begin(), vstamp.end(), 0u);
    query_stamp = 1;
  }
  for (VertexId t : targets_set) is_target[t] = 0;
  targets_set.assign(options.targets.begin(), options.targets.end());
  for (VertexId t : options.targets) is_target[t] = 1;
  // The windows method's edge state (2 MB on bunny_hr, first touched by its first query) is
  // reset where it was written, and only when that method runs.
  if (!use_front) {
    if (edge_slot.size() != edges.size()) edge_slot.assign(edges.size(), EdgeSlot{});
    for (std::uint32_t e : touched_edges) edge_slot[e] = EdgeSlot{};
    touched_edges.clear();
    slot_arena.clear();
    windows.clear();
    free_windows.clear();
  }
  heap.clear();
  retire_queue.clear();
  retired_edges = retire_fallbacks = 0;
  retiring = options.retire_passed_edges;
  alive_windows = 0;
  stats = GeodesicResult{};
  allowed = nullptr;
  mask = Mask::none;
  if (!options.allowed_face_list.empty()) {
    mask = Mask::list;
    if (fstamp.size() != nf) fstamp.assign(nf, 0u), face_stamp = 0;
    if (++face_stamp == 0) {
      std::fill(fstamp.begin(), fstamp.end(), 0u);
      face_stamp = 1;
    }
    for (FaceId f : options.allowed_face_list) fstamp[f] = face_stamp;
  } else if (!options.allowed_faces.empty()) {
    mask = Mask::dense;
    allowed = &options.allowed_faces;
  }
  last_max_distance = options.max_distance;
  targets_now = &options.targets;
  target_max = options.targets.empty() ? kInf : -1;
  targets_dirty = true;
  max_distance_now = options.max_distance;
  pruned = false;
  targets_only = options.targets_only && !options.targets.empty() && s.kind == SurfacePoint::Kind::vertex;
  ellipse_first = 0;
  if (targets_only) seed_target_bounds(s.vertex);
  source_faces = {kInvalidId, kInvalidId};

  stats.method = use_front ? "front" : "windows";
  front_mode = false;
  if (use_front) {
    front_run(s.vertex, options.max_windows);
    front_mode = false;
    complete = stats.stop_reason == "exhausted";
    // The front's order is only about right: nothing is known final before it has run out.
    settled = complete ? kInf : 0;
    stats.complete = complete;
    stats.settled_distance = settled;
    stats.targets_settled = true;
    last_targets_final = false;
    return finish(options, t_start);
  }
  if (s.kind == SurfacePoint::Kind::vertex) {
    touch(s.vertex);
    dist[s.vertex] = 0;
    rec[s.vertex].kind = Record::source;
    if (is_target[s.vertex]) targets_dirty = true;
    emit(s.vertex);
  } else {
    const Vec3 sp =
        s.kind == SurfacePoint::Kind::face
            ? pos[faces[sface][0]] * bary[0] + pos[faces[sface][1]] * bary[1] + pos[faces[sface][2]] * bary[2]
            : pos[s.edge_a] * (1 - s.t) + pos[s.edge_b] * s.t;
    if (s.kind == SurfacePoint::Kind::face) {
      source_faces = {sface, kInvalidId};
    } else {
      source_faces = edges[sedge].f;
    }
    for (FaceId g : source_faces) {
      if (!face_allowed(g)) continue;
      for (int k = 0; k < 3; ++k) {
        offer(faces[g][k], distance(sp, pos[faces[g][k]]), direct_record(kInvalidId));
        if (face_edges[g][k] != sedge)
          emit_window_from_point(face_edges[g][k], g, sp, 0.0, kInvalidId, 0.0, 1.0);
      }
    }
  }

  windows_run(options);
  return finish(options, t_start);
}

// The end of run() for either method: the dense distances and the time.
GeodesicResult Solver::finish(const GeodesicOptions& options, std::chrono::steady_clock::time_point t_start) {
  if (options.dense_distance) {
    stats.distance.assign(dist.begin(), dist.end());
    if (std::isfinite(options.max_distance))
      for (double& d : stats.distance)
        if (d > options.max_distance) d = kInf;
  }
  has_run = true;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return stats;
}

}  // namespace pdemesh::geodesic

namespace pdemesh {

// The solver is geodesic::Solver (core/geodesic_internal.h), shared by the core/geodesic*.cpp files;
// the public header only names Impl.
struct GeodesicSolver::Impl : geodesic::Solver {
  using Solver::Solver;
};

GeodesicSolver::GeodesicSolver(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>(mesh)) {}
GeodesicSolver::~GeodesicSolver() = default;
GeodesicSolver GeodesicSolver::copy_precomputation() const {
  GeodesicSolver s;
  s.impl_ = std::make_unique<Impl>(*impl_);
  return s;
}
GeodesicSolver::GeodesicSolver(GeodesicSolver&&) noexcept = default;
GeodesicSolver& GeodesicSolver::operator=(GeodesicSolver&&) noexcept = default;

const Status& GeodesicSolver::status() const { return impl_->status; }

Result<GeodesicResult> GeodesicSolver::propagate(VertexId source, const GeodesicOptions& options) {
  return propagate(SurfacePoint::at_vertex(source), options);
}
Result<GeodesicResult> GeodesicSolver::propagate(const SurfacePoint& source, const GeodesicOptions& options) {
  try {
    return impl_->run(source, options);
  } catch (const std::bad_alloc&) {
    impl_->has_run = false;
    return make_error(ErrorKind::too_large, "geodesic_out_of_memory", "not enough memory for the windows");
  }
}
Result<std::vector<SurfacePoint>> GeodesicSolver::trace_path(VertexId target) const {
  return impl_->trace(target);
}
double GeodesicSolver::vertex_distance(VertexId v) const {
  const Impl& m = *impl_;
  if (!m.has_run || v >= m.dist.size()) return geodesic::kInf;
  return m.dist[v] > m.last_max_distance ? geodesic::kInf : m.dist[v];
}
const std::vector<VertexId>& GeodesicSolver::reached_vertices() const { return impl_->touched_vertices; }
std::size_t GeodesicSolver::edge_count() const { return impl_->edges.size(); }
std::size_t GeodesicSolver::boundary_edge_count() const { return impl_->boundary_edges; }
std::size_t GeodesicSolver::saddle_vertex_count() const { return impl_->saddles; }
std::size_t GeodesicSolver::pseudo_source_vertex_count() const { return impl_->pseudo_count; }

Result<GeodesicResult> exact_geodesic_distances(const TriangleMesh& mesh, VertexId source,
                                                const GeodesicOptions& options) {
  GeodesicSolver solver(mesh);
  return solver.propagate(source, options);
}

double path_length(const TriangleMesh& mesh, const std::vector<SurfacePoint>& path) {
  double total = 0;
  for (std::size_t i = 1; i < path.size(); ++i)
    total += distance(position_of(mesh, path[i - 1]), position_of(mesh, path[i]));
  return total;
}

}  // namespace pdemesh