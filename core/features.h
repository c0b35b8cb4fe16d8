// Sharp features of a surface (issue 20, item 1): feature edges (creases whose dihedral angle is
// over a threshold, and boundary edges), the curves they form and the corners where curves end,
// meet or turn sharply. The decimation keeps the corners as base vertices and removes the other
// feature vertices only along their curve; the layout takes the chain of feature edges between two
// base vertices as their patch boundary (DecimateResult::feature_paths, LayoutInput::fixed_paths).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/mesh.h"

namespace pdemesh {

// The measurements behind these values: docs/decisions/features.md.
inline constexpr double kDefaultFeatureAngleDeg = 60;
// A vertex with two crease edges whose directions turn by more than this is a corner.
inline constexpr double kFeatureTurnDeg = 50;
// A network of connected creases is kept only when it is at least this share of the bounding-box
// diagonal long and has at most this many corners per diagonal of its length (scan noise is short
// and wiggly).
inline constexpr double kFeatureMinLength = 0.5;
inline constexpr double kFeatureMaxCornerDensity = 8;

struct FeatureGraph {
  // Per vertex: its feature edges as neighbour ids (creases and boundary edges alike).
  std::vector<std::vector<VertexId>> neighbours;
  // Per vertex: 1 where the base must keep it (!= 2 feature edges, a sharp turn, or one of the
  // points that split a closed or self-returning crease curve in three).
  std::vector<std::uint8_t> corner;
  std::vector<std::uint8_t> on_crease;  // per vertex: has a crease edge
  std::size_t crease_edges = 0;         // interior edges over the angle
  std::size_t boundary_edges = 0;       // edges with one face (they count as feature edges)
  std::size_t curves = 0;               // crease curves: chains between corners, and closed loops
  std::size_t corners = 0;              // corner vertices on creases (boundary-only ones are not counted)
  // No crease: the boundary rules of the decimation and layout already cover the rest.
  bool empty() const { return crease_edges == 0; }
  bool is_feature_vertex(VertexId v) const { return v < neighbours.size() && !neighbours[v].empty(); }
  bool is_feature_edge(VertexId a, VertexId b) const;
};

// Feature edges of a cleaned (manifold, consistently oriented) mesh: interior edges whose two face
// normals differ by more than angle_deg, and boundary edges. angle_deg <= 0: none (empty graph).
// Faces naming vertices that do not exist are ignored (the decimation reports them).
FeatureGraph detect_features(const TriangleMesh& mesh, double angle_deg);

// For every base edge whose two vertices are joined by a crease chain of `features` that passes no
// other base vertex: that chain as original vertex ids, from the lower id to the higher. `is_base`
// is per original vertex; base_edges are pairs of original ids. Boundary chains are left out (the
// layout follows the boundary by itself).
std::vector<std::vector<VertexId>> feature_chains(const TriangleMesh& mesh, const FeatureGraph& features,
                                                  const std::vector<std::uint8_t>& is_base,
                                                  const std::vector<std::uint64_t>& base_feature_edges);

}  // namespace pdemesh
