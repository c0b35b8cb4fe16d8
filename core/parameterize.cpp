// Mean value parameterization (Floater 2003; paper §2.2 with its eq. 7 cases corrected as in
// PIPELINE.md §3) and the inverse map (paper eqs. 11-12).
#include "core/parameterize.h"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>

#include "core/mean_value.h"

namespace pdemesh {

const char* to_string(ParameterSolver solver) {
  switch (solver) {
    case ParameterSolver::none: return "none";
    case ParameterSolver::sparse_lu: return "sparse_lu";
    case ParameterSolver::bicgstab: return "bicgstab";
  }
  return "unknown";
}

namespace {

// Edge lengths below this fraction of the patch's bounding-box diagonal are treated as this long
// (coincident vertices would divide by zero); far below any meaningful feature.
constexpr double kMinRelativeLength = 1e-14;

using SideMask = std::uint8_t;  // bit s: the vertex lies on side s

std::uint64_t edge_key(VertexId a, VertexId b) { return (std::uint64_t{a} << 32) | b; }

Error input_error(std::string code, std::string message) {
  return make_error(ErrorKind::invalid_input, std::move(code), std::move(message));
}

using Bary = std::array<double, 3>;
using CornerBary = std::array<Bary, 3>;

Bary mid(const Bary& a, const Bary& b) {
  return {0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])};
}

// Outgoing half-edges per vertex (CSR): the patch's adjacency without a hash map, which for
// ~300-face patches cost more in allocations than the whole linear solve.
struct HalfEdges {
  std::vector<std::uint32_t> start;  // per vertex, into `to` / `face`
  std::vector<VertexId> to;
  std::vector<FaceId> face;

  // Face holding the directed edge a -> b, kInvalidId if none.
  FaceId find(VertexId a, VertexId b) const {
    for (std::uint32_t k = start[a]; k < start[a + 1]; ++k) {
      if (to[k] == b) return face[k];
    }
    return kInvalidId;
  }
};

// Builds the half-edge table; false when a directed edge occurs twice (non-manifold edge or
// inconsistent orientation).
bool build_half_edges(std::size_t vertex_count, const std::vector<Triangle>& faces, HalfEdges& h) {
  h.start.assign(vertex_count + 1, 0);
  for (const Triangle& t : faces) {
    for (VertexId v : t) ++h.start[v + 1];
  }
  for (std::size_t v = 0; v < vertex_count; ++v) h.start[v + 1] += h.start[v];
  h.to.resize(h.start[vertex_count]);
  h.face.resize(h.start[vertex_count]);
  std::vector<std::uint32_t> fill(h.start.begin(), h.start.end() - 1);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const Triangle& t = faces[f];
    for (int k = 0; k < 3; ++k) {
      const VertexId a = t[k], b = t[(k + 1) % 3];
      for (std::uint32_t i = h.start[a]; i < fill[a]; ++i) {
        if (h.to[i] == b) return false;
      }
      h.to[fill[a]] = b;
      h.face[fill[a]] = static_cast<FaceId>(f);
      ++fill[a];
    }
  }
  return true;
}

