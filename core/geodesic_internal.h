// Internal to the exact geodesics (core/geodesic*.cpp): the solver's state and the declarations
// of its parts, shared by the files that implement them. Conventions and papers: core/geodesic.cpp.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <new>
#include <utility>
#include <vector>

#include "core/geodesic.h"
#include "core/geodesic_containers.h"

namespace pdemesh::geodesic {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

// Angular slack (radians) by which a window's visibility cone is widened when it is propagated.
// Without it, a ray that passes exactly through a vertex (every ray of a regular grid does) can
// miss the vertex in both neighbouring windows by one rounding error. A point taken in by the slack
// gets the straight distance from the source instead of the path bent by < 1e-10 at the window's
// end: a relative error of order 1e-20, far below anything measurable.
constexpr double kConeSlack = 1e-10;
// A face is degenerate when twice its area is below this fraction of its longest edge squared;
// angles there mean nothing, so its vertices become pseudo-sources (always correct, costs a little).
constexpr double kDegenerateArea = 1e-12;
// Windows narrower than this fraction of their edge are dropped: they cannot hold a vertex that a
// neighbouring (slack-widened) window does not also cover.
constexpr double kMinWidth = 1e-12;
// A new window replaces an old one only where it is shorter by this relative amount. Equal
// distances arrive by several routes (symmetric meshes, rays along edges); keeping the old window
// there stops the same front from being propagated again and again.
constexpr double kTrimTolerance = 1e-13;
// A window whose end lies within this fraction of the edge length of a vertex sets that vertex.
constexpr double kEndpointTolerance = 1e-10;

constexpr std::uint32_t kVertexEventBit = 0x80000000u;
constexpr std::uint32_t kNoWindow = 0xFFFFFFFFu;

struct Vec2 {
  double x = 0, y = 0;
};
inline Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
inline Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
inline Vec2 operator*(Vec2 a, double s) { return {a.x * s, a.y * s}; }
inline double cross2(Vec2 a, Vec2 b) { return a.x * b.y - a.y * b.x; }
inline double dot2(Vec2 a, Vec2 b) { return a.x * b.x + a.y * b.y; }
// Plain square root of the sum of squares: std::hypot guards against overflow that mesh
// coordinates never reach, and it was a third of the propagation time. Both are within an ulp.
inline double len2(double x, double y) { return std::sqrt(x * x + y * y); }
inline double norm2(Vec2 a) { return len2(a.x, a.y); }

enum VertexFlag : std::uint8_t { kBoundary = 1, kSaddle = 2, kDegenerate = 4 };

struct Edge {
  std::array<VertexId, 2> v{kInvalidId, kInvalidId};
  std::array<FaceId, 2> f{kInvalidId, kInvalidId};
  std::array<VertexId, 2> opp{kInvalidId, kInvalidId};  // vertex of f[k] not on the edge
  double length = 0;
};

struct Window {
  double b0 = 0, b1 = 0;
  double sx = 0, sy = 0;
  double sigma = 0;
  std::uint32_t edge = 0;
  std::uint32_t version = 0;
  VertexId origin = kInvalidId;  // pseudo-source vertex; kInvalidId: the point source
  std::uint8_t side = 0;
  bool alive = false;
  bool queued = false;  // still to be propagated
};

// How a vertex got its distance.
struct Record {
  enum Kind : std::uint8_t { none, source, window, direct };
  Kind kind = none;
  std::uint8_t window_side = 0;  // the window's target side on `edge`
  std::uint8_t start_side = 0;   // face of `edge` where the walk from the vertex starts
  std::uint32_t edge = kInvalidId;
  VertexId origin = kInvalidId;  // window's origin, or for `direct` the vertex reached (or source)
  double sx = 0, sy = 0;
};

struct FanEntry {
  FaceId face = kInvalidId;
  VertexId first = kInvalidId;   // the fan edge (v, first) starts this face's angular range
  VertexId second = kInvalidId;  // and (v, second) ends it
  double start = 0, angle = 0;
  // The face laid out around v: `first` at (l1, 0), `second` at q (angle `angle` from it); a
  // pseudo-source clips its shadow against them at every emission.
  double l1 = 0;
  Vec2 q{};
};

inline double window_distance(const Window& w, double x) { return w.sigma + len2(x - w.sx, w.sy); }
inline double window_key(const Window& w) {
  if (w.sx >= w.b0 && w.sx <= w.b1) return w.sigma + w.sy;
  return w.sigma + std::min(len2(w.b0 - w.sx, w.sy), len2(w.b1 - w.sx, w.sy));
}

// An entry of insert()'s replacement list, with the start it is sorted by.
struct ReplEntry {
  double b0;
  SlotEntry e;
};
// An edge's run: `count` entries at `run`, room for SlotArena::capacity(cap_class).
struct EdgeSlot {
  SlotEntry* run = nullptr;
  std::uint32_t count = 0;
  std::uint8_t cap_class = 0;
  bool retired = false;  // the front has passed: its windows are freed
  // Largest distance of any window inserted on the edge (at its ends; a window's distance is
  // convex): trimming keeps the smaller distance, so the edge's field never exceeds it. Once
  // retired: the bound of the whole field, gaps included (field_bound).
  double max_distance = 0;
};

// Window storage in fixed-size chunks: a full propagation creates over a million windows, and a
// growing std::vector copied all of them at every doubling (and touched twice the memory). Chunks
// are kept across queries, so repeated queries reuse the memory. A chunk is one 2 MiB huge page
// where the kernel allows it: first-touch page faults were a tenth of a full propagation.
class WindowPool {
 public:
  static constexpr std::uint32_t kShift = 15, kChunk = 1u << kShift, kMask = kChunk - 1;
  static constexpr std::size_t kChunkBytes = std::size_t{kChunk} * sizeof(Window);
  WindowPool() = default;
  WindowPool(const WindowPool&) = delete;
  WindowPool& operator=(const WindowPool&) = delete;
  ~WindowPool() {
    for (Window* c : chunks_) std::free(c);
  }
  Window& operator[](std::uint32_t id) { return chunks_[id >> kShift][id & kMask]; }
  const Window& operator[](std::uint32_t id) const { return chunks_[id >> kShift][id & kMask]; }
  std::size_t size() const { return size_; }
  void clear() { size_ = 0; }
  void push_back(const Window& w) {
    if ((size_ >> kShift) >= chunks_.size())
      chunks_.push_back(static_cast<Window*>(allocate_huge_pages(kChunkBytes)));
    Window* slot = &chunks_[size_ >> kShift][size_ & kMask];
    new (slot) Window(w);
    ++size_;
  }

