// Subdivision-connectivity polygonization (paper §2.6, "uniform mask" per base face; PIPELINE.md §6).
// The paper builds the mask per patch; we number the grid points globally (base vertices, shared
// base-edge points, own interior points) so the levels are one watertight mesh, and in nested order
// so level k is literally a prefix of level k+1 (subdivision connectivity, Lounsbery et al. 1997).
#include "core/resample.h"

#include <bit>
#include <cmath>
#include <cstdint>
#include <new>
#include <string>
#include <unordered_map>

#include "core/parallel.h"

namespace pdemesh {

namespace {

constexpr int kMaxLevels = 10;
// Faces of the finest level are counted in 32-bit ids (FaceId) with room to spare for callers that
// sum levels; above this a level would not fit the mesh type anyway.
constexpr std::uint64_t kMaxFinestFaces = std::uint64_t{1} << 31;
// Base vertices evaluated per work item: vertex evaluations are cheap, so batch them.
constexpr std::size_t kVertexBatch = 256;

struct GridPoint {
  std::uint32_t w0 = 0, w1 = 0;  // integer barycentric weights of corners 0 and 1 at the finest scale
};
using GridTriangle = std::array<GridPoint, 3>;

// Row-major index of grid point (w0, w1) in a grid of side g: rows by w0, then w1.
inline std::size_t grid_index(std::uint32_t g, std::uint32_t w0, std::uint32_t w1) {
  const std::size_t r = w0;
  return r * (g + 1) - r * (r - 1) / 2 + w1;  // r (r - 1) is even, and 0 for r = 0 despite wrap-around
}

// Level-by-level triangles of the mask, nested: children of triangle t of level k are 4t..4t+3 of
// level k+1. Corners in finest-grid weights; orientation that of the base face.
std::vector<std::vector<GridTriangle>> mask_triangles(int levels) {
  const std::uint32_t g = 1u << levels;
  std::vector<std::vector<GridTriangle>> out(levels + 1);
  out[0].push_back({GridPoint{g, 0}, GridPoint{0, g}, GridPoint{0, 0}});
  auto mid = [](const GridPoint& a, const GridPoint& b) {
    return GridPoint{(a.w0 + b.w0) / 2, (a.w1 + b.w1) / 2};
  };
  for (int k = 1; k <= levels; ++k) {
    out[k].reserve(out[k - 1].size() * 4);
    for (const GridTriangle& t : out[k - 1]) {
      const GridPoint ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
      out[k].push_back({t[0], ab, ca});
      out[k].push_back({ab, t[1], bc});
      out[k].push_back({ca, bc, t[2]});
      out[k].push_back({ab, bc, ca});
    }
  }
  return out;
}

struct BaseEdge {
  VertexId lo = 0, hi = 0;
  int uses = 0;
  bool first_forward = false;  // first face traverses it lo -> hi
};

// A relaxed parameter triangle of level k keeps at least this fraction of its uniform-mask area:
// positive with a margin, so rounding never flips it.
constexpr double kMinAreaFraction = 0.02;
// Step halvings tried per proposal before it is given up.
constexpr int kMaxHalvings = 5;
// The Jacobian pull-back is skipped where the neighbours span (nearly) no 3D area: det(J^T J)
// below this times trace(J^T J)^2 (a 1e6 : 1 stretch).
constexpr double kMinJacobianConditioning = 1e-12;
// Only points with an incident 3D triangle (at any level) of quality below this are moved: the
// relaxation repairs slivers and leaves the rest of the mean-value map (curvature-adapted) as it
// is. Measured on bunny_hr 200 (8 sweeps): 0.15 and 0.4 give the same minima within 0.003, 0.4
// costs ~0.3 s more CPU (it moves most points of a mean-Q-0.7 mesh).
constexpr double kRelaxTriggerQuality = 0.15;
// The compass search (where the Jacobian step fails) stops below this fraction of the spacing.
constexpr double kCompassSmallest = 0.01;
// Trial evaluations per base face are capped at this multiple of its movable point count, so the
// relaxation costs at most that much more than the uniform mask even on a sliver-ridden layout
// (dragon, 14k base faces, mean Q 0.51: uncapped, resample took 1.2 -> 4.0 s; capped 1.6 s;
// bunny_hr's figures are the same with 2 or 4, 0.5 left its level 5 at 0.059 on the tree-moved base).
constexpr double kRelaxBudget = 4.0;
// The six neighbour directions of the triangular grid in (w0, w1, w2) steps, in cyclic order; each
// consecutive pair spans a mask triangle of positive orientation in (w0, w1).
constexpr int kNeighbour[6][3] = {{1, -1, 0}, {1, 0, -1}, {0, 1, -1}, {-1, 1, 0}, {-1, 0, 1}, {0, -1, 1}};

struct RelaxCounters {
  std::atomic<std::size_t> evaluations{0}, moves{0}, refused{0};
};

// Interior points of one base face (ResampleOptions::relax_iterations). `row` is the face's finest
// grid of vertex ids; the frame (corners, sides) is read from `positions`, already evaluated. Points
// start at the nested midpoints (the uniform mask); then each interior point new at a level
// 1..relax_to whose incident triangles include a sliver at SOME level it belongs to (it is in every
// level from its own to L, with neighbours 2^(L-j) apart at level j) is moved, in the face's
// barycentric domain, only when that raises the minimum quality over all its incident triangles at
// all those levels, lets no level's incident minimum fall below min(its value, the trigger), and
// inverts no parameter triangle at any of them. A point has one position in every level, so nesting
// holds; the minimum over all levels never falls, nor does any level's minimum below the trigger.
// Every point is stored exactly once.
template <class Store>
void relax_face(FaceId face, const VertexId* row, std::uint32_t g, int L, int relax_to, int iterations,
                const LevelEvaluator& evaluator, const std::vector<Vec3>& positions, RelaxCounters& counters,
                Store& store) {
  const std::size_t count = static_cast<std::size_t>(g + 1) * (g + 2) / 2;
  const double inv_g = 1.0 / g;
  std::vector<std::array<double, 3>> b(count);
  std::vector<Vec3> x(count);
  for (std::uint32_t w0 = 0; w0 <= g; ++w0)
    for (std::uint32_t w1 = 0; w0 + w1 <= g; ++w1) {
      const std::uint32_t w2 = g - w0 - w1;
      const std::size_t i = grid_index(g, w0, w1);
      // Exactly the uniform mask's barycentrics.
      b[i] = {w0 * inv_g, w1 * inv_g, w2 * inv_g};
      if (w0 != 0 && w1 != 0 && w2 != 0)
        x[i] = evaluator.interior(face, b[i]);
      else
        x[i] = positions[row[i]];
    }
  // Movable points in coarse-to-fine order with the level each is new at.
  struct Movable {
    std::uint32_t w0, w1;
    int level;
  };
  std::vector<Movable> movable;
  for (int k = 1; k <= relax_to; ++k) {
    const std::uint32_t s = g >> k;
    for (std::uint32_t w0 = s; w0 < g; w0 += s)
      for (std::uint32_t w1 = s; w0 + w1 < g; w1 += s)
        if (((w0 | w1 | (g - w0 - w1)) & s) != 0) movable.push_back({w0, w1, k});
  }
  std::size_t evaluations = 0, moves = 0, refused = 0;
  constexpr int kMaxLevelsHere = 11;
  std::array<std::array<std::size_t, 6>, kMaxLevelsHere> nb{};
  // A point for which no improving move was found is not tried again until a neighbour (at any of
  // its levels) moves: on a sliver-ridden mesh the repeated trials would dominate the cost.
  std::vector<char> stuck(movable.size(), 0);
  std::vector<std::uint32_t> movable_of(count, kInvalidId);
  for (std::size_t index = 0; index < movable.size(); ++index)
    movable_of[grid_index(g, movable[index].w0, movable[index].w1)] = static_cast<std::uint32_t>(index);
  const std::size_t budget = static_cast<std::size_t>(kRelaxBudget * static_cast<double>(movable.size()));
  for (int it = 0; it < iterations; ++it) {
    const std::size_t moves_before = moves;
    for (std::size_t index = 0; index < movable.size(); ++index) {
      if (stuck[index]) continue;
      if (evaluations >= budget) break;
      const Movable& mv = movable[index];
      const std::size_t i = grid_index(g, mv.w0, mv.w1);
      for (int j = mv.level; j <= L; ++j) {
        const std::int64_t s = std::int64_t{g >> j};
        for (int m = 0; m < 6; ++m)
          nb[j][m] = grid_index(g, static_cast<std::uint32_t>(std::int64_t{mv.w0} + kNeighbour[m][0] * s),
                                static_cast<std::uint32_t>(std::int64_t{mv.w1} + kNeighbour[m][1] * s));
      }
      int worst_level = mv.level, worst_m = 0;
      // Minimum quality of the point's incident triangles at each of its levels, and over all.
      std::array<double, kMaxLevelsHere> per_level{};
      auto local_quality = [&](const Vec3& p, bool record) {
        double q = 1.0;
        for (int j = mv.level; j <= L; ++j) {
          per_level[j] = 1.0;
          for (int m = 0; m < 6; ++m) {
            const double t = triangle_quality(p, x[nb[j][m]], x[nb[j][(m + 1) % 6]]);
            per_level[j] = std::min(per_level[j], t);
            if (t < q) {
              q = t;
              if (record) worst_level = j, worst_m = m;
            }
          }
        }
        return q;
      };
      const double q_now = local_quality(x[i], true);
      if (q_now >= kRelaxTriggerQuality) continue;
      // A level's triangles may get worse only while they stay above the trigger: no level's
      // minimum quality falls unless it was above the trigger already.
      std::array<double, kMaxLevelsHere> floor_level{};
      for (int j = mv.level; j <= L; ++j) floor_level[j] = std::min(per_level[j], kRelaxTriggerQuality);
      // Least-squares Jacobian J = [j0 j1] of the evaluator in (b0, b1) from the finest neighbours.
      Vec3 xd0{0, 0, 0}, xd1{0, 0, 0};
      double m00 = 0, m01 = 0, m11 = 0;
      for (int m = 0; m < 6; ++m) {
        const Vec3 dx = x[nb[L][m]] - x[i];
        const double d0 = b[nb[L][m]][0] - b[i][0], d1 = b[nb[L][m]][1] - b[i][1];
        xd0 = xd0 + dx * d0;
        xd1 = xd1 + dx * d1;
        m00 += d0 * d0;
        m01 += d0 * d1;
        m11 += d1 * d1;
      }
      const double md = m00 * m11 - m01 * m01;
      if (!(md > 0)) {
        ++refused;
        stuck[index] = 1;
        continue;
      }
      const Vec3 j0 = (xd0 * m11 - xd1 * m01) * (1.0 / md);
      const Vec3 j1 = (xd1 * m00 - xd0 * m01) * (1.0 / md);
      const double g00 = dot(j0, j0), g01 = dot(j0, j1), g11 = dot(j1, j1);
      const double gd = g00 * g11 - g01 * g01;
      if (!(gd > kMinJacobianConditioning * (g00 + g11) * (g00 + g11))) {
        ++refused;
        stuck[index] = 1;
        continue;
      }
      // Proposals in 3D at the worst triangle's level, pulled back through J: the apex that makes
      // the worst triangle equilateral (in its plane, on the point's side), then the centroid of
      // that level's six neighbours.
      const auto& wn = nb[worst_level];
      const Vec3 ea = x[wn[worst_m]], ec = x[wn[(worst_m + 1) % 6]];
      const Vec3 mid = (ea + ec) * 0.5, along = ec - ea;
      const double len2 = dot(along, along);
      Vec3 centroid{0, 0, 0};
      for (int m = 0; m < 6; ++m) centroid = centroid + x[wn[m]];
      centroid = centroid * (1.0 / 6.0);
      Vec3 apex = centroid;
      if (len2 > 0) {
        const Vec3 off = (x[i] - mid) - along * (dot(x[i] - mid, along) / len2);
        const double off_len = norm(off);
        if (off_len > 0) apex = mid + off * (std::sqrt(0.75 * len2) / off_len);
      }
      // Takes (c0, c1) when no parameter triangle of any of the point's levels degenerates and the
      // minimum quality of its incident triangles rises.
      auto try_move = [&](double c0, double c1) {
        for (int j = mv.level; j <= L; ++j) {
          const double sj = static_cast<double>(g >> j) * inv_g;
          const double min_area = kMinAreaFraction * sj * sj;
          for (int m = 0; m < 6; ++m) {
            const auto& u = b[nb[j][m]];
            const auto& v = b[nb[j][(m + 1) % 6]];
            if (!((u[0] - c0) * (v[1] - c1) - (u[1] - c1) * (v[0] - c0) >= min_area)) return false;
          }
        }
        const std::array<double, 3> cand = {c0, c1, 1.0 - c0 - c1};
        const Vec3 xc = evaluator.interior(face, cand);
        ++evaluations;
        if (!(local_quality(xc, false) > q_now)) return false;
        for (int j = mv.level; j <= L; ++j)
          if (per_level[j] < floor_level[j]) return false;
        b[i] = cand;
        x[i] = xc;
        return true;
      };
      bool moved = false;
      for (const Vec3& target : {apex, centroid}) {
        const Vec3 r = target - x[i];
        const double r0 = dot(j0, r), r1 = dot(j1, r);
        const double step0 = (g11 * r0 - g01 * r1) / gd, step1 = (g00 * r1 - g01 * r0) / gd;
        double alpha = 1.0;
        for (int h = 0; h <= kMaxHalvings && !moved; ++h, alpha *= 0.5) {
          moved = try_move(b[i][0] + alpha * step0, b[i][1] + alpha * step1);
        }
        if (moved) break;
      }
      // Where the map is too non-linear for the pull-back: a compass search along the six grid
      // directions, from a quarter of the worst level's spacing down.
      const double worst_spacing = static_cast<double>(g >> worst_level) * inv_g;
      for (double frac = 0.25; frac > kCompassSmallest && !moved; frac *= 0.5)
        for (int d = 0; d < 6 && !moved; ++d) {
          const double c0 = b[i][0] + frac * worst_spacing * kNeighbour[d][0];
          const double c1 = b[i][1] + frac * worst_spacing * kNeighbour[d][1];
          if (!try_move(c0, c1)) continue;
          moved = true;
        }
      if (moved) {
        ++moves;
        for (int j = mv.level; j <= L; ++j)
          for (int m = 0; m < 6; ++m)
            if (movable_of[nb[j][m]] != kInvalidId) stuck[movable_of[nb[j][m]]] = 0;
      } else {
        ++refused;
        stuck[index] = 1;
      }
    }
    if (moves == moves_before) break;
  }
  for (std::uint32_t w0 = 1; w0 < g; ++w0)
    for (std::uint32_t w1 = 1; w0 + w1 < g; ++w1) {
      const std::size_t i = grid_index(g, w0, w1);
      store(row[i], x[i], SurfacePoint::in_face(face, b[i]));
    }
  counters.evaluations += evaluations;
  counters.moves += moves;
  counters.refused += refused;
}

Error input_error(const char* code, const std::string& message) {
  return make_error(ErrorKind::invalid_input, code, message);
}

}  // namespace

Result<ResampleResult> resample_levels(std::size_t base_vertex_count, const std::vector<Triangle>& base_faces,
                                       const LevelEvaluator& evaluator, const ResampleOptions& options) {
  const int L = options.levels;
  if (L < 0 || L > kMaxLevels ||
      (static_cast<std::uint64_t>(base_faces.size()) << (2 * L)) >= kMaxFinestFaces)
    return make_error(ErrorKind::invalid_option, "resample_invalid_levels",
                      "levels must be in 0..10 and the finest level must stay below 2^31 faces");
  if (!evaluator.vertex || !evaluator.edge || !evaluator.interior)
    return input_error("resample_missing_evaluator",
                       "the level evaluator lacks a vertex, edge or interior function");
  if (base_vertex_count >= kInvalidId) return input_error("resample_bad_vertex_id", "too many base vertices");

  // Base edges in order of first appearance (face by face, side by side), with the manifold and
  // orientation checks that make "shared by both faces in one order" well defined.
  std::vector<BaseEdge> edges;
  std::unordered_map<std::uint64_t, std::uint32_t> edge_of;
  edge_of.reserve(base_faces.size() * 2);
  std::vector<std::array<std::uint32_t, 3>> face_edges(base_faces.size());
  std::vector<char> used(base_vertex_count, 0);
  for (std::size_t f = 0; f < base_faces.size(); ++f) {
    const Triangle& t = base_faces[f];
    for (int s = 0; s < 3; ++s) {
      if (t[s] >= base_vertex_count)
        return input_error("resample_bad_vertex_id",
                           "base face " + std::to_string(f) + " names a vertex out of range");
      used[t[s]] = 1;
    }
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0])
      return input_error("resample_degenerate_face", "base face " + std::to_string(f) + " repeats a vertex");
    for (int s = 0; s < 3; ++s) {
      const VertexId a = t[s], b = t[(s + 1) % 3];
      const VertexId lo = std::min(a, b), hi = std::max(a, b);
      const std::uint64_t key = (std::uint64_t{lo} << 32) | hi;
      auto [it, inserted] = edge_of.try_emplace(key, static_cast<std::uint32_t>(edges.size()));
      if (inserted) edges.push_back(BaseEdge{lo, hi, 0, a < b});
      BaseEdge& e = edges[it->second];
      if (e.uses >= 2)
        return input_error(
            "resample_non_manifold_edge",
            "base edge (" + std::to_string(lo) + ", " + std::to_string(hi) + ") is in more than two faces");
      if (e.uses == 1 && e.first_forward == (a < b))
        return input_error("resample_inconsistent_orientation",
                           "base edge (" + std::to_string(lo) + ", " + std::to_string(hi) +
                               ") is traversed in the same direction by both of its faces");
      ++e.uses;
      face_edges[f][s] = it->second;
    }
  }
  for (std::size_t v = 0; v < base_vertex_count; ++v)
    if (!used[v])
      return input_error("resample_unused_vertex", "base vertex " + std::to_string(v) + " is in no face");

  try {
    const std::size_t n = base_vertex_count, E = edges.size(), F = base_faces.size();
    const std::uint32_t g = 1u << L;
    const std::size_t points_per_face = static_cast<std::size_t>(g + 1) * (g + 2) / 2;

    // Local index of the interior points new at each level k within one face (same for all faces),
    // indexed by the level-k grid position; and the vertex-id offsets of each level's blocks.
    std::vector<std::vector<std::uint32_t>> new_interior(L + 1);
    std::vector<std::size_t> interior_count(L + 1, 0), edge_block(L + 1, 0), interior_block(L + 1, 0);
    std::size_t offset = n;
    for (int k = 1; k <= L; ++k) {
      const std::uint32_t gk = 1u << k;
      new_interior[k].assign(static_cast<std::size_t>(gk + 1) * (gk + 2) / 2, kInvalidId);
      for (std::uint32_t i = 0; i <= gk; ++i)
        for (std::uint32_t j = 0; i + j <= gk; ++j) {
          const std::uint32_t l = gk - i - j;
          const bool interior = i > 0 && j > 0 && l > 0;
          const bool is_new = (i | j | l) & 1u;
          if (interior && is_new)
            new_interior[k][grid_index(gk, i, j)] = static_cast<std::uint32_t>(interior_count[k]++);
        }
      edge_block[k] = offset;
      offset += E * (std::size_t{1} << (k - 1));
      interior_block[k] = offset;
      offset += F * interior_count[k];
    }
    const std::size_t total = offset;
    if (total >= kInvalidId)
      return make_error(ErrorKind::invalid_option, "resample_invalid_levels",
                        "the finest level has too many vertices");

    auto edge_point_id = [&](std::size_t e, std::uint32_t p) {  // p in 1..g-1 from the lower id
      const int tz = std::countr_zero(p);
      const int k = L - tz;
      return static_cast<VertexId>(edge_block[k] + e * (std::size_t{1} << (k - 1)) + ((p >> tz) >> 1));
    };
    auto interior_point_id = [&](std::size_t f, std::uint32_t w0, std::uint32_t w1, std::uint32_t w2) {
      const int tz = std::min({std::countr_zero(w0), std::countr_zero(w1), std::countr_zero(w2)});
      const int k = L - tz;
      const std::uint32_t gk = 1u << k;
      const std::uint32_t local = new_interior[k][grid_index(gk, w0 >> tz, w1 >> tz)];
      return static_cast<VertexId>(interior_block[k] + f * interior_count[k] + local);
    };

    // Global id of every grid point of every face at the finest level.
    std::vector<VertexId> ids(F * points_per_face);
    for (std::size_t f = 0; f < F; ++f) {
      const Triangle& t = base_faces[f];
      VertexId* row = ids.data() + f * points_per_face;
      for (std::uint32_t w0 = 0; w0 <= g; ++w0)
        for (std::uint32_t w1 = 0; w0 + w1 <= g; ++w1) {
          const std::uint32_t w2 = g - w0 - w1;
          const std::array<std::uint32_t, 3> w = {w0, w1, w2};
          VertexId id = kInvalidId;
          const int zeros = (w0 == 0) + (w1 == 0) + (w2 == 0);
          if (zeros == 2) {
            id = t[w0 == g ? 0 : (w1 == g ? 1 : 2)];
          } else if (zeros == 1) {
            // Side s runs from corner s to corner s+1; the weight of the corner opposite is zero.
            const int s = w2 == 0 ? 0 : (w0 == 0 ? 1 : 2);
            const std::uint32_t toward_next = w[(s + 1) % 3];  // g * fraction from corner s
            const VertexId a = t[s], b = t[(s + 1) % 3];
            id = edge_point_id(face_edges[f][s], a < b ? toward_next : g - toward_next);
          } else {
            id = interior_point_id(f, w0, w1, w2);
          }
          row[grid_index(g, w0, w1)] = id;
        }
    }

    // Evaluate the finest grid once: every id exactly once, so shared points are bit-identical.
    ResampleResult result;
    std::vector<Vec3> positions(total);
    result.origins.resize(total);
    std::atomic<bool> non_finite{false};
    auto store = [&](VertexId id, const Vec3& p, const SurfacePoint& origin) {
      if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))) non_finite.store(true);
      positions[id] = p;
      result.origins[id] = origin;
    };
    const std::size_t vertex_items = (n + kVertexBatch - 1) / kVertexBatch;
    const double inv_g = 1.0 / g;
    const int relax_to = options.relax_iterations > 0 ? std::min(L, options.relax_levels) : 0;
    RelaxCounters relax;
    // Pass 0: base vertices and edge points (the fixed frame of every face); pass 1: each face's
    // interior, which reads its frame's positions.
    auto frame_body = [&](std::size_t item) {
      if (item < E) {
        const BaseEdge& e = edges[item];
        for (std::uint32_t p = 1; p < g; ++p) {
          const double t = p * inv_g;
          store(edge_point_id(item, p), evaluator.edge(e.lo, e.hi, t), SurfacePoint::on_edge(e.lo, e.hi, t));
        }
      } else {
        const std::size_t begin = (item - E) * kVertexBatch, end = std::min(n, begin + kVertexBatch);
        for (std::size_t v = begin; v < end; ++v) {
          const auto id = static_cast<VertexId>(v);
          store(id, evaluator.vertex(id), SurfacePoint::at_vertex(id));
        }
      }
    };
    auto face_body = [&](std::size_t f) {
      const auto face = static_cast<FaceId>(f);
      const VertexId* row = ids.data() + f * points_per_face;
      if (relax_to == 0) {
        for (std::uint32_t w0 = 1; w0 < g; ++w0)
          for (std::uint32_t w1 = 1; w0 + w1 < g; ++w1) {
            const std::array<double, 3> bary = {w0 * inv_g, w1 * inv_g, (g - w0 - w1) * inv_g};
            store(row[grid_index(g, w0, w1)], evaluator.interior(face, bary),
                  SurfacePoint::in_face(face, bary));
          }
        return;
      }
      relax_face(face, row, g, L, relax_to, options.relax_iterations, evaluator, positions, relax, store);
    };
    const std::size_t frame_items = E + vertex_items;
    const std::size_t items = frame_items + F;
    result.threads_used = std::max(1, std::min<int>(resolve_thread_count(options.threads),
                                                    static_cast<int>(std::max<std::size_t>(items, 1))));
    bool finished = false;
    try {
      finished = parallel_for(frame_items, options.threads, frame_body, 1, options.cancel) &&
                 parallel_for(F, options.threads, face_body, 1, options.cancel);
    } catch (const std::bad_alloc&) {
      throw;
    } catch (...) {
      return make_error(ErrorKind::cannot_process, "resample_evaluator_failed",
                        "evaluating a grid point of the subdivision levels failed");
    }
    if (!finished || (options.cancel && options.cancel->load()))
      return make_error(ErrorKind::canceled, "canceled", "the subdivision levels were canceled");
    if (non_finite.load())
      return make_error(ErrorKind::cannot_process, "resample_non_finite_position",
                        "an evaluator returned a non-finite position for a subdivision grid point");
    result.relax_moves = relax.moves.load();
    result.relax_refused = relax.refused.load();
    result.evaluations = total + relax.evaluations.load();

    // Connectivity of every level from the nested mask; positions are prefixes of the finest.
    const auto masks = mask_triangles(L);
    result.levels.resize(L + 1);
    for (int k = 0; k <= L; ++k) {
      if (options.cancel && options.cancel->load())
        return make_error(ErrorKind::canceled, "canceled", "the subdivision levels were canceled");
      TriangleMesh& mesh = result.levels[k];
      const std::size_t count = k == L ? total : edge_block[k + 1];
      mesh.positions.assign(positions.begin(), positions.begin() + static_cast<std::ptrdiff_t>(count));
      mesh.faces.reserve(F * masks[k].size());
      for (std::size_t f = 0; f < F; ++f) {
        const VertexId* row = ids.data() + f * points_per_face;
        for (const GridTriangle& tri : masks[k])
          mesh.faces.push_back({row[grid_index(g, tri[0].w0, tri[0].w1)],
                                row[grid_index(g, tri[1].w0, tri[1].w1)],
                                row[grid_index(g, tri[2].w0, tri[2].w1)]});
      }
    }
    result.base_edges = E;
    for (const BaseEdge& e : edges) result.boundary_edges += e.uses == 1;
    return result;
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "resample_out_of_memory",
                      "not enough memory for the subdivision levels");
  }
}

}  // namespace pdemesh
