// Base mesh by decimation (PIPELINE.md §1, paper §2.1): half-edge collapses u -> v ordered by the
// paper's curvature weight, spread over "levels of freezing", refused whenever they would change
// the topology or create a badly shaped or flipped triangle. No vertex is created or moved, so
// every base vertex is an original vertex and the collapse history forms a forest over the
// original vertices (used by the patch layout to assign original vertices to base vertices).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

// The measurements behind these defaults: docs/decisions/decimate.md.
struct DecimateOptions {
  // Target number of base faces. 0 = max(faces / 300, 100 + 50 * genus), capped at the input's:
  // ~300 original faces per patch keep the mean-value parameterization stable; the floor keeps
  // small and high-genus inputs off their topological minimum (long, thin patches).
  std::size_t target_faces = 0;
  // Q (paper eq. 6) every face created by a collapse must reach; where the faces around the
  // removed vertex are already worse, their worst Q is the floor instead (a collapse never makes
  // the local minimum worse), so sliver-rich scans still decimate.
  double min_quality = 0.25;
  // Beyond the paper: the weight of a collapse u -> v is (1 - w) * (paper eq. 5) + w * (RMS distance
  // of v to the planes of the original faces that u and v stand for: Garland-Heckbert quadrics,
  // area-weighted, accumulated per vertex over its decimation tree). 0 = the paper's weight alone.
  // The shape floors below stay hard constraints either way. 0 (off) by default: at 0.9, level 1
  // of bunny_hr and camelhead comes 30-50 % closer to the original, but some meshes' level floors
  // drop (bunny.off min Q 0.144 -> 0.057) and five tests that pin a particular base fail
  // (docs/decisions/decimate.md, "quadric_weight").
  double quadric_weight = 0;
  // With quadrics, a level of freezing performs only the candidates weighing at most this quantile
  // of the weights at its start (the rest wait for the next level): without it every level takes
  // an independent set of all legal collapses whatever they cost, and the weight only orders them.
  // 1 = every legal collapse (the paper's levels).
  double quadric_level_share = 0.4;
  double max_normal_change_deg = 60;  // a face around v may turn by at most this much per collapse
  // A face created by a collapse must also stay within this angle of each of its corners' original
  // (area-weighted) vertex normals: the per-collapse bound alone lets normals drift over many
  // collapses. 180 switches the test off.
  double max_original_normal_deviation_deg = 90;
  // Boundary vertices where the boundary turns by more than this angle (degrees, in the plane of
  // the surface) are kept as shape corners. 180 (default) keeps none: scanned holes are jagged,
  // and keeping every jag would stop the reduction long before the target.
  double boundary_corner_deg = 180;
  // Boundary corners kept as base vertices (never removed): where the boundary turns by more than
  // this angle (degrees) between chords reaching boundary_feature_scale x the bounding-box diagonal
  // along it on either side (the loop's length / 8 for smaller loops), the sharpest vertex near
  // each. At that scale a plane's corners keep their 90 degrees while a scan's jagged holes do not
  // turn (core/decimate_corners.cpp). 0 = off. Before it, normal_map_plane's base cut three of its
  // four corners (level 0 silhouette IoU 0.94).
  double boundary_feature_deg = 75;
  double boundary_feature_scale = 0.01;
  // Sharp features (core/features.h): edges whose faces' normals differ by more than this angle
  // (degrees) are creases; their corners are kept as base vertices, their other vertices removed
  // only along their curve, and DecimateResult::feature_paths gives the layout each base edge's
  // crease chain. 0 (the stage's default) = off; the pipeline's default is kDefaultFeatureAngleDeg.
  // Inputs with creases are decimated in one piece (split_min_faces is not used).
  double feature_angle_deg = 0;
  // Beyond the paper: after the collapses, flip base edges where that raises the worse Q of the two
  // faces (every level inherits the base faces' shapes) and the old and new pair both bend by less
  // than this (degrees; 20 measured best), so ridges are never flipped away. 0: no flips.
  double flip_max_dihedral_deg = 20;
  // Also flip (same rules) inside the working mesh before the first and after every freezing
  // level, so later collapses start from better-shaped triangles. Off here (PIPELINE.md §1 as
  // written); the pipeline turns it on with move_within_trees (PipelineOptions::improve_base).
  bool flip_between_levels = false;
  // Beyond the paper: after the flips, move a base vertex to another original vertex of its own
  // decimation tree when that raises the shape of its base faces (the trees are re-rooted, so they
  // stay the base vertices' regions). Off here, on in the pipeline (PipelineOptions::improve_base).
  bool move_within_trees = false;
  // A move may let the largest distance from the base vertex's own region (its tree's original
  // vertices) to its fan of base faces grow by at most this fraction.
  double move_max_error_growth = 0.1;
  // A move's score is the fan's mean Q + min Q minus this times the RMS distance of the vertex to
  // its region's original face planes (its tree's quadric) over the square root of the region's
  // area: moves then also seek the region's best-fitting vertex. 0 = shape alone.
  double move_quadric_weight = 0;
  // When a component can go no further above its target, loosen the quality floor and normal
  // bounds in stages (DecimateResult::quality_floor_used) until it is reached. Off: the dragon then
  // reaches 2,000 faces, but level-4 Hausdorff 5.8 % against 0.40 % where the strict bounds stop.
  bool relax_bounds_when_stuck = false;
  // Inputs with at least this many faces are decimated on two threads: two halves split at the
  // median of the longest bounding-box axis, seams kept, then glued and finished in one piece (same
  // rules, topology and forest; not the same base). Below 300k one thread is fast enough. 0: never.
  std::size_t split_min_faces = 300000;
  int threads = 0;  // threads for the split (0 = all cores; 1 never splits)
};

