// Base mesh by decimation: PIPELINE.md §1, after He et al., "Constructing Subdivision Connectivity
// Mesh via PDE Parameterization", §2.1 (weight eq. 5 with the indices fixed, quality eq. 6, levels
// of freezing, topology-preserving refusal rules).
//
// Data structure: a compact half-edge mesh on flat arrays. Half-edge h = 3 * face + corner runs
// from t[corner] to t[corner + 1] of its face's record, which also holds its twin (kNone on the
// boundary); vout[x] is one outgoing half-edge of x, and for a boundary vertex the clockwise-most
// one (the outgoing boundary half-edge), so one counter-clockwise sweep visits all faces of x. A
// collapse only relabels corners, glues the twins of the two dead faces and fixes three vout
// entries: no allocation, no std::set/map in the loop (rejected alternative: per-vertex face
// lists, which need merging on every collapse). The loop is bound by memory latency (the heap
// order visits the mesh at random): a face's data sits in one cache line, a vertex's sweep is
// cached in one line until its faces change, and the big arrays use huge pages. On the dragon
// these took the strict decimation from 5.8 to about 3.3-3.7 s CPU with bit-identical bases
// (rejected: a Morton-order relabelling of the mesh, within the noise once a face is one line;
// a 4-ary heap, no faster and it changes the order among equal weights on fandisk).
//
// Candidates live in a binary heap with lazy invalidation: an entry for u -> v carries the
// version stamp of u; whenever the 1-ring of a vertex changes its stamp is bumped and its
// candidates are pushed again, so stale entries are recognised and skipped at pop time.
// (Rejected: re-evaluating a stale entry only when it reaches the top, one evaluation per
// vertex however often it was touched: no faster on the dragon, and the late entries changed
// the bunny_hr base enough to change its layout.)
#include "core/decimate.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <numeric>
#include <tuple>
#include <unordered_map>
#include <vector>

#include "core/huge_pages.h"
#include "core/normals.h"
#include "core/parallel.h"

namespace pdemesh {
namespace {

constexpr std::uint32_t kNone = kInvalidId;
constexpr double kPi = 3.14159265358979323846;
// Faces with Q below this are slivers (about a 1:40 aspect ratio) whose normals are too noisy to
// bound the turn of; found in marching-cubes scans such as the dragon.
constexpr double kSliverQuality = 0.05;
// Bounds tried in turn when a component can go no further above its target. On a marching-cubes
// scan (the dragon) the slivers pin their neighbourhoods at min_quality 0.25: 871k faces stop at
// 14,320; lowering only the quality floor stops at 4,364, the normal bounds block the rest.
// Each stage still never makes the local worst Q worse than min(floor, what was there); the
// stages only start once the strict bounds are exhausted, so well-shaped inputs never see them.
// The link, valence, boundary and topology rules are never relaxed.
struct RelaxedStage {
  double min_quality;
  double max_normal_change_deg;  // never below the option's own bound
  // Per-corner bound against the original vertex normals, never below the option's own. A new
  // face must in every stage still face the way of the sum of its corners' original normals
  // (what "flipped" means for the base mesh), so thin parts (the dragon's claws) cannot fold.
  double max_original_normal_deviation_deg;
};
constexpr RelaxedStage kRelaxedStages[] = {{0.15, 0, 0},  {0.08, 0, 0},  {0.04, 0, 0},   {0.02, 0, 0},
                                           {0.01, 0, 0},  {0.0, 0, 0},   {0.0, 90, 0},   {0.0, 120, 120},
                                           {0.0, 120, 150}, {0.0, 120, 180}};

// Rounds of tree moves, each followed by base flips (a move can make a flip worthwhile and back).
constexpr int kMoveRounds = 3;

// The large arrays the collapse loop reads at random (face records, sweep cache, heap) are on
// huge pages from 256 KiB up (core/huge_pages.h): a random access rarely misses the TLB (4 KiB
// pages: the dragon's 56 MB of face records span 14k pages, far beyond the TLB) and the first
// touch faults once per 2 MiB. Also the build's per-half-edge arrays and the original normals: on
// this (virtual) machine a 4 KiB page fault costs about 6 us, and bunny_hr's 1,480 faults in the
// decimation were 9 ms of its 0.14 s (now 390).
template <class T>
using BigVector = HugePageVector<T, std::size_t{256} << 10>;

inline std::uint32_t next_he(std::uint32_t h) { return h % 3 == 2 ? h - 2 : h + 1; }
inline std::uint32_t prev_he(std::uint32_t h) { return h % 3 == 0 ? h + 2 : h - 1; }

struct Candidate {
  double weight;       // paper eq. 5
  float tie;           // |u - v| * deg(u)^2: orders the many zero-weight (flat) candidates
  std::uint32_t code;  // half-edge * 2 + direction (1: u = to(h), only for boundary half-edges)
  VertexId u;
  std::uint32_t stamp;  // stamp of u when the entry was made
};

// std heap functions build a max-heap; this "greater" order turns it into a min-heap.
struct LaterFirst {
  bool operator()(const Candidate& a, const Candidate& b) const {
    return a.weight > b.weight || (a.weight == b.weight && a.tie > b.tie);
  }
};

enum class Refusal { none, link, quality, normal, boundary, valence, topology_minimum };

// Fewest vertices a closed surface of genus g can be triangulated with (Heawood bound; 4 for the
// sphere: the tetrahedron).
std::size_t min_vertices_closed(int genus) {
  if (genus <= 0) return 4;
  return static_cast<std::size_t>(std::ceil((7.0 + std::sqrt(1.0 + 48.0 * genus)) / 2.0));
}

struct Component {
  std::size_t vertices = 0;
  std::size_t faces = 0;
  std::size_t edges = 0;
  std::size_t loops = 0;
  int genus = 0;
  std::size_t min_vertices = 3;
  std::size_t target = 0;
};

// result.forest_root_base from result.collapsed_into and result.original_to_base, for the vertices
// marked used (those of some face; the others stay kInvalidId).
void find_forest_roots(const std::vector<std::uint8_t>& used, DecimateResult& result) {
  const std::size_t nv = used.size();
  result.forest_root_base.assign(nv, kNone);
  // Roots are found by walking the chain; memoising each resolved vertex keeps this linear.
  std::vector<VertexId> root(nv, kNone);
  std::vector<VertexId> path;
  for (VertexId x = 0; x < nv; ++x) {
    if (!used[x]) continue;
    VertexId y = x;
    path.clear();
    while (root[y] == kNone && result.collapsed_into[y] != kNone) {
      path.push_back(y);
      y = result.collapsed_into[y];
    }
    const VertexId r = root[y] != kNone ? root[y] : y;
    root[y] = r;
    for (VertexId p : path) root[p] = r;
    result.forest_root_base[x] = result.original_to_base[r];
  }
}

class Decimator {
 public:
  Decimator(const TriangleMesh& mesh, const DecimateOptions& options)
      : pos_(mesh.positions), opt_(options) {
    fr_.resize(mesh.faces.size());
    for (std::size_t f = 0; f < fr_.size(); ++f) fr_[f].t = mesh.faces[f];
  }

  Status build();
  void run(std::size_t target_total, DecimateResult& result);
  void assemble(DecimateResult& result) const;
  const BigVector<Vec3>& original_normals() const { return orig_vnormal_; }
  int total_genus() const {
    int g = 0;
    for (const Component& c : comps_) g += c.genus;
    return g;
  }

  // For the split decimation (decimate_in_halves), called between build() and run().
  // Pinned vertices are never removed nor collapsed into, and keep 2 faces on their side as if
  // they were interior: they are a half's seam, whose other side another Decimator changes.
  void pin(std::vector<std::uint8_t> pinned) { pinned_ = std::move(pinned); }
  // The original surface's vertex normals (a half sees only its side of a seam vertex's faces;
  // the seam's mesh only the base faces).
  void use_original_normals(const BigVector<Vec3>& normals, const std::vector<VertexId>& to_global) {
    for (std::size_t x = 0; x < orig_vnormal_.size(); ++x) orig_vnormal_[x] = normals[to_global[x]];
  }
  // Component targets as shares of a larger mesh: target_total * scale * faces / total_faces,
  // faces being those of the component, or per vertex those of its component in the larger mesh.
  void share_targets(std::size_t total_faces, std::size_t scale, std::vector<std::size_t> faces_of_vertex) {
    share_total_faces_ = total_faces;
    share_scale_ = scale;
    share_faces_of_vertex_ = std::move(faces_of_vertex);
  }
  // Directed edges (as original vertex ids, from << 32 | to) with no twin in this mesh.
  void twinless_half_edges(const std::vector<VertexId>& to_global, std::vector<std::uint64_t>& out) const {
    for (std::uint32_t h = 0; h < fr_.size() * 3; ++h) {
      if (twin(h) == kNone) out.push_back((std::uint64_t(to_global[from(h)]) << 32) | to_global[to(h)]);
    }
  }

 private:
  VertexId from(std::uint32_t h) const { return tri(h / 3)[h % 3]; }
  VertexId to(std::uint32_t h) const { return tri(h / 3)[(h % 3 + 1) % 3]; }
  bool is_boundary(VertexId x) const { return boundary_[x] != 0; }
  bool pinned(VertexId x) const { return !pinned_.empty() && pinned_[x] != 0; }
  bool frozen(std::uint32_t h) const {
    return fr_[h / 3].frozen == level_id_ || (twin(h) != kNone && fr_[twin(h) / 3].frozen == level_id_);
  }

  // Outgoing half-edges of x, counter-clockwise from vout[x]. The sweep is a chain of dependent
  // loads, one face record each; its result is kept per vertex (out_cache_) until a collapse or
  // flip changes the faces or twins around x.
  void gather_out(VertexId x, std::vector<std::uint32_t>& out) const {
    OutSlot& slot = out_cache_[x];
    if (slot.count != 0) {
      out.assign(slot.h, slot.h + slot.count);
      return;
    }
    out.clear();
    const std::uint32_t start = vout_[x];
    std::uint32_t h = start;
    do {
      out.push_back(h);
      const std::uint32_t o = twin(prev_he(h));
      if (o == kNone) break;
      h = o;
    } while (h != start);
    if (out.size() <= std::size(slot.h)) {
      slot.count = static_cast<std::uint32_t>(out.size());
      std::copy(out.begin(), out.end(), slot.h);
    }
  }
  void forget_out(VertexId x) { out_cache_[x].count = 0; }
  // Neighbours of x given its outgoing half-edges (the boundary adds the last one's origin).
  void gather_ring(const std::vector<std::uint32_t>& out, std::vector<VertexId>& ring) const {
    ring.clear();
    for (std::uint32_t h : out) ring.push_back(to(h));
    const std::uint32_t last_in = prev_he(out.back());
    if (twin(last_in) == kNone) ring.push_back(from(last_in));
  }
  // Makes vout[x] the outgoing boundary half-edge of a boundary vertex (interior vertices may
  // start their sweep anywhere).
  void normalize_vout(VertexId x) {
    if (!boundary_[x]) return;
    std::uint32_t h = vout_[x];
    const std::uint32_t start = h;
    while (twin(h) != kNone) {
      h = next_he(twin(h));
      if (h == start) break;
    }
    vout_[x] = h;
  }
  Vec3 face_normal_unit(std::uint32_t f) const {
    const Triangle& t = tri(f);
    return normalized(triangle_normal_unnormalized(pos_[t[0]], pos_[t[1]], pos_[t[2]]));
  }

