#include "core/pipeline_report.h"

#include <nlohmann/json.hpp>

namespace pdemesh {
namespace {

using json = nlohmann::json;

json stages_json(const std::vector<StageTiming>& stages) {
  json out = json::array();
  for (const StageTiming& s : stages) out.push_back({{"name", s.name}, {"seconds", s.seconds}});
  return out;
}

json decimation_json(const DecimationReport& d) {
  json retries = json::array();
  for (const BaseRetry& r : d.retries) {
    retries.push_back({{"base_faces", r.base_faces},
                       {"backward_max_percent", r.backward_max_percent},
                       {"forward_max_percent", r.forward_max_percent}});
  }
  return {{"base_vertices", d.base_vertices},
          {"base_faces", d.base_faces},
          {"target_faces", d.target_faces},
          {"components", d.components},
          {"collapses", d.collapses},
          {"freezing_levels", d.freezing_levels},
          {"collapses_per_level", d.collapses_per_level},
          {"stop_reason", d.stop_reason},
          {"level_flips", d.level_flips},
          {"base_flips", d.base_flips},
          {"tree_moves", d.tree_moves},
          {"halves", d.halves},
          {"seam_vertices", d.seam_vertices},
          {"boundary_corners", d.boundary_corners},
          {"seam_pass_faces", d.seam_pass_faces},
          {"quadric_weight", d.quadric_weight},
          {"quadric_level_share", d.quadric_level_share},
          {"retries", retries},
          {"refusals",
           {{"link", d.refusals.link},
            {"quality", d.refusals.quality},
            {"normal", d.refusals.normal},
            {"boundary", d.refusals.boundary},
            {"valence", d.refusals.valence},
            {"topology_minimum", d.refusals.topology_minimum},
            {"feature", d.refusals.feature}}},
          {"features",
           {{"angle_deg", d.features.angle_deg},
            {"crease_edges", d.features.crease_edges},
            {"boundary_edges", d.features.boundary_edges},
            {"curves", d.features.curves},
            {"corners", d.features.corners},
            {"base_vertices", d.features.base_vertices},
            {"base_edges", d.features.base_edges},
            {"paths", d.features.paths}}},
          {"target_missed", d.target_missed.empty() ? json(nullptr) : json(d.target_missed)},
          {"seconds", d.seconds}};
}

json handles_json(const std::optional<HandlesReport>& h) {
  if (!h) return nullptr;
  auto genus = [](const std::optional<int>& g) { return g ? json(*g) : json(nullptr); };
  return {{"size_percent", h->size_percent},
          {"genus_before", genus(h->genus_before)},
          {"genus_after", genus(h->genus_after)},
          {"removed", h->removed},
          {"cuts", h->cuts},
          {"band_cuts", h->band_cuts},
          {"enclosed_cuts", h->enclosed_cuts},
          {"refused_separating", h->refused_separating},
          {"refused_boundary", h->refused_boundary},
          {"seeds", h->seeds},
          {"passes", h->passes},
          {"faces_removed", h->faces_removed},
          {"faces_added", h->faces_added},
          {"vertices_added", h->vertices_added},
          {"seconds", h->seconds}};
}

json layout_json(const LayoutReport& l) {
  const LayoutStats& s = l.stats;
  return {{"patches", s.patches},
          {"paths", s.paths},
          {"geodesic_paths", s.geodesic_paths},
          {"fallback_paths", s.fallback_paths},
          {"straightened_paths", s.straightened_paths},
          {"recut_paths", s.recut_paths},
          {"recut_wide_corners", s.recut_wide_corners},
          {"recut_bulging_sides", s.recut_bulging_sides},
          {"boundary_paths", s.boundary_paths},
          {"feature_paths", s.fixed_paths},
          {"feature_paths_refused", s.fixed_refused},
          {"points_inserted", s.points_inserted},
          {"non_disk_patches", s.non_disk_patches},
          {"inverted_parameter_triangles", l.inverted_parameter_triangles},
          {"degenerate_parameter_triangles", l.degenerate_parameter_triangles},
          {"parameterization_edges_split", l.parameterization_edges_split},
          {"parameterization_faces_split", l.parameterization_faces_split},
          {"area_relative_error", s.area_relative_error},
          {"geodesics_skipped_for_size", l.geodesics_skipped_for_size},
          {"geodesic_refused_cut", s.geodesic_refused_cut},
          {"geodesic_refused_sector", s.geodesic_refused_sector},
          {"geodesic_refused_topology", s.geodesic_refused_topology},
          {"seconds", s.seconds}};
}

json bake_json(const BakeReport& b) {
  json maps = json::array(), textures = json::array();
  for (const BakedMapReport& m : b.maps) {
    maps.push_back({{"name", m.name},
                    {"texels_written", m.texels_written},
                    {"texels_empty", m.texels_empty},
                    {"seconds", m.seconds}});
  }
  for (const TextureFileReport& t : b.textures) {
    textures.push_back({{"file", t.file},
                        {"role", t.role},
                        {"media_type", t.media_type},
                        {"width", t.width},
                        {"height", t.height},
                        {"bytes", t.bytes}});
  }
  return {{"baked", b.baked},
          {"reason", b.reason},
          {"input",
           {{"materials", b.input_materials},
            {"images", b.input_images},
            {"uv", b.input_uv},
            {"colors", b.input_colors},
            {"normals", b.input_normals},
            {"tangents", b.input_tangents}}},
          {"texture_size", b.texture_size},
          {"texture_size_automatic", b.texture_size_automatic},
          {"charts", b.charts},
          {"paired_faces", b.paired_faces},
          {"texel_utilisation", b.texel_utilisation},
          {"maps", maps},
          {"textures", textures},
          {"texture_bytes", b.texture_bytes},
          {"folded_maps", b.folded_maps},
          {"warnings", b.warnings},
          {"seconds", b.seconds}};
}

json tolerance_json(const std::optional<ToleranceReport>& t) {
  if (!t) return nullptr;
  return {{"percent", t->percent},
          {"met", t->met_at_level.has_value()},
          {"met_at_level", t->met_at_level ? json(*t->met_at_level) : json(nullptr)},
          {"finest_level", t->finest_level},
          {"finest_hausdorff_percent", t->finest_hausdorff_percent}};
}

json pde_json(const std::optional<PdeReport>& pde) {
  if (!pde) return nullptr;
  const PdeReport& p = *pde;
  return {{"modes", p.modes},
          {"modes_used_min", p.modes_used_min},
          {"a", p.a},
          {"u1", p.u1},
          {"u2", p.u2},
          {"samples", p.samples},
          {"max_fit_residual_relative", p.max_fit_residual_relative},
          {"rms_fit_residual_relative", p.rms_fit_residual_relative},
          {"max_curve_residual_relative", p.max_curve_residual_relative},
          {"guard_level", p.guard_level},
          {"guard_blended_patches", p.guard_blended_patches},
          {"guard_refused_faces", p.guard_refused_faces},
          {"guard_blended_node_fraction", p.guard_blended_node_fraction},
          {"guard_unresolved_faces", p.guard_unresolved_faces},
          {"seconds", p.seconds}};
}

json level_json(const LevelReport& l) {
  json j = {{"level", l.level},
            {"vertices", l.vertices},
            {"faces", l.faces},
            {"bytes", l.bytes},
            {"min_quality", l.min_quality},
            {"mean_quality", l.mean_quality},
            {"components", l.components},
            {"boundary_loops", l.boundary_loops},
            {"genus", l.genus ? json(*l.genus) : json(nullptr)},
            {"non_manifold_edges", l.non_manifold_edges},
            {"non_manifold_vertices", l.non_manifold_vertices}};
  if (l.distance) {
    const LevelDistanceReport& d = *l.distance;
    j["hausdorff_percent"] = d.hausdorff_percent;
    j["rms_percent"] = d.rms_percent;
    j["forward_max_percent"] = d.forward_max_percent;
    j["backward_max_percent"] = d.backward_max_percent;
    j["samples_per_side"] = d.samples_per_side;
    j["degenerate_faces"] = d.degenerate_faces;
    if (d.normal_deviation_mean_deg) j["normal_deviation_mean_deg"] = *d.normal_deviation_mean_deg;
    if (d.normal_deviation_max_deg) j["normal_deviation_max_deg"] = *d.normal_deviation_max_deg;
    if (d.normal_deviation_faces) j["normal_deviation_faces"] = *d.normal_deviation_faces;
  }
  return j;
}

}  // namespace

namespace {

json normal_fit_json(const std::vector<NormalFitLevelReport>& levels) {
  if (levels.empty()) return nullptr;
  json list = json::array();
  for (const NormalFitLevelReport& l : levels) {
    list.push_back({{"level", l.level},
                    {"new_vertices", l.new_vertices},
                    {"on_line", l.on_line},
                    {"missed", l.missed},
                    {"folded", l.folded}});
  }
  return list;
}

json stream_json(const std::optional<StreamReport>& s) {
  if (!s) return nullptr;
  return {{"file", s->file},
          {"bytes", s->bytes},
          {"position_bits", s->position_bits},
          {"tangent_shift", s->tangent_shift},
          {"step_percent", s->step_percent},
          {"level_end", s->level_end},
          {"seconds", s->seconds}};
}

}  // namespace

std::string PipelineReport::to_json() const {
  json level_list = json::array();
  for (const LevelReport& l : levels) level_list.push_back(level_json(l));
  const json input = json::parse(input_json, nullptr, false);
  json report = {{"input", input.is_discarded() ? json(nullptr) : input},
                 {"options",
                  {{"levels", options.levels},
                   {"base_faces", options.base_faces},
                   {"fit", options.fit},
                   {"format", options.format},
                   {"compression", options.compression},
                   {"textures", options.textures},
                   {"texture_size", options.texture_size},
                   {"tolerance", options.tolerance},
                   {"threads", options.threads},
                   {"improve_base", options.improve_base}}},
                 {"stages", stages_json(stages)},
                 {"handles", handles_json(handles)},
                 {"decimation", decimation_json(decimation)},
                 {"layout", layout_json(layout)},
                 {"pde", pde_json(pde)},
                 {"bake", bake_json(bake)},
                 {"tolerance", tolerance_json(tolerance)},
                 {"resample",
                  {{"relax_iterations", resample.relax_iterations},
                   {"relax_moves", resample.relax_moves},
                   {"relax_refused", resample.relax_refused},
                   {"evaluations", resample.evaluations}}},
                 {"levels", level_list},
                 {"normal_fit", normal_fit_json(normal_fit)},
                 {"stream", stream_json(stream)},
                 {"seconds", seconds}};
  return report.dump(2) + "\n";
}

}  // namespace pdemesh
