// Mean value parameterization of one patch onto the parameter triangle, and its inverse map
// (paper §2.2, PIPELINE.md §3; M. S. Floater, "Mean value coordinates", CAGD 20, 2003).
//
// Corner s of the PatchDisk goes to parameter_triangle::kCorners[s], each side onto its triangle
// side by the given side fractions (or its own arc length), interior vertices solve the mean value
// system. The triangle is only weakly convex, so interior edges (and faces) whose vertices all lie
// on one side are split first. The result is checked (inverted and degenerate parameter triangles
// are counted, never hidden) and carries a point locator for the inverse map.
//
// Thread safety: parameterize_patch keeps no shared state, and a finished PatchParameterization is
// read-only for locate(), so patches can be processed from several threads at once.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "core/parameter_triangle.h"
#include "core/patch.h"
#include "core/status.h"

namespace pdemesh {

// The measurements behind these defaults: docs/decisions/parameterize.md.
struct ParameterizeOptions {
  // Split interior edges / faces whose vertices all lie on one triangle side before solving (they
  // would map to degenerate segments). Off only to demonstrate the failure in tests.
  bool split_degenerate = true;
  // Interior-vertex count from which BiCGSTAB + incomplete LU (one ILUT for both coordinates) is
  // used instead of SparseLU (0 = always SparseLU): 25-40 % faster on ~300-face patches, where
  // SparseLU's set-up dominates; SparseLU remains the fallback when BiCGSTAB misses its tolerance.
  std::size_t iterative_min_unknowns = 1;
  double iterative_tolerance = 1e-14;   // BiCGSTAB relative residual (then SparseLU if not reached)
  int iterative_max_iterations = 1000;  // BiCGSTAB iterations per coordinate
  // Parameter points up to this far outside every parameter triangle (parameter units; the triangle
  // has circumradius 1) still locate, snapped onto the nearest triangle: covers rounding of grid
  // points computed from barycentric coordinates (~1e-16) with a wide margin.
  double locate_tolerance = 1e-9;
};

enum class ParameterSolver { none, sparse_lu, bicgstab };
const char* to_string(ParameterSolver solver);

struct PatchParameterization {
  // The patch after splits: a superset of the input. Vertices [0, input vertex count) are the
  // input's, in order; faces may be reordered/replaced by their split pieces.
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
  std::vector<Vec2> uv;  // per vertex, in the parameter triangle
  // Per vertex: PatchDisk::source_vertex of the input vertex (its local id when the PatchDisk has
  // no source_vertex); kInvalidId for inserted vertices.
  std::vector<VertexId> source_vertex;
  // Per face: the input face it is part of, and the barycentric coordinates of its three corners
  // in that input face (identity for unsplit faces), so a location maps back to the input patch.
  std::vector<FaceId> source_face;
  std::vector<std::array<std::array<double, 3>, 3>> corner_in_source;

  std::size_t boundary_vertices = 0;
  std::size_t interior_vertices = 0;     // unknowns of the linear system
  std::size_t edges_split = 0;           // interior edges joining two vertices of one side
  std::size_t faces_split = 0;           // faces with all three vertices on one side
  std::size_t uniform_weight_rows = 0;   // interior vertices whose mean value weights all vanished
                                         // (fully degenerate 1-ring): uniform weights used instead
  std::size_t inverted_triangles = 0;    // signed uv area below -kMinUvDoubleArea (clockwise)
  std::size_t degenerate_triangles = 0;  // |signed uv area| within kMinUvDoubleArea
  ParameterSolver solver = ParameterSolver::none;
  bool iterative_fell_back = false;  // BiCGSTAB missed its tolerance; SparseLU was used
  double seconds = 0;

  struct Location {
    FaceId face = kInvalidId;                    // face of `faces`; kInvalidId: not found
    std::array<double, 3> barycentric{};         // weights of faces[face]'s corners, >= 0, sum 1
    Vec3 position;                               // the surface point
    FaceId source_face = kInvalidId;             // input face of the PatchDisk
    std::array<double, 3> source_barycentric{};  // weights of the input face's corners
    double snapped_distance = 0;                 // > 0 when p lay outside and was snapped
    bool found() const { return face != kInvalidId; }
  };
  // Inverse map: the surface point whose parameter is p. Points within locate_tolerance outside
  // every parameter triangle snap onto the nearest one; farther points are not found.
  Location locate(Vec2 p) const;
  // The same, trying face `hint` first (the face of a previous nearby query; kInvalidId: none):
  // queries in scan order (the baker's texel rows) mostly stay in one face. Where p lies on an
  // edge, the answer may be either face's (the same surface point).
  Location locate(Vec2 p, FaceId hint) const;

  // (Re)builds the point locator from uv and faces; parameterize_patch calls it.
  void build_locator(double tolerance);

 private:
  Location location_in(FaceId f, const std::array<double, 3>& bary, double snapped) const;
  // Uniform grid over the uv bounding box; every face is listed in each cell its bounding box,
  // widened by the tolerance, overlaps, so a query only scans its own cell. At most 16 entries
  // per face (at least 2^20): a patch of long uv slivers gets a coarser grid instead.
  double grid_x0_ = 0, grid_y0_ = 0, grid_cell_ = 1, grid_tolerance_ = 0;
  int grid_nx_ = 0, grid_ny_ = 0;
  std::vector<std::uint32_t> cell_start_;  // CSR offsets, nx * ny + 1
  std::vector<FaceId> cell_faces_;
};

// Twice the signed uv area under which a parameter triangle counts as degenerate. The parameter
// triangle's doubled area is 2.6 and patches have at most ~1e5 faces (mean ~2.6e-5), while the
// rounding noise of a cross product of O(1) coordinates is ~1e-16: 1e-14 separates the two.
inline constexpr double kMinUvDoubleArea = 1e-14;

// Errors (ErrorKind::invalid_input): patch_empty, patch_bad_vertex_id, patch_bad_sides,
// patch_bad_side_fractions, patch_boundary_not_simple, patch_not_manifold, patch_isolated_vertex,
// patch_orientation_mismatch, patch_sides_mismatch, patch_not_disk. ErrorKind::internal:
// parameterize_solve_failed.
Result<PatchParameterization> parameterize_patch(const PatchDisk& patch,
                                                 const ParameterizeOptions& options = {});

}  // namespace pdemesh