  bool push_best(VertexId x);
  double curvature(std::size_t face1, std::size_t face2) const;
  Refusal check(VertexId u, VertexId v, std::uint32_t edge_he);
  void collapse(VertexId u, VertexId v, std::uint32_t edge_he);
  bool try_flip(std::uint32_t e1);
  std::size_t flip_sweep(const std::vector<VertexId>& vertices, bool repush);

  const std::vector<Vec3>& pos_;
  const DecimateOptions& opt_;
  // Everything a sweep around a vertex and its candidates read of a face, in one cache line: the
  // sweep is a chain of dependent loads (twin after twin), and the candidates' weights and tests
  // then read the corners, normal, freeze level and refusal stamps of the same faces.
  struct alignas(64) FaceRecord {
    Triangle t;                                     // corners; half-edge 3f + i runs t[i] -> t[i + 1]
    std::uint32_t opp[3] = {kNone, kNone, kNone};  // twin half-edges, kNone on the boundary
    std::uint32_t frozen = 0;                       // level id that froze this face's edges
    // Per half-edge: stamp of u + 1 when the collapse from(h) -> to(h) was refused.
    std::uint32_t refused[3] = {};
    Vec3 n;  // unit normal
  };
  static_assert(sizeof(FaceRecord) == 64);
  BigVector<FaceRecord> fr_;
  std::uint32_t& twin(std::uint32_t h) { return fr_[h / 3].opp[h % 3]; }
  std::uint32_t twin(std::uint32_t h) const { return fr_[h / 3].opp[h % 3]; }
  Triangle& tri(std::uint32_t f) { return fr_[f].t; }
  const Triangle& tri(std::uint32_t f) const { return fr_[f].t; }
  Vec3& nrm(std::uint32_t f) { return fr_[f].n; }
  double& fq(std::uint32_t f) { return face_q_[f]; }
  BigVector<double> face_q_;  // Q of the current faces (paper eq. 6), read by check() only
  // Refusal stamps of the reverse direction to(h) -> from(h), used by boundary half-edges only.
  BigVector<std::uint32_t> refused_reverse_;
  std::uint32_t& refused(std::uint32_t code) {
    return (code & 1) ? refused_reverse_[code / 2] : fr_[code / 6].refused[(code / 2) % 3];
  }
  std::vector<std::uint32_t> vout_;  // kNone for vertices used by no face
  std::vector<std::uint32_t> valence_;
  // Per vertex one cache line: its outgoing half-edges in gather_out's order. Only the faces
  // around u, v and the two opposite vertices change in a collapse (a ring vertex's half-edge to
  // u keeps its id and now ends at v), so most sweeps after a collapse come from here.
  struct alignas(64) OutSlot {
    std::uint32_t count = 0;  // 0: nothing cached (never swept, changed, or more than fit)
    std::uint32_t h[15];
  };
  mutable BigVector<OutSlot> out_cache_;
  // Per vertex: on the boundary. Fixed by build(): no collapse or flip changes whether a vertex
  // is on the boundary (a boundary vertex is only removed into one along a boundary edge).
  std::vector<std::uint8_t> boundary_;
  std::vector<std::uint8_t> face_alive_;
  std::vector<std::uint8_t> removed_;
  BigVector<Vec3> orig_vnormal_;  // unit area-weighted normals of the original surface
  std::vector<std::uint32_t> stamp_;
  std::vector<std::uint32_t> mark_;
  std::uint32_t mark_id_ = 0;
  std::vector<std::uint32_t> waiting_;  // per vertex: level id when it was put on deferred_
  BigVector<Candidate> heap_;
  Candidate pushed_{};  // the entry push_best pushed last
  std::vector<VertexId> deferred_;      // vertices whose candidates were all frozen this level
  std::vector<VertexId> waiting_list_;
  std::uint32_t level_id_ = 1;
  std::vector<std::uint32_t> comp_of_;  // per vertex
  std::vector<Component> comps_;
  std::vector<VertexId> collapsed_into_;
  DecimateResult::Refusals refusals_;
  double min_quality_ = 0.25;  // the quality floor of the current stage (see kRelaxedQuality)
  double normal_deg_ = 60;     // the per-collapse normal bound of the current stage
  double original_deg_ = 90;   // the original-normal bound of the current stage
  std::size_t stage_ = 0;      // next entry of kRelaxedStages
  double cos_normal_ = 0.5;
  double opt_cos_normal_ = 0.5;      // the options' own bounds, for well-shaped regions
  double opt_cos_original_ = 0.0;
  double cos_original_ = 0.0;
  double cos_corner_ = -1.0;
  // Scratch buffers reused by every candidate evaluation (no allocation in the loop).
  std::vector<std::uint32_t> out_u_, out_v_, out_x_;
  std::vector<VertexId> ring_u_, ring_v_, ring_x_;
  std::vector<Vec3> normals_u_;
  std::vector<double> gram_;  // dot products of normals_u_ (see curvature)
  std::vector<std::uint32_t> flip_work_;
  std::vector<VertexId> flip_touched_;
  // The candidates the flip sweep at a level's end pushed for the vertices it touched, which
  // all wait for that level too: the waiting list's push of such a vertex would compute the same
  // candidate again (nothing changes in between), so it pushes this copy instead.
  std::vector<Candidate> repushed_;
  std::vector<std::uint32_t> repushed_level_;  // per vertex: level id of its repushed_ entry
  std::vector<std::uint32_t> repushed_slot_;   // per vertex: index into repushed_, kNone if none
  std::vector<VertexId> ring_f_;
  std::vector<std::uint32_t> out_f_;
  double cos_flip_ = 1.0;
  std::vector<std::uint8_t> pinned_;  // per vertex (empty: none); see pin()
  std::size_t share_total_faces_ = 0;  // see share_targets(); 0: this mesh's own face count
  std::size_t share_scale_ = 1;
  std::vector<std::size_t> share_faces_of_vertex_;
};

Status Decimator::build() {
  const std::size_t nv = pos_.size();
  const std::size_t nf = fr_.size();
  if (nf == 0) return make_error(ErrorKind::invalid_input, "decimate_empty_input", "the mesh has no faces");
  if (nf * 3 >= kNone / 2) {
    return make_error(ErrorKind::invalid_input, "decimate_too_many_faces", "the mesh has too many faces to decimate");
  }
  for (const Vec3& p : pos_) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return make_error(ErrorKind::invalid_input, "decimate_non_finite_position", "a vertex position is NaN or infinite");
    }
  }
  std::vector<std::uint32_t> offset(nv + 1, 0);
  for (const FaceRecord& r : fr_) {
    const Triangle& t = r.t;
    for (VertexId x : t) {
      if (x >= nv) return make_error(ErrorKind::invalid_input, "decimate_index_out_of_range", "a face names a vertex that does not exist");
    }
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      return make_error(ErrorKind::invalid_input, "decimate_degenerate_face", "a face repeats a vertex (clean the mesh first)");
    }
    for (VertexId x : t) ++offset[x + 1];
  }
  for (std::size_t i = 0; i < nv; ++i) offset[i + 1] += offset[i];
  // Outgoing half-edges bucketed by origin (CSR), to find twins without a hash map.
  BigVector<std::uint32_t> out(nf * 3);
  {
    std::vector<std::uint32_t> fill(offset.begin(), offset.end() - 1);
    for (std::uint32_t h = 0; h < nf * 3; ++h) out[fill[from(h)]++] = h;
  }
  // Each vertex's outgoing targets side by side, so the twin search scans contiguous memory.
  BigVector<VertexId> out_to(nf * 3);
  for (std::size_t k = 0; k < out.size(); ++k) out_to[k] = to(out[k]);
  bool any_boundary = false;
  for (VertexId a = 0; a < nv; ++a) {
    for (std::uint32_t i = offset[a]; i < offset[a + 1]; ++i) {
      const VertexId b = out_to[i];
      std::size_t same = 0, reverse = 0;
      std::uint32_t found = kNone;
      for (std::uint32_t k = offset[a]; k < offset[a + 1]; ++k) same += out_to[k] == b;
      for (std::uint32_t k = offset[b]; k < offset[b + 1]; ++k) {
        if (out_to[k] == a) {
          ++reverse;
          found = out[k];
        }
      }
      if (same + reverse > 2) {
        return make_error(ErrorKind::invalid_input, "decimate_non_manifold_edge", "an edge has more than two faces (clean the mesh first)");
      }
      if (same > 1) {
        return make_error(ErrorKind::invalid_input, "decimate_inconsistent_orientation", "two faces on an edge disagree in orientation (clean the mesh first)");
      }
      twin(out[i]) = reverse == 1 ? found : kNone;
      any_boundary = any_boundary || reverse == 0;
    }
  }
  face_q_.assign(nf, 0.0);
  // Only boundary half-edges have a reverse-direction candidate.
  if (any_boundary) refused_reverse_.assign(nf * 3, 0);
  vout_.assign(nv, kNone);
  valence_.assign(nv, 0);
  out_cache_.assign(nv, OutSlot{});
  boundary_.assign(nv, 0);
  for (VertexId x = 0; x < nv; ++x) {
    if (offset[x] == offset[x + 1]) continue;
    // A boundary vertex starts its sweep at its (only) outgoing boundary half-edge.
    vout_[x] = out[offset[x]];
    for (std::uint32_t k = offset[x]; k < offset[x + 1]; ++k) {
      if (twin(out[k]) == kNone) {
        vout_[x] = out[k];
        boundary_[x] = 1;
        break;
      }
    }
    gather_out(x, out_x_);
    if (out_x_.size() != offset[x + 1] - offset[x]) {
      return make_error(ErrorKind::invalid_input, "decimate_non_manifold_vertex", "the faces around a vertex do not form one fan (clean the mesh first)");
    }
    valence_[x] = static_cast<std::uint32_t>(out_x_.size() + (is_boundary(x) ? 1 : 0));
  }

  face_alive_.assign(nf, 1);
  removed_.assign(nv, 0);
  orig_vnormal_.assign(nv, Vec3{});
  for (std::uint32_t f = 0; f < nf; ++f) {
    const Triangle& t = tri(f);
    const Vec3 n = triangle_normal_unnormalized(pos_[t[0]], pos_[t[1]], pos_[t[2]]);
    nrm(f) = normalized(n);
    fq(f) = triangle_quality(pos_[t[0]], pos_[t[1]], pos_[t[2]]);
    for (VertexId x : t) orig_vnormal_[x] += n;
  }
  for (Vec3& n : orig_vnormal_) n = normalized(n);
  stamp_.assign(nv, 0);
  mark_.assign(nv, 0);
  waiting_.assign(nv, 0);
  collapsed_into_.assign(nv, kNone);

  // Components through shared vertices (union-find), then Euler characteristic and boundary
  // loops per component for the genus-dependent minimum.
  std::vector<std::uint32_t> parent(nv);
  std::iota(parent.begin(), parent.end(), 0u);
  auto find = [&](std::uint32_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  };
  for (const FaceRecord& r : fr_) {
    const Triangle& t = r.t;
    for (int i = 1; i < 3; ++i) {
      const std::uint32_t ra = find(t[0]), rb = find(t[i]);
      if (ra != rb) parent[ra] = rb;
    }
  }
  comp_of_.assign(nv, kNone);
  std::vector<std::uint32_t> comp_of_root(nv, kNone);
  for (VertexId x = 0; x < nv; ++x) {
    if (vout_[x] == kNone) continue;
    const std::uint32_t r = find(x);
    if (comp_of_root[r] == kNone) {
      comp_of_root[r] = static_cast<std::uint32_t>(comps_.size());
      comps_.emplace_back();
    }
    comp_of_[x] = comp_of_root[r];
    ++comps_[comp_of_[x]].vertices;
  }
  BigVector<std::uint8_t> loop_seen(nf * 3, 0);
  for (std::uint32_t f = 0; f < nf; ++f) ++comps_[comp_of_[tri(f)[0]]].faces;
  for (std::uint32_t h = 0; h < nf * 3; ++h) {
    Component& c = comps_[comp_of_[from(h)]];
    if (twin(h) != kNone) {
      if (h < twin(h)) ++c.edges;
      continue;
    }
    ++c.edges;
    if (loop_seen[h]) continue;
    ++c.loops;
    for (std::uint32_t g = h; !loop_seen[g]; g = vout_[to(g)]) loop_seen[g] = 1;
  }
  for (Component& c : comps_) {
    const long chi = static_cast<long>(c.vertices) - static_cast<long>(c.edges) + static_cast<long>(c.faces);
    c.genus = static_cast<int>((2 - chi - static_cast<long>(c.loops)) / 2);
    if (c.loops == 0) {
      c.min_vertices = min_vertices_closed(c.genus);
    } else {
      c.min_vertices = std::max<std::size_t>(3 * c.loops, c.genus > 0 ? min_vertices_closed(c.genus) : 3);
    }
  }
  return Status::success();
}