 private:
  std::vector<Window*> chunks_;
  std::size_t size_ = 0;
};

// A window crossing its face, unfolded in its edge's frame: the face's corners (v[0], v[1], the
// opposite vertex), the source s = (sx, -sy), the directions from s to the window's ends and
// their lengths, and the distances from s to the three corners.
struct Crossing {
  Vec2 a2, b2, c2, s, d0, d1;
  double nd0, nd1, ra, rb, rc;
  // A neighbour on the same side that touches the window at b0 (b1) and whose boundary ray there
  // points away from the window's cone: the wedge between the two rays (e0 or e1 their
  // directions) is covered by neither, so the window's cone is widened over it.
  bool gap0 = false, gap1 = false;
  Vec2 e0{}, e1{};
};

// The solver: the mesh precomputation, the state of the last query and the methods working on
// them (GeodesicSolver::Impl is this type). A member declared `inline` without a body here is
// defined in, and used only by, the file of its section. The keyword (always_inline where the
// compiler's size limits still refused) keeps these inlined into their callers as when the solver
// was one class in one file, whose members had internal linkage: without it the windows method ran
// 9 % more instructions (callgrind, bench_geodesic).
struct Solver {
  // ---- mesh precomputation (core/geodesic_mesh.cpp) ----
  BigVector<Vec3> pos;
  BigVector<Triangle> faces;
  std::vector<std::uint8_t> face_ok;  // false: repeated index, ignored
  BigVector<Edge> edges;
  BigVector<std::array<std::uint32_t, 3>> face_edges;  // edge of corners (i, i+1)
  // Per edge and side: the opposite vertex in the edge's frame (v[0] at the origin, v[1] on +x),
  // at y >= 0; every propagated window needs it.
  BigVector<std::array<Vec2, 2>> opp2;
  std::vector<std::uint32_t> vf_offset;
  BigVector<std::uint32_t> vf_faces;  // vertex -> incident faces
  // Vertex -> incident edges, with the far vertex and the length inline (the edge-graph search
  // then reads one packed list per vertex).
  struct VertexEdge {
    double length;
    VertexId other;
    std::uint32_t edge;
  };
  std::vector<std::uint32_t> ve_offset;
  BigVector<VertexEdge> ve_edges;
  std::vector<std::uint8_t> vflags;
  // Ordered fans of the saddle and boundary vertices (empty when the fan is not one strip).
  std::vector<std::uint32_t> fan_offset;
  BigVector<FanEntry> fan;
  std::vector<std::uint8_t> fan_closed;
  BigVector<std::array<double, 3>> corner_angles;  // build() scratch
  double tiny_edge = 0;
  // Retiring: how far the front moves before an edge whose field has no bound yet (a window
  // still queued, a gap next to an unreached vertex) is looked at again: the mean edge length.
  double retry_step = 0;
  std::size_t boundary_edges = 0, saddles = 0, pseudo_count = 0;
  Status status;

