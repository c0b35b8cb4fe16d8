// Re-cutting paths along the diagonal of their two patches mapped onto a square (layout_internal.h;
// LayoutOptions::recut_*): fallbacks, thin and wide patch corners, bulging sides.
//
// A fallback exists because the geodesic of its base edge was refused, mostly for running along
// or across a neighbouring path; its replacement (edge path or corridor geodesic) then runs beside
// that neighbour, and one of the two patches becomes a wedge a few degrees wide at the shared base
// vertex, where every level has slivers (bunny_hr with a tree-moved base: a 4-degree corner,
// level-5 min Q 0.09). Once every path is in place, the two patches of such a path form a disk
// with four corners (the path's base vertices and the two opposite ones). Mapped by mean-value
// coordinates onto the unit square, each side by arc length, the disk's diagonal between the
// path's base vertices splits both corners about evenly and keeps to the middle of the disk; the
// path is replaced by the preimage of that diagonal, straight in every face of the cut mesh
// since the map is linear there. recut_along_diagonal leaves the path as it is (and returns false)
// where the union is not a disk with four corners, the map folds, the diagonal meets the disk's
// boundary, or the re-cut would not reach its RecutGoal.
#include "core/layout_internal.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <functional>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include "core/mean_value.h"
#include "core/parallel.h"