// Splits every interior edge whose two ends share a side, then every face whose three corners
// share a side (PIPELINE.md §3: such elements would map onto a segment of the triangle's side).
// A split edge gets its midpoint, which is interior and so never creates a new bad edge: one
// pass over the initial bad edges suffices.
void split_degenerate_elements(PatchParameterization& out, std::vector<SideMask>& mask,
                               const HalfEdges& half_edges) {
  // The faces of both directions of every bad edge, kept current while faces are split.
  std::vector<std::pair<std::uint64_t, FaceId>> bad_face;
  std::vector<std::pair<VertexId, VertexId>> bad;
  for (VertexId a = 0; a + 1 < half_edges.start.size(); ++a) {
    for (std::uint32_t k = half_edges.start[a]; k < half_edges.start[a + 1]; ++k) {
      const VertexId b = half_edges.to[k];
      if ((mask[a] & mask[b]) == 0) continue;
      const FaceId twin = half_edges.find(b, a);
      if (twin == kInvalidId) continue;
      bad_face.emplace_back(edge_key(a, b), half_edges.face[k]);
      if (a < b) bad.emplace_back(a, b);
    }
  }
  if (bad.empty()) return;
  std::sort(bad_face.begin(), bad_face.end());
  auto bad_slot = [&](VertexId a, VertexId b) -> FaceId* {
    const std::uint64_t key = edge_key(a, b);
    const auto it =
        std::lower_bound(bad_face.begin(), bad_face.end(), std::pair<std::uint64_t, FaceId>{key, 0});
    return it != bad_face.end() && it->first == key ? &it->second : nullptr;
  };

  auto split_face_at = [&](FaceId f, VertexId x, VertexId y, VertexId m) {
    Triangle& t = out.faces[f];
    int r = 0;
    while (!(t[r] == x && t[(r + 1) % 3] == y)) ++r;
    const VertexId z = t[(r + 2) % 3];
    const CornerBary cb = out.corner_in_source[f];
    const Bary bx = cb[r], by = cb[(r + 1) % 3], bz = cb[(r + 2) % 3];
    const Bary bm = mid(bx, by);
    const auto g = static_cast<FaceId>(out.faces.size());
    out.faces[f] = {x, m, z};
    out.corner_in_source[f] = {bx, bm, bz};
    out.faces.push_back({m, y, z});
    out.corner_in_source.push_back({bm, by, bz});
    out.source_face.push_back(out.source_face[f]);
    // Of the old face's edges, only y -> z changes face (z -> x stays in f).
    if (FaceId* slot = bad_slot(y, z)) *slot = g;
  };

  for (const auto& [a, b] : bad) {
    const FaceId f1 = *bad_slot(a, b), f2 = *bad_slot(b, a);
    const auto m = static_cast<VertexId>(out.positions.size());
    out.positions.push_back((out.positions[a] + out.positions[b]) * 0.5);
    out.source_vertex.push_back(kInvalidId);
    mask.push_back(0);
    split_face_at(f1, a, b, m);
    split_face_at(f2, b, a, m);
    ++out.edges_split;
  }

  const std::size_t face_count = out.faces.size();
  for (std::size_t f = 0; f < face_count; ++f) {
    const Triangle t = out.faces[f];
    if ((mask[t[0]] & mask[t[1]] & mask[t[2]]) == 0) continue;
    const auto m = static_cast<VertexId>(out.positions.size());
    out.positions.push_back((out.positions[t[0]] + out.positions[t[1]] + out.positions[t[2]]) / 3.0);
    out.source_vertex.push_back(kInvalidId);
    mask.push_back(0);
    const CornerBary cb = out.corner_in_source[f];
    const Bary bm = {(cb[0][0] + cb[1][0] + cb[2][0]) / 3.0, (cb[0][1] + cb[1][1] + cb[2][1]) / 3.0,
                     (cb[0][2] + cb[1][2] + cb[2][2]) / 3.0};
    out.faces[f] = {t[0], t[1], m};
    out.corner_in_source[f] = {cb[0], cb[1], bm};
    for (int k = 1; k < 3; ++k) {
      out.faces.push_back({t[k], t[(k + 1) % 3], m});
      out.corner_in_source.push_back({cb[k], cb[(k + 1) % 3], bm});
      out.source_face.push_back(out.source_face[f]);
    }
    ++out.faces_split;
  }
}

using SparseMatrix = Eigen::SparseMatrix<double>;

// Solves A X = B for both uv coordinates at once. One factorization serves both columns.
bool solve_system(const SparseMatrix& a, const Eigen::MatrixXd& b, const ParameterizeOptions& options,
                  Eigen::MatrixXd& x, PatchParameterization& out) {
  if (options.iterative_min_unknowns > 0 &&
      static_cast<std::size_t>(a.rows()) >= options.iterative_min_unknowns) {
    Eigen::BiCGSTAB<SparseMatrix, Eigen::IncompleteLUT<double>> solver;
    solver.setTolerance(options.iterative_tolerance);
    solver.setMaxIterations(options.iterative_max_iterations);
    solver.compute(a);
    if (solver.info() == Eigen::Success) {
      x.resize(b.rows(), 2);
      bool converged = true;
      for (int c = 0; c < 2 && converged; ++c) {
        x.col(c) = solver.solve(b.col(c));
        converged = solver.info() == Eigen::Success;
      }
      if (converged && x.allFinite()) {
        out.solver = ParameterSolver::bicgstab;
        return true;
      }
    }
    out.iterative_fell_back = true;
  }
  Eigen::SparseLU<SparseMatrix, Eigen::AMDOrdering<int>> lu;
  lu.analyzePattern(a);
  lu.factorize(a);
  if (lu.info() != Eigen::Success) return false;
  x = lu.solve(b);
  if (lu.info() != Eigen::Success || !x.allFinite()) return false;
  out.solver = ParameterSolver::sparse_lu;
  return true;
}

}  // namespace