// C(u, v) of PIPELINE.md §1: max over the faces around u of the min over the faces on the edge of
// (1 - ni.nj) / 2.
// The edge faces are given as indices into normals_u_ (the faces around u in sweep order);
// face2 == face1 for a boundary edge.
// gram_ holds the dot products of those normals (k x k, row-major), computed once per vertex:
// every candidate reads two of its columns.
double Decimator::curvature(std::size_t face1, std::size_t face2) const {
  const std::size_t k = normals_u_.size();
  double c = 0;
  for (std::size_t i = 0; i < k; ++i) c = std::max(c, 1.0 - std::max(gram_[i * k + face1], gram_[i * k + face2]));
  return 0.5 * c;
}

// Pushes the best candidate of x: the lowest weight among its candidates that are neither frozen
// nor refused since x last changed. One entry per vertex instead of one per half-edge keeps the
// heap about six times smaller; the next one is pushed when this one is refused. A vertex whose
// remaining candidates are all frozen waits for the next level.
bool Decimator::push_best(VertexId x) {
  if (pinned(x)) return false;
  gather_out(x, out_x_);
  const std::size_t k = out_x_.size();
  normals_u_.resize(k);
  for (std::size_t i = 0; i < k; ++i) normals_u_[i] = nrm(out_x_[i] / 3);
  // dot() multiplies and adds in the same order for (a, b) and (b, a), so the symmetric fill
  // gives the same values as computing each product where it is used.
  gram_.resize(k * k);
  for (std::size_t i = 0; i < k; ++i) {
    for (std::size_t j = i; j < k; ++j) gram_[i * k + j] = gram_[j * k + i] = dot(normals_u_[i], normals_u_[j]);
  }
  const double deg = valence_[x];
  const double deg2 = deg * deg;
  Candidate best{0, 0, kNone, x, stamp_[x]};
  bool waits = false;
  // Sweeping counter-clockwise, the twin of out_x_[i] lies in the face of out_x_[i - 1].
  auto consider = [&](std::uint32_t h, std::uint32_t dir, VertexId v, std::size_t f1, std::size_t f2) {
    const std::uint32_t code = h * 2 + dir;
    if (refused(code) == stamp_[x] + 1 || pinned(v)) return;
    if (frozen(h)) {
      waits = true;
      return;
    }
    const double len = distance(pos_[x], pos_[v]);
    const double w = len * curvature(f1, f2) * deg2;
    const float tie = static_cast<float>(len * deg2);
    if (best.code == kNone || w < best.weight || (w == best.weight && tie < best.tie)) {
      best.weight = w;
      best.tie = tie;
      best.code = code;
    }
  };
  for (std::size_t i = 0; i < k; ++i) {
    const std::uint32_t h = out_x_[i];
    consider(h, 0, to(h), i, twin(h) == kNone ? i : (i + k - 1) % k);
  }
  const std::uint32_t last_in = prev_he(out_x_.back());
  if (twin(last_in) == kNone) consider(last_in, 1, from(last_in), k - 1, k - 1);
  if (best.code != kNone) {
    heap_.push_back(best);
    std::push_heap(heap_.begin(), heap_.end(), LaterFirst{});
    pushed_ = best;
    return true;
  }
  if (waits && waiting_[x] != level_id_) {
    waiting_[x] = level_id_;
    deferred_.push_back(x);
  }
  return false;
}

Refusal Decimator::check(VertexId u, VertexId v, std::uint32_t e1) {
  const std::uint32_t e2 = twin(e1);
  const bool edge_boundary = e2 == kNone;
  const bool ub = is_boundary(u), vb = is_boundary(v);
  if (ub && !edge_boundary) return Refusal::boundary;

  const std::uint32_t f1 = e1 / 3, f2 = edge_boundary ? kNone : e2 / 3;
  const VertexId a = from(prev_he(e1));
  const VertexId b = edge_boundary ? kNone : from(prev_he(e2));
  const std::uint32_t edge_faces = edge_boundary ? 1 : 2;

  auto min_valence = [&](VertexId x) { return is_boundary(x) && !pinned(x) ? 2u : 3u; };
  if (valence_[u] + valence_[v] - edge_faces - 2 < min_valence(v)) return Refusal::valence;
  if (valence_[a] - 1 < min_valence(a)) return Refusal::valence;
  if (b != kNone && valence_[b] - 1 < min_valence(b)) return Refusal::valence;

  if (comps_[comp_of_[u]].vertices - 1 < comps_[comp_of_[u]].min_vertices) return Refusal::topology_minimum;

  gather_out(u, out_u_);
  gather_ring(out_u_, ring_u_);
  if (ub && cos_corner_ > -1.0) {
    // The boundary neighbours of u are the first and last entries of its ring.
    const Vec3 d_in = normalized(pos_[u] - pos_[ring_u_.back()]);
    const Vec3 d_out = normalized(pos_[ring_u_.front()] - pos_[u]);
    if (dot(d_in, d_out) < cos_corner_) return Refusal::boundary;
  }
  if (vb) {
    // An interior edge between two boundary vertices pinches the surface: the patch layout
    // would get a base face touching the boundary along two sides.
    for (std::size_t i = 0; i < out_u_.size(); ++i) {
      const VertexId x = ring_u_[i];
      if (x == v || x == a || x == b) continue;
      if (is_boundary(x) && twin(out_u_[i]) != kNone) return Refusal::boundary;
    }
  }

  // Quality floor: min_quality, lowered to the worst face around u when that is already worse.
  // Scanned and marching-cubes meshes (the dragon) are full of slivers; a strict floor would
  // freeze every region that contains one, while "never worse than before" still removes them.
  double local_min = 1;
  for (std::uint32_t h : out_u_) local_min = std::min(local_min, fq(h / 3));
  const double floor = std::min(min_quality_, local_min);
  // The relaxed normal bounds are only for clearing badly shaped regions: a vertex whose faces
  // all reach min_quality keeps the options' bounds in every stage.
  const bool poor_region = local_min < opt_.min_quality;
  const double cos_normal = poor_region ? cos_normal_ : opt_cos_normal_;
  const double cos_original = poor_region ? cos_original_ : opt_cos_original_;
  // The faces around u that survive, with u replaced by v.
  bool bad_normal = false;
  for (std::uint32_t h : out_u_) {
    const std::uint32_t f = h / 3;
    if (f == f1 || f == f2) continue;
    Triangle t = tri(f);
    t[h % 3] = v;
    const Vec3 p0 = pos_[t[0]], p1 = pos_[t[1]], p2 = pos_[t[2]];
    const Vec3 n = normalized(triangle_normal_unnormalized(p0, p1, p2));
    if (triangle_quality(p0, p1, p2) < floor || squared_norm(n) == 0) return Refusal::quality;
    // A sliver's normal is numerical noise: measuring the turn against it would pin every
    // sliver forever. Its replacement is still held to the original vertex normals below.
    const bool sliver = fq(f) < kSliverQuality;
    if (!sliver && dot(nrm(f), n) < cos_normal) bad_normal = true;
    Vec3 around;
    for (VertexId x : t) {
      if (squared_norm(orig_vnormal_[x]) > 0 && dot(orig_vnormal_[x], n) < cos_original) bad_normal = true;
      around += orig_vnormal_[x];
    }
    if (opt_.max_original_normal_deviation_deg < 180 && squared_norm(around) > 0 && dot(around, n) <= 0) bad_normal = true;
  }
  if (bad_normal) return Refusal::normal;

  // Link condition: u and v share exactly the opposite vertices of the edge's faces. Tested last:
  // the geometric tests need only u's ring and refuse most candidates (the refusal counts are
  // per first failing rule in this order).
  ++mark_id_;
  for (VertexId x : ring_u_) mark_[x] = mark_id_;
  gather_out(v, out_v_);
  gather_ring(out_v_, ring_v_);
  std::uint32_t common = 0;
  for (VertexId x : ring_v_) common += mark_[x] == mark_id_;
  if (common != edge_faces) return Refusal::link;

  return Refusal::none;
}