namespace pdemesh::layout_detail {

namespace {

// A patch corner narrower than this (degrees, at the levels' scale) and than half its base
// triangle's angle is a thin wedge worth re-cutting (a 12-degree corner in a 60-degree parameter
// corner already squeezes the levels' triangles there about fivefold).
constexpr double kThinCornerDeg = 12;
// A patch corner wider than this (degrees, at the levels' scale) and than its base triangle's
// angle by kWideCornerSlackDeg makes a cap of the levels' corner triangle (apex 160 degrees:
// Q ~ 0.2 for equal sides; 171 degrees: 0.09, bunny_hr.draco.glb level 3), so it is re-cut too.
constexpr double kWideCornerDeg = 160;
constexpr double kWideCornerSlackDeg = 15;
// Level 1's middle triangle joins the three sides' arc-length midpoints. When one side bulges far
// from its chord the three nearly line up (suzanne: a 178-degree middle triangle, level-1 min Q
// 0.018, in a base face of Q 0.68), so a base face whose middle triangle's Q is below this and
// below half its own has its most bulging side re-cut.
constexpr double kMiddleQuality = 0.15;

// Identifies a system bit for bit (two independent 64-bit hashes over its size, entries and right
// hand sides), so a solution computed earlier is reused only for exactly the same system.
std::array<std::uint64_t, 2> fingerprint(const SquareSystem& sq) {
  std::uint64_t h1 = 0xcbf29ce484222325ull, h2 = 0x9e3779b97f4a7c15ull;
  auto mix = [&](std::uint64_t w) {
    h1 = (h1 ^ w) * 0x100000001b3ull;
    h2 += w * 0xbf58476d1ce4e5b9ull;
    h2 = ((h2 << 31) | (h2 >> 33)) * 0x94d049bb133111ebull;
  };
  auto bits = [](double x) {
    std::uint64_t w;
    std::memcpy(&w, &x, sizeof w);
    return w;
  };
  mix(static_cast<std::uint64_t>(sq.rhs_u.size()));
  mix(sq.triplets.size());
  for (const Eigen::Triplet<double>& t : sq.triplets) {
    mix((static_cast<std::uint64_t>(static_cast<std::uint32_t>(t.row())) << 32) |
        static_cast<std::uint32_t>(t.col()));
    mix(bits(t.value()));
  }
  for (Eigen::Index r = 0; r < sq.rhs_u.size(); ++r) {
    mix(bits(sq.rhs_u[r]));
    mix(bits(sq.rhs_v[r]));
  }
  return {h1, h2};
}

// Solves the square map's system (the unknowns' u and v); false: singular or not finite.
bool solve_square_system(const SquareSystem& sq, Eigen::VectorXd& su, Eigen::VectorXd& sv) {
  const Eigen::Index m = sq.rhs_u.size();
  Eigen::SparseMatrix<double> system(m, m);
  system.setFromTriplets(sq.triplets.begin(), sq.triplets.end());
  // SparseLU with its default COLAMD ordering: on these small systems (dragon edge-path layout:
  // ~100 unknowns each) BiCGSTAB, natural and AMD orderings were all measured slower.
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(system);
  if (lu.info() != Eigen::Success) return false;
  su = lu.solve(sq.rhs_u);
  sv = lu.solve(sq.rhs_v);
  if (lu.info() != Eigen::Success) return false;
  for (Eigen::Index r = 0; r < m; ++r)
    if (!std::isfinite(su[r]) || !std::isfinite(sv[r])) return false;
  return true;
}

}  // namespace

// Builds the square map's system for path e (see recut_along_diagonal) on the current cut mesh;
// reads the mesh only, so several threads can build for different paths at once, each with its
// own scratch. The scratch flags of sq.faces and sq.locals are left set (the caller clears them).
// False: the union is not a disk with four corners or has a zero-length edge.
Result<bool> LayoutBuilder::build_square_system(std::uint32_t e, RecutScratch& scratch,
                                                SquareSystem& sq) const {
  const BaseEdge& be = edges_[e];
  const std::vector<VertexId>& old = paths_[e].vertices;
  const std::int32_t lab = static_cast<std::int32_t>(e);
  auto is_rim = [&](std::uint32_t h) {  // a half-edge on the boundary of the two patches' union
    return cut_.opp[h] == kNone || (cut_.label[h] >= 0 && cut_.label[h] != lab);
  };
  std::vector<std::uint8_t>& in_union = scratch.in_union;
  std::vector<std::int64_t>& local_of = scratch.local_of;
  in_union.resize(cut_.face_count(), 0);
  local_of.resize(cut_.vertex_count(), -1);
  std::vector<FaceId>& faces = sq.faces;
  std::vector<FaceId> stack;

  // The union: faces reached from the path across uncut edges and the path itself.
  for (std::size_t i = 0; i + 1 < old.size(); ++i) {
    const std::uint32_t h = cut_.find_halfedge(old[i], old[i + 1], scratch.spokes);
    if (h == kNone) return internal_error("a path step is not a mesh edge");
    for (std::uint32_t g : {h, cut_.opp[h]})
      if (g != kNone && !in_union[g / 3]) {
        in_union[g / 3] = 1;
        faces.push_back(g / 3);
        stack.push_back(g / 3);
      }
  }
  while (!stack.empty()) {
    const FaceId f = stack.back();
    stack.pop_back();
    for (std::uint32_t h = 3 * f; h < 3 * f + 3; ++h) {
      if (is_rim(h)) continue;
      const FaceId g = cut_.opp[h] / 3;
      if (!in_union[g]) {
        in_union[g] = 1;
        faces.push_back(g);
        stack.push_back(g);
      }
    }
  }

  // Its boundary must be one loop a -> x -> b -> y -> a through exactly four base vertices.
  std::unordered_map<VertexId, std::uint32_t> rim_out;
  for (FaceId f : faces)
    for (std::uint32_t h = 3 * f; h < 3 * f + 3; ++h)
      if (is_rim(h) && !rim_out.emplace(cut_.src(h), h).second) return false;
  std::vector<VertexId> loop;
  for (VertexId v = be.a;;) {
    auto it = rim_out.find(v);
    if (it == rim_out.end() || loop.size() > rim_out.size()) return false;
    loop.push_back(v);
    v = cut_.dst(it->second);
    if (v == be.a) break;
  }
  if (loop.size() != rim_out.size()) return false;
  std::vector<std::size_t> corners;
  for (std::size_t i = 0; i < loop.size(); ++i)
    if (base_id(loop[i]) != kNone) corners.push_back(i);
  if (corners.size() != 4 || loop[corners[2]] != be.b) return false;

  // Square parameters: corners (0,0) a, (1,0) x, (1,1) b, (0,1) y; sides by arc length. Local
  // indices: the loop first, then the unknowns (inner vertices).
  std::vector<VertexId>& locals = sq.locals;
  std::vector<double>& pu = sq.pu;
  std::vector<double>& pv = sq.pv;
  const std::size_t n = loop.size();
  constexpr double kCornerU[4] = {0, 1, 1, 0}, kCornerV[4] = {0, 0, 1, 1};
  for (int k = 0; k < 4; ++k) {
    const std::size_t i0 = corners[k], i1 = k == 3 ? n : corners[k + 1];
    double total = 0;
    for (std::size_t i = i0; i < i1; ++i) total += distance(cut_.pos[loop[i]], cut_.pos[loop[(i + 1) % n]]);
    double run = 0;
    for (std::size_t i = i0; i < i1; ++i) {
      const double f = total > 0 ? run / total : 0;
      sq.add_local(loop[i], local_of);
      pu.back() = kCornerU[k] + f * (kCornerU[(k + 1) % 4] - kCornerU[k]);
      pv.back() = kCornerV[k] + f * (kCornerV[(k + 1) % 4] - kCornerV[k]);
      run += distance(cut_.pos[loop[i]], cut_.pos[loop[(i + 1) % n]]);
    }
  }
  for (FaceId f : faces)
    for (VertexId w : cut_.tri[f])
      if (local_of[w] < 0) sq.add_local(w, local_of);
  sq.first_unknown = n;
  if (locals.size() == n) return false;

  // Floater's mean value weights (core/mean_value.h), as in the patches' parameterization.
  const Eigen::Index m = static_cast<Eigen::Index>(locals.size() - n);
  std::vector<Eigen::Triplet<double>>& triplets = sq.triplets;
  triplets.reserve(static_cast<std::size_t>(m) * 13);
  sq.rhs_u = Eigen::VectorXd::Zero(m);
  sq.rhs_v = Eigen::VectorXd::Zero(m);
  std::vector<Spoke>& sp = scratch.spokes;
  for (Eigen::Index r = 0; r < m; ++r) {
    const VertexId c = locals[n + static_cast<std::size_t>(r)];
    cut_.spokes(c, sp);
    double diagonal = 0;
    auto add = [&](VertexId w, double weight) {
      diagonal += weight;
      const std::size_t j = static_cast<std::size_t>(local_of[w]);
      if (j >= n) {
        triplets.emplace_back(r, static_cast<Eigen::Index>(j - n), -weight);
      } else {
        sq.rhs_u[r] += weight * pu[j];
        sq.rhs_v[r] += weight * pv[j];
      }
    };
    for (const Spoke& s : sp) {
      if (s.out == kNone) return false;
      const VertexId w = s.w, x = cut_.dst(CutMesh::next(s.out));
      if (cut_.pos[w] == cut_.pos[c] || cut_.pos[x] == cut_.pos[c]) return false;  // a zero-length edge
      // A (nearly) flat angle gets the clamped weight; recut_along_diagonal refuses a map it folds.
      const MeanValueShare share = mean_value_share(cut_.pos[c], cut_.pos[w], cut_.pos[x], 0);
      add(w, share.p);
      add(x, share.q);
    }
    triplets.emplace_back(r, r, diagonal);
  }
  return true;
}

// The re-cuts are sequential (each changes its two patches and the next one's choice depends on
// it), but most of their cost is the square map's sparse solve, which depends only on the two
// patches. When the re-cut at position i of a loop needs a solve, this solves in parallel its
// system and those of the next re-cuts expected (expected(j): the path the loop would re-cut at
// position j as things are now, kNone for none) whose two patches no earlier expected re-cut from
// i on touches, so they still hold when their turn comes. A re-cut uses a solution only for exactly
// the system it was computed from (same fingerprint), so the result is that of solving each in
// turn; a wrong expectation costs only time.
void LayoutBuilder::presolve_ahead(std::size_t i, std::size_t count,
                                   const std::function<std::uint32_t(std::size_t)>& expected) {
  // Look at most this far ahead and solve at most this many at once: enough to keep both cores
  // busy on systems of very different sizes, few enough that the expectation still holds.
  constexpr std::size_t kLookahead = 64, kBatch = 32;
  const int threads = resolve_thread_count(opt_.threads);
  if (threads <= 1) return;  // nothing to overlap: each re-cut solves its own
  presolved_.resize(edges_.size());
  patch_version_.resize(in_.base_faces.size(), 0);
  std::vector<std::uint32_t> batch;
  std::vector<FaceId> claimed;
  for (std::size_t j = i; j < count && j < i + kLookahead && batch.size() < kBatch; ++j) {
    const std::uint32_t e = expected(j);
    if (e == kNone) continue;
    const BaseEdge& be = edges_[e];
    if (be.fixed || be.left == kNone || be.right == kNone) continue;
    const bool conflict = contains(claimed, be.left) || contains(claimed, be.right);
    claimed.push_back(be.left);
    claimed.push_back(be.right);
    if (conflict || presolved_current(e) || std::find(batch.begin(), batch.end(), e) != batch.end()) continue;
    batch.push_back(e);
  }
  if (batch.size() < 2) return;  // only the current one: it solves itself
  // Build every system first, then solve the largest first: the batch's cost is mostly a few
  // large solves (the dragon's 2,000-face base: 29,670 unknowns, 0.2 s), so they must not start
  // last. Per-thread scratch kept across batches: its flags span the whole cut mesh.
  std::vector<RecutScratch>& scratch = presolve_scratch_;
  scratch.resize(static_cast<std::size_t>(threads));
  const std::size_t workers = std::min<std::size_t>(scratch.size(), batch.size());
  std::vector<SquareSystem> systems(batch.size());
  std::vector<std::uint8_t> built(batch.size(), 0);
  std::atomic<std::size_t> next{0};
  parallel_for(workers, static_cast<int>(workers), [&](std::size_t t) {
    RecutScratch& sc = scratch[t];
    for (std::size_t k; (k = next.fetch_add(1)) < batch.size();) {
      presolved_[batch[k]].valid = false;
      Result<bool> ok = build_square_system(batch[k], sc, systems[k]);
      for (FaceId f : systems[k].faces) sc.in_union[f] = 0;
      for (VertexId v : systems[k].locals) sc.local_of[v] = -1;
      built[k] = ok && *ok;  // if not, the re-cut itself finds the same and says so
    }
  });
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < batch.size(); ++k)
    if (built[k]) order.push_back(k);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
    return systems[x].rhs_u.size() > systems[y].rhs_u.size();
  });
  next = 0;
  parallel_for(order.size(), static_cast<int>(workers), [&](std::size_t i) {
    const std::size_t k = order[i];
    const std::uint32_t e = batch[k];
    PresolvedSquare& ps = presolved_[e];
    ps.solved = solve_square_system(systems[k], ps.su, ps.sv);
    ps.fingerprint = fingerprint(systems[k]);
    ps.versions = {patch_version_[edges_[e].left], patch_version_[edges_[e].right]};
    ps.valid = true;
  });
}

