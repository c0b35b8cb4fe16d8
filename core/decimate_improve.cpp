// Beyond the paper: improvements of the finished base mesh. Quality flips of base edges
// (DecimateOptions::flip_max_dihedral_deg) and moves of base vertices within their own decimation
// trees (DecimateOptions::move_within_trees). Neither creates a vertex: every base vertex stays
// an original vertex.
#include "core/decimate_internal.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <utility>
#include <vector>

namespace pdemesh::decimate_detail {
namespace {

// Rounds of tree moves, each followed by base flips (a move can make a flip worthwhile and back).
constexpr int kMoveRounds = 3;

// Quality flips on the finished base mesh (see DecimateOptions::flip_max_dihedral_deg). Lawson-
// style: an interior edge (a, b) with faces (a, b, c) and (b, a, d) becomes (c, d) when that
// raises min(Q) of the pair, the quad is nearly flat, (c, d) is not already an edge, and a and b
// keep valence >= 3. Each accepted flip strictly raises the pair's minimum Q, so the passes end;
// the pass cap only bounds the work on pathological inputs.
// corner_normal: per base vertex, its unit original normal; a flip must not create a face that
// opposes the sum of its corners' normals (the collapses guarantee the same, see Decimator::check).
// fixed: base edges never flipped (crease chains), as (lower << 32 | higher) base ids, sorted.
std::size_t flip_for_quality(TriangleMesh& mesh, double max_dihedral_deg,
                             const std::vector<Vec3>& corner_normal,
                             const std::vector<std::uint64_t>& fixed) {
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
        if (!fixed.empty() && std::binary_search(fixed.begin(), fixed.end(), key(a, b))) continue;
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
            double max_error_growth, double cos_normal, double cos_original,
            const std::vector<std::uint8_t>& crease_vertex, double error_weight)
      : P_(original.positions),
        error_weight_(error_weight),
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
    if (error_weight_ > 0) {
      // Each region's quadric: the planes of its members' original faces (area split among the
      // corners), as the collapses accumulated them (boundary base vertices never move).
      std::vector<Quadric> vq(nv);
      for (const Triangle& t : original.faces) {
        const Vec3 n2 = triangle_normal_unnormalized(P_[t[0]], P_[t[1]], P_[t[2]]);
        const double area = 0.5 * norm(n2);
        if (!(area > 0)) continue;
        const Vec3 n = n2 / (2 * area);
        for (VertexId x : t) vq[x].add_plane(n, -dot(n, P_[t[0]]), area / 3);
      }
      tree_q_.assign(nb, Quadric{});
      for (VertexId x = 0; x < nv; ++x) {
        if (r.forest_root_base[x] != kInvalidId) tree_q_[r.forest_root_base[x]] += vq[x];
      }
    }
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
    // Base vertices on creases stay too: their decimation tree holds vertices off the crease.
    if (!crease_vertex.empty()) {
      for (std::size_t b = 0; b < nb; ++b) on_boundary_[b] |= crease_vertex[r.base_to_original[b]];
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
  double error_weight_;          // DecimateOptions::move_quadric_weight (0: shape alone)
  std::vector<Quadric> tree_q_;  // per base vertex: its region's quadric (empty when error_weight_ is 0)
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
  constexpr double kKeepMinQ = 0.5;  // above this, trading some of the fan's worst Q for its mean is fine
  constexpr double kMinGain = 1e-3;  // score gain below rounding noise is no gain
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
    auto fan_corners = [&](std::uint32_t f, const Vec3& at, Vec3(&c)[3]) {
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
    // The quadric term: the RMS distance of the candidate to its region's original planes, in
    // units of the region's size (the square root of its area).
    auto region_rms = [&](VertexId p) {
      return error_weight_ > 0 && tree_q_[b].weight > 0
                 ? error_weight_ * tree_q_[b].rms(P[p]) / std::sqrt(tree_q_[b].weight)
                 : 0.0;
    };
    const double old_score = old_mean + old_min - region_rms(current);
    const double min_floor = std::min(old_min, kKeepMinQ);
    scored.clear();
    const std::uint32_t fan_size = fan_start_[b + 1] - fan_start_[b];
    for (std::uint32_t m = member_start_[b]; m < member_start_[b + 1]; ++m) {
      const VertexId p = members_[m];
      if (p == current) continue;
      // fan_shape with early refusals: a face below the floor, or a score that cannot exceed
      // the current one even if every face left were equilateral.
      double q_min = 1, q_sum = 0;
      const double p_error = region_rms(p);
      bool hopeless = false;
      for (std::uint32_t i = 0; i < fan_size && !hopeless; ++i) {
        Vec3 c[3];
        fan_corners(fan_[fan_start_[b] + i], P[p], c);
        const double q = triangle_quality(c[0], c[1], c[2]);
        q_min = std::min(q_min, q);
        q_sum += q;
        const double best_score = (q_sum + static_cast<double>(fan_size - i - 1)) / fan_size + q_min;
        hopeless = q_min < min_floor || best_score - p_error + kScoreSlack < old_score + kMinGain;
      }
      if (hopeless) continue;
      const double q_mean = q_sum / static_cast<double>(std::max<std::uint32_t>(1, fan_size));
      if (q_min < min_floor || !(q_mean + q_min - p_error > old_score + kMinGain)) continue;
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
      if (ok) scored.push_back({q_mean + q_min - p_error, p});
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
    constexpr double kStopSlack =
        1e-9;  // the stop test is squared; the decision is re-checked as the bound is computed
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

}  // namespace

void improve_base(const TriangleMesh& original, const DecimateOptions& options,
                  const BigVector<Vec3>& normals, const std::vector<std::uint8_t>& crease_vertex,
                  DecimateResult& result) {
  std::vector<Vec3> corner_normal(result.base_to_original.size());
  for (std::size_t b = 0; b < corner_normal.size(); ++b)
    corner_normal[b] = normals[result.base_to_original[b]];
  // The base crease edges in base ids (crease vertices never move, so these stay valid).
  std::vector<std::uint64_t> fixed;
  for (std::uint64_t k : result.base_feature_edges) {
    const VertexId x = result.original_to_base[k >> 32], y = result.original_to_base[k & 0xffffffffu];
    fixed.push_back((std::uint64_t{std::min(x, y)} << 32) | std::max(x, y));
  }
  std::sort(fixed.begin(), fixed.end());
  result.quality_flips =
      flip_for_quality(result.base_mesh, options.flip_max_dihedral_deg, corner_normal, fixed);
  if (options.move_within_trees) {
    const double cos_normal = std::cos(options.max_normal_change_deg * kPi / 180.0);
    const double cos_original = options.max_original_normal_deviation_deg >= 180
                                    ? -2.0
                                    : std::cos(options.max_original_normal_deviation_deg * kPi / 180.0);
    TreeMover mover(original, result, normals, options.move_max_error_growth, cos_normal, cos_original,
                    crease_vertex, options.move_quadric_weight);
    std::vector<Triangle> before;
    for (int round = 0; round < kMoveRounds; ++round) {
      const std::size_t moved = mover.round(result);
      result.tree_moves += moved;
      if (moved == 0) break;
      for (std::size_t b = 0; b < corner_normal.size(); ++b)
        corner_normal[b] = normals[result.base_to_original[b]];
      before = result.base_mesh.faces;
      result.quality_flips +=
          flip_for_quality(result.base_mesh, options.flip_max_dihedral_deg, corner_normal, fixed);
      mover.faces_changed(before, result.base_mesh.faces);
    }
  }
}

}  // namespace pdemesh::decimate_detail