void Decimator::collapse(VertexId u, VertexId v, std::uint32_t e1) {
  const std::uint32_t e2 = twin(e1);
  const std::uint32_t f1 = e1 / 3, f2 = e2 == kNone ? kNone : e2 / 3;
  const VertexId a = from(prev_he(e1));
  const VertexId b = e2 == kNone ? kNone : from(prev_he(e2));
  const std::uint32_t edge_faces = e2 == kNone ? 1 : 2;
  // Runs right after check() accepted u -> v: out_u_ and ring_u_ still describe u.
  ring_x_.swap(ring_u_);
  for (VertexId x : {u, v, a, b}) {
    if (x != kNone) forget_out(x);
  }

  for (std::uint32_t h : out_u_) {
    const std::uint32_t f = h / 3;
    if (f != f1 && f != f2) tri(f)[h % 3] = v;
  }
  // Glue the twins of the two remaining edges of each dead face.
  std::uint32_t glued[4] = {kNone, kNone, kNone, kNone};
  for (int k = 0; k < 2; ++k) {
    const std::uint32_t e = k == 0 ? e1 : e2;
    if (e == kNone) continue;
    const std::uint32_t x = twin(next_he(e)), y = twin(prev_he(e));
    if (x != kNone) twin(x) = y;
    if (y != kNone) twin(y) = x;
    glued[2 * k] = x;
    glued[2 * k + 1] = y;
    face_alive_[e / 3] = 0;
  }
  Component& comp = comps_[comp_of_[u]];
  comp.faces -= edge_faces;
  comp.vertices -= 1;
  removed_[u] = 1;
  collapsed_into_[u] = v;
  valence_[v] = valence_[u] + valence_[v] - edge_faces - 2;
  --valence_[a];
  if (b != kNone) --valence_[b];

  // v, a and b may have lost their vout (it was in a dead face) or changed which of their
  // half-edges is on the boundary; every glued half-edge's face contains v and a (or b).
  for (VertexId x : {v, a, b}) {
    if (x == kNone) continue;
    if (!face_alive_[vout_[x] / 3]) {
      for (std::uint32_t c : glued) {
        if (c == kNone || !face_alive_[c / 3]) continue;
        for (std::uint32_t k : {c, next_he(c), prev_he(c)}) {
          if (from(k) == x) vout_[x] = k;
        }
      }
    }
    if (x == v && !face_alive_[vout_[x] / 3]) {
      for (std::uint32_t h : out_u_) {
        if (face_alive_[h / 3]) vout_[x] = h;  // u's surviving half-edges now start at v
      }
    }
    normalize_vout(x);
  }
  for (std::uint32_t h : out_u_) {
    const std::uint32_t f = h / 3;
    if (f == f1 || f == f2) continue;
    nrm(f) = face_normal_unit(f);
    const Triangle& t = tri(f);
    fq(f) = triangle_quality(pos_[t[0]], pos_[t[1]], pos_[t[2]]);
  }

  gather_out(v, out_v_);
  for (std::uint32_t h : out_v_) {
    const std::uint32_t f = h / 3;
    fr_[f].frozen = level_id_;
  }
  // The weight of x -> y depends only on the faces around x, which changed for v and the old
  // neighbours of u. (Rejected: re-pushing the whole new ring of v, 1/3 more heap traffic, only
  // to catch a candidate whose opposite vertex gained valence.)
  // The ring's per-vertex data is loaded ahead, so its cache misses overlap instead of queueing
  // behind each push_best's own work.
  for (VertexId x : ring_x_) {
    __builtin_prefetch(&out_cache_[x]);
    __builtin_prefetch(&pos_[x]);
    __builtin_prefetch(&stamp_[x]);
    __builtin_prefetch(&valence_[x]);
  }
  ++stamp_[v];
  push_best(v);
  for (VertexId x : ring_x_) {
    if (x == v) continue;
    ++stamp_[x];
    push_best(x);
  }
}

// Quality flip of the interior edge of half-edge e1 inside the working mesh: faces (a, b, c) and
// (b, a, d) become (a, d, c) and (b, c, d) when that raises the pair's worse Q, the quad is
// near-flat (DecimateOptions::flip_max_dihedral_deg), (c, d) is not yet an edge, a and b keep
// valence >= 3, no interior edge joins two boundary vertices and the new faces pass the same
// original-normal tests as a collapse. No vertex moves, so the forest is untouched.
bool Decimator::try_flip(std::uint32_t e1) {
  constexpr double kMinGain = 1e-3;  // ignore flips that improve Q by rounding noise
  constexpr double kRoundingBand = 1e-9;  // far above the rounding of Q (a few 1e-16)
  if (!face_alive_[e1 / 3]) return false;
  const std::uint32_t e2 = twin(e1);
  if (e2 == kNone) return false;
  const std::uint32_t f1 = e1 / 3, f2 = e2 / 3;
  const VertexId a = from(e1), b = to(e1), c = from(prev_he(e1)), d = from(prev_he(e2));
  if (c == d || valence_[a] <= 3 || valence_[b] <= 3) return false;
  if (is_boundary(c) && is_boundary(d)) return false;
  const Vec3 &pa = pos_[a], &pb = pos_[b], &pc = pos_[c], &pd = pos_[d];
  // Both new faces must beat the old pair's worse Q. Most edges fail that clearly, which the
  // stored Q of the old faces already shows: it differs from q1, q2 below only by rounding
  // (their corners are taken in another rotation), far less than kRoundingBand.
  const double q_needed_est = std::min(fq(f1), fq(f2)) + kMinGain;
  const double q_new1 = triangle_quality(pa, pd, pc);
  if (q_new1 < q_needed_est - kRoundingBand) return false;
  const double q_new2 = triangle_quality(pb, pc, pd);
  if (q_new2 < q_needed_est - kRoundingBand) return false;
  const double q1 = triangle_quality(pa, pb, pc), q2 = triangle_quality(pb, pa, pd);
  const double q_needed = std::min(q1, q2) + kMinGain;
  if (!(q_new1 > q_needed) || !(q_new2 > q_needed)) return false;
  const Vec3 m1u = triangle_normal_unnormalized(pa, pd, pc), m2u = triangle_normal_unnormalized(pb, pc, pd);
  if (squared_norm(m1u) == 0 || squared_norm(m2u) == 0) return false;
  const Vec3 m1 = normalized(m1u), m2 = normalized(m2u);
  if (dot(m1, m2) < cos_flip_) return false;
  // The old pair's bend is only measured between faces whose normals mean something.
  if (q1 >= kSliverQuality && q2 >= kSliverQuality && dot(nrm(f1), nrm(f2)) < cos_flip_) return false;
  const Vec3 mean_old = normalized(triangle_normal_unnormalized(pa, pb, pc) + triangle_normal_unnormalized(pb, pa, pd));
  if (dot(m1, mean_old) < cos_flip_ || dot(m2, mean_old) < cos_flip_) return false;
  for (const auto& [n, x, y, z] : {std::tuple{m1, a, d, c}, std::tuple{m2, b, c, d}}) {
    Vec3 around;
    for (VertexId w : {x, y, z}) {
      if (squared_norm(orig_vnormal_[w]) > 0 && dot(orig_vnormal_[w], n) < cos_original_) return false;
      around += orig_vnormal_[w];
    }
    if (squared_norm(around) > 0 && dot(around, n) <= 0) return false;
  }
  gather_out(c, out_f_);
  gather_ring(out_f_, ring_f_);
  if (std::find(ring_f_.begin(), ring_f_.end(), d) != ring_f_.end()) return false;

  const std::uint32_t o_bc = twin(next_he(e1)), o_ca = twin(prev_he(e1));
  const std::uint32_t o_ad = twin(next_he(e2)), o_db = twin(prev_he(e2));
  tri(f1) = Triangle{a, d, c};  // half-edges a->d, d->c, c->a
  tri(f2) = Triangle{b, c, d};  // half-edges b->c, c->d, d->b
  auto link = [&](std::uint32_t h, std::uint32_t o) {
    fr_[h / 3].refused[h % 3] = 0;
    if (!refused_reverse_.empty()) refused_reverse_[h] = 0;
    twin(h) = o;
    if (o != kNone) twin(o) = h;
  };
  link(3 * f1, o_ad);
  link(3 * f1 + 2, o_ca);
  link(3 * f2, o_bc);
  link(3 * f2 + 2, o_db);
  link(3 * f1 + 1, kNone);
  link(3 * f2 + 1, 3 * f1 + 1);
  fr_[f1].frozen = fr_[f2].frozen = 0;
  vout_[a] = 3 * f1;
  vout_[d] = 3 * f1 + 1;
  vout_[c] = 3 * f1 + 2;
  vout_[b] = 3 * f2;
  for (VertexId x : {a, b, c, d}) {
    forget_out(x);
    normalize_vout(x);
  }
  --valence_[a];
  --valence_[b];
  ++valence_[c];
  ++valence_[d];
  nrm(f1) = m1;
  nrm(f2) = m2;
  fq(f1) = q_new1;
  fq(f2) = q_new2;
  for (VertexId x : {a, b, c, d}) {
    ++stamp_[x];
    flip_touched_.push_back(x);
  }
  for (std::uint32_t h : {3 * f1, 3 * f1 + 2, 3 * f2, 3 * f2 + 2}) flip_work_.push_back(h);
  return true;
}

// Flips every edge among the faces of `vertices` that try_flip accepts, re-examining the four
// outer edges of each flipped quad, then re-pushes the touched vertices' candidates. Each flip
// raises its pair's worse Q by kMinGain; the cap only bounds the work on pathological inputs.
std::size_t Decimator::flip_sweep(const std::vector<VertexId>& vertices, bool repush) {
  if (cos_flip_ >= 1.0) return 0;
  flip_work_.clear();
  flip_touched_.clear();
  std::size_t live_faces = 0;
  for (VertexId x : vertices) {
    if (removed_[x] || vout_[x] == kNone) continue;
    gather_out(x, out_f_);
    for (std::uint32_t h : out_f_) {
      live_faces += 1;
      if (twin(h) != kNone && x < to(h)) flip_work_.push_back(h);
    }
  }
  const std::size_t cap = live_faces + 64;
  std::size_t flips = 0;
  while (!flip_work_.empty() && flips < cap) {
    const std::uint32_t h = flip_work_.back();
    flip_work_.pop_back();
    if (try_flip(h)) ++flips;
  }
  if (!repush) return flips;
  if (repushed_level_.empty()) {
    repushed_level_.assign(pos_.size(), 0);
    repushed_slot_.assign(pos_.size(), kNone);
  }
  repushed_.clear();
  for (VertexId x : flip_touched_) {
    if (repushed_level_[x] == level_id_) continue;
    repushed_level_[x] = level_id_;
    repushed_slot_[x] = kNone;
    if (push_best(x)) {
      repushed_slot_[x] = static_cast<std::uint32_t>(repushed_.size());
      repushed_.push_back(pushed_);
    }
  }
  return flips;
}