// Whether a solution for path e is at hand and its two patches have not changed since.
bool LayoutBuilder::presolved_current(std::uint32_t e) const {
  if (e >= presolved_.size() || !presolved_[e].valid) return false;
  const BaseEdge& be = edges_[e];
  return presolved_[e].versions ==
         std::array<std::uint32_t, 2>{patch_version_[be.left], patch_version_[be.right]};
}

Result<bool> LayoutBuilder::recut_along_diagonal(std::uint32_t e, RecutGoal goal) {
  const BaseEdge& be = edges_[e];
  if (be.fixed || be.left == kNone || be.right == kNone) return false;
  const std::vector<VertexId> old = paths_[e].vertices;
  if (old.size() < 2) return false;
  // Scratch flags stay all clear between calls (cleared on every return), so the cost is that of
  // the two patches, not of the whole mesh (the dragon's edge-path layout re-cuts 18k paths).
  SquareSystem sq;
  std::vector<std::uint8_t>& in_union = recut_.in_union;
  std::vector<std::int64_t>& local_of = recut_.local_of;
  std::vector<FaceId>& faces = sq.faces;
  std::vector<VertexId>& locals = sq.locals;
  struct Clear {
    std::vector<std::uint8_t>& in_union;
    std::vector<std::int64_t>& local_of;
    std::vector<FaceId>& faces;
    std::vector<VertexId>& locals;
    ~Clear() {
      for (FaceId f : faces)
        if (f < in_union.size()) in_union[f] = 0;
      for (VertexId v : locals)
        if (v < local_of.size()) local_of[v] = -1;
    }
  } clear{in_union, local_of, faces, locals};
  Result<bool> built = build_square_system(e, recut_, sq);
  if (!built || !*built) return built;
  const std::size_t union_faces = faces.size();
  std::vector<double>& pu = sq.pu;
  std::vector<double>& pv = sq.pv;
  auto uv_index = [&](VertexId w) { return static_cast<std::size_t>(local_of[w]); };
  const std::size_t first_unknown = sq.first_unknown;
  std::vector<Spoke>& sp = recut_.spokes;

  Eigen::VectorXd su, sv;
  PresolvedSquare* presolved = e < presolved_.size() ? &presolved_[e] : nullptr;
  bool solved = false;
  if (presolved != nullptr && presolved->valid && presolved->fingerprint == fingerprint(sq)) {
    ++stats_.recut_presolved;
    solved = presolved->solved;
    su = std::move(presolved->su);
    sv = std::move(presolved->sv);
    presolved->valid = false;  // moved out; a later re-cut of e solves again
  } else {
    solved = solve_square_system(sq, su, sv);
  }
  if (!solved) return false;
  const Eigen::Index m = su.size();
  for (Eigen::Index r = 0; r < m; ++r) {
    pu[first_unknown + static_cast<std::size_t>(r)] = su[r];
    pv[first_unknown + static_cast<std::size_t>(r)] = sv[r];
  }
  for (FaceId f : faces) {
    const Triangle& t = cut_.tri[f];
    const std::size_t i = uv_index(t[0]), j = uv_index(t[1]), k = uv_index(t[2]);
    const double area2 = (pu[j] - pu[i]) * (pv[k] - pv[i]) - (pu[k] - pu[i]) * (pv[j] - pv[i]);
    if (!(area2 > 0)) return false;  // folded or flat: the map is not one-to-one
  }

  // Walk the diagonal from a towards b, splitting every edge it crosses. The old path is taken
  // out first (its edges uncut, its inner vertices free), all inside one journal transaction.
  cut_.begin();
  auto give_up = [&]() -> Result<bool> {
    cut_.rollback();
    return false;
  };
  for (std::size_t i = 0; i + 1 < old.size(); ++i) {
    const std::uint32_t h = cut_.find_halfedge(old[i], old[i + 1], scratch_);
    cut_.set_label(h, -1);
    if (cut_.opp[h] != kNone) cut_.set_label(cut_.opp[h], -1);
  }
  for (std::size_t i = 1; i + 1 < old.size(); ++i) cut_.unblock(old[i]);
  const double dir = 1 / std::sqrt(2.0);  // the diagonal's direction (dir, dir)
  const double snap = opt_.snap_fraction;
  std::vector<VertexId> verts{be.a};
  VertexId c = be.a;
  for (std::size_t guard = 0; c != be.b; ++guard) {
    if (guard > 4 * union_faces + 16) return give_up();
    // The face around c whose corner holds the diagonal's direction (c, p, q counter-clockwise).
    cut_.spokes(c, sp);
    std::uint32_t best = kNone;
    double best_score = -kInf;
    const std::size_t ic = uv_index(c);
    for (const Spoke& s : sp) {
      if (s.out == kNone || !in_union[s.out / 3]) continue;
      const std::size_t ip = uv_index(s.w), iq = uv_index(cut_.dst(CutMesh::next(s.out)));
      const double up = pu[ip] - pu[ic], vp = pv[ip] - pv[ic], uq = pu[iq] - pu[ic], vq = pv[iq] - pv[ic];
      const double lp = std::hypot(up, vp), lq = std::hypot(uq, vq);
      if (lp == 0 || lq == 0) continue;
      // Sines of the angles from side c-p to the direction and from the direction to side c-q.
      const double score = std::min((up * dir - vp * dir) / lp, (dir * vq - dir * uq) / lq);
      if (score > best_score) {
        best_score = score;
        best = s.out;
      }
    }
    if (best == kNone || best_score < -kOnEdge) return give_up();
    const std::uint32_t h_pq = CutMesh::next(best);
    const VertexId p = cut_.src(h_pq), q = cut_.dst(h_pq);
    const std::size_t ip = uv_index(p), iq = uv_index(q);
    const double eu = pu[iq] - pu[ip], ev = pv[iq] - pv[ip];
    const double den = eu * dir - ev * dir;
    if (den == 0) return give_up();
    const double s = ((pu[ic] - pu[ip]) * dir - (pv[ic] - pv[ip]) * dir) / den;
    VertexId next = kNone;
    if (s <= snap) {
      next = p;
    } else if (s >= 1 - snap) {
      next = q;
    } else {
      if (cut_.is_cut(h_pq)) return give_up();  // the diagonal would leave the disk
      const std::size_t old_faces = cut_.face_count();
      next = cut_.split_edge(h_pq, s);
      const double nu = (1 - s) * pu[ip] + s * pu[iq], nv = (1 - s) * pv[ip] + s * pv[iq];
      local_of.resize(cut_.vertex_count(), -1);
      sq.add_local(next, local_of);
      pu.back() = nu;
      pv.back() = nv;
      in_union.resize(cut_.face_count(), 0);
      for (FaceId f = static_cast<FaceId>(old_faces); f < cut_.face_count(); ++f) {
        in_union[f] = 1;  // the new faces are pieces of union faces
        faces.push_back(f);
      }
    }
    if (next != be.b && (cut_.blocked[next] || std::find(verts.begin(), verts.end(), next) != verts.end()))
      return give_up();
    verts.push_back(next);
    c = next;
  }
  if (Status st = mark_path(e, verts); !st) return st.error();
  // The worse level-1 middle triangle of the path's two faces (see recut_bulging_sides).
  auto middle = [&] { return std::min(middle_quality(be.left), middle_quality(be.right)); };
  const CornerSpan before = corners_along(e);
  const double middle_before = goal == RecutGoal::straighten ? middle() : 0;
  paths_[e].vertices = verts;
  const CornerSpan after = corners_along(e);
  const bool keep_thin_open = after.smallest >= std::min(before.smallest, kThinCornerDeg);
  bool kept = keep_thin_open;
  switch (goal) {
    case RecutGoal::keep_corners: break;
    case RecutGoal::open_thin: kept = after.smallest > before.smallest; break;
    case RecutGoal::narrow_wide: kept = keep_thin_open && after.widest < before.widest; break;
    case RecutGoal::straighten:  // better, without a new wide corner
      kept = keep_thin_open && middle() > middle_before &&
             after.widest <= std::max(before.widest, kWideCornerDeg);
      break;
  }
  if (!kept) {
    paths_[e].vertices = old;
    return give_up();
  }
  for (VertexId v : verts)
    if (Status st = refine_around(v); !st) return st.error();
  cut_.commit();
  if (!patch_version_.empty()) {
    ++patch_version_[be.left];
    ++patch_version_[be.right];
  }
  return true;
}

