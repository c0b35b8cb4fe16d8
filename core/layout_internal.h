// Internals of the patch layout (core/layout.h), shared by its sources and nothing else: the cut
// mesh, the topology of a cut surface, the edge-graph search and the LayoutBuilder, whose steps are
// spread over layout.cpp (set-up, accepting paths, run, extract), layout_cut_mesh.cpp (the cut
// mesh's edits), layout_topology.cpp (the cut original against the cut base), layout_edge_paths.cpp
// (fallback paths and their straightening), layout_geodesic_paths.cpp (exact geodesics inserted
// into the cut mesh) and layout_recut.cpp (re-cuts along the diagonal of a square map). Eigen comes
// in with it (the square maps' systems), which is one more reason to include it nowhere else.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/SparseCore>

#include "core/geodesic.h"
#include "core/layout.h"
#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh::layout_detail {

inline constexpr std::uint32_t kNone = kInvalidId;
inline constexpr double kInf = std::numeric_limits<double>::infinity();
inline constexpr double kPi = 3.14159265358979323846;

// Where a cut-mesh vertex lies on the ORIGINAL surface.
struct Location {
  enum class Kind : std::uint8_t { vertex, edge, face } kind = Kind::vertex;
  VertexId a = kNone;   // vertex: the original vertex; edge: lower original end id
  VertexId b = kNone;   // edge: higher original end id
  double t = 0;         // edge: 0 at a, 1 at b
  FaceId face = kNone;  // face: the original face
  std::array<double, 3> bary{};
};

struct Spoke {
  VertexId w = kNone;         // neighbour
  std::uint32_t out = kNone;  // half-edge v -> w (kNone at the end of a boundary fan)
  std::uint32_t in = kNone;   // half-edge w -> v (kNone at the start of a boundary fan)
};

// Half-edge h = 3 * face + corner, running from tri[f][corner] to tri[f][corner + 1].
class CutMesh {
 public:
  std::vector<Vec3> pos;
  std::vector<Triangle> tri;
  std::vector<std::uint32_t> opp;
  std::vector<std::int32_t> label;  // path id on cut edges (both halves), -1 otherwise
  std::vector<FaceId> parent;       // original face containing this face
  std::vector<FaceId> vface;        // one face around each vertex (kNone: unreferenced)
  std::vector<std::uint8_t> blocked;
  std::vector<Location> loc;       // empty for the base mesh
  std::vector<VertexId> cell;      // decimation-forest root (base vertex, original id) or kNone
  std::vector<Triangle> orig_tri;  // the original faces, for locations

  static std::uint32_t next(std::uint32_t h) { return h - h % 3 + (h % 3 + 1) % 3; }
  static std::uint32_t prev(std::uint32_t h) { return h - h % 3 + (h % 3 + 2) % 3; }
  VertexId src(std::uint32_t h) const { return tri[h / 3][h % 3]; }
  VertexId dst(std::uint32_t h) const { return tri[h / 3][(h % 3 + 1) % 3]; }
  bool is_cut(std::uint32_t h) const { return opp[h] == kNone || label[h] >= 0; }
  bool spoke_cut(const Spoke& s) const { return s.out == kNone || s.in == kNone || label[s.out] >= 0; }
  std::int32_t spoke_label(const Spoke& s) const { return s.out != kNone ? label[s.out] : label[s.in]; }
  std::size_t vertex_count() const { return pos.size(); }
  std::size_t face_count() const { return tri.size(); }

  // Builds adjacency; refuses non-manifold or inconsistently oriented input.
  Status build(std::vector<Vec3> positions, const std::vector<Triangle>& faces);

  std::uint32_t corner_halfedge(FaceId f, VertexId v) const {
    for (std::uint32_t i = 0; i < 3; ++i)
      if (tri[f][i] == v) return 3 * f + i;
    return kNone;
  }

  // Spokes of v in counter-clockwise order (seen from outside). For a boundary vertex the first
  // spoke is its outgoing boundary edge and the last its incoming one.
  void spokes(VertexId v, std::vector<Spoke>& out, bool* boundary = nullptr) const {
    out.clear();
    const std::uint32_t h0 = corner_halfedge(vface[v], v);
    std::uint32_t h = h0;
    bool is_boundary = false;
    for (;;) {
      if (opp[h] == kNone) {
        is_boundary = true;
        break;
      }
      const std::uint32_t g = next(opp[h]);
      if (g == h0) break;
      h = g;
    }
    if (!is_boundary) h = h0;
    const std::uint32_t first = h;
    for (;;) {
      out.push_back(Spoke{dst(h), h, opp[h]});
      const std::uint32_t p = prev(h);
      if (opp[p] == kNone) {
        out.push_back(Spoke{src(p), kNone, p});
        break;
      }
      h = opp[p];
      if (h == first) break;
    }
    if (boundary) *boundary = is_boundary;
  }

