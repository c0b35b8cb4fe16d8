// Internals of the decimation (core/decimate.h), shared by its sources and nothing else: the
// working half-edge mesh and its collapse loop (Decimator, core/decimate_collapse.cpp), the split
// decimation in two halves (core/decimate_halves.cpp) and the improvements of the finished base
// (base flips and tree moves, core/decimate_improve.cpp); core/decimate.cpp checks the options and
// runs them in turn.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <utility>
#include <vector>

#include "core/decimate.h"
#include "core/features.h"
#include "core/huge_pages.h"
#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh::decimate_detail {

inline constexpr std::uint32_t kNone = kInvalidId;
inline constexpr double kPi = 3.14159265358979323846;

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
  double weight;       // paper eq. 5, mixed with the quadric error (DecimateOptions::quadric_weight)
  float tie;           // |u - v| * deg(u)^2: orders the many zero-weight (flat) candidates
  std::uint32_t code;  // half-edge * 2 + direction (1: u = to(h), only for boundary half-edges)
  VertexId u;
  std::uint32_t stamp;  // stamp of u when the entry was made
  // quad_version_ of v when the entry was made: v's quadric grows when v absorbs a collapse,
  // which makes this weight stale although u's faces did not change.
  std::uint32_t target_version;
};

// Garland-Heckbert error quadric, area-weighted: Q(p) = sum of w_i * (n_i . p + d_i)^2 over the
// planes it was built from (a vertex's original faces and, on the boundary, planes through its
// boundary edges perpendicular to the surface). Stored as the 10 entries of the symmetric 4x4
// matrix plus the summed weight, so rms() is the weighted RMS distance of p to those planes: a
// length, comparable across regions of any size.
struct Quadric {
  double xx = 0, xy = 0, xz = 0, xw = 0, yy = 0, yz = 0, yw = 0, zz = 0, zw = 0, ww = 0;
  double weight = 0;

  void add_plane(const Vec3& n, double d, double w) {
    xx += w * n.x * n.x;
    xy += w * n.x * n.y;
    xz += w * n.x * n.z;
    xw += w * n.x * d;
    yy += w * n.y * n.y;
    yz += w * n.y * n.z;
    yw += w * n.y * d;
    zz += w * n.z * n.z;
    zw += w * n.z * d;
    ww += w * d * d;
    weight += w;
  }
  Quadric& operator+=(const Quadric& o) {
    xx += o.xx;
    xy += o.xy;
    xz += o.xz;
    xw += o.xw;
    yy += o.yy;
    yz += o.yz;
    yw += o.yw;
    zz += o.zz;
    zw += o.zw;
    ww += o.ww;
    weight += o.weight;
    return *this;
  }
  double eval(const Vec3& p) const {
    const double x = p.x, y = p.y, z = p.z;
    return x * (xx * x + 2 * (xy * y + xz * z + xw)) + y * (yy * y + 2 * (yz * z + yw)) +
           z * (zz * z + 2 * zw) + ww;
  }
  // Weighted RMS distance of p to the planes (0 for an empty quadric).
  double rms(const Vec3& p) const { return weight > 0 ? std::sqrt(std::max(0.0, eval(p)) / weight) : 0.0; }
};

enum class Refusal { none, link, quality, normal, boundary, valence, topology_minimum, feature };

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
void find_forest_roots(const std::vector<std::uint8_t>& used, DecimateResult& result);

// Boundary corners of `mesh` per vertex (empty when there are none or turn_deg is 0); see
// DecimateOptions::boundary_feature_deg. `scale` is in the mesh's units.
std::vector<std::uint8_t> boundary_feature_corners(const TriangleMesh& mesh, double turn_deg, double scale);