Result<PatchParameterization> parameterize_patch(const PatchDisk& patch, const ParameterizeOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const std::size_t n = patch.positions.size();
  if (patch.faces.empty() || n < 3) return input_error("patch_empty", "the patch has no faces");
  if (n >= kInvalidId) return input_error("patch_bad_vertex_id", "the patch has too many vertices");
  for (const Triangle& t : patch.faces) {
    for (VertexId v : t) {
      if (v >= n) return input_error("patch_bad_vertex_id", "a patch face names a missing vertex");
    }
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) {
      return input_error("patch_bad_vertex_id", "a patch face repeats a vertex");
    }
  }
  if (!patch.source_vertex.empty() && patch.source_vertex.size() != n) {
    return input_error("patch_bad_vertex_id", "source_vertex must be empty or one per vertex");
  }

  // ---- sides: validation, side membership and boundary parameters ----
  std::vector<SideMask> mask(n, 0);
  std::vector<Vec2> boundary_uv(n);
  std::vector<VertexId> walk;  // the boundary loop, counter-clockwise, each vertex once
  for (int s = 0; s < 3; ++s) {
    const auto& side = patch.sides[s];
    if (side.size() < 2) return input_error("patch_bad_sides", "every side needs its two corners");
    if (side.back() != patch.sides[(s + 1) % 3].front()) {
      return input_error("patch_bad_sides", "consecutive sides must share their corner");
    }
    for (VertexId v : side) {
      if (v >= n) return input_error("patch_bad_vertex_id", "a side names a missing vertex");
    }
    const auto& given = patch.side_fractions[s];
    std::vector<double> fraction(side.size());
    if (!given.empty()) {
      if (given.size() != side.size() || given.front() != 0.0 || given.back() != 1.0) {
        return input_error("patch_bad_side_fractions",
                           "side fractions must be one per side vertex, from 0 to 1");
      }
      for (std::size_t i = 1; i < given.size(); ++i) {
        if (!(given[i] >= given[i - 1])) {
          return input_error("patch_bad_side_fractions", "side fractions must not decrease");
        }
      }
      fraction = given;
    } else {
      double total = 0;
      fraction[0] = 0;
      for (std::size_t i = 1; i < side.size(); ++i) {
        total += distance(patch.positions[side[i - 1]], patch.positions[side[i]]);
        fraction[i] = total;
      }
      for (std::size_t i = 0; i < side.size(); ++i) {
        // A side of zero length (coincident vertices) is spread by vertex count instead.
        fraction[i] =
            total > 0 ? fraction[i] / total : static_cast<double>(i) / static_cast<double>(side.size() - 1);
      }
      fraction.back() = 1.0;
    }
    for (std::size_t i = 0; i < side.size(); ++i) {
      const VertexId v = side[i];
      const bool corner = i == 0 || i + 1 == side.size();
      if (!corner && mask[v] != 0) {
        return input_error("patch_boundary_not_simple", "a boundary vertex appears twice");
      }
      mask[v] |= static_cast<SideMask>(1u << s);
      if (i == 0)
        boundary_uv[v] = parameter_triangle::kCorners[s];
      else if (i + 1 == side.size())
        boundary_uv[v] = parameter_triangle::kCorners[(s + 1) % 3];
      else
        boundary_uv[v] = parameter_triangle::side_point(s, fraction[i]);
      if (i + 1 < side.size()) walk.push_back(v);
    }
  }
  for (int s = 0; s < 3; ++s) {
    const VertexId c = patch.sides[s].front();
    const SideMask expected = static_cast<SideMask>((1u << s) | (1u << ((s + 2) % 3)));
    if (mask[c] != expected) {
      return input_error("patch_boundary_not_simple", "corners must be three distinct vertices");
    }
  }

  // ---- topology: manifold, oriented like the sides, a disk ----
  HalfEdges half_edges;
  if (!build_half_edges(n, patch.faces, half_edges)) {
    return input_error("patch_not_manifold",
                       "an edge is used twice in one direction (non-manifold or misoriented)");
  }
  for (std::size_t v = 0; v < n; ++v) {
    if (half_edges.start[v] == half_edges.start[v + 1]) {
      return input_error("patch_isolated_vertex", "a patch vertex is in no face");
    }
  }
  std::size_t boundary_half_edges = 0, edges = 0;
  for (VertexId a = 0; a < n; ++a) {
    for (std::uint32_t k = half_edges.start[a]; k < half_edges.start[a + 1]; ++k) {
      const VertexId b = half_edges.to[k];
      const bool twin = half_edges.find(b, a) != kInvalidId;
      if (!twin) ++boundary_half_edges;
      if (!twin || a < b) ++edges;
    }
  }
  for (std::size_t i = 0; i < walk.size(); ++i) {
    const VertexId a = walk[i], b = walk[(i + 1) % walk.size()];
    const bool forward = half_edges.find(a, b) != kInvalidId;
    const bool backward = half_edges.find(b, a) != kInvalidId;
    if (!forward && backward) {
      return input_error("patch_orientation_mismatch", "the sides run clockwise around the patch faces");
    }
    if (!forward || backward) {
      return input_error("patch_sides_mismatch", "the sides are not the patch's boundary");
    }
  }
  if (boundary_half_edges != walk.size()) {
    return input_error("patch_sides_mismatch", "the patch has boundary edges off its sides");
  }
  const long long euler =
      static_cast<long long>(n) - static_cast<long long>(edges) + static_cast<long long>(patch.faces.size());
  if (euler != 1) return input_error("patch_not_disk", "the patch is not a topological disk");

  // ---- copy, then split what would map onto a side ----
  PatchParameterization out;
  out.positions = patch.positions;
  out.faces = patch.faces;
  out.source_vertex.resize(n);
  for (std::size_t v = 0; v < n; ++v) {
    out.source_vertex[v] = patch.source_vertex.empty() ? static_cast<VertexId>(v) : patch.source_vertex[v];
  }
  out.source_face.resize(out.faces.size());
  for (std::size_t f = 0; f < out.faces.size(); ++f) out.source_face[f] = static_cast<FaceId>(f);
  out.corner_in_source.assign(out.faces.size(), CornerBary{Bary{1, 0, 0}, Bary{0, 1, 0}, Bary{0, 0, 1}});
  if (options.split_degenerate) split_degenerate_elements(out, mask, half_edges);

  // ---- mean value system ----
  const std::size_t nv = out.positions.size();
  Vec3 lo = out.positions[0], hi = out.positions[0];
  for (const Vec3& p : out.positions) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  }
  const double min_length =
      std::max(kMinRelativeLength * distance(lo, hi), std::numeric_limits<double>::min());

  std::vector<std::uint32_t> unknown(nv, kInvalidId);
  std::uint32_t unknowns = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    if (mask[v] == 0) unknown[v] = unknowns++;
  }
  out.interior_vertices = unknowns;
  out.boundary_vertices = nv - unknowns;
  out.uv.assign(nv, Vec2{});
  for (std::size_t v = 0; v < nv; ++v) {
    if (mask[v] != 0) out.uv[v] = boundary_uv[v];
  }

  if (unknowns > 0) {
    // w_ij = (tan(alpha_ij / 2) + tan(beta_ij / 2)) / |v_j - v_i| (core/mean_value.h): each face
    // contributes the tangent of its angle at v_i to both of its edges at v_i.
    struct Entry {
      std::uint32_t row;
      VertexId column;
      double weight;
    };
    std::vector<Entry> entries;
    entries.reserve(out.faces.size() * 4);
    std::vector<double> row_sum(unknowns, 0.0);
    for (const Triangle& t : out.faces) {
      for (int k = 0; k < 3; ++k) {
        const VertexId i = t[k];
        if (unknown[i] == kInvalidId) continue;
        const VertexId j = t[(k + 1) % 3], l = t[(k + 2) % 3];
        const Vec3& pi = out.positions[i];
        const MeanValueShare w = mean_value_share(pi, out.positions[j], out.positions[l], min_length);
        entries.push_back({unknown[i], j, w.p});
        entries.push_back({unknown[i], l, w.q});
        row_sum[unknown[i]] += w.p + w.q;
      }
    }
    std::vector<char> uniform(unknowns, 0);
    for (std::uint32_t r = 0; r < unknowns; ++r) {
      if (!(row_sum[r] > 0) || !std::isfinite(row_sum[r])) {
        uniform[r] = 1;
        ++out.uniform_weight_rows;
      }
    }
    if (out.uniform_weight_rows > 0) {
      std::fill(row_sum.begin(), row_sum.end(), 0.0);
      for (Entry& e : entries) {
        if (uniform[e.row]) e.weight = 1.0;  // each edge appears twice in an interior 1-ring
        row_sum[e.row] += e.weight;
      }
    }

    // Rows normalised to lambda_ij = w_ij / sum_k w_ik (diagonal 1), which also keeps the
    // iterative solver's preconditioner well scaled.
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(entries.size() + unknowns);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(unknowns, 2);
    for (std::uint32_t r = 0; r < unknowns; ++r) triplets.emplace_back(r, r, 1.0);
    for (const Entry& e : entries) {
      const double lambda = e.weight / row_sum[e.row];
      if (unknown[e.column] != kInvalidId) {
        triplets.emplace_back(e.row, unknown[e.column], -lambda);
      } else {
        rhs(e.row, 0) += lambda * out.uv[e.column].x;
        rhs(e.row, 1) += lambda * out.uv[e.column].y;
      }
    }
    SparseMatrix a(unknowns, unknowns);
    a.setFromTriplets(triplets.begin(), triplets.end());
    a.makeCompressed();
    Eigen::MatrixXd x;
    if (!solve_system(a, rhs, options, x, out)) {
      return make_error(ErrorKind::internal, "parameterize_solve_failed",
                        "the mean value system of a patch could not be solved");
    }
    for (std::size_t v = 0; v < nv; ++v) {
      if (unknown[v] != kInvalidId) out.uv[v] = Vec2{x(unknown[v], 0), x(unknown[v], 1)};
    }
  }

  // ---- check: every parameter triangle counter-clockwise and not degenerate ----
  for (const Triangle& t : out.faces) {
    const double doubled = cross(out.uv[t[1]] - out.uv[t[0]], out.uv[t[2]] - out.uv[t[0]]);
    if (doubled < -kMinUvDoubleArea)
      ++out.inverted_triangles;
    else if (!(doubled > kMinUvDoubleArea))
      ++out.degenerate_triangles;
  }

  out.build_locator(options.locate_tolerance);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