// Smallest of the four patch corners along path e (its two patches at its two ends).
LayoutBuilder::CornerSpan LayoutBuilder::corners_along(std::uint32_t e) const {
  const BaseEdge& be = edges_[e];
  CornerSpan span;
  for (FaceId f : {be.left, be.right}) {
    if (f == kNone) continue;
    const Triangle& t = in_.base_faces[f];
    for (VertexId v : {be.a, be.b}) {
      const VertexId other =
          t[0] != be.a && t[0] != be.b ? t[0] : (t[1] != be.a && t[1] != be.b ? t[1] : t[2]);
      const std::uint32_t side = edge_of(compact_[v], compact_[other]);
      if (side == kNone) continue;
      const CornerSpan c = corner_angles(v, e, side);
      span.smallest = std::min(span.smallest, c.smallest);
      span.widest = std::max(span.widest, c.widest);
    }
  }
  return span;
}

// Angles (degrees) at base vertex v between paths e1 and e2 (both ending at v), seen at the scale
// of the levels: the smallest and the widest angle between the chords from v to the two paths'
// points at 1/32, 1/8 and 1/4 of their lengths (the corner triangles of levels 5, 3 and 2).
LayoutBuilder::CornerSpan LayoutBuilder::corner_angles(VertexId v, std::uint32_t e1, std::uint32_t e2) const {
  constexpr std::array<double, 3> kFractions = {1.0 / 32, 1.0 / 8, 1.0 / 4};
  // The points of path e at kFractions of its length from its end at v, in one walk.
  auto points_at = [&](std::uint32_t e) {
    const std::vector<VertexId>& vs = paths_[e].vertices;
    const bool from_a = vs.front() == v;
    const std::size_t n = vs.size();
    auto at = [&](std::size_t i) { return cut_.pos[vs[from_a ? i : n - 1 - i]]; };
    double total = 0;
    for (std::size_t i = 1; i < n; ++i) total += distance(at(i - 1), at(i));
    std::array<Vec3, 3> out;
    out.fill(at(n - 1));
    std::size_t k = 0;
    double run = 0;
    for (std::size_t i = 1; i < n && k < kFractions.size(); ++i) {
      const double step = distance(at(i - 1), at(i));
      for (; k < kFractions.size() && step > 0 && run + step >= kFractions[k] * total; ++k)
        out[k] = at(i - 1) + ((kFractions[k] * total - run) / step) * (at(i) - at(i - 1));
      run += step;
    }
    return out;
  };
  const std::array<Vec3, 3> p1 = points_at(e1), p2 = points_at(e2);
  CornerSpan span;
  for (std::size_t k = 0; k < kFractions.size(); ++k) {
    const Vec3 d1 = p1[k] - cut_.pos[v], d2 = p2[k] - cut_.pos[v];
    const double l = norm(d1) * norm(d2);
    if (l == 0) return CornerSpan{0, 180};
    const double a = std::acos(std::clamp(dot(d1, d2) / l, -1.0, 1.0)) * 180 / kPi;
    span.smallest = std::min(span.smallest, a);
    span.widest = std::max(span.widest, a);
  }
  return span;
}