void Decimator::run(std::size_t target_total, DecimateResult& result) {
  cos_normal_ = std::cos(opt_.max_normal_change_deg * kPi / 180.0);
  cos_original_ = opt_.max_original_normal_deviation_deg >= 180 ? -2.0 : std::cos(opt_.max_original_normal_deviation_deg * kPi / 180.0);
  cos_corner_ = opt_.boundary_corner_deg >= 180 ? -2.0 : std::cos(opt_.boundary_corner_deg * kPi / 180.0);
  cos_flip_ = opt_.flip_max_dihedral_deg > 0 ? std::cos(opt_.flip_max_dihedral_deg * kPi / 180.0) : 1.0;

  const std::size_t total_faces = share_total_faces_ > 0 ? share_total_faces_ : fr_.size();
  std::vector<std::vector<VertexId>> comp_vertices(comps_.size());
  for (VertexId x = 0; x < pos_.size(); ++x) {
    if (comp_of_[x] != kNone) comp_vertices[comp_of_[x]].push_back(x);
  }
  bool all_reached = true;
  for (std::size_t ci = 0; ci < comps_.size(); ++ci) {
    Component& comp = comps_[ci];
    // The target is shared in proportion to face counts; rounding to nearest keeps the sum close.
    const std::size_t share_faces =
        share_faces_of_vertex_.empty() ? comp.faces : share_faces_of_vertex_[comp_vertices[ci].front()];
    comp.target = static_cast<std::size_t>(std::llround(static_cast<double>(target_total * share_scale_) *
                                                        static_cast<double>(share_faces) /
                                                        static_cast<double>(total_faces)));
    comp.target = std::max<std::size_t>(comp.target, 1);
    heap_.clear();
    deferred_.clear();
    min_quality_ = opt_.min_quality;
    normal_deg_ = opt_.max_normal_change_deg;
    cos_normal_ = std::cos(normal_deg_ * kPi / 180.0);
    original_deg_ = opt_.max_original_normal_deviation_deg;
    cos_original_ = original_deg_ >= 180 ? -2.0 : std::cos(original_deg_ * kPi / 180.0);
    opt_cos_normal_ = cos_normal_;
    opt_cos_original_ = cos_original_;
    stage_ = 0;
    if (opt_.flip_between_levels) result.level_flips += flip_sweep(comp_vertices[ci], false);
    for (VertexId x : comp_vertices[ci]) push_best(x);
    std::size_t level = 0;
    std::size_t level_collapses = 0;
    auto stale = [&](const Candidate& c) { return removed_[c.u] || stamp_[c.u] != c.stamp; };
    while (comp.faces > comp.target) {
      if (heap_.empty() && level_collapses == 0) {
        // Stuck above the target: try the next lower quality floor with every vertex again
        // (fresh stamps forget the refusals made under the stricter floor).
        if (!opt_.relax_bounds_when_stuck || stage_ == std::size(kRelaxedStages)) break;
        const RelaxedStage& st = kRelaxedStages[stage_++];
        if (st.min_quality >= min_quality_ && st.max_normal_change_deg <= normal_deg_ &&
            st.max_original_normal_deviation_deg <= original_deg_) {
          continue;
        }
        min_quality_ = std::min(min_quality_, st.min_quality);
        normal_deg_ = std::max(normal_deg_, st.max_normal_change_deg);
        cos_normal_ = std::cos(normal_deg_ * kPi / 180.0);
        original_deg_ = std::max(original_deg_, st.max_original_normal_deviation_deg);
        cos_original_ = original_deg_ >= 180 ? -2.0 : std::cos(original_deg_ * kPi / 180.0);
        result.original_normal_bound_used_deg = std::max(result.original_normal_bound_used_deg, original_deg_);
        result.quality_floor_used = std::min(result.quality_floor_used, min_quality_);
        result.normal_bound_used_deg = std::max(result.normal_bound_used_deg, normal_deg_);
        ++level_id_;
        for (VertexId x : comp_vertices[ci]) {
          if (removed_[x] || vout_[x] == kNone) continue;
          ++stamp_[x];
          push_best(x);
        }
        deferred_.clear();
        continue;
      }
      if (heap_.empty()) {
        // Level done: unfreeze everything (a new level id) and retry the vertices that waited.
        ++level;
        ++level_id_;
        level_collapses = 0;
        waiting_list_.swap(deferred_);
        deferred_.clear();
        if (opt_.flip_between_levels) result.level_flips += flip_sweep(comp_vertices[ci], true);
        for (VertexId x : waiting_list_) {
          if (removed_[x]) continue;
          if (!repushed_level_.empty() && repushed_level_[x] == level_id_) {
            if (repushed_slot_[x] != kNone) {
              heap_.push_back(repushed_[repushed_slot_[x]]);
              std::push_heap(heap_.begin(), heap_.end(), LaterFirst{});
            }
            continue;
          }
          push_best(x);
        }
        continue;
      }
      std::pop_heap(heap_.begin(), heap_.end(), LaterFirst{});
      const Candidate c = heap_.back();
      heap_.pop_back();
      if (stale(c)) continue;
      const VertexId u = c.u;
      const std::uint32_t h = c.code / 2;
      const VertexId v = (c.code & 1) ? from(h) : to(h);
      // Frozen since it was pushed: push the next candidate of u (or let u wait).
      if (frozen(h)) {
        push_best(u);
        continue;
      }
      const Refusal why = check(u, v, h);
      if (why != Refusal::none) {
        switch (why) {
          case Refusal::link: ++refusals_.link; break;
          case Refusal::quality: ++refusals_.quality; break;
          case Refusal::normal: ++refusals_.normal; break;
          case Refusal::boundary: ++refusals_.boundary; break;
          case Refusal::valence: ++refusals_.valence; break;
          case Refusal::topology_minimum: ++refusals_.topology_minimum; break;
          case Refusal::none: break;
        }
        refused(c.code) = stamp_[u] + 1;
        push_best(u);
        continue;
      }
      collapse(u, v, h);
      ++level_collapses;
      ++result.collapses;
      if (stage_ > 0) ++result.relaxed_collapses;
      if (result.collapses_per_level.size() <= level) result.collapses_per_level.resize(level + 1, 0);
      ++result.collapses_per_level[level];
      // Lazy invalidation leaves stale entries behind; drop them once they outnumber the live
      // ones (at most one per vertex) so the heap stays small and cache-friendly.
      if (heap_.size() > 2 * comp.vertices + 4096) {
        heap_.erase(std::remove_if(heap_.begin(), heap_.end(), stale), heap_.end());
        std::make_heap(heap_.begin(), heap_.end(), LaterFirst{});
      }
    }
    if (comp.faces > comp.target) all_reached = false;
    const int levels = static_cast<int>(level + (level_collapses > 0 ? 1 : 0));
    result.freezing_levels = std::max(result.freezing_levels, levels);
  }
  result.stop_reason = all_reached ? "target_reached" : "no_legal_collapse";
  result.refusals = refusals_;
  result.components = comps_.size();
}

void Decimator::assemble(DecimateResult& result) const {
  const std::size_t nv = pos_.size();
  result.original_to_base.assign(nv, kNone);
  result.base_to_original.clear();
  result.base_mesh = TriangleMesh{};
  result.low_quality_faces = 0;
  for (VertexId x = 0; x < nv; ++x) {
    if (vout_[x] == kNone || removed_[x]) continue;
    result.original_to_base[x] = static_cast<VertexId>(result.base_to_original.size());
    result.base_to_original.push_back(x);
    result.base_mesh.positions.push_back(pos_[x]);
  }
  for (std::size_t f = 0; f < fr_.size(); ++f) {
    if (!face_alive_[f]) continue;
    const Triangle& t = tri(f);
    result.base_mesh.faces.push_back(
        Triangle{result.original_to_base[t[0]], result.original_to_base[t[1]], result.original_to_base[t[2]]});
    if (triangle_quality(pos_[t[0]], pos_[t[1]], pos_[t[2]]) < opt_.min_quality) ++result.low_quality_faces;
  }
  result.collapsed_into = collapsed_into_;
  std::vector<std::uint8_t> used(nv);
  for (VertexId x = 0; x < nv; ++x) used[x] = vout_[x] != kNone;
  find_forest_roots(used, result);
}

// Quality flips on the finished base mesh (see DecimateOptions::flip_max_dihedral_deg). Lawson-
// style: an interior edge (a, b) with faces (a, b, c) and (b, a, d) becomes (c, d) when that
// raises min(Q) of the pair, the quad is nearly flat, (c, d) is not already an edge, and a and b
// keep valence >= 3. Each accepted flip strictly raises the pair's minimum Q, so the passes end;
// the pass cap only bounds the work on pathological inputs.
// corner_normal: per base vertex, its unit original normal; a flip must not create a face that
// opposes the sum of its corners' normals (the collapses guarantee the same, see check()).
std::size_t flip_for_quality(TriangleMesh& mesh, double max_dihedral_deg, const std::vector<Vec3>& corner_normal) {
  if (!(max_dihedral_deg > 0)) return 0;
  constexpr int kMaxPasses = 20;
  constexpr double kMinGain = 1e-3;  // ignore flips that improve Q by rounding noise
  const double cos_max = std::cos(max_dihedral_deg * kPi / 180.0);
  auto key = [](VertexId u, VertexId v) { return (std::uint64_t(u) << 32) | v; };
  std::unordered_map<std::uint64_t, std::uint32_t> half_edge_face;  // directed edge -> face
  half_edge_face.reserve(mesh.faces.size() * 3);
  std::vector<std::uint32_t> face_count(mesh.positions.size(), 0);
  for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
    const Triangle& t = mesh.faces[f];
    for (int i = 0; i < 3; ++i) {
      half_edge_face[key(t[i], t[(i + 1) % 3])] = f;
      ++face_count[t[i]];
    }
  }
  const auto& P = mesh.positions;
  auto unit_normal = [&](VertexId x, VertexId y, VertexId z) {
    return normalized(triangle_normal_unnormalized(P[x], P[y], P[z]));
  };
  auto third = [](const Triangle& t, VertexId u, VertexId v) {
    for (VertexId x : t) {
      if (x != u && x != v) return x;
    }
    return kInvalidId;
  };
  std::size_t flips = 0;
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    std::size_t flips_this_pass = 0;
    for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
      for (int i = 0; i < 3; ++i) {
        const Triangle tf = mesh.faces[f];
        const VertexId a = tf[i], b = tf[(i + 1) % 3];
        if (a > b) continue;  // each interior edge once, from the face holding a -> b with a < b
        const auto twin = half_edge_face.find(key(b, a));
        if (twin == half_edge_face.end()) continue;  // boundary edge
        const std::uint32_t g = twin->second;
        const VertexId c = third(tf, a, b), d = third(mesh.faces[g], a, b);
        if (c == d || c == kInvalidId || d == kInvalidId) continue;
        if (half_edge_face.count(key(c, d)) || half_edge_face.count(key(d, c))) continue;
        // Faces around a and b drop by one: an interior vertex keeps valence >= 3.
        if (face_count[a] < 4 || face_count[b] < 4) continue;
        const Vec3 n1 = unit_normal(a, b, c), n2 = unit_normal(b, a, d);
        const Vec3 m1 = unit_normal(c, a, d), m2 = unit_normal(d, b, c);
        const Vec3 mean_old = normalized(n1 + n2);
        if (dot(n1, n2) < cos_max || dot(m1, m2) < cos_max) continue;
        if (dot(m1, mean_old) < cos_max || dot(m2, mean_old) < cos_max) continue;
        if (dot(m1, corner_normal[c] + corner_normal[a] + corner_normal[d]) <= 0 ||
            dot(m2, corner_normal[d] + corner_normal[b] + corner_normal[c]) <= 0) {
          continue;
        }
        const double q_old = std::min(triangle_quality(P[a], P[b], P[c]), triangle_quality(P[b], P[a], P[d]));
        const double q_new = std::min(triangle_quality(P[c], P[a], P[d]), triangle_quality(P[d], P[b], P[c]));
        if (!(q_new > q_old + kMinGain)) continue;
        mesh.faces[f] = Triangle{c, a, d};
        mesh.faces[g] = Triangle{d, b, c};
        half_edge_face.erase(key(a, b));
        half_edge_face.erase(key(b, a));
        half_edge_face[key(c, a)] = f;
        half_edge_face[key(a, d)] = f;
        half_edge_face[key(d, c)] = f;
        half_edge_face[key(d, b)] = g;
        half_edge_face[key(b, c)] = g;
        half_edge_face[key(c, d)] = g;
        --face_count[a];
        --face_count[b];
        ++face_count[c];
        ++face_count[d];
        ++flips_this_pass;
        break;  // face f changed: its other edges are looked at in the next pass
      }
    }
    flips += flips_this_pass;
    if (flips_this_pass == 0) break;
  }
  return flips;
}

// A triangle prepared for many point distance queries: the values point_triangle_distance_sq
// would compute from the corners on every call, computed once (the same operations, so the same
// distances bit for bit).
struct DistanceTriangle {
  Vec3 a, b, c;
  Vec3 ab, bc, ca;  // edge vectors b - a, c - b, a - c
  Vec3 n;           // cross(b - a, c - a), not normalized
  double nn = 0, ab2 = 0, bc2 = 0, ca2 = 0;