void PatchParameterization::build_locator(double tolerance) {
  grid_tolerance_ = std::max(tolerance, 0.0);
  cell_start_.clear();
  cell_faces_.clear();
  grid_nx_ = grid_ny_ = 0;
  if (faces.empty() || uv.empty()) return;
  // Faces naming a missing vertex leave the locator empty (nothing is found) rather than reading
  // past uv; faces with a non-finite corner can contain no point and stay out of the grid.
  auto finite = [&](const Triangle& t) {
    for (VertexId v : t) {
      if (!std::isfinite(uv[v].x) || !std::isfinite(uv[v].y)) return false;
    }
    return true;
  };
  bool any = false;
  Vec2 lo, hi;
  for (const Triangle& t : faces) {
    for (VertexId v : t) {
      if (v >= uv.size()) return;
    }
    if (!finite(t)) continue;
    if (!any) lo = hi = uv[t[0]];
    any = true;
    for (VertexId v : t) {
      lo = {std::min(lo.x, uv[v].x), std::min(lo.y, uv[v].y)};
      hi = {std::max(hi.x, uv[v].x), std::max(hi.y, uv[v].y)};
    }
  }
  if (!any) return;
  lo = lo - Vec2{grid_tolerance_, grid_tolerance_};
  hi = hi + Vec2{grid_tolerance_, grid_tolerance_};
  // About one face per cell: the cost of a query is one cell scan of a handful of faces. The cap
  // bounds memory for a degenerate (huge) uv extent.
  constexpr int kMaxCellsPerAxis = 4096;
  const double width = std::max(hi.x - lo.x, 1e-300), height = std::max(hi.y - lo.y, 1e-300);
  auto set_grid = [&](double cell) {
    grid_cell_ = cell;
    if (!(grid_cell_ > 0) || !std::isfinite(grid_cell_)) grid_cell_ = std::max(width, height);
    grid_nx_ =
        std::clamp(static_cast<int>(std::ceil(std::min(width / grid_cell_, 1e9))), 1, kMaxCellsPerAxis);
    grid_ny_ =
        std::clamp(static_cast<int>(std::ceil(std::min(height / grid_cell_, 1e9))), 1, kMaxCellsPerAxis);
    grid_cell_ = std::max(width / grid_nx_, height / grid_ny_);
  };
  set_grid(std::sqrt(width * height / static_cast<double>(faces.size())));
  grid_x0_ = lo.x;
  grid_y0_ = lo.y;

  auto cell_range = [&](const Triangle& t, int& x0, int& x1, int& y0, int& y1) {
    double bx0 = uv[t[0]].x, bx1 = bx0, by0 = uv[t[0]].y, by1 = by0;
    for (int k = 1; k < 3; ++k) {
      bx0 = std::min(bx0, uv[t[k]].x);
      bx1 = std::max(bx1, uv[t[k]].x);
      by0 = std::min(by0, uv[t[k]].y);
      by1 = std::max(by1, uv[t[k]].y);
    }
    auto cell_of = [&](double c, double origin, int count) {
      // Clamped before the conversion, which is undefined for values beyond int.
      return static_cast<int>(
          std::clamp(std::floor((c - origin) / grid_cell_), 0.0, static_cast<double>(count - 1)));
    };
    x0 = cell_of(bx0 - grid_tolerance_, grid_x0_, grid_nx_);
    x1 = cell_of(bx1 + grid_tolerance_, grid_x0_, grid_nx_);
    y0 = cell_of(by0 - grid_tolerance_, grid_y0_, grid_ny_);
    y1 = cell_of(by1 + grid_tolerance_, grid_y0_, grid_ny_);
  };
  // Entries are counted in 64 bits before anything is allocated. A patch whose uv triangles are
  // long slivers across the parameter triangle (a strip winding around other patches) lists most
  // faces in thousands of cells: 2CylinderEngine.glb had a 725k-face patch needing 2.6e10 entries,
  // which wrapped the 32-bit offsets and wrote past cell_faces_. Over the budget the grid gets
  // coarser until it fits (at one cell it holds each face once). Which face a query finds does not
  // depend on the grid, since every face within the tolerance of p is listed in p's cell and cells
  // are scanned in face order; only the scan gets longer.
  constexpr std::uint64_t kEntriesPerFace = 16;
  constexpr std::uint64_t kMinEntryBudget = std::uint64_t{1} << 20;
  const std::uint64_t budget = std::min<std::uint64_t>(
      std::max(kEntriesPerFace * faces.size(), kMinEntryBudget), std::numeric_limits<std::uint32_t>::max());
  for (;;) {
    std::uint64_t entries = 0;
    for (const Triangle& t : faces) {
      if (!finite(t)) continue;
      int x0, x1, y0, y1;
      cell_range(t, x0, x1, y0, y1);
      entries += static_cast<std::uint64_t>(x1 - x0 + 1) * static_cast<std::uint64_t>(y1 - y0 + 1);
    }
    if (entries <= budget) break;
    if (grid_nx_ == 1 && grid_ny_ == 1) {  // more faces than 32-bit offsets can list
      grid_nx_ = grid_ny_ = 0;
      return;
    }
    // Entries of large faces fall with the square of the cell size; at least 1.5x per round, so
    // the cell count falls strictly and the loop ends.
    set_grid(grid_cell_ *
             std::max(1.5, std::sqrt(static_cast<double>(entries) / static_cast<double>(budget))));
  }
  const std::size_t cells = static_cast<std::size_t>(grid_nx_) * grid_ny_;
  cell_start_.assign(cells + 1, 0);
  for (const Triangle& t : faces) {
    if (!finite(t)) continue;
    int x0, x1, y0, y1;
    cell_range(t, x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) ++cell_start_[static_cast<std::size_t>(y) * grid_nx_ + x + 1];
    }
  }
  for (std::size_t c = 0; c < cells; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_faces_.resize(cell_start_[cells]);
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (!finite(faces[f])) continue;
    int x0, x1, y0, y1;
    cell_range(faces[f], x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        cell_faces_[fill[static_cast<std::size_t>(y) * grid_nx_ + x]++] = static_cast<FaceId>(f);
      }
    }
  }
}

