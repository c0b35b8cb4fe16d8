// The patch layout on the welded dragon (871k faces, genus 55) with a 2,000-face base that left
// the edge-path layout stuck before paths could be taken out again (layout.cpp, rip_up_around):
// around the scan's tiny handles 30 base edges had no candidate path that the topology comparison
// accepted, and the layout ended with layout_invalid. The base is stored (tests/data) so the case
// does not depend on how the decimation evolves; no decimation forest is given (the layout failed
// without it too), so only the base faces matter.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/clean.h"
#include "core/layout.h"
#include "core/mesh_io.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

std::vector<Triangle> read_base_faces(const std::string& path) {
  std::vector<Triangle> faces;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream row(line);
    Triangle t{};
    if (row >> t[0] >> t[1] >> t[2]) faces.push_back(t);
  }
  return faces;
}

TEST(LayoutDragon, EdgesNoPathFitsAreTracedAfterTakingNeighbouringPathsOut) {
  PDEMESH_SHARED_OR_SKIP(path, "converted/dragon_vrip.glb");
  Result<ReadResult> read = read_mesh_file(path);
  ASSERT_TRUE(read) << read.error().message;
  Result<CleanResult> clean = clean_mesh(read->mesh);
  ASSERT_TRUE(clean) << clean.error().message;
  const TriangleMesh& mesh = clean->mesh;

  LayoutInput in;
  in.original = &mesh;
  in.base_faces = read_base_faces(test::source_dir() + "/tests/data/dragon_split_relaxed_base_2000.txt");
  ASSERT_EQ(in.base_faces.size(), 2000u);
  for (const Triangle& f : in.base_faces)
    for (VertexId v : f)
      ASSERT_LT(v, mesh.vertex_count()) << "the stored base no longer matches the cleaned dragon";
  LayoutOptions options;
  options.use_geodesics = false;  // the pipeline's layout above 250k faces
  Result<PatchLayout> layout = build_layout(in, options);
  ASSERT_TRUE(layout) << layout.error().code << ": " << layout.error().message;
  const LayoutStats& s = layout->stats;

  EXPECT_GT(s.ripped_paths, 0u) << "this base no longer needs paths taken out: the test lost its point";
  EXPECT_EQ(s.non_disk_patches, 0u);
  EXPECT_LE(s.area_relative_error, 1e-9);
  EXPECT_EQ(s.paths, 3000u);
  EXPECT_EQ(s.geodesic_paths + s.fallback_paths + s.boundary_paths, s.paths);
  ASSERT_EQ(layout->patches.size(), in.base_faces.size());

  // Every cut face belongs to exactly one patch, and each patch's corners are its base face's
  // vertices (original vertices keep their ids in the cut mesh).
  ASSERT_EQ(layout->face_patch.size(), layout->cut_mesh.face_count());
  std::vector<std::size_t> faces_per_patch(in.base_faces.size(), 0);
  for (FaceId p : layout->face_patch) {
    ASSERT_LT(p, in.base_faces.size());
    ++faces_per_patch[p];
  }
  for (std::size_t k = 0; k < layout->patches.size(); ++k) {
    const PatchDisk& patch = layout->patches[k];
    EXPECT_EQ(patch.faces.size(), faces_per_patch[k]) << "patch " << k;
    for (int c = 0; c < 3; ++c) {
      ASSERT_FALSE(patch.sides[c].empty());
      EXPECT_EQ(patch.source_vertex[patch.sides[c].front()], in.base_faces[k][c])
          << "patch " << k << " corner " << c;
    }
  }
}

}  // namespace
}  // namespace pdemesh
