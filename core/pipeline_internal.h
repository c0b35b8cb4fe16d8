// What run_pipeline (core/pipeline.cpp) shares with the files its steps were split into
// (core/pipeline_bake.cpp): the levels as built, the run's cancel check, and the bake step. Only
// those files include it; the stages themselves stay siblings that know nothing of each other.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/appearance.h"
#include "core/bake.h"
#include "core/clean.h"
#include "core/decimate.h"
#include "core/layout.h"
#include "core/normal_fit.h"
#include "core/parameterize.h"
#include "core/pipeline.h"
#include "core/pipeline_report.h"
#include "core/resample.h"

namespace pdemesh::pipeline_internal {

bool canceled(const PipelineContext& context);
Error canceled_error();

// What build_levels() made: the base mesh and its levels, with what the report needs.
struct BuiltLevels {
  DecimateResult decimated;
  PatchLayout layout;
  std::vector<PatchParameterization> params;  // per base face; the baker's way back to the original
  std::optional<PdeReport> pde;
  ResampleResult levels;
  std::size_t inverted = 0, degenerate_uv = 0, edges_split = 0, faces_split = 0;
  int relax_iterations = 0;
  std::vector<NormalFitLevel> normal_fit;  // fit = normal: per level 1..L
};

// What bake_levels() made: every level split at the atlas's chart seams with its UVs and tangents,
// the material its file gets (the shared one plus the level's own normal map), and the texture
// files all levels refer to.
struct BakedLevels {
  std::vector<TexturedLevel> levels;
  std::vector<Material> materials;       // per level
  std::vector<std::string> image_files;  // per image index the materials use: its file name
  std::vector<SharedFile> files;
};

// Why no bake runs ("" when one does): format_not_glb, textures_none, nothing_to_bake.
std::string bake_skip_reason(const Appearance* app, const PipelineOptions& options);
// The atlas, the levels split at its seams, the bake and its files (issue 16: one texture set for
// every level, because levels nest). nullopt: the base has more faces than an atlas of
// kMaxTextureSize can hold charts for.
Result<std::optional<BakedLevels>> bake_levels(const TriangleMesh& raw_mesh, const Appearance& app,
                                               const CleanResult& cleaned, const BuiltLevels& built,
                                               const PipelineOptions& options, int threads,
                                               PipelineContext& context, BakeReport& report);

}  // namespace pdemesh::pipeline_internal