  DistanceTriangle() = default;
  DistanceTriangle(const Vec3& a_, const Vec3& b_, const Vec3& c_) : a(a_), b(b_), c(c_) {
    ab = b - a;
    bc = c - b;
    ca = a - c;
    n = cross(ab, c - a);
    nn = squared_norm(n);
    ab2 = squared_norm(ab);
    bc2 = squared_norm(bc);
    ca2 = squared_norm(ca);
  }
  // Squared distance from p to the closest point: the plane when p projects inside, else the
  // nearest of the three edge segments.
  double distance_sq(const Vec3& p) const {
    if (nn > 0) {
      const double s = dot(p - a, n) / nn;
      const Vec3 q = p - n * s;  // projection onto the plane
      if (dot(cross(ab, q - a), n) >= 0 && dot(cross(bc, q - b), n) >= 0 && dot(cross(ca, q - c), n) >= 0) {
        return squared_norm(p - q);
      }
    }
    auto segment = [&](const Vec3& x, const Vec3& d, double dd) {
      const double t = dd > 0 ? std::clamp(dot(p - x, d) / dd, 0.0, 1.0) : 0.0;
      return squared_norm(p - (x + d * t));
    };
    return std::min({segment(a, ab, ab2), segment(b, bc, bc2), segment(c, ca, ca2)});
  }
};

// Beyond the paper: moves each base vertex to another original vertex of ITS OWN forest tree (a
// vertex that was collapsed into it) when that raises the shape of its fan of base faces. Every
// base vertex stays an original vertex and the trees stay the base vertices' regions, only
// re-rooted at the moved vertex, so the layout's forest restriction still holds. A move must not
// lower the fan's worst Q below min(before, kKeepMinQ), must pass the collapse's normal tests,
// and must keep the fan as close to its own region's original vertices as before (max distance
// grown by at most `max_error_growth`): the tips and ridges a base vertex stands on stay put.
// The rounds (each followed by base flips) share one TreeMover: the regions never change, only
// their roots, and a base vertex is looked at again only when its fan changed since it was last
// looked at (a move of it or of a fan corner, a flip of a fan face); otherwise the same
// candidates would be scored and refused again.
class TreeMover {
 public:
  TreeMover(const TriangleMesh& original, const DecimateResult& r, const BigVector<Vec3>& orig_vnormal,
            double max_error_growth, double cos_normal, double cos_original)
      : P_(original.positions),
        orig_vnormal_(orig_vnormal),
        max_error_growth_(max_error_growth),
        cos_normal_(cos_normal),
        cos_original_(cos_original) {
    const TriangleMesh& base = r.base_mesh;
    const std::size_t nb = base.positions.size();
    const std::size_t nv = original.positions.size();
    member_start_.assign(nb + 1, 0);
    for (VertexId x = 0; x < nv; ++x) {
      if (r.forest_root_base[x] != kInvalidId) ++member_start_[r.forest_root_base[x] + 1];
    }
    for (std::size_t b = 0; b < nb; ++b) member_start_[b + 1] += member_start_[b];
    members_.resize(member_start_[nb]);
    {
      std::vector<std::uint32_t> fill(member_start_.begin(), member_start_.end() - 1);
      for (VertexId x = 0; x < nv; ++x) {
        if (r.forest_root_base[x] != kInvalidId) members_[fill[r.forest_root_base[x]]++] = x;
      }
    }
    check_order_ = members_;
    nearest_.assign(members_.size(), 0);
    // Base vertices on the boundary stay: a base boundary edge must follow the original boundary
    // chain between its ends (the layout relies on it), and their trees hold interior vertices.
    // Neither moves nor flips change which base edges are on the boundary.
    on_boundary_.assign(nb, 0);
    std::unordered_map<std::uint64_t, int> edge_use;
    edge_use.reserve(base.faces.size() * 3);
    for (const Triangle& t : base.faces) {
      for (int k = 0; k < 3; ++k) {
        const VertexId x = std::min(t[k], t[(k + 1) % 3]), y = std::max(t[k], t[(k + 1) % 3]);
        ++edge_use[(std::uint64_t(x) << 32) | y];
      }
    }
    for (const auto& [key, uses] : edge_use) {
      if (uses != 1) continue;
      on_boundary_[key >> 32] = 1;
      on_boundary_[key & 0xffffffffu] = 1;
    }
    dirty_.assign(nb, 1);
  }

  // One pass over the base vertices whose fan changed; returns the number of moves.
  std::size_t round(DecimateResult& r);
  // The base flips between rounds turned `before` into r.base_mesh.faces: the corners of every
  // changed face (old and new) have a changed fan.
  void faces_changed(const std::vector<Triangle>& before, const std::vector<Triangle>& after) {
    for (std::size_t f = 0; f < before.size(); ++f) {
      if (before[f] == after[f]) continue;
      for (VertexId x : before[f]) dirty_[x] = 1;
      for (VertexId x : after[f]) dirty_[x] = 1;
    }
  }

 private:
  double region_error(std::uint32_t b, double limit_sq,
                      double stop_sq = std::numeric_limits<double>::infinity());

  const std::vector<Vec3>& P_;
  const BigVector<Vec3>& orig_vnormal_;
  double max_error_growth_, cos_normal_, cos_original_;
  std::vector<std::uint32_t> member_start_, members_;  // base vertex -> its tree's original vertices
  // The same members per base vertex, in the order the error bound tests them: a member that
  // exceeded the bound is moved to the front, as the next candidate most likely fails there too.
  std::vector<std::uint32_t> check_order_;
  std::vector<std::uint32_t> nearest_;  // per check_order_ entry: the fan face last found nearest
  std::vector<std::uint8_t> on_boundary_, dirty_;
  std::vector<std::uint32_t> fan_start_, fan_;  // base vertex -> its faces (rebuilt every round)
  std::vector<DistanceTriangle> tris_;          // the fan being tested, as distance triangles
};

// Largest squared distance from base vertex b's region (its tree's original vertices) to the fan
// in tris_; stops as soon as it exceeds limit_sq (the candidate is refused then anyway) or
// reaches stop_sq (the caller needs no more).
// A member whose distance to some fan face is already at most the largest so far cannot raise
// it, so its search stops there; trying first the face that was nearest last time makes that the
// usual case. Whether the limit is exceeded, and the value when it is not, do not depend on the
// order of members or faces.
double TreeMover::region_error(std::uint32_t b, double limit_sq, double stop_sq) {
  const std::size_t k = tris_.size();
  if (k == 0) return std::numeric_limits<double>::infinity();
  double worst = 0;
  for (std::uint32_t m = member_start_[b]; m < member_start_[b + 1]; ++m) {
    const Vec3& p = P_[check_order_[m]];
    const std::size_t hint = nearest_[m] < k ? nearest_[m] : 0;
    double best = tris_[hint].distance_sq(p);
    for (std::size_t i = 0; i < k && best > worst; ++i) {
      if (i == hint) continue;
      const double d = tris_[i].distance_sq(p);
      if (d < best) {
        best = d;
        nearest_[m] = static_cast<std::uint32_t>(i);
      }
    }
    worst = std::max(worst, best);
    if (worst > limit_sq || worst >= stop_sq) {
      std::swap(check_order_[m], check_order_[member_start_[b]]);
      std::swap(nearest_[m], nearest_[member_start_[b]]);
      break;
    }
  }
  return worst;
}

std::size_t TreeMover::round(DecimateResult& r) {
  constexpr double kKeepMinQ = 0.5;   // above this, trading some of the fan's worst Q for its mean is fine
  constexpr double kMinGain = 1e-3;   // score gain below rounding noise is no gain
  constexpr std::size_t kFidelityTries = 8;  // best-scoring candidates tried against the error bound
  // Rounding allowance of the score bound (Q of a face never exceeds 1 by more than rounding).
  constexpr double kScoreSlack = 1e-9;
  TriangleMesh& base = r.base_mesh;
  const std::size_t nb = base.positions.size();
  fan_start_.assign(nb + 1, 0);
  for (const Triangle& t : base.faces)
    for (VertexId x : t) ++fan_start_[x + 1];
  for (std::size_t b = 0; b < nb; ++b) fan_start_[b + 1] += fan_start_[b];
  fan_.resize(fan_start_[nb]);
  {
    std::vector<std::uint32_t> fill(fan_start_.begin(), fan_start_.end() - 1);
    for (std::uint32_t f = 0; f < base.faces.size(); ++f)
      for (VertexId x : base.faces[f]) fan_[fill[x]++] = f;
  }
  const auto& P = P_;
  struct Scored {
    double score;
    VertexId candidate;
  };
  std::vector<Scored> scored;
  std::size_t moves = 0;
  for (VertexId b = 0; b < nb; ++b) {
    if (on_boundary_[b] || !dirty_[b]) continue;
    dirty_[b] = 0;
    const VertexId current = r.base_to_original[b];
    auto fan_corners = [&](std::uint32_t f, const Vec3& at, Vec3 (&c)[3]) {
      for (int k = 0; k < 3; ++k) c[k] = base.faces[f][k] == b ? at : base.positions[base.faces[f][k]];
    };
    auto fan_shape = [&](const Vec3& at, double& min_q, double& mean_q) {
      min_q = 1;
      mean_q = 0;
      for (std::uint32_t i = fan_start_[b]; i < fan_start_[b + 1]; ++i) {
        Vec3 c[3];
        fan_corners(fan_[i], at, c);
        const double q = triangle_quality(c[0], c[1], c[2]);
        min_q = std::min(min_q, q);
        mean_q += q;
      }
      mean_q /= static_cast<double>(std::max<std::uint32_t>(1, fan_start_[b + 1] - fan_start_[b]));
    };
    auto load_fan = [&](const Vec3& at) {
      tris_.clear();
      for (std::uint32_t i = fan_start_[b]; i < fan_start_[b + 1]; ++i) {
        Vec3 c[3];
        fan_corners(fan_[i], at, c);
        tris_.emplace_back(c[0], c[1], c[2]);
      }
    };
    double old_min = 0, old_mean = 0;
    fan_shape(P[current], old_min, old_mean);
    const double old_score = old_mean + old_min;
    const double min_floor = std::min(old_min, kKeepMinQ);
    scored.clear();
    const std::uint32_t fan_size = fan_start_[b + 1] - fan_start_[b];
    for (std::uint32_t m = member_start_[b]; m < member_start_[b + 1]; ++m) {
      const VertexId p = members_[m];
      if (p == current) continue;
      // fan_shape with early refusals: a face below the floor, or a score that cannot exceed
      // the current one even if every face left were equilateral.
      double q_min = 1, q_sum = 0;
      bool hopeless = false;
      for (std::uint32_t i = 0; i < fan_size && !hopeless; ++i) {
        Vec3 c[3];
        fan_corners(fan_[fan_start_[b] + i], P[p], c);
        const double q = triangle_quality(c[0], c[1], c[2]);
        q_min = std::min(q_min, q);
        q_sum += q;
        const double best_score = (q_sum + static_cast<double>(fan_size - i - 1)) / fan_size + q_min;
        hopeless = q_min < min_floor || best_score + kScoreSlack < old_score + kMinGain;
      }
      if (hopeless) continue;
      const double q_mean = q_sum / static_cast<double>(std::max<std::uint32_t>(1, fan_size));
      if (q_min < min_floor || !(q_mean + q_min > old_score + kMinGain)) continue;
      bool ok = true;
      for (std::uint32_t i = fan_start_[b]; i < fan_start_[b + 1] && ok; ++i) {
        Vec3 c[3], o[3];
        fan_corners(fan_[i], P[p], c);
        fan_corners(fan_[i], P[current], o);
        const Vec3 n = normalized(triangle_normal_unnormalized(c[0], c[1], c[2]));
        const Vec3 n_old = normalized(triangle_normal_unnormalized(o[0], o[1], o[2]));
        if (squared_norm(n) == 0 || dot(n, n_old) < cos_normal_) ok = false;
        Vec3 around;
        for (VertexId x : base.faces[fan_[i]]) {
          const Vec3& vn = orig_vnormal_[x == b ? p : r.base_to_original[x]];
          if (squared_norm(vn) > 0 && dot(vn, n) < cos_original_) ok = false;
          around += vn;
        }
        if (squared_norm(around) > 0 && dot(around, n) <= 0) ok = false;
      }
      if (ok) scored.push_back({q_mean + q_min, p});
    }
    if (scored.empty()) continue;
    const std::size_t tries = std::min(scored.size(), kFidelityTries);
    std::partial_sort(scored.begin(), scored.begin() + static_cast<std::ptrdiff_t>(tries), scored.end(),
                      [](const Scored& x, const Scored& y) { return x.score > y.score; });
    // The best candidate passes when its error is at most bound = (current fan's error) * (1 +
    // growth). Its error is computed in full first, so the current one only has to be followed
    // until it is large enough for that (the usual case: 188 of 249 on bunny_hr); only when the
    // first candidate fails is the current error needed exactly, for the others.
    constexpr double kInf = std::numeric_limits<double>::infinity();
    constexpr double kStopSlack = 1e-9;  // the stop test is squared; the decision is re-checked as the bound is computed
    load_fan(P[scored[0].candidate]);
    const double first = std::sqrt(region_error(b, kInf));
    load_fan(P[current]);
    const double stop = first / (1 + max_error_growth_);
    const double stop_sq = stop * stop * (1 + kStopSlack);
    const double partial_sq = region_error(b, kInf, stop_sq);
    VertexId chosen = kInvalidId;
    if (std::sqrt(partial_sq) * (1 + max_error_growth_) >= first) {
      chosen = scored[0].candidate;  // bound >= this >= first
    } else {
      const double current_sq = partial_sq >= stop_sq ? region_error(b, kInf) : partial_sq;
      const double bound = std::sqrt(current_sq) * (1 + max_error_growth_);
      if (first <= bound) chosen = scored[0].candidate;
      for (std::size_t k = 1; k < tries && chosen == kInvalidId; ++k) {
        load_fan(P[scored[k].candidate]);
        if (std::sqrt(region_error(b, bound * bound)) <= bound) chosen = scored[k].candidate;
      }
    }
    if (chosen == kInvalidId) continue;
    // Re-root the tree at the chosen vertex: reverse the parent chain from it to the old root.
    VertexId prev = kInvalidId, x = chosen;
    while (x != kInvalidId) {
      const VertexId next = r.collapsed_into[x];
      r.collapsed_into[x] = prev;
      prev = x;
      x = next;
    }
    r.original_to_base[current] = kInvalidId;
    r.original_to_base[chosen] = b;
    r.base_to_original[b] = chosen;
    base.positions[b] = P[chosen];
    // b's corners see it in their fans.
    for (std::uint32_t i = fan_start_[b]; i < fan_start_[b + 1]; ++i)
      for (VertexId y : base.faces[fan_[i]]) dirty_[y] = 1;
    ++moves;
  }
  return moves;
}