// The arc-length midpoint of path e: level 1's point on that base edge.
Vec3 LayoutBuilder::path_midpoint(std::uint32_t e) const {
  const std::vector<VertexId>& vs = paths_[e].vertices;
  double total = 0;
  for (std::size_t i = 1; i < vs.size(); ++i) total += distance(cut_.pos[vs[i - 1]], cut_.pos[vs[i]]);
  double run = 0;
  for (std::size_t i = 1; i < vs.size(); ++i) {
    const double step = distance(cut_.pos[vs[i - 1]], cut_.pos[vs[i]]);
    if (step > 0 && run + step >= 0.5 * total)
      return cut_.pos[vs[i - 1]] + ((0.5 * total - run) / step) * (cut_.pos[vs[i]] - cut_.pos[vs[i - 1]]);
    run += step;
  }
  return cut_.pos[vs.back()];
}

// Q of level 1's middle triangle of base face f (its three sides' midpoints); 1 when a side has no
// path (boundary faces are measured the same way: the boundary chain is the path).
double LayoutBuilder::middle_quality(FaceId f) const {
  if (f == kNone) return 1;
  const Triangle& t = in_.base_faces[f];
  std::array<Vec3, 3> m;
  for (int k = 0; k < 3; ++k) {
    const std::uint32_t e = edge_of(compact_[t[k]], compact_[t[(k + 1) % 3]]);
    if (e == kNone || paths_[e].vertices.size() < 2) return 1;
    m[k] = path_midpoint(e);
  }
  return triangle_quality(m[0], m[1], m[2]);
}