  explicit Solver(const TriangleMesh& mesh);
  explicit Solver(const Solver& o);  // the precomputation only, no query state
  void build(const TriangleMesh& mesh);
  void build_fans();
  static VertexId third_vertex(const Triangle& t, VertexId a, VertexId b);
  FaceId face_across(FaceId g, VertexId a, VertexId b) const;
  std::uint32_t find_edge(VertexId a, VertexId b) const;

  // ---- per query ----
  bool has_run = false;
  bool last_targets_final = false;  // targets_only query: its targets are final (not only <= settled)
  SurfacePoint source_point;
  std::array<FaceId, 2> source_faces{kInvalidId, kInvalidId};
  BigVector<double> dist;
  BigVector<Record> rec;
  BigVector<double> event_key;       // key of the latest pseudo-source event pushed per vertex
  std::vector<std::uint8_t> pseudo;  // effective pseudo-source flag (mesh flags + face mask)
  std::vector<std::uint8_t> is_target;
  std::vector<VertexId> targets_set;  // the flags set in is_target, cleared by the next query
  // Per-vertex state is reset only where the previous query wrote it: a vertex is "touched" the
  // first time a query offers it a distance (vstamp == query_stamp), which also decides its
  // effective pseudo-source flag under the face mask.
  BigVector<std::uint32_t> vstamp;
  std::uint32_t query_stamp = 0;
  std::vector<VertexId> touched_vertices;
  // Face mask: none, the dense per-face flags, or the listed faces stamped in fstamp.
  enum class Mask : std::uint8_t { none, dense, list };
  Mask mask = Mask::none;
  BigVector<std::uint32_t> fstamp;
  std::uint32_t face_stamp = 0;
  double last_max_distance = kInf;
  std::vector<std::uint8_t> tied;  // pseudo-source reached by several shortest geodesics
  WindowPool windows;
  std::vector<std::uint32_t> free_windows;
  BigVector<EdgeSlot> edge_slot;
  SlotArena slot_arena;
  std::vector<ReplEntry> slot_scratch;  // insert(): the replacement of the entries it overlapped
  std::vector<std::uint32_t> touched_edges;
  RadixQueue heap;
  // Edges that hold windows, by the distance at which they may be retired (its keys rise with the
  // front, so the window queue's kind of queue fits).
  RadixQueue retire_queue;  // entries: (distance, edge, 0)
  std::size_t retired_edges = 0, retire_fallbacks = 0;
  bool retiring = true;  // GeodesicOptions::retire_passed_edges
  std::vector<Window> split_scratch;
  Intervals wins_scratch;
  const std::vector<std::uint8_t>* allowed = nullptr;  // Mask::dense
  bool targets_dirty = false;
  // The stop bounds of the query: the loop stops at the first key above max_distance or at or
  // above the farthest target's distance, so a window whose smallest distance is already beyond
  // them is never propagated. It is not inserted either (exact: it could only trim other windows
  // where they are beyond the bound too); `pruned` remembers that the front did not run out.
  const std::vector<VertexId>* targets_now = nullptr;
  double target_max = kInf;
  double max_distance_now = kInf;
  bool pruned = false;
  // targets_only: per target, the best known distance (edge-graph seed, then the windows').
  bool targets_only = false;
  std::vector<double> target_ub;
  std::size_t ellipse_first = 0;  // off_every_ellipse: the target tried first
  BigVector<double> graph_dist;   // edge-graph search scratch, reset through graph_touched
  std::vector<VertexId> graph_touched;
  std::vector<std::pair<double, VertexId>> graph_queue;  // its heap, kept for the capacity
  std::size_t alive_windows = 0;
  GeodesicResult stats;
  double settled = 0;
  bool complete = false;

