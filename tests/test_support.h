// Helpers shared by the test executables: where the real meshes are, and skipping when absent.
#pragma once

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/mesh.h"

namespace pdemesh::test {

// Folder of ../shared/data (env PDEMESH_SHARED_DATA overrides); empty when it does not exist.
std::string shared_data_dir();
// Full path of a file under ../shared/data, or empty when the file is absent.
std::string shared_data(const std::string& relative_path);
// The project's own sample model (always present): tests/data/torus.glb.
std::string sample_model();
// Source and build folders, for tests that run the CLI or the server binaries.
std::string source_dir();
std::string binary_dir();

// Icosahedron subdivided `levels` times (1-to-4), vertices projected onto the unit sphere; closed,
// genus 0, counter-clockwise seen from outside. 12 vertices and 20 faces at level 0.
TriangleMesh icosphere(int levels);

// Dijkstra along the mesh's edges from `source`: the edge-graph distance to every vertex
// (infinite where unreachable), an upper bound of the geodesic distance.
std::vector<double> edge_graph_distances(const TriangleMesh& m, VertexId source);

}  // namespace pdemesh::test

// Skips the current test with a clear message when a shared mesh is missing.
#define PDEMESH_SHARED_OR_SKIP(var, relative_path)                                        \
  const std::string var = ::pdemesh::test::shared_data(relative_path);                    \
  if (var.empty()) {                                                                      \
    GTEST_SKIP() << "../shared/data/" << (relative_path)                                  \
                 << " is absent (set PDEMESH_SHARED_DATA): skipping this real-mesh test"; \
  }
