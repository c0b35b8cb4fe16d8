// Base mesh by decimation: PIPELINE.md §1, after He et al., "Constructing Subdivision Connectivity
// Mesh via PDE Parameterization", §2.1 (weight eq. 5 with the indices fixed, quality eq. 6, levels
// of freezing, topology-preserving refusal rules).
//
// The public entry point: option checks, the choice between one piece and the split in halves,
// then the improvements of the base (see core/decimate_internal.h for where each part lives).
#include "core/decimate.h"

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <memory>

#include "core/decimate_internal.h"
#include "core/features.h"
#include "core/parallel.h"
#include "core/topology_internal.h"

namespace pdemesh {

using decimate_detail::BigVector;
using decimate_detail::decimate_in_halves;
using decimate_detail::Decimator;
using decimate_detail::improve_base;

Result<DecimateResult> decimate(const TriangleMesh& original, const DecimateOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!(options.min_quality >= 0 && options.min_quality <= 1)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "min_quality must lie in [0, 1]");
  }
  if (!(options.quadric_weight >= 0 && options.quadric_weight <= 1)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "quadric_weight must lie in [0, 1]");
  }
  if (!(options.quadric_level_share > 0 && options.quadric_level_share <= 1) ||
      !(options.move_quadric_weight >= 0)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "quadric_level_share must lie in (0, 1] and move_quadric_weight be >= 0");
  }
  if (!(options.max_normal_change_deg > 0 && options.max_normal_change_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "max_normal_change_deg must lie in (0, 180]");
  }
  if (!(options.max_original_normal_deviation_deg > 0 && options.max_original_normal_deviation_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "max_original_normal_deviation_deg must lie in (0, 180]");
  }
  if (!(options.boundary_corner_deg > 0 && options.boundary_corner_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "boundary_corner_deg must lie in (0, 180]");
  }
  if (!(options.boundary_feature_deg >= 0 && options.boundary_feature_deg <= 180) ||
      !(options.boundary_feature_scale > 0)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "boundary_feature_deg must lie in [0, 180] and boundary_feature_scale be positive");
  }
  if (!(options.feature_angle_deg >= 0 && options.feature_angle_deg <= 180)) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option",
                      "feature_angle_deg must lie in [0, 180]");
  }
  if (options.threads < 0) {
    return make_error(ErrorKind::invalid_option, "decimate_bad_option", "threads must be >= 0");
  }
  DecimateResult result;
  // The original vertex normals: the one Decimator's, or the split's own copy.
  std::unique_ptr<Decimator> dec;
  BigVector<Vec3> split_normals;
  const BigVector<Vec3>* normals = &split_normals;
  const int threads = resolve_thread_count(options.threads);
  // Boundary corners, found once on the original and kept by every Decimator.
  std::vector<std::uint8_t> corners;
  if (options.boundary_feature_deg > 0) {
    MeshTopology box;
    topology_detail::compute_bbox(original.positions, box);
    corners = decimate_detail::boundary_feature_corners(original, options.boundary_feature_deg,
                                                        options.boundary_feature_scale * box.bbox_diagonal);
  }
  // Sharp features, found once on the original: their corners are kept like the boundary's.
  const FeatureGraph features = detect_features(original, options.feature_angle_deg);
  std::vector<std::uint8_t> crease_vertex;
  if (!features.empty()) {
    if (corners.empty()) corners.assign(original.positions.size(), 0);
    crease_vertex = features.on_crease;
    for (VertexId x = 0; x < original.positions.size(); ++x) {
      if (features.corner[x]) corners[x] = 1;
    }
  }
  // The halves do not carry the creases' half-edge flags across their seams: one piece then.
  const bool split = features.empty() && options.split_min_faces > 0 && threads >= 2 &&
                     original.faces.size() >= options.split_min_faces &&
                     decimate_in_halves(original, options, threads, corners, result, split_normals);
  if (!split) {
    result = DecimateResult{};
    dec = std::make_unique<Decimator>(original, options);
    if (Status s = dec->build(); !s.ok()) return s.error();
    if (!corners.empty()) dec->keep(corners);
    dec->use_features(features);
    std::size_t target = options.target_faces;
    if (target == 0) {
      target = std::max<std::size_t>(original.faces.size() / 300,
                                     100 + 50 * static_cast<std::size_t>(std::max(0, dec->total_genus())));
    }
    target = std::min(target, original.faces.size());
    result.target_faces = target;
    result.quality_floor_used = options.min_quality;
    result.normal_bound_used_deg = options.max_normal_change_deg;
    result.original_normal_bound_used_deg = options.max_original_normal_deviation_deg;
    dec->run(target, result);
    dec->assemble(result);
    normals = &dec->original_normals();
  }
  improve_base(original, options, *normals, crease_vertex, result);
  // Boundary corners only (crease corners are counted in result.features).
  result.boundary_corners = 0;
  for (std::size_t x = 0; x < corners.size(); ++x)
    result.boundary_corners += corners[x] && (features.empty() || !features.corner[x] || !crease_vertex[x]);
  result.features.angle_deg = options.feature_angle_deg;
  if (!features.empty()) {
    DecimateResult::Features& f = result.features;
    f.crease_edges = features.crease_edges;
    f.boundary_edges = features.boundary_edges;
    f.curves = features.curves;
    f.corners = features.corners;
    std::vector<std::uint8_t> is_base(original.positions.size(), 0);
    for (VertexId x : result.base_to_original) {
      is_base[x] = 1;
      f.base_vertices += crease_vertex[x];
    }
    f.base_edges = result.base_feature_edges.size();
    result.feature_paths = feature_chains(original, features, is_base, result.base_feature_edges);
    f.paths = result.feature_paths.size();
  }
  result.low_quality_faces = 0;
  for (const Triangle& t : result.base_mesh.faces) {
    const auto& P = result.base_mesh.positions;
    if (triangle_quality(P[t[0]], P[t[1]], P[t[2]]) < options.min_quality) ++result.low_quality_faces;
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace pdemesh