class Decimator {
 public:
  Decimator(const TriangleMesh& mesh, const DecimateOptions& options) : pos_(mesh.positions), opt_(options) {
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
  // Kept vertices are never removed (other vertices may collapse into them): boundary corners.
  void keep(std::vector<std::uint8_t> kept) { kept_ = std::move(kept); }
  // Sharp features (core/features.h): a crease vertex is removed only along one of its crease
  // edges (into the next vertex of its curve), and crease edges are never flipped, so every
  // crease stays a chain of edges of the working mesh. Its corners are kept (keep()).
  void use_features(const FeatureGraph& features);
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
  // Quadric error (DecimateOptions::quadric_weight): per vertex, given by the caller instead of
  // computed from this mesh's faces at run() (the split's seam pass: the halves' accumulated
  // quadrics). After run(), each surviving vertex's quadric covers the faces of its tree.
  void use_quadrics(BigVector<Quadric> q) { quad_ = std::move(q); }
  const BigVector<Quadric>& quadrics() const { return quad_; }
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
  bool kept(VertexId x) const { return !kept_.empty() && kept_[x] != 0; }
  bool sliver_corner(VertexId x) const { return !sliver_corner_.empty() && sliver_corner_[x] != 0; }
  bool crease_vertex(VertexId x) const { return !crease_vertex_.empty() && crease_vertex_[x] != 0; }
  bool crease_edge(std::uint32_t h) const { return !crease_he_.empty() && crease_he_[h] != 0; }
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

  // Defined in decimate_collapse.cpp and called only there. inline keeps the inlining they had
  // when the class had internal linkage; check and collapse, called once each, went into run(),
  // which GCC no longer did for members of a class with external linkage (always_inline).
  inline bool push_best(VertexId x);
  inline double curvature(std::size_t face1, std::size_t face2) const;
  [[gnu::always_inline]] inline Refusal check(VertexId u, VertexId v, std::uint32_t edge_he);
  [[gnu::always_inline]] inline void collapse(VertexId u, VertexId v, std::uint32_t edge_he);
  inline bool try_flip(std::uint32_t e1);
  inline void compute_quadrics();
  inline std::size_t flip_sweep(const std::vector<VertexId>& vertices, bool repush);

  const std::vector<Vec3>& pos_;
  const DecimateOptions& opt_;
  // Everything a sweep around a vertex and its candidates read of a face, in one cache line: the
  // sweep is a chain of dependent loads (twin after twin), and the candidates' weights and tests
  // then read the corners, normal, freeze level and refusal stamps of the same faces.
  struct alignas(64) FaceRecord {
    Triangle t;                                    // corners; half-edge 3f + i runs t[i] -> t[i + 1]
    std::uint32_t opp[3] = {kNone, kNone, kNone};  // twin half-edges, kNone on the boundary
    std::uint32_t frozen = 0;                      // level id that froze this face's edges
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
  Candidate pushed_{};              // the entry push_best pushed last
  std::vector<VertexId> deferred_;  // vertices whose candidates were all frozen this level
  std::vector<VertexId> waiting_list_;
  std::uint32_t level_id_ = 1;
  std::vector<std::uint32_t> comp_of_;  // per vertex
  std::vector<Component> comps_;
  std::vector<VertexId> collapsed_into_;
  DecimateResult::Refusals refusals_;
  double min_quality_ = 0.25;  // the quality floor of the current stage (see kRelaxedStages)
  double normal_deg_ = 60;     // the per-collapse normal bound of the current stage
  double original_deg_ = 90;   // the original-normal bound of the current stage
  std::size_t stage_ = 0;      // next entry of kRelaxedStages
  double cos_normal_ = 0.5;
  double opt_cos_normal_ = 0.5;  // the options' own bounds, for well-shaped regions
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
  std::vector<std::uint8_t> kept_;    // per vertex (empty: none); see keep()
  // See use_features(); empty without creases. Per half-edge, equal on both halves of an edge and
  // carried along when a collapse glues two edges or a flip renumbers them.
  std::vector<std::uint8_t> crease_he_;
  std::vector<std::uint8_t> crease_vertex_;  // per vertex: on a crease (and not on the boundary)
  // Per crease vertex that may be removed (not a corner): its two original crease neighbours.
  std::vector<std::array<VertexId, 2>> crease_nb_;
  // Whether removing crease vertex u would leave a base edge whose chain bulges too far from it.
  inline bool chain_bulges(VertexId u) const;
  // Per vertex (empty: none): a corner of an original sliver (Q < kSliverQuality). When a collapse
  // removes a short edge of such a vertex, the sliver corners' original normals are not held against
  // the new faces, only their sum's orientation: those normals are noise, and camelhead's cluster
  // of slivers (Q 0.017, around vertex 8, an edge 1 % as long as its neighbours) was never
  // collapsed, leaving original slivers in the base and every level.
  std::vector<std::uint8_t> sliver_corner_;
  // Per vertex (empty when quadric_weight is 0): the quadric of the original faces it stands for,
  // and a version bumped whenever it grows (Candidate::target_version).
  BigVector<Quadric> quad_;
  std::vector<std::uint32_t> quad_version_;
  double quadric_weight_ = 0;
  double level_share_ = 0;  // DecimateOptions::quadric_level_share when quadrics are on, else 0 (off)
  std::size_t share_total_faces_ = 0;  // see share_targets(); 0: this mesh's own face count
  std::size_t share_scale_ = 1;
  std::vector<std::size_t> share_faces_of_vertex_;
};

// The result before the base flips and tree moves, as decimate() would get it from one Decimator,
// and the original vertex normals. Returns false when the split is not possible (then nothing
// was decided: the caller decimates in one piece, which also reports any input error).
// `corners`: boundary_feature_corners of the original (empty: none), kept in both passes.
bool decimate_in_halves(const TriangleMesh& original, const DecimateOptions& options, int threads,
                        const std::vector<std::uint8_t>& corners, DecimateResult& result,
                        BigVector<Vec3>& normals);

// The base flips (DecimateOptions::flip_max_dihedral_deg) and, with move_within_trees, the rounds
// of tree moves, each followed by base flips; `normals` are the original vertex normals.
// Crease vertices and base crease edges (result.base_feature_edges) stay as they are.
void improve_base(const TriangleMesh& original, const DecimateOptions& options,
                  const BigVector<Vec3>& normals, const std::vector<std::uint8_t>& crease_vertex,
                  DecimateResult& result);

}  // namespace pdemesh::decimate_detail