  // For a face known to exist and be usable.
  bool mask_allows(FaceId f) const {
    switch (mask) {
      case Mask::none: return true;
      case Mask::dense: return (*allowed)[f] != 0;
      case Mask::list: return fstamp[f] == face_stamp;
    }
    return true;
  }
  bool face_allowed(FaceId f) const { return f != kInvalidId && face_ok[f] && mask_allows(f); }

  // ---- one query: checks, reset, the method's run, the result (core/geodesic.cpp) ----
  Result<GeodesicResult> run(const SurfacePoint& src, const GeodesicOptions& options);
  GeodesicResult finish(const GeodesicOptions& options, std::chrono::steady_clock::time_point t_start);

  // ---- vertex distances and records, pseudo-sources: both methods (core/geodesic_vertices.cpp) ----
  void touch(VertexId v);
  void offer(VertexId v, double d, const Record& r);
  inline bool distinct_directions(VertexId v, const Record& a, const Record& b) const;
  bool incoming_angle(VertexId v, const Record& r, double& theta) const;
  // A face laid out in a window's edge frame: corners and their 2D positions.
  struct WalkFace {
    FaceId f = kInvalidId;
    std::array<VertexId, 3> c{};
    std::array<Vec2, 3> p{};
  };
  bool start_face(const Record& r, WalkFace& wf) const;  // defined below: the path walk uses it too
  Record window_record(const Window& w, std::uint8_t start_side) const {
    Record r;
    r.kind = Record::window;
    r.window_side = w.side;
    r.start_side = start_side;
    r.edge = w.edge;
    r.origin = w.origin;
    r.sx = w.sx;
    r.sy = w.sy;
    return r;
  }
  static Record direct_record(VertexId from) {
    Record r;
    r.kind = Record::direct;
    r.origin = from;
    return r;
  }
  void emit(VertexId v);
  inline FaceId on_far_edge_line(FaceId g, std::uint32_t far_edge, VertexId v) const;
  void emit_window_from_point(std::uint32_t edge_id, FaceId g, const Vec3& p, double sigma, VertexId origin,
                              double t0, double t1);
  inline bool window_from_point(std::uint32_t edge_id, FaceId g, const Vec3& p, double sigma, VertexId origin,
                                double t0, double t1, Window& w) const;

  // ---- dominance by an edge's end vertices: both methods (their kernels: core/geodesic_kernels.h) ----
  // A window is useless when a path through one end vertex and then along the edge is shorter
  // at every point. D(x) - x is non-increasing, so comparing at the far end suffices (and alike
  // for the other vertex).
  bool dominated(const Window& w) const {
    return dominated(w, window_distance(w, w.b0), window_distance(w, w.b1));
  }
  // The same with the window's distances at b0 and b1 given.
  bool dominated(const Window& w, double d0, double d1) const {
    return dominated(edges[w.edge], w.b0, w.b1, d0, d1);
  }
  // The same for the piece [b0, b1] of a window on e.
  bool dominated(const Edge& e, double b0, double b1, double d0, double d1) const {
    const double tol = kTrimTolerance * (d0 + d1 + e.length);
    if (d1 > dist[e.v[0]] + b1 + tol) return true;
    if (d0 > dist[e.v[1]] + (e.length - b0) + tol) return true;
    return false;
  }

  // ---- the windows method (core/geodesic_windows.cpp) ----
  void windows_run(const GeodesicOptions& options);
  void insert(Window w);
  [[gnu::always_inline]] void push_window(std::uint32_t id) {
    heap.push({window_key(windows[id]), id, windows[id].version});
  }
  inline std::uint32_t new_window(const Window& w);
  [[gnu::always_inline]] inline void splice_entries(std::uint32_t edge, std::uint32_t first,
                                                    std::uint32_t stop, const std::vector<ReplEntry>& repl);
  inline double target_bound();
  inline bool beyond_bounds(double key);
  void seed_target_bounds(VertexId source);
  // targets_only: no target can be reached through w faster than it already is.
  bool off_every_ellipse(const Window& w) { return off_every_ellipse(w, window_key(w)); }
  bool off_every_ellipse(const Window& w, double key);
  void propagate_window(std::uint32_t id);
  inline void find_gaps(std::uint32_t id, const Window& w, Crossing& cr) const;
  inline bool child_window(const Window& w, const Crossing& cr, FaceId f, std::uint32_t ce_id,
                           Window& child) const;
  void retire_passed_edges(double front);
  inline double field_bound(std::uint32_t e) const;

