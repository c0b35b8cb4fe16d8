// The refinement rule shared by the progressive stream (core/stream.h) and the normal-mesh fit
// (core/normal_fit.h): where a vertex new at level k+1 is predicted from level k, and the local
// frame its detail is expressed in. Levels nest (core/resample.h): faces 4t..4t+3 of level k+1 are
// the children of face t, so each new vertex is the midpoint of one coarse edge, found from the
// children alone (corner child 4t = (c0, m01, m20), 4t+1 = (m01, c1, m12)).
//
// Prediction, interpolating (old vertices never move, so a level is a prefix of the next):
//   both faces of the edge and all four wing faces present: the butterfly
//     1/2 (a + b) + 1/8 (c + d) - 1/16 (e + f + g + h)      (Dyn, Levin, Gregory 1990)
//   a wing missing (next to a boundary):                   3/8 (a + b) + 1/8 (c + d)
//   a boundary edge:                                       1/2 (a + b)
// Zorin's rules at extraordinary vertices are not used: the prediction only has to be good on
// average (it is coded against), and one rule everywhere keeps the JavaScript decoder short.
// Frame: normal = the normalised sum of the (area-weighted) normals of the edge's coarse faces;
// tangent = (b - a) without its normal part, normalised; bitangent = normal x tangent.
//
// The arithmetic is written out in a fixed order so web/viewer/stream_decoder.js reproduces the
// decoded positions bit for bit (IEEE doubles, no FMA contraction on the targets we build for).
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

// Coarse vertices of a new vertex's stencil: a, b its edge (a -> b in the edge's first face),
// c the opposite corner there, d the one in the other face, e..h the wings (e, f across the first
// face's other sides, g, h across the second's); kInvalidId where absent.
struct RefineStencil {
  std::array<VertexId, 8> v{kInvalidId, kInvalidId, kInvalidId, kInvalidId,
                            kInvalidId, kInvalidId, kInvalidId, kInvalidId};
};

struct PredictedFrame {
  Vec3 prediction, normal, tangent, bitangent;
};

// The stencil of every vertex new at level k+1 (index coarse_vertices + i), from the two levels'
// faces. Errors: invalid_input "stream_levels_not_nested" when fine is not the 1-to-4 split of
// coarse in the nested order (or an edge is in more than two faces).
Result<std::vector<RefineStencil>> refine_stencils(const std::vector<Triangle>& coarse_faces,
                                                   std::size_t coarse_vertices,
                                                   const std::vector<Triangle>& fine_faces,
                                                   std::size_t fine_vertices);

// The prediction and frame of one new vertex from the coarse positions its stencil names.
PredictedFrame predict_refined(const RefineStencil& s, const std::vector<Vec3>& positions);

}  // namespace pdemesh