// See kMiddleQuality: worst faces first, each side tried in order of how far its midpoint lies
// from its chord's (relative to the chord) until the middle triangle is no longer bad. Where the
// bulge is forced by the surface (bun_zipper's sides around its holes) no re-cut helps.
Status LayoutBuilder::recut_bulging_sides() {
  auto base_quality = [&](FaceId f) {
    const Triangle& t = in_.base_faces[f];
    return triangle_quality(cut_.pos[t[0]], cut_.pos[t[1]], cut_.pos[t[2]]);
  };
  auto is_bad = [&](FaceId f) {
    const double q = middle_quality(f);
    return q < kMiddleQuality && q < 0.5 * base_quality(f);
  };
  // The sides in order of bulge (most first).
  auto sides_by_bulge = [&](FaceId f) {
    const Triangle& t = in_.base_faces[f];
    std::array<std::pair<double, std::uint32_t>, 3> sides{};
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t e = edge_of(compact_[t[k]], compact_[t[(k + 1) % 3]]);
      sides[k] = {-1.0, kNone};
      if (e == kNone || edges_[e].fixed) continue;
      const Vec3 a = cut_.pos[t[k]], b = cut_.pos[t[(k + 1) % 3]];
      const double chord = distance(a, b);
      sides[k] = {chord > 0 ? distance(path_midpoint(e), 0.5 * (a + b)) / chord : 0, e};
    }
    std::sort(sides.begin(), sides.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
    return sides;
  };
  std::vector<std::pair<double, FaceId>> bad;
  for (FaceId f = 0; f < in_.base_faces.size(); ++f)
    if (is_bad(f)) bad.push_back({middle_quality(f), f});
  std::sort(bad.begin(), bad.end());
  auto expected = [&](std::size_t j) {
    return is_bad(bad[j].second) ? sides_by_bulge(bad[j].second)[0].second : kNone;
  };
  for (std::size_t i = 0; i < bad.size(); ++i) {
    // The most bulging side first; when its re-cut does not help, the next.
    for (const auto& [bulge, e] : sides_by_bulge(bad[i].second)) {
      if (e == kNone || !is_bad(bad[i].second)) break;
      if (!presolved_current(e)) presolve_ahead(i, bad.size(), expected);
      Result<bool> recut = recut_along_diagonal(e, RecutGoal::straighten);
      if (!recut) return recut.error();
      if (*recut) ++stats_.recut_bulging_sides;
    }
  }
  return Status::success();
}