  // ---- the front method (core/geodesic_front.cpp) ----
  struct FrontList {
    std::uint32_t head = kNoWindow, tail = kNoWindow;
    bool queued = false;  // waits in front_fifo
  };
  // A window of a crossing list, trimmed to [b0, b1]: the geometry stays in the pool (`id`). r0, r1:
  // the distances from its source to b0 and b1 (each is needed three times, and square roots were
  // a large part of a crossing).
  struct FrontPiece {
    double b0, b1, r0, r1;
    std::uint32_t id;
  };
  // A piece that crosses, with its window's geometry (the window's slot is freed before the
  // children are made, so that they take slots that are still in cache).
  struct FrontItem {
    std::uint32_t id;  // in front_pieces
    std::uint32_t window;
    double nd0, nd1, rc;  // distances from the source to the window's ends and to c
    double sx, sy, sigma;
    VertexId origin;
  };
  BigVector<std::array<FrontList, 2>> front_lists;  // per edge and side
  // Per edge: bit k set when list k holds windows that wait for a settled end (a byte per edge
  // stays in cache; testing the lists themselves at every settled vertex missed it).
  std::vector<std::uint8_t> front_waiting;
  std::vector<std::uint8_t> front_settled;
  std::vector<std::uint32_t> front_fifo;  // lists that may cross (edge * 2 + side)
  std::size_t front_fifo_next = 0;
  std::vector<VertexId> front_reemit;  // settled pseudo-sources that got shorter
  bool front_mode = false;             // offer() and emit() work the front method's way
  PodVector<FrontItem> front_items;
  // The lists' links, by window id: apart from the windows (64 bytes each), so that walking a list
  // reads a few packed words instead of missing the cache at every window.
  std::vector<std::uint32_t> front_next;
  std::vector<std::array<double, 2>> front_r;  // per window id: FrontPiece's r0, r1 for the whole window
  PodVector<std::uint32_t> front_ids;          // front_cross() scratch
  PodVector<FrontPiece> front_pieces, front_repl;

  // The front method's windows: few are alive at once (those waiting in lists), so a flat pool
  // with a free list, indexed directly, beats the windows method's chunked one.
  std::vector<Window> front_pool;
  std::vector<std::uint32_t> front_free_ids;
  Window& fwin(std::uint32_t id) { return front_pool[id]; }
  const Window& fwin(std::uint32_t id) const { return front_pool[id]; }
  inline std::uint32_t front_new(const Window& w);
  inline void front_free(std::uint32_t id);
  void front_append(Window w, VertexId known = kInvalidId, VertexId known2 = kInvalidId);
  inline void front_trim(const PodVector<std::uint32_t>& ids, double len, PodVector<FrontPiece>& pieces);
  void front_cross(std::uint32_t eid, int side);
  void front_run(VertexId source, std::size_t max_windows);

  // ---- path tracing (core/geodesic_trace.cpp) ----
  static void append(std::vector<SurfacePoint>& path, const SurfacePoint& p);
  static inline bool point_in_face(const WalkFace& wf, Vec2 p, double tol);
  inline bool walk(VertexId from, const Record& r, std::vector<SurfacePoint>& path) const;
  Result<std::vector<SurfacePoint>> trace(VertexId target) const;
};

// The face a window record starts in, in that window's frame (edge v0 -> v1 along +x, the
// source at (sx, -sy)); false when that side of the edge has no face.
inline bool Solver::start_face(const Record& r, WalkFace& wf) const {
  const Edge& e = edges[r.edge];
  const FaceId f0 = e.f[r.start_side];
  if (f0 == kInvalidId) return false;
  // opp2 holds the opposite vertex in this frame, computed as (dot(ao, u), |u x ao|) (records
  // exist only on edges longer than tiny_edge, where opp2 is set).
  const Vec2 o = opp2[r.edge][r.start_side];
  wf.f = f0;
  for (int k = 0; k < 3; ++k) {
    const VertexId v = faces[f0][k];
    wf.c[k] = v;
    if (v == e.v[0])
      wf.p[k] = {0, 0};
    else if (v == e.v[1])
      wf.p[k] = {e.length, 0};
    else
      wf.p[k] = {o.x, r.start_side == r.window_side ? o.y : -o.y};
  }
  return true;
}

}  // namespace pdemesh::geodesic