PatchParameterization::Location PatchParameterization::locate(Vec2 p, FaceId hint) const {
  if (hint < faces.size() && std::isfinite(p.x) && std::isfinite(p.y)) {
    const Triangle& t = faces[hint];
    const Vec2 a = uv[t[0]], b = uv[t[1]], c = uv[t[2]];
    const double doubled = cross(b - a, c - a);
    if (std::abs(doubled) > kMinUvDoubleArea) {
      const double l0 = cross(b - p, c - p) / doubled;
      const double l1 = cross(c - p, a - p) / doubled;
      const double l2 = 1.0 - l0 - l1;
      if (l0 >= 0 && l1 >= 0 && l2 >= 0) return location_in(hint, {l0, l1, l2}, 0);
    }
  }
  return locate(p);
}

PatchParameterization::Location PatchParameterization::location_in(FaceId f,
                                                                   const std::array<double, 3>& bary,
                                                                   double snapped) const {
  Location result;
  result.face = f;
  result.barycentric = bary;
  result.snapped_distance = snapped;
  const Triangle& t = faces[f];
  result.position = positions[t[0]] * bary[0] + positions[t[1]] * bary[1] + positions[t[2]] * bary[2];
  result.source_face = source_face[f];
  const auto& cb = corner_in_source[f];
  for (int k = 0; k < 3; ++k)
    result.source_barycentric[k] = cb[0][k] * bary[0] + cb[1][k] * bary[1] + cb[2][k] * bary[2];
  return result;
}