  std::uint32_t find_halfedge(VertexId u, VertexId v, std::vector<Spoke>& scratch) const {
    spokes(u, scratch);
    for (const Spoke& s : scratch)
      if (s.w == v) return s.out != kNone ? s.out : (s.in != kNone ? s.in : kNone);
    return kNone;
  }

  // ---- journal: tentative changes (a candidate path) can be undone exactly ----
  struct FaceRecord {
    FaceId f;
    Triangle t;
    std::array<std::uint32_t, 3> o;
    std::array<std::int32_t, 3> l;
  };
  bool journal_on = false;
  std::vector<FaceRecord> jfaces;
  std::vector<std::pair<VertexId, FaceId>> jvface;
  std::vector<VertexId> jblocked;
  std::vector<VertexId> junblocked;
  std::size_t mark_faces = 0, mark_vertices = 0;

  void begin() {
    journal_on = true;
    jfaces.clear();
    jvface.clear();
    jblocked.clear();
    junblocked.clear();
    mark_faces = tri.size();
    mark_vertices = pos.size();
  }
  void commit() { journal_on = false; }
  void rollback();
  void touch(FaceId f) {
    if (journal_on && f < mark_faces)
      jfaces.push_back(FaceRecord{f,
                                  tri[f],
                                  {opp[3 * f], opp[3 * f + 1], opp[3 * f + 2]},
                                  {label[3 * f], label[3 * f + 1], label[3 * f + 2]}});
  }
  void set_vface(VertexId v, FaceId f) {
    if (journal_on && v < mark_vertices) jvface.emplace_back(v, vface[v]);
    vface[v] = f;
  }
  void block(VertexId v) {
    if (blocked[v]) return;
    blocked[v] = 1;
    if (journal_on && v < mark_vertices) jblocked.push_back(v);
  }
  void unblock(VertexId v) {
    if (!blocked[v]) return;
    blocked[v] = 0;
    if (journal_on && v < mark_vertices) junblocked.push_back(v);
  }
  void set_label(std::uint32_t h, std::int32_t l) {
    touch(h / 3);
    label[h] = l;
  }

  // Barycentric coordinates of a located vertex in original face f.
  std::array<double, 3> bary_in(FaceId f, const Location& l) const {
    std::array<double, 3> r{};
    const Triangle& t = orig_tri[f];
    switch (l.kind) {
      case Location::Kind::vertex:
        for (int k = 0; k < 3; ++k)
          if (t[k] == l.a) r[k] = 1;
        break;
      case Location::Kind::edge:
        for (int k = 0; k < 3; ++k) {
          if (t[k] == l.a) r[k] = 1 - l.t;
          if (t[k] == l.b) r[k] = l.t;
        }
        break;
      case Location::Kind::face: r = l.bary; break;
    }
    return r;
  }

  // Location of the point at parameter s along half-edge h (0 at src, 1 at dst).
  Location location_on(std::uint32_t h, double s) const;

  // Splits the edge of half-edge h at parameter s (0 at src(h)); returns the new vertex. The new
  // vertex joins the opposite corners of both faces, so it is free and adds only free spokes.
  VertexId split_edge(std::uint32_t h, double s);
};

// ---- topology of a cut surface ------------------------------------------------------------------

struct ComponentTopology {
  long long chi = 0;
  long long loops = 0;
  std::vector<std::uint64_t> corners;  // sorted (base vertex << 32 | starting path label + 1)
  bool operator==(const ComponentTopology&) const = default;
};

struct SurfaceTopology {
  std::vector<ComponentTopology> components;  // in component id order
  std::vector<std::uint32_t> face_component;
};

// Components of the whole cut surface (faces joined across uncut edges) with their topology.
// base_id(v): index of v as a base vertex, or kNone.
SurfaceTopology cut_topology(const CutMesh& m, const std::function<std::uint32_t(VertexId)>& base_id);

// ---- edge-graph shortest paths on the cut surface -----------------------------------------------

