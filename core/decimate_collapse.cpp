// The collapse loop of the decimation (PIPELINE.md §1; He et al., "Constructing Subdivision
// Connectivity Mesh via PDE Parameterization", §2.1): the Decimator's build, candidate weights,
// refusal rules, collapses, flips between levels and the levels of freezing.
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
#include "core/decimate_internal.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <numeric>
#include <tuple>
#include <vector>

namespace pdemesh::decimate_detail {
namespace {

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
constexpr RelaxedStage kRelaxedStages[] = {{0.15, 0, 0},    {0.08, 0, 0},   {0.04, 0, 0}, {0.02, 0, 0},
                                           {0.01, 0, 0},    {0.0, 0, 0},    {0.0, 90, 0}, {0.0, 120, 120},
                                           {0.0, 120, 150}, {0.0, 120, 180}};

// std heap functions build a max-heap; this "greater" order turns it into a min-heap.
struct LaterFirst {
  bool operator()(const Candidate& a, const Candidate& b) const {
    return a.weight > b.weight || (a.weight == b.weight && a.tie > b.tie);
  }
};

// Fewest vertices a closed surface of genus g can be triangulated with (Heawood bound; 4 for the
// sphere: the tetrahedron).
std::size_t min_vertices_closed(int genus) {
  if (genus <= 0) return 4;
  return static_cast<std::size_t>(std::ceil((7.0 + std::sqrt(1.0 + 48.0 * genus)) / 2.0));
}

}  // namespace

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

Status Decimator::build() {
  const std::size_t nv = pos_.size();
  const std::size_t nf = fr_.size();
  if (nf == 0) return make_error(ErrorKind::invalid_input, "decimate_empty_input", "the mesh has no faces");
  if (nf * 3 >= kNone / 2) {
    return make_error(ErrorKind::invalid_input, "decimate_too_many_faces",
                      "the mesh has too many faces to decimate");
  }
  for (const Vec3& p : pos_) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return make_error(ErrorKind::invalid_input, "decimate_non_finite_position",
                        "a vertex position is NaN or infinite");
    }
  }
  std::vector<std::uint32_t> offset(nv + 1, 0);
  for (const FaceRecord& r : fr_) {
    const Triangle& t = r.t;
    for (VertexId x : t) {
      if (x >= nv)
        return make_error(ErrorKind::invalid_input, "decimate_index_out_of_range",
                          "a face names a vertex that does not exist");
    }
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      return make_error(ErrorKind::invalid_input, "decimate_degenerate_face",
                        "a face repeats a vertex (clean the mesh first)");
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
        return make_error(ErrorKind::invalid_input, "decimate_non_manifold_edge",
                          "an edge has more than two faces (clean the mesh first)");
      }
      if (same > 1) {
        return make_error(ErrorKind::invalid_input, "decimate_inconsistent_orientation",
                          "two faces on an edge disagree in orientation (clean the mesh first)");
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
      return make_error(ErrorKind::invalid_input, "decimate_non_manifold_vertex",
                        "the faces around a vertex do not form one fan (clean the mesh first)");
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
    if (fq(f) < kSliverQuality) {
      if (sliver_corner_.empty()) sliver_corner_.assign(nv, 0);
      for (VertexId x : t) sliver_corner_[x] = 1;
    }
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

void Decimator::use_features(const FeatureGraph& features) {
  crease_he_.clear();
  crease_vertex_.clear();
  if (features.empty() || features.neighbours.size() != pos_.size()) return;
  crease_he_.assign(fr_.size() * 3, 0);
  crease_vertex_.assign(pos_.size(), 0);
  for (std::uint32_t h = 0; h < fr_.size() * 3; ++h) {
    // Boundary edges are feature edges too, but the boundary rules already keep them.
    if (twin(h) == kNone || !features.is_feature_edge(from(h), to(h))) continue;
    crease_he_[h] = 1;
    crease_vertex_[from(h)] = crease_vertex_[to(h)] = 1;
  }
  crease_nb_.assign(pos_.size(), {kNone, kNone});
  for (VertexId x = 0; x < pos_.size(); ++x) {
    if (is_boundary(x)) crease_vertex_[x] = 0;  // a crease reaching the boundary ends at a corner
    if (crease_vertex_[x] && features.neighbours[x].size() == 2)
      crease_nb_[x] = {features.neighbours[x][0], features.neighbours[x][1]};
  }
}

// The chain that removing u leaves between the surviving vertices on either side of it along its
// curve (through the crease vertices removed before) must stay within kMaxChainBulge of its
// length from the straight base edge: the layout takes the chain as that edge's patch boundary, and
// a bulging side makes thin level triangles (fandisk at 100 base faces: level-1 min Q 0.055).
bool Decimator::chain_bulges(VertexId u) const {
  constexpr double kMaxChainBulge = 0.1;
  if (crease_nb_.empty() || crease_nb_[u][0] == kNone) return false;
  VertexId ends[2];
  for (int side = 0; side < 2; ++side) {
    VertexId prev = u, x = crease_nb_[u][side];
    for (std::size_t guard = 0; removed_[x] && crease_nb_[x][0] != kNone && guard < pos_.size(); ++guard) {
      const VertexId next = crease_nb_[x][0] == prev ? crease_nb_[x][1] : crease_nb_[x][0];
      prev = x;
      x = next;
    }
    ends[side] = x;
  }
  const Vec3 a = pos_[ends[0]], d = pos_[ends[1]] - a;
  const double dd = squared_norm(d);
  auto off_chord = [&](VertexId x) {
    const double t = dd > 0 ? std::clamp(dot(pos_[x] - a, d) / dd, 0.0, 1.0) : 0.0;
    return squared_norm(pos_[x] - (a + d * t));
  };
  const double limit = kMaxChainBulge * kMaxChainBulge * dd;
  if (off_chord(u) > limit) return true;
  for (int side = 0; side < 2; ++side) {
    VertexId prev = u, x = crease_nb_[u][side];
    for (std::size_t guard = 0; x != ends[side] && guard < pos_.size(); ++guard) {
      if (off_chord(x) > limit) return true;
      const VertexId next = crease_nb_[x][0] == prev ? crease_nb_[x][1] : crease_nb_[x][0];
      prev = x;
      x = next;
    }
  }
  return false;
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
  for (std::size_t i = 0; i < k; ++i)
    c = std::max(c, 1.0 - std::max(gram_[i * k + face1], gram_[i * k + face2]));
  return 0.5 * c;
}

// Pushes the best candidate of x: the lowest weight among its candidates that are neither frozen
// nor refused since x last changed. One entry per vertex instead of one per half-edge keeps the
// heap about six times smaller; the next one is pushed when this one is refused. A vertex whose
// remaining candidates are all frozen waits for the next level.
bool Decimator::push_best(VertexId x) {
  if (pinned(x) || kept(x)) return false;
  gather_out(x, out_x_);
  const std::size_t k = out_x_.size();
  normals_u_.resize(k);
  for (std::size_t i = 0; i < k; ++i) normals_u_[i] = nrm(out_x_[i] / 3);
  // dot() multiplies and adds in the same order for (a, b) and (b, a), so the symmetric fill
  // gives the same values as computing each product where it is used.
  gram_.resize(k * k);
  for (std::size_t i = 0; i < k; ++i) {
    for (std::size_t j = i; j < k; ++j)
      gram_[i * k + j] = gram_[j * k + i] = dot(normals_u_[i], normals_u_[j]);
  }
  const double deg = valence_[x];
  const double deg2 = deg * deg;
  Candidate best{0, 0, kNone, x, stamp_[x], 0};
  bool waits = false;
  // Sweeping counter-clockwise, the twin of out_x_[i] lies in the face of out_x_[i - 1].
  auto consider = [&](std::uint32_t h, std::uint32_t dir, VertexId v, std::size_t f1, std::size_t f2) {
    const std::uint32_t code = h * 2 + dir;
    if (refused(code) == stamp_[x] + 1 || pinned(v)) return;
    if (crease_vertex(x) && !crease_edge(h)) return;  // only along its curve (check() says why)
    if (frozen(h)) {
      waits = true;
      return;
    }
    const double len = distance(pos_[x], pos_[v]);
    double w = len * curvature(f1, f2) * deg2;
    if (quadric_weight_ > 0) {
      // v stays where it is and stands for both regions: the RMS distance of v to their planes.
      Quadric q = quad_[x];
      q += quad_[v];
      w = (1 - quadric_weight_) * w + quadric_weight_ * q.rms(pos_[v]);
    }
    const float tie = static_cast<float>(len * deg2);
    if (best.code == kNone || w < best.weight || (w == best.weight && tie < best.tie)) {
      best.weight = w;
      best.tie = tie;
      best.code = code;
      best.target_version = quad_version_.empty() ? 0 : quad_version_[v];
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
  if (crease_vertex(u) && (!crease_edge(e1) || chain_bulges(u))) return Refusal::feature;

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
  // Removing a sliver's short edge (at most a quarter of u's longest) moves the surface by less than
  // that edge: its corners' noisy original normals are then not held against the new faces.
  bool short_sliver_edge = false;
  if (sliver_corner(u)) {
    double longest = 0;
    for (VertexId x : ring_u_) longest = std::max(longest, squared_norm(pos_[u] - pos_[x]));
    short_sliver_edge = squared_norm(pos_[u] - pos_[v]) * 16 <= longest;
  }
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
      if (squared_norm(orig_vnormal_[x]) > 0 && !(short_sliver_edge && sliver_corner(x)) &&
          dot(orig_vnormal_[x], n) < cos_original)
        bad_normal = true;
      around += orig_vnormal_[x];
    }
    if (opt_.max_original_normal_deviation_deg < 180 && squared_norm(around) > 0 && dot(around, n) <= 0)
      bad_normal = true;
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
    if (!crease_he_.empty()) {
      // The two edges become one: a crease if either was (the curve runs on through v).
      const std::uint8_t c = (x != kNone && crease_he_[x]) || (y != kNone && crease_he_[y]);
      if (x != kNone) crease_he_[x] = c;
      if (y != kNone) crease_he_[y] = c;
    }
    glued[2 * k] = x;
    glued[2 * k + 1] = y;
    face_alive_[e / 3] = 0;
  }
  Component& comp = comps_[comp_of_[u]];
  comp.faces -= edge_faces;
  comp.vertices -= 1;
  removed_[u] = 1;
  collapsed_into_[u] = v;
  if (!quad_.empty()) {
    quad_[v] += quad_[u];
    ++quad_version_[v];
  }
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
  constexpr double kMinGain = 1e-3;       // ignore flips that improve Q by rounding noise
  constexpr double kRoundingBand = 1e-9;  // far above the rounding of Q (a few 1e-16)
  if (!face_alive_[e1 / 3]) return false;
  const std::uint32_t e2 = twin(e1);
  if (e2 == kNone || crease_edge(e1)) return false;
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
  const Vec3 mean_old =
      normalized(triangle_normal_unnormalized(pa, pb, pc) + triangle_normal_unnormalized(pb, pa, pd));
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
    // The outer edges get new half-edge ids: their crease flag goes with them.
    if (!crease_he_.empty()) crease_he_[h] = o != kNone ? crease_he_[o] : 0;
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

// Each face's plane, weighted by its area, goes to its three corners; each boundary edge adds the
// plane through it perpendicular to its face, weighted by its squared length, to its two ends, so
// cutting a boundary's corner costs like cutting a ridge. A half's seam (both ends pinned) is no
// boundary of the surface: it adds nothing.
void Decimator::compute_quadrics() {
  quad_.assign(pos_.size(), Quadric{});
  for (std::uint32_t f = 0; f < fr_.size(); ++f) {
    if (!face_alive_[f]) continue;
    const Triangle& t = tri(f);
    const Vec3 n2 = triangle_normal_unnormalized(pos_[t[0]], pos_[t[1]], pos_[t[2]]);
    const double area = 0.5 * norm(n2);
    if (!(area > 0)) continue;
    const Vec3 n = n2 / (2 * area);
    const double d = -dot(n, pos_[t[0]]);
    for (VertexId x : t) quad_[x].add_plane(n, d, area / 3);
    for (int i = 0; i < 3; ++i) {
      const std::uint32_t h = 3 * f + static_cast<std::uint32_t>(i);
      if (twin(h) != kNone) continue;
      const VertexId a = from(h), b = to(h);
      if (pinned(a) && pinned(b)) continue;
      const Vec3 e = pos_[b] - pos_[a];
      const Vec3 m = normalized(cross(e, n));
      if (squared_norm(m) == 0) continue;
      const double dm = -dot(m, pos_[a]);
      quad_[a].add_plane(m, dm, 0.5 * squared_norm(e));
      quad_[b].add_plane(m, dm, 0.5 * squared_norm(e));
    }
  }
}

void Decimator::run(std::size_t target_total, DecimateResult& result) {
  cos_normal_ = std::cos(opt_.max_normal_change_deg * kPi / 180.0);
  cos_original_ = opt_.max_original_normal_deviation_deg >= 180
                      ? -2.0
                      : std::cos(opt_.max_original_normal_deviation_deg * kPi / 180.0);
  cos_corner_ = opt_.boundary_corner_deg >= 180 ? -2.0 : std::cos(opt_.boundary_corner_deg * kPi / 180.0);
  cos_flip_ = opt_.flip_max_dihedral_deg > 0 ? std::cos(opt_.flip_max_dihedral_deg * kPi / 180.0) : 1.0;

  quadric_weight_ = opt_.quadric_weight;
  level_share_ = quadric_weight_ > 0 && opt_.quadric_level_share < 1 ? opt_.quadric_level_share : 0.0;
  if (quadric_weight_ > 0) {
    if (quad_.size() != pos_.size()) compute_quadrics();
    quad_version_.assign(pos_.size(), 0);
  }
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
    comp.target = static_cast<std::size_t>(
        std::llround(static_cast<double>(target_total * share_scale_) * static_cast<double>(share_faces) /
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
    // With quadrics, a level performs only its cheapest candidates (those weighing at most the
    // level_share quantile of the candidates at its start); the others wait for the next level,
    // so the error decides where the mesh is reduced, not only in which order.
    double level_limit = -1;  // < 0: not yet computed for this level
    std::vector<double> level_weights;
    while (comp.faces > comp.target) {
      if (level_share_ > 0 && level_limit < 0 && !heap_.empty()) {
        level_weights.clear();
        for (const Candidate& c : heap_) {
          if (!stale(c)) level_weights.push_back(c.weight);
        }
        level_limit = std::numeric_limits<double>::infinity();
        if (!level_weights.empty()) {
          const std::size_t k =
              std::min(level_weights.size() - 1,
                       static_cast<std::size_t>(level_share_ * static_cast<double>(level_weights.size())));
          std::nth_element(level_weights.begin(), level_weights.begin() + static_cast<std::ptrdiff_t>(k),
                           level_weights.end());
          level_limit = level_weights[k];
        }
      }
      if (level_share_ > 0 && level_collapses > 0 && !heap_.empty() && heap_.front().weight > level_limit) {
        // The rest of this level's candidates wait for the next level.
        for (const Candidate& c : heap_) {
          if (stale(c) || waiting_[c.u] == level_id_) continue;
          waiting_[c.u] = level_id_;
          deferred_.push_back(c.u);
        }
        heap_.clear();
      }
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
        result.original_normal_bound_used_deg =
            std::max(result.original_normal_bound_used_deg, original_deg_);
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
        level_limit = -1;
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
      // v's quadric grew since the entry was made (v absorbed another vertex): weigh u's
      // candidates again.
      if (!quad_version_.empty() && quad_version_[v] != c.target_version) {
        push_best(u);
        continue;
      }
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
          case Refusal::feature: ++refusals_.feature; break;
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
    result.base_mesh.faces.push_back(Triangle{result.original_to_base[t[0]], result.original_to_base[t[1]],
                                              result.original_to_base[t[2]]});
    if (triangle_quality(pos_[t[0]], pos_[t[1]], pos_[t[2]]) < opt_.min_quality) ++result.low_quality_faces;
  }
  result.base_feature_edges.clear();
  if (!crease_he_.empty()) {
    for (std::uint32_t h = 0; h < fr_.size() * 3; ++h) {
      if (!face_alive_[h / 3] || !crease_he_[h] || twin(h) == kNone || h > twin(h)) continue;
      const VertexId x = from(h), y = to(h);
      result.base_feature_edges.push_back((std::uint64_t{std::min(x, y)} << 32) | std::max(x, y));
    }
    std::sort(result.base_feature_edges.begin(), result.base_feature_edges.end());
  }
  result.collapsed_into = collapsed_into_;
  std::vector<std::uint8_t> used(nv);
  for (VertexId x = 0; x < nv; ++x) used[x] = vout_[x] != kNone;
  find_forest_roots(used, result);
}

}  // namespace pdemesh::decimate_detail