PatchParameterization::Location PatchParameterization::locate(Vec2 p) const {
  Location result;
  if (grid_nx_ == 0 || !std::isfinite(p.x) || !std::isfinite(p.y)) return result;
  // Clamped before the conversion: a far point's cell index may exceed int.
  const int cx = static_cast<int>(
      std::clamp(std::floor((p.x - grid_x0_) / grid_cell_), 0.0, static_cast<double>(grid_nx_ - 1)));
  const int cy = static_cast<int>(
      std::clamp(std::floor((p.y - grid_y0_) / grid_cell_), 0.0, static_cast<double>(grid_ny_ - 1)));
  const std::size_t cell = static_cast<std::size_t>(cy) * grid_nx_ + cx;

  FaceId best = kInvalidId;
  std::array<double, 3> best_bary{};
  double best_distance = std::numeric_limits<double>::infinity();
  const std::uint32_t begin = cell_start_[cell], end = cell_start_[cell + 1];
  for (std::uint32_t i = begin; i < end && best == kInvalidId; ++i) {
    const FaceId f = cell_faces_[i];
    const Triangle& t = faces[f];
    const Vec2 a = uv[t[0]], b = uv[t[1]], c = uv[t[2]];
    const double doubled = cross(b - a, c - a);
    if (!(std::abs(doubled) > kMinUvDoubleArea)) continue;
    const double l0 = cross(b - p, c - p) / doubled;
    const double l1 = cross(c - p, a - p) / doubled;
    const double l2 = 1.0 - l0 - l1;
    if (l0 >= 0 && l1 >= 0 && l2 >= 0) {
      best = f;
      best_bary = {l0, l1, l2};
      best_distance = 0;
    }
  }
  // Outside every triangle of the cell (rounding on a shared edge, or a point just beyond the
  // patch boundary), or only degenerate ones: the nearest point on their edges, whose barycentric
  // coordinates are exact and non-negative.
  for (std::uint32_t i = begin; i < end && best_distance > 0; ++i) {
    const FaceId f = cell_faces_[i];
    const Triangle& t = faces[f];
    const Vec2 corner[3] = {uv[t[0]], uv[t[1]], uv[t[2]]};
    for (int k = 0; k < 3; ++k) {
      const Vec2 e0 = corner[k], e = corner[(k + 1) % 3] - e0;
      const double len2 = dot(e, e);
      const double s = len2 > 0 ? std::clamp(dot(p - e0, e) / len2, 0.0, 1.0) : 0.0;
      const Vec2 d = p - (e0 + e * s);
      const double dist = std::sqrt(dot(d, d));
      if (dist < best_distance) {
        best_distance = dist;
        best = f;
        best_bary = {0, 0, 0};
        best_bary[k] = 1.0 - s;
        best_bary[(k + 1) % 3] = s;
      }
    }
  }
  if (best == kInvalidId || best_distance > grid_tolerance_) return result;
  return location_in(best, best_bary, best_distance);
}

}  // namespace pdemesh