// Split decimation of large inputs (DecimateOptions::split_min_faces). The collapse loop is bound
// by memory latency on one core; the second core can only help on a part of the mesh that no
// collapse elsewhere reads. So the faces are cut in two halves at the median along the longest
// bounding-box axis, and each half is decimated by its own Decimator on its own thread with its
// seam vertices (those with faces on both sides) pinned: never removed, never collapsed into, and
// keeping two faces on their side. Then every collapse of a half changes only faces of that half,
// its link and valence tests see complete rings (the vertices involved are not on the seam), and
// no edge between two seam vertices is ever created, so the two halves' results glue back into a
// manifold mesh of the same topology. That mesh (the halves' coarse faces and the seam band still
// at full resolution) is then decimated in one piece, with the caller's options, to the target.
// Each half stops at kHalfTargetScale times its share of the target, so the band and the
// coarse faces around it meet the final target together, in one weight order. Measured, base
// mean Q with the halves split at any size (whole -> split): scale 4: bunny_hr 200 faces 0.711 ->
// 0.637, bun_zipper 0.714 -> 0.659; 16: 0.732 and 0.701 (camelhead 0.603 -> 0.577 at every
// scale); the dragon's final pass then starts from 38k faces and takes 0.19 s of its 1.77 s.
// The result depends only on the input and the options, not on thread timing.
constexpr std::size_t kHalfTargetScale = 16;

struct Half {
  TriangleMesh mesh;                  // the half's faces on its own vertex ids
  std::vector<VertexId> to_global;    // half vertex -> original vertex
  std::vector<std::uint8_t> pinned;   // per half vertex: on the seam
  std::unique_ptr<Decimator> dec;
  DecimateResult result;
  bool built = false;
};

// Cuts half p (faces with side p) out of `original` (see above). A seam vertex whose faces on one side form
// several fans (the cut passes it more than once) gets one half vertex per fan, so each half is
// manifold; all its copies are pinned.
void cut_half(const TriangleMesh& original, const std::vector<std::uint8_t>& side,
              const std::vector<std::uint8_t>& seam, int p, Half& h) {
  const std::size_t nv = original.positions.size();
  std::vector<VertexId> local_of(nv, kNone);
  struct Corner {
    VertexId x;       // seam vertex
    std::uint32_t f;  // original face
    std::uint32_t k;  // face index within the half
    std::uint32_t c;  // corner
  };
  std::vector<Corner> corners;
  std::vector<std::uint32_t> label;
  std::vector<VertexId> fan_vertex;
  auto add_vertex = [&](VertexId g, std::uint8_t on_seam) {
    h.to_global.push_back(g);
    h.pinned.push_back(on_seam);
    return static_cast<VertexId>(h.to_global.size() - 1);
  };
  for (std::uint32_t f = 0; f < original.faces.size(); ++f) {
    if (side[f] != p) continue;
    const std::uint32_t k = static_cast<std::uint32_t>(h.mesh.faces.size());
    Triangle t = original.faces[f];
    for (std::uint32_t c = 0; c < 3; ++c) {
      const VertexId g = t[c];
      if (seam[g]) {
        corners.push_back({g, f, k, c});
      } else {
        if (local_of[g] == kNone) local_of[g] = add_vertex(g, 0);
        t[c] = local_of[g];
      }
    }
    h.mesh.faces.push_back(t);
  }
  // The seam corners, grouped by vertex, then by fan: two faces around x are in one fan when
  // they share another vertex (in a manifold mesh, the edge to it).
  std::sort(corners.begin(), corners.end(),
            [](const Corner& l, const Corner& r) { return l.x < r.x || (l.x == r.x && l.k < r.k); });
  for (std::size_t i = 0; i < corners.size();) {
    std::size_t j = i;
    while (j < corners.size() && corners[j].x == corners[i].x) ++j;
    const std::size_t n = j - i;
    label.resize(n);
    std::iota(label.begin(), label.end(), 0u);
    auto root = [&](std::uint32_t e) {
      while (label[e] != e) e = label[e] = label[label[e]];
      return e;
    };
    const VertexId x = corners[i].x;
    for (std::uint32_t e1 = 0; e1 < n; ++e1) {
      const Triangle& t1 = original.faces[corners[i + e1].f];
      for (std::uint32_t e2 = e1 + 1; e2 < n; ++e2) {
        const Triangle& t2 = original.faces[corners[i + e2].f];
        bool share = false;
        for (VertexId y : t1) share = share || (y != x && (y == t2[0] || y == t2[1] || y == t2[2]));
        if (share) label[root(e2)] = root(e1);
      }
    }
    fan_vertex.assign(n, kNone);
    for (std::uint32_t e = 0; e < n; ++e) {
      const std::uint32_t r = root(e);
      if (fan_vertex[r] == kNone) fan_vertex[r] = add_vertex(x, 1);
      h.mesh.faces[corners[i + e].k][corners[i + e].c] = fan_vertex[r];
    }
    i = j;
  }
  h.mesh.positions.resize(h.to_global.size());
  for (std::size_t l = 0; l < h.to_global.size(); ++l) h.mesh.positions[l] = original.positions[h.to_global[l]];
}

struct UnionFind {
  std::vector<std::uint32_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[a] = b;
  }
};