// Two geodesics from one base vertex can run side by side for a while (on fandisk, a path that
// crosses a crease follows its neighbour up to the crease and then turns away); the patch between
// them is then a thin wedge at that vertex and every level has slivers there (fandisk with a
// tree-moved base: a 1.4-degree corner, level-5 min Q 0.035). Such a corner is opened by
// re-cutting one of its two paths along the diagonal of that path's two patches: the one whose
// other patch has the wider corner there, so the diagonal has room to share. The opposite, a
// corner opened nearly flat (paths leaving a base vertex almost in opposite directions), makes a
// cap of every level's corner triangle; it is narrowed the same way through the side whose other
// patch has the narrower corner there. Thin corners first, narrowest first; then wide ones, widest
// first.
Status LayoutBuilder::recut_bad_corners() {
  struct Corner {
    double key;  // see badness: the worst corner first
    FaceId face;
    int corner;
  };
  auto base_angle = [&](FaceId f, int k) {
    const Triangle& t = in_.base_faces[f];
    const Vec3 p = cut_.pos[t[k]];
    const Vec3 d1 = cut_.pos[t[(k + 1) % 3]] - p, d2 = cut_.pos[t[(k + 2) % 3]] - p;
    return std::acos(std::clamp(dot(d1, d2) / (norm(d1) * norm(d2)), -1.0, 1.0)) * 180 / kPi;
  };
  auto side = [&](FaceId f, int k, int step) {  // the base edge from corner k to corner k + step
    const Triangle& t = in_.base_faces[f];
    return edge_of(compact_[t[k]], compact_[t[(k + step) % 3]]);
  };
  auto surface_angles = [&](FaceId f, int k) {
    return corner_angles(in_.base_faces[f][k], side(f, k, 1), side(f, k, 2));
  };
  // A bad corner's sort key (thin: its smallest angle; wide: minus its widest, so the worst comes
  // first); nullopt for a corner that is not bad.
  auto badness = [&](FaceId f, int k, bool thin) -> std::optional<double> {
    const CornerSpan a = surface_angles(f, k);
    const double base = base_angle(f, k);
    if (thin && a.smallest < std::min(kThinCornerDeg, 0.5 * base)) return a.smallest;
    if (!thin && a.widest > kWideCornerDeg && a.widest > base + kWideCornerSlackDeg) return -a.widest;
    return std::nullopt;
  };
  // Of the two sides at a corner, the one whose patch on the other side has the widest (thin
  // corner) or the narrowest (wide corner) corner at this vertex.
  auto pick_side = [&](const Corner& c, bool thin) {
    const VertexId v = in_.base_faces[c.face][c.corner];
    std::uint32_t pick = kNone;
    double best = thin ? -1 : 361;
    for (int step : {1, 2}) {
      const std::uint32_t e = side(c.face, c.corner, step);
      if (e == kNone || edges_[e].fixed) continue;
      const FaceId other = edges_[e].left == c.face ? edges_[e].right : edges_[e].left;
      if (other == kNone) continue;
      int ko = 0;
      while (ko < 3 && in_.base_faces[other][ko] != v) ++ko;
      if (ko == 3) continue;
      const double a = surface_angles(other, ko).smallest;
      if (thin ? a > best : a < best) {
        best = a;
        pick = e;
      }
    }
    return pick;
  };
  auto pass = [&](bool thin) -> Status {
    std::vector<Corner> bad;
    for (FaceId f = 0; f < in_.base_faces.size(); ++f)
      for (int k = 0; k < 3; ++k)
        if (const std::optional<double> key = badness(f, k, thin)) bad.push_back({*key, f, k});
    std::sort(bad.begin(), bad.end(), [](const Corner& x, const Corner& y) { return x.key < y.key; });
    auto still_bad = [&](const Corner& c) { return badness(c.face, c.corner, thin).has_value(); };
    auto expected = [&](std::size_t j) { return still_bad(bad[j]) ? pick_side(bad[j], thin) : kNone; };
    for (std::size_t i = 0; i < bad.size(); ++i) {
      if (!still_bad(bad[i])) continue;  // changed meanwhile
      const std::uint32_t pick = pick_side(bad[i], thin);
      if (pick == kNone) continue;
      if (!presolved_current(pick)) presolve_ahead(i, bad.size(), expected);
      Result<bool> recut = recut_along_diagonal(pick, thin ? RecutGoal::open_thin : RecutGoal::narrow_wide);
      if (!recut) return recut.error();
      if (*recut) ++(thin ? stats_.recut_paths : stats_.recut_wide_corners);
    }
    return Status::success();
  };
  if (opt_.recut_thin_corners)
    if (Status s = pass(true); !s) return s;
  if (opt_.recut_wide_corners)
    if (Status s = pass(false); !s) return s;
  return Status::success();
}

}  // namespace pdemesh::layout_detail
