// A patch as a stand-alone disk mesh: the hand-over between the layout stage (which cuts the
// original surface into one patch per base face) and the parameterization stage (which maps each
// patch onto the parameter triangle). Plain data so the two stages stay siblings.
#pragma once

#include <array>
#include <vector>

#include "core/mesh.h"

namespace pdemesh {

struct PatchDisk {
  // Local mesh of the patch: a topological disk, oriented like the original surface.
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
  // The boundary split into the three sides of the base face (a, b, c): side 0 runs from corner 0
  // (= a) to corner 1 (= b), side 1 from b to c, side 2 from c to a. Local vertex ids, both corners
  // included, so sides[s].back() == sides[(s + 1) % 3].front(). Walking the sides in order goes
  // around the boundary counter-clockwise (interior on the left, seen from outside).
  std::array<std::vector<VertexId>, 3> sides;
  // For each vertex of sides[s], its fraction in [0, 1] along that side (0 at corner s, 1 at corner
  // s + 1), from the arc length of the shared path, so the two patches along a path agree. Empty:
  // the parameterization computes it from the arc length of the side itself.
  std::array<std::vector<double>, 3> side_fractions;
  // Local vertex id -> vertex id in the mesh the patch was cut from (for attributes and checks).
  std::vector<VertexId> source_vertex;
  // Local face id -> face id in the mesh the patch was cut from (the layout's cut mesh), so a
  // point of the patch names a point of the original surface (the baker, core/surface_map.h).
  // Empty when not known.
  std::vector<FaceId> source_face;
};

}  // namespace pdemesh