struct DecimateResult {
  TriangleMesh base_mesh;                  // positions copied bit-identically from the original
  std::vector<VertexId> base_to_original;  // base vertex id -> original vertex id
  std::vector<VertexId> original_to_base;  // original vertex id -> base vertex id, kInvalidId if removed
  // Original vertex id -> original vertex it was collapsed into (kInvalidId for surviving
  // vertices): the decimation forest.
  std::vector<VertexId> collapsed_into;
  // Original vertex id -> base vertex id at the root of its tree (kInvalidId only for vertices
  // used by no face, which are dropped).
  std::vector<VertexId> forest_root_base;
  int freezing_levels = 0;  // levels that performed at least one collapse (max over components)
  std::vector<std::size_t> collapses_per_level;  // summed over components, level 1 first
  std::size_t boundary_corners = 0;              // vertices kept as boundary corners (boundary_feature_deg)
  std::string stop_reason;  // "target_reached" | "no_legal_collapse" (some component could go no further)
  struct Refusals {
    std::size_t link = 0;              // link condition failed (would change topology)
    std::size_t quality = 0;           // a new face would have Q below min_quality
    std::size_t normal = 0;            // a face would flip, turn too far, or oppose the original normal
    std::size_t boundary = 0;          // boundary rules (incl. interior edge between two boundary vertices)
    std::size_t valence = 0;           // a vertex would drop below valence 3 (2 on the boundary)
    std::size_t topology_minimum = 0;  // the component would drop below the minimum for its genus
    std::size_t feature = 0;           // a crease vertex would leave its curve
  } refusals;
  // What feature_angle_deg found and kept (all 0 when off or when the input has no crease).
  struct Features {
    double angle_deg = 0;            // the threshold used (0: off)
    std::size_t crease_edges = 0;    // original edges over the angle
    std::size_t boundary_edges = 0;  // original boundary edges (feature edges too)
    std::size_t curves = 0;          // crease curves between corners
    std::size_t corners = 0;         // crease corners, all kept as base vertices
    std::size_t base_vertices = 0;   // base vertices on creases (corners included)
    std::size_t base_edges = 0;      // base edges standing for a crease chain
    std::size_t paths = 0;           // of which the chain was found (feature_paths; = base_edges)
  } features;
  // Per base crease edge: its chain of original crease edges as original vertex ids, lower end
  // first (LayoutInput::fixed_paths).
  std::vector<std::vector<VertexId>> feature_paths;
  // The base crease edges as (lower original id << 32 | higher).
  std::vector<std::uint64_t> base_feature_edges;
  std::size_t collapses = 0;
  // Base faces with Q below min_quality: left where the original was already worse (see
  // min_quality); 0 on well-shaped inputs.
  std::size_t low_quality_faces = 0;
  std::size_t quality_flips = 0;  // base edges flipped to improve triangle quality
  std::size_t level_flips = 0;    // working-mesh edges flipped between freezing levels
  std::size_t tree_moves = 0;     // base vertices moved within their own tree (re-rooted)
  // Staged bounds (DecimateOptions::relax_bounds_when_stuck): the quality floor is lowered step by
  // step (0.15 ... 0), then the normal bounds are widened (per collapse up to 120 degrees, against
  // the original normals up to 180, never letting a new face oppose the sum of its corners'
  // original normals), the normal bounds only around faces below min_quality. These say how far
  // that went (the options' values when it was not needed) and how many collapses it relaxed.
  double quality_floor_used = 0;
  double normal_bound_used_deg = 0;           // largest per-collapse normal bound used (degrees)
  double original_normal_bound_used_deg = 0;  // largest original-normal bound used (degrees)
  std::size_t relaxed_collapses = 0;
  std::size_t components = 0;  // connected components decimated (each kept)
  // Split decimation (DecimateOptions::split_min_faces): 2 when the input was decimated in two
  // halves, else 1; the halves' seam vertices; the faces of the glued halves that the final
  // one-piece pass started from. freezing_levels and collapses_per_level then count the halves'
  // levels (per level summed, the deeper half's count) followed by the final pass's.
  std::size_t halves = 1;
  std::size_t seam_vertices = 0;
  std::size_t seam_pass_faces = 0;
  std::size_t target_faces = 0;  // the target actually used (after choosing the default)
  double seconds = 0;
};

// Preconditions: `original` is cleaned (clean_mesh): edge- and vertex-manifold, consistently
// oriented per component, no repeated-index faces. It may have boundaries and several components.
// Base faces keep the original orientation.
// Errors (stable codes): invalid_option: decimate_bad_option; invalid_input:
// decimate_empty_input, decimate_too_many_faces, decimate_index_out_of_range,
// decimate_degenerate_face, decimate_non_finite_position, decimate_non_manifold_edge,
// decimate_inconsistent_orientation, decimate_non_manifold_vertex.
// Vertices used by no face are dropped (original_to_base and forest_root_base kInvalidId).
Result<DecimateResult> decimate(const TriangleMesh& original, const DecimateOptions& options = {});

}  // namespace pdemesh