// The result before the base flips and tree moves, as decimate() would get it from one Decimator,
// and the original vertex normals. Returns false when the split is not possible (then nothing
// was decided: the caller decimates in one piece, which also reports any input error).
bool decimate_in_halves(const TriangleMesh& original, const DecimateOptions& options, int threads,
                        DecimateResult& result, BigVector<Vec3>& normals) {
  const std::size_t nv = original.positions.size();
  const std::size_t nf = original.faces.size();
  if (nf < 2 || nf * 3 >= kNone / 2) return false;
  std::vector<std::uint8_t> used(nv, 0);
  for (const Triangle& t : original.faces) {
    for (VertexId x : t) {
      if (x >= nv) return false;
      used[x] = 1;
    }
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return false;
  }
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi = lo * -1.0;
  for (VertexId x = 0; x < nv; ++x) {
    if (!used[x]) continue;
    const Vec3& q = original.positions[x];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) return false;
    lo = Vec3{std::min(lo.x, q.x), std::min(lo.y, q.y), std::min(lo.z, q.z)};
    hi = Vec3{std::max(hi.x, q.x), std::max(hi.y, q.y), std::max(hi.z, q.z)};
  }
  const Vec3 extent = hi - lo;
  const int axis = extent.x >= extent.y && extent.x >= extent.z ? 0 : (extent.y >= extent.z ? 1 : 2);
  auto coordinate = [axis](const Vec3& q) { return axis == 0 ? q.x : (axis == 1 ? q.y : q.z); };
  // Faces ordered by centroid (ties by index, so the halves are equal in size on flat inputs).
  std::vector<std::pair<double, std::uint32_t>> order(nf);
  for (std::uint32_t f = 0; f < nf; ++f) {
    const Triangle& t = original.faces[f];
    order[f] = {coordinate(original.positions[t[0]]) + coordinate(original.positions[t[1]]) +
                    coordinate(original.positions[t[2]]),
                f};
  }
  std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(nf / 2), order.end());
  std::vector<std::uint8_t> side(nf, 0);
  for (std::size_t i = nf / 2; i < nf; ++i) side[order[i].second] = 1;
  std::vector<std::uint8_t> sides(nv, 0), seam(nv, 0);
  for (std::uint32_t f = 0; f < nf; ++f) {
    for (VertexId x : original.faces[f]) sides[x] |= static_cast<std::uint8_t>(1u << side[f]);
  }
  std::size_t seam_vertices = 0;
  for (VertexId x = 0; x < nv; ++x) {
    seam[x] = sides[x] == 3;
    seam_vertices += seam[x];
  }
  std::array<Half, 2> halves;

  // The original vertex normals (the same sums, in the same order, as Decimator::build's).
  {
    const std::vector<Vec3> n = compute_vertex_normals(original);
    normals.assign(n.begin(), n.end());
  }

  DecimateOptions half_options = options;
  half_options.relax_bounds_when_stuck = false;  // the seam's pass relaxes, with everything in view
  half_options.flip_between_levels = false;      // a flip could join two seam vertices
  parallel_for(2, threads, [&](std::size_t p) {
    Half& h = halves[p];
    cut_half(original, side, seam, static_cast<int>(p), h);
    h.dec = std::make_unique<Decimator>(h.mesh, half_options);
    h.built = h.dec->build().ok();
  });
  if (!halves[0].built || !halves[1].built) return false;

  // Components: each keeps its share of the target in the final pass.
  UnionFind components(nv);
  for (const Triangle& t : original.faces) {
    components.unite(t[0], t[1]);
    components.unite(t[0], t[2]);
  }
  std::vector<std::size_t> component_faces(nv, 0);
  for (const Triangle& t : original.faces) ++component_faces[components.find(t[0])];
  std::size_t component_count = 0, used_vertices = 0;
  for (VertexId x = 0; x < nv; ++x) {
    if (!used[x]) continue;
    ++used_vertices;
    component_count += components.find(x) == x;
  }
  // The genus (only for the default target), from Euler's formula: E = (3F + B) / 2 with B the
  // boundary half-edges (those without a twin in either half, nor across the seam).
  auto genus = [&] {
    std::vector<std::uint64_t> twinless;
    for (const Half& h : halves) h.dec->twinless_half_edges(h.to_global, twinless);
    std::sort(twinless.begin(), twinless.end());
    UnionFind loops(nv);
    std::vector<std::uint8_t> on_boundary(nv, 0);
    std::size_t boundary_half_edges = 0;
    for (const std::uint64_t e : twinless) {
      const VertexId a = static_cast<VertexId>(e >> 32), b = static_cast<VertexId>(e & 0xffffffffu);
      if (std::binary_search(twinless.begin(), twinless.end(), (std::uint64_t(b) << 32) | a)) continue;
      ++boundary_half_edges;
      loops.unite(a, b);
      on_boundary[a] = on_boundary[b] = 1;
    }
    std::size_t loop_count = 0;
    for (VertexId x = 0; x < nv; ++x) loop_count += on_boundary[x] && loops.find(x) == x;
    const long edges = static_cast<long>((3 * nf + boundary_half_edges) / 2);
    const long chi = static_cast<long>(used_vertices) - edges + static_cast<long>(nf);
    return static_cast<int>((2 * static_cast<long>(component_count) - chi - static_cast<long>(loop_count)) / 2);
  };
  std::size_t target = options.target_faces;
  if (target == 0) target = std::max<std::size_t>(nf / 300, 100 + 50 * static_cast<std::size_t>(std::max(0, genus())));
  target = std::min(target, nf);

  parallel_for(2, threads, [&](std::size_t p) {
    Half& h = halves[p];
    h.dec->pin(h.pinned);
    h.dec->use_original_normals(normals, h.to_global);
    h.dec->share_targets(nf, kHalfTargetScale, {});
    h.dec->run(target, h.result);
    h.dec->assemble(h.result);
    h.dec.reset();  // its arrays are not needed any more: the seam's Decimator comes next
  });

  // Glue the halves' results (their base vertices are original vertices; seam vertices are in
  // both) and decimate that mesh to the target.
  std::vector<VertexId> merged_of(nv, kNone), merged_to_global;
  TriangleMesh merged;
  for (const Half& h : halves) {
    for (const Triangle& t : h.result.base_mesh.faces) {
      Triangle m;
      for (int c = 0; c < 3; ++c) {
        const VertexId g = h.to_global[h.result.base_to_original[t[c]]];
        if (merged_of[g] == kNone) {
          merged_of[g] = static_cast<VertexId>(merged_to_global.size());
          merged_to_global.push_back(g);
        }
        m[c] = merged_of[g];
      }
      merged.faces.push_back(m);
    }
  }
  merged.positions.resize(merged_to_global.size());
  for (std::size_t m = 0; m < merged_to_global.size(); ++m) merged.positions[m] = original.positions[merged_to_global[m]];
  DecimateResult seam_result;
  seam_result.quality_floor_used = options.min_quality;
  seam_result.normal_bound_used_deg = options.max_normal_change_deg;
  seam_result.original_normal_bound_used_deg = options.max_original_normal_deviation_deg;
  {
    Decimator dec(merged, options);
    if (!dec.build().ok()) return false;  // cannot happen for a cleaned input (see above)
    dec.use_original_normals(normals, merged_to_global);
    std::vector<std::size_t> faces_of_vertex(merged_to_global.size());
    for (std::size_t m = 0; m < merged_to_global.size(); ++m)
      faces_of_vertex[m] = component_faces[components.find(merged_to_global[m])];
    dec.share_targets(nf, 1, std::move(faces_of_vertex));
    dec.run(target, seam_result);
    dec.assemble(seam_result);
  }

  // Back to original vertex ids: a vertex removed in a half points to its half's parent, one
  // removed in the seam's pass to that pass's parent, so every chain still ends at a base vertex.
  result = DecimateResult{};
  result.base_mesh = std::move(seam_result.base_mesh);
  result.base_to_original.resize(seam_result.base_to_original.size());
  result.original_to_base.assign(nv, kNone);
  for (std::size_t b = 0; b < result.base_to_original.size(); ++b) {
    const VertexId g = merged_to_global[seam_result.base_to_original[b]];
    result.base_to_original[b] = g;
    result.original_to_base[g] = static_cast<VertexId>(b);
  }
  result.collapsed_into.assign(nv, kNone);
  for (const Half& h : halves) {
    for (std::size_t l = 0; l < h.to_global.size(); ++l) {
      if (h.result.collapsed_into[l] != kNone) result.collapsed_into[h.to_global[l]] = h.to_global[h.result.collapsed_into[l]];
    }
  }
  for (std::size_t m = 0; m < merged_to_global.size(); ++m) {
    if (seam_result.collapsed_into[m] != kNone)
      result.collapsed_into[merged_to_global[m]] = merged_to_global[seam_result.collapsed_into[m]];
  }
  find_forest_roots(used, result);

  auto add_refusals = [&](const DecimateResult::Refusals& r) {
    result.refusals.link += r.link;
    result.refusals.quality += r.quality;
    result.refusals.normal += r.normal;
    result.refusals.boundary += r.boundary;
    result.refusals.valence += r.valence;
    result.refusals.topology_minimum += r.topology_minimum;
  };
  for (const Half& h : halves) {
    result.collapses += h.result.collapses;
    result.freezing_levels = std::max(result.freezing_levels, h.result.freezing_levels);
    if (result.collapses_per_level.size() < h.result.collapses_per_level.size())
      result.collapses_per_level.resize(h.result.collapses_per_level.size(), 0);
    for (std::size_t k = 0; k < h.result.collapses_per_level.size(); ++k)
      result.collapses_per_level[k] += h.result.collapses_per_level[k];
    add_refusals(h.result.refusals);
  }
  add_refusals(seam_result.refusals);
  result.collapses += seam_result.collapses;
  result.freezing_levels += seam_result.freezing_levels;
  result.collapses_per_level.insert(result.collapses_per_level.end(), seam_result.collapses_per_level.begin(),
                                    seam_result.collapses_per_level.end());
  result.stop_reason = seam_result.stop_reason;
  result.level_flips = seam_result.level_flips;
  result.quality_floor_used = seam_result.quality_floor_used;
  result.normal_bound_used_deg = seam_result.normal_bound_used_deg;
  result.original_normal_bound_used_deg = seam_result.original_normal_bound_used_deg;
  result.relaxed_collapses = seam_result.relaxed_collapses;
  result.components = seam_result.components;
  result.target_faces = target;
  result.halves = 2;
  result.seam_vertices = seam_vertices;
  result.seam_pass_faces = merged.faces.size();
  return true;
}

}  // namespace

Result<DecimateResult> decimate(const TriangleMesh& original, const DecimateOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!(options.min_quality >= 0 && options.min_quality <= 1)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "min_quality must lie in [0, 1]");
  }
  if (!(options.max_normal_change_deg > 0 && options.max_normal_change_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "max_normal_change_deg must lie in (0, 180]");
  }
  if (!(options.max_original_normal_deviation_deg > 0 && options.max_original_normal_deviation_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "max_original_normal_deviation_deg must lie in (0, 180]");
  }
  if (!(options.boundary_corner_deg > 0 && options.boundary_corner_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "boundary_corner_deg must lie in (0, 180]");
  }
  if (options.threads < 0) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "threads must be >= 0");
  }
  DecimateResult result;
  // The original vertex normals: the one Decimator's, or the split's own copy.
  std::unique_ptr<Decimator> dec;
  BigVector<Vec3> split_normals;
  const BigVector<Vec3>* normals = &split_normals;
  const int threads = resolve_thread_count(options.threads);
  const bool split = options.split_min_faces > 0 && threads >= 2 && original.faces.size() >= options.split_min_faces &&
                     decimate_in_halves(original, options, threads, result, split_normals);
  if (!split) {
    result = DecimateResult{};
    dec = std::make_unique<Decimator>(original, options);
    if (Status s = dec->build(); !s.ok()) return s.error();
    std::size_t target = options.target_faces;
    if (target == 0) {
      target = std::max<std::size_t>(original.faces.size() / 300, 100 + 50 * static_cast<std::size_t>(std::max(0, dec->total_genus())));
    }
    target = std::min(target, original.faces.size());
    result.target_faces = target;
    result.quality_floor_used = options.min_quality;
    result.normal_bound_used_deg = options.max_normal_change_deg;
    result.original_normal_bound_used_deg = options.max_original_normal_deviation_deg;
    dec->run(target, result);
    dec->assemble(result);
    normals = &dec->original_normals();
  }
  std::vector<Vec3> corner_normal(result.base_to_original.size());
  for (std::size_t b = 0; b < corner_normal.size(); ++b) corner_normal[b] = (*normals)[result.base_to_original[b]];
  result.quality_flips = flip_for_quality(result.base_mesh, options.flip_max_dihedral_deg, corner_normal);
  if (options.move_within_trees) {
    const double cos_normal = std::cos(options.max_normal_change_deg * kPi / 180.0);
    const double cos_original = options.max_original_normal_deviation_deg >= 180
                                    ? -2.0
                                    : std::cos(options.max_original_normal_deviation_deg * kPi / 180.0);
    TreeMover mover(original, result, *normals, options.move_max_error_growth, cos_normal, cos_original);
    std::vector<Triangle> before;
    for (int round = 0; round < kMoveRounds; ++round) {
      const std::size_t moved = mover.round(result);
      result.tree_moves += moved;
      if (moved == 0) break;
      for (std::size_t b = 0; b < corner_normal.size(); ++b) corner_normal[b] = (*normals)[result.base_to_original[b]];
      before = result.base_mesh.faces;
      result.quality_flips += flip_for_quality(result.base_mesh, options.flip_max_dihedral_deg, corner_normal);
      mover.faces_changed(before, result.base_mesh.faces);
    }
  }
  result.low_quality_faces = 0;
  for (const Triangle& t : result.base_mesh.faces) {
    const auto& P = result.base_mesh.positions;
    if (triangle_quality(P[t[0]], P[t[1]], P[t[2]]) < options.min_quality) ++result.low_quality_faces;
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace pdemesh
