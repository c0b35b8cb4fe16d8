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
  auto mid = [](const GridPoint& a, const GridPoint& b) { return GridPoint{(a.w0 + b.w0) / 2, (a.w1 + b.w1) / 2}; };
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

Error input_error(const char* code, const std::string& message) {
  return make_error(ErrorKind::invalid_input, code, message);
}

}  // namespace

Result<ResampleResult> resample_levels(std::size_t base_vertex_count,
                                       const std::vector<Triangle>& base_faces,
                                       const LevelEvaluator& evaluator,
                                       const ResampleOptions& options) {
  const int L = options.levels;
  if (L < 0 || L > kMaxLevels ||
      (static_cast<std::uint64_t>(base_faces.size()) << (2 * L)) >= kMaxFinestFaces)
    return make_error(ErrorKind::invalid_option, "resample_invalid_levels",
                      "levels must be in 0..10 and the finest level must stay below 2^31 faces");
  if (!evaluator.vertex || !evaluator.edge || !evaluator.interior)
    return input_error("resample_missing_evaluator", "the level evaluator lacks a vertex, edge or interior function");
  if (base_vertex_count >= kInvalidId)
    return input_error("resample_bad_vertex_id", "too many base vertices");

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
        return input_error("resample_bad_vertex_id", "base face " + std::to_string(f) + " names a vertex out of range");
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
        return input_error("resample_non_manifold_edge",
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
    if (!used[v]) return input_error("resample_unused_vertex", "base vertex " + std::to_string(v) + " is in no face");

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
          if (interior && is_new) new_interior[k][grid_index(gk, i, j)] = static_cast<std::uint32_t>(interior_count[k]++);
        }
      edge_block[k] = offset;
      offset += E * (std::size_t{1} << (k - 1));
      interior_block[k] = offset;
      offset += F * interior_count[k];
    }
    const std::size_t total = offset;
    if (total >= kInvalidId)
      return make_error(ErrorKind::invalid_option, "resample_invalid_levels", "the finest level has too many vertices");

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
    auto body = [&](std::size_t item) {
      if (item < E) {
        const BaseEdge& e = edges[item];
        for (std::uint32_t p = 1; p < g; ++p) {
          const double t = p * inv_g;
          store(edge_point_id(item, p), evaluator.edge(e.lo, e.hi, t), SurfacePoint::on_edge(e.lo, e.hi, t));
        }
      } else if (item < E + F) {
        const std::size_t f = item - E;
        const auto face = static_cast<FaceId>(f);
        const VertexId* row = ids.data() + f * points_per_face;
        for (std::uint32_t w0 = 1; w0 < g; ++w0)
          for (std::uint32_t w1 = 1; w0 + w1 < g; ++w1) {
            const std::array<double, 3> bary = {w0 * inv_g, w1 * inv_g, (g - w0 - w1) * inv_g};
            store(row[grid_index(g, w0, w1)], evaluator.interior(face, bary), SurfacePoint::in_face(face, bary));
          }
      } else {
        const std::size_t begin = (item - E - F) * kVertexBatch, end = std::min(n, begin + kVertexBatch);
        for (std::size_t v = begin; v < end; ++v) {
          const auto id = static_cast<VertexId>(v);
          store(id, evaluator.vertex(id), SurfacePoint::at_vertex(id));
        }
      }
    };
    const std::size_t items = E + F + vertex_items;
    result.threads_used = std::max(1, std::min<int>(resolve_thread_count(options.threads), static_cast<int>(std::max<std::size_t>(items, 1))));
    bool finished = false;
    try {
      finished = parallel_for(items, options.threads, body, 1, options.cancel);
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
    result.evaluations = total;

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
          mesh.faces.push_back({row[grid_index(g, tri[0].w0, tri[0].w1)], row[grid_index(g, tri[1].w0, tri[1].w1)],
                                row[grid_index(g, tri[2].w0, tri[2].w1)]});
      }
    }
    result.base_edges = E;
    for (const BaseEdge& e : edges) result.boundary_edges += e.uses == 1;
    return result;
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "resample_out_of_memory", "not enough memory for the subdivision levels");
  }
}

}  // namespace pdemesh
