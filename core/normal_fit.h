// The normal-mesh fit (fit = normal; Guskov et al., "Normal Meshes", 2000): every vertex new at
// level k+1 is moved from where the surface fit put it to where the line along the normal of its
// butterfly prediction from level k (core/stream_refine.h) meets the original surface, so its
// detail in the progressive stream is one scalar. Levels are refined coarse to fine, each from the
// already fitted coarser one; old vertices never move, so the levels stay nested and watertight
// with the same connectivity.
//
// Which hit: among those within the coarse edge's length of the prediction whose triangle faces
// the same way as the prediction's normal (the back of a thin part is never taken), the one nearest
// the surface fit's point along the line.
// Fallbacks, counted per level: no such hit (`missed`): the surface fit's point stays; a child
// triangle of the new vertices that turns against its coarse face (`folded`): the three new
// vertices of that coarse face go back to their surface-fit points (repeated until none turns, at
// most a few sweeps). Both fallbacks are on the original surface too.
#pragma once

#include <atomic>
#include <cstddef>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

struct NormalFitOptions {
  int threads = 0;  // 0 = all cores
  // Hits farther from the prediction than this times the coarse edge's length are ignored.
  double reach = 1.0;
  // A hit farther than this times the coarse edge's length from the surface fit's point is not
  // taken (the surface-fit point stays, counted as `missed`): unbounded, the normal mesh drifts
  // along the surface level after level and leaves parts of it thinly sampled (bunny_hr level 5:
  // Hausdorff 0.19 -> 0.88 %, min Q 0.22 -> 0.001); see docs/decisions/stream.md.
  double max_slide = 0;  // 0 = no limit
  const std::atomic<bool>* cancel = nullptr;
};

struct NormalFitLevel {
  int level = 0;  // the level whose new vertices these are (1..L)
  std::size_t new_vertices = 0;
  std::size_t on_line = 0;  // placed on the normal line
  std::size_t missed = 0;   // no usable hit: surface-fit point
  std::size_t folded = 0;   // put back to the surface-fit point because a child triangle turned
};

struct NormalFitResult {
  std::vector<NormalFitLevel> levels;
  double seconds = 0;
};

// levels: the surface fit's nested levels 0..L (core/resample.h), changed in place; original: the
// surface they lie on. Errors: the stencils' (invalid_input "stream_levels_not_nested"); canceled.
Result<NormalFitResult> normal_fit_levels(std::vector<TriangleMesh>& levels, const TriangleMesh& original,
                                          const NormalFitOptions& options = {});

}  // namespace pdemesh