struct DijkstraWorkspace {
  std::vector<double> dist;
  std::vector<VertexId> pred;
  std::vector<VertexId> touched;
  std::vector<Spoke> spokes;
  void ensure(std::size_t n) {
    if (dist.size() < n) {
      dist.resize(n, kInf);
      pred.resize(n, kNone);
    }
  }
  void reset() {
    for (VertexId v : touched) {
      dist[v] = kInf;
      pred[v] = kNone;
    }
    touched.clear();
  }
};

inline bool contains(const std::vector<VertexId>& v, VertexId x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

// Shortest edge path from a (leaving through a neighbour in allowed_a) to b (arriving from a
// neighbour in allowed_b) through free vertices only; cells (if not empty) restricts the free
// vertices to those decimation-forest regions.
bool trace_edge_path(const CutMesh& m, VertexId a, const std::vector<VertexId>& allowed_a, VertexId b,
                     const std::vector<VertexId>& allowed_b, const std::vector<VertexId>& cells,
                     DijkstraWorkspace& ws, std::vector<VertexId>& path);

// ---- the layout builder -------------------------------------------------------------------------

struct BaseEdge {
  VertexId a = kNone, b = kNone;         // original ids, a < b
  std::uint32_t ca = kNone, cb = kNone;  // compact base ids
  FaceId left = kNone, right = kNone;    // base faces holding a -> b and b -> a
  bool boundary = false;
  bool fixed = false;  // boundary, or a given chain (LayoutInput::fixed_paths): never traced or re-cut
  double length = 0;
};

// Outcome of inserting a geodesic (insert_geodesic's reason).
inline constexpr int kAccepted = 0;
inline constexpr int kUnavailable = 1;    // the polyline could not be located on the cut mesh
inline constexpr int kRefusedCut = 2;     // it touches or crosses the cut, or another base vertex
inline constexpr int kRefusedSector = 3;  // it leaves or arrives in the wrong sector

// Barycentric coordinates below this (in units of the face being tested) count as zero: a point
// of the geodesic lies on that face's edge. Far below any edge-parameter snap, far above rounding
// of coordinates that are themselves computed from edge parameters.
inline constexpr double kOnEdge = 1e-9;

// An internal error (code layout_internal): a broken invariant of the construction.
Error internal_error(const std::string& what);

// Scratch of one square-map build: union-face flags and local vertex indices (all clear between
// builds), spokes.
struct RecutScratch {
  std::vector<std::uint8_t> in_union;
  std::vector<std::int64_t> local_of;
  std::vector<Spoke> spokes;
};

// The mean-value system mapping the two patches of a path onto the unit square (recut_along_diagonal).
struct SquareSystem {
  std::vector<FaceId> faces;     // the union's faces
  std::vector<VertexId> locals;  // local index -> cut-mesh vertex: the boundary loop, then the unknowns
  std::size_t first_unknown = 0;
  std::vector<double> pu, pv;  // per local index; the loop's are set, the unknowns' 0 until solved
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs_u, rhs_v;

  // Gives cut-mesh vertex v the next local index (parameters 0 until set or solved).
  void add_local(VertexId v, std::vector<std::int64_t>& local_of) {
    local_of[v] = static_cast<std::int64_t>(locals.size());
    locals.push_back(v);
    pu.push_back(0);
    pv.push_back(0);
  }
};

// A square map solved ahead of its re-cut (presolve_ahead).
struct PresolvedSquare {
  bool valid = false;   // computed and not yet used
  bool solved = false;  // solve_square_system's answer
  std::array<std::uint64_t, 2> fingerprint{};
  std::array<std::uint32_t, 2> versions{};  // patch_version_ of the path's two patches when solved
  Eigen::VectorXd su, sv;
};

class LayoutBuilder {
 public:
  LayoutBuilder(const LayoutInput& in, const LayoutOptions& opt) : in_(in), opt_(opt) {}

  Result<PatchLayout> run();

 private:
  Status setup();
  Status accept_boundary_paths();
  Status accept_fixed_paths();
  Status refine_around(VertexId v);
  Status sector(std::uint32_t e, bool at_a, std::vector<VertexId>& allowed);
  Status mark_path(std::uint32_t e, const std::vector<VertexId>& verts);
  void mark_base(std::uint32_t e, std::int32_t value);
  bool topology_ok(std::uint32_t e, const std::vector<VertexId>& verts);
  // Scratch of topology_ok: face flags (all zero between calls) and the faces grown.
  std::vector<std::uint8_t> side_, base_side_;
  std::array<std::vector<FaceId>, 2> visited_, base_visited_;
  Result<bool> try_edge(std::uint32_t e);
  Result<bool> keep_if_topology_ok(std::uint32_t e, const std::vector<VertexId>& verts,
                                   LayoutPath::Kind kind);
  Status commit_path(std::uint32_t e, std::vector<VertexId> verts, LayoutPath::Kind kind);
  Status rip_up_around(const std::vector<std::uint32_t>& stuck, std::vector<std::uint32_t>& ripped);
  Result<PatchLayout> extract();
  Status compute_geodesics();
  Status insert_geodesic(std::uint32_t e, std::vector<VertexId>& verts, int& reason) {
    return insert_polyline(e, geodesic_[e], verts, reason);
  }
  Status insert_polyline(std::uint32_t e, const std::vector<SurfacePoint>& g, std::vector<VertexId>& verts,
                         int& reason);
  Result<bool> try_straightened(std::uint32_t e, const std::vector<VertexId>& edge_path);
  // What a re-cut must achieve to be kept (see recut_along_diagonal).
  enum class RecutGoal { keep_corners, open_thin, narrow_wide, straighten };
  Result<bool> recut_along_diagonal(std::uint32_t e, RecutGoal goal);
  Result<bool> build_square_system(std::uint32_t e, RecutScratch& scratch, SquareSystem& sq) const;
  void presolve_ahead(std::size_t i, std::size_t count,
                      const std::function<std::uint32_t(std::size_t)>& expected);
  bool presolved_current(std::uint32_t e) const;
  struct CornerSpan {
    double smallest = 180, widest = 0;  // degrees
  };
  CornerSpan corners_along(std::uint32_t e) const;
  CornerSpan corner_angles(VertexId v, std::uint32_t e1, std::uint32_t e2) const;
  Vec3 path_midpoint(std::uint32_t e) const;
  double middle_quality(FaceId f) const;
  Status recut_bulging_sides();
  Status recut_bad_corners();
  // Built by compute_geodesics (or by the first straightening) unless the caller gave one, and
  // reused by try_straightened.
  std::unique_ptr<GeodesicSolver> own_solver_;
  // The solver on the original: the caller's (LayoutInput::geodesic_solver) or one built here
  // on first use.
  GeodesicSolver& solver() {
    if (in_.geodesic_solver != nullptr) return *in_.geodesic_solver;
    if (!own_solver_) own_solver_ = std::make_unique<GeodesicSolver>(*in_.original);
    return *own_solver_;
  }
  FaceId refused_face_ = kNone;  // original face where insert_polyline met the cut, if it did

  // Union-find over base vertices joined by accepted paths.
  std::uint32_t cut_component(std::uint32_t c) {
    while (cut_uf_[c] != c) c = cut_uf_[c] = cut_uf_[cut_uf_[c]];
    return c;
  }
  std::vector<std::uint32_t> cut_uf_;

  std::uint32_t base_id(VertexId v) const { return v < compact_.size() ? compact_[v] : kNone; }

  const LayoutInput& in_;
  const LayoutOptions& opt_;
  std::size_t n_orig_ = 0;
  CutMesh cut_;
  CutMesh base_;                         // base mesh over compact ids, labels = accepted edge ids
  std::vector<VertexId> base_vertices_;  // compact -> original id
  std::vector<std::uint32_t> compact_;   // original id -> compact (kNone for non-base)
  std::vector<BaseEdge> edges_;
  std::unordered_map<std::uint64_t, std::uint32_t> edge_index_;  // (ca, cb) sorted -> edge
  std::vector<std::uint8_t> accepted_;
  std::vector<std::uint8_t> straightened_,
      forest_restricted_;  // per edge: how its path was found (for the counts)
  std::vector<LayoutPath> paths_;
  LayoutStats stats_;
  DijkstraWorkspace ws_;
  std::vector<Spoke> scratch_;
  // Scratch of recut_along_diagonal (flags all clear between calls).
  RecutScratch recut_;
  // presolve_ahead's solutions, per edge (empty until the first), and per base face a count of the
  // re-cuts committed on its patch.
  std::vector<PresolvedSquare> presolved_;
  std::vector<std::uint32_t> patch_version_;
  std::vector<RecutScratch> presolve_scratch_;
  std::vector<std::vector<SurfacePoint>> geodesic_;  // per edge, original-mesh points, a -> b

  std::uint32_t edge_of(std::uint32_t ca, std::uint32_t cb) const {
    const std::uint64_t key = (std::uint64_t{std::min(ca, cb)} << 32) | std::max(ca, cb);
    auto it = edge_index_.find(key);
    return it == edge_index_.end() ? kNone : it->second;
  }
};

}  // namespace pdemesh::layout_detail
