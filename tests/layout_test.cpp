// Patch layout (core/layout.h): tiny cases with exact answers, synthetic surfaces of every
// topology the pipeline meets (sphere, torus, plane with boundary), real meshes decimated by
// core/decimate.h, and a constructed base mesh that forces the fallback.
//
// The validity checks below are re-implemented here from the raw output (faces, paths, patches)
// rather than read from the layout's own counters, so a bug in the layout's checks cannot hide.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <queue>
#include <set>
#include <string>
#include <vector>

#include "core/clean.h"
#include "core/decimate.h"
#include "core/layout.h"
#include "core/mesh_io.h"
#include "test_support.h"

namespace pdemesh {
namespace {

// Splitting faces at points on their edges keeps the area exactly up to rounding: a few ulps per
// face, summed over <= 1e6 faces.
constexpr double kAreaTolerance = 1e-9;

std::uint64_t key(VertexId a, VertexId b) { return (std::uint64_t{a} << 32) | b; }

// Loop-style midpoint subdivision; old vertex ids are kept, new ones appended.
TriangleMesh subdivide(const TriangleMesh& m, bool to_unit_sphere) {
  TriangleMesh r;
  r.positions = m.positions;
  std::map<std::uint64_t, VertexId> mid;
  auto midpoint = [&](VertexId a, VertexId b) {
    const std::uint64_t k = key(std::min(a, b), std::max(a, b));
    auto it = mid.find(k);
    if (it != mid.end()) return it->second;
    Vec3 p = (m.positions[a] + m.positions[b]) * 0.5;
    if (to_unit_sphere) p = normalized(p);
    const auto id = static_cast<VertexId>(r.positions.size());
    r.positions.push_back(p);
    mid[k] = id;
    return id;
  };
  for (const Triangle& f : m.faces) {
    const VertexId ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
    r.faces.push_back({f[0], ab, ca});
    r.faces.push_back({ab, f[1], bc});
    r.faces.push_back({ca, bc, f[2]});
    r.faces.push_back({ab, bc, ca});
  }
  return r;
}

TriangleMesh octahedron() {
  TriangleMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

TriangleMesh icosahedron() {
  const double t = (1 + std::sqrt(5.0)) / 2;
  TriangleMesh m;
  m.positions = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (Vec3& p : m.positions) p = normalized(p);
  m.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  return m;
}

// (n_u x n_v) grid on a torus (periodic both ways) or on the unit square (open), triangulated with
// the diagonal (i, j)-(i+1, j+1). The base is the same pattern on every step-th grid line.
struct GridSurface {
  TriangleMesh mesh;
  std::vector<Triangle> base_faces;
};

GridSurface grid_surface(int n_u, int n_v, int step, bool torus) {
  GridSurface g;
  const int vu = torus ? n_u : n_u + 1, vv = torus ? n_v : n_v + 1;
  auto id = [&](int i, int j) {
    if (torus) {
      i = (i % n_u + n_u) % n_u;
      j = (j % n_v + n_v) % n_v;
    }
    return static_cast<VertexId>(i * vv + j);
  };
  for (int i = 0; i < vu; ++i)
    for (int j = 0; j < vv; ++j) {
      if (torus) {
        const double th = 2 * std::numbers::pi * i / n_u, ph = 2 * std::numbers::pi * j / n_v;
        g.mesh.positions.push_back({(2 + 0.7 * std::cos(ph)) * std::cos(th),
                                    (2 + 0.7 * std::cos(ph)) * std::sin(th), 0.7 * std::sin(ph)});
      } else {
        g.mesh.positions.push_back(
            {double(i) / n_u, double(j) / n_v, 0.05 * std::sin(3.0 * i / n_u + 2.0 * j / n_v)});
      }
    }
  auto quads = [&](int nu, int nv, int s, std::vector<Triangle>& out) {
    for (int i = 0; i < nu; i += s)
      for (int j = 0; j < nv; j += s) {
        out.push_back({id(i, j), id(i + s, j), id(i + s, j + s)});
        out.push_back({id(i, j), id(i + s, j + s), id(i, j + s)});
      }
  };
  quads(n_u, n_v, 1, g.mesh.faces);
  quads(n_u, n_v, step, g.base_faces);
  return g;
}

// A forest that sends every vertex straight to its nearest base vertex (what a decimation forest
// looks like from far away).
std::vector<VertexId> nearest_forest(const TriangleMesh& m, const std::vector<Triangle>& base_faces) {
  std::set<VertexId> base;
  for (const Triangle& f : base_faces) base.insert(f.begin(), f.end());
  std::vector<VertexId> into(m.vertex_count(), kInvalidId);
  for (VertexId v = 0; v < m.vertex_count(); ++v) {
    if (base.count(v)) continue;
    double best = 1e300;
    for (VertexId b : base) {
      const double d = distance(m.positions[v], m.positions[b]);
      if (d < best) {
        best = d;
        into[v] = b;
      }
    }
  }
  return into;
}

// Counter-clockwise successor map around vertex v in a face list: face (v, x, y) sends x -> y.
std::map<VertexId, VertexId> rotation(const std::vector<Triangle>& faces, VertexId v,
                                      const std::vector<std::vector<std::uint32_t>>& faces_of) {
  std::map<VertexId, VertexId> succ;
  for (std::uint32_t f : faces_of[v]) {
    const Triangle& t = faces[f];
    for (int k = 0; k < 3; ++k)
      if (t[k] == v) succ[t[(k + 1) % 3]] = t[(k + 2) % 3];
  }
  return succ;
}

std::vector<std::vector<std::uint32_t>> faces_around(const std::vector<Triangle>& faces, std::size_t n) {
  std::vector<std::vector<std::uint32_t>> r(n);
  for (std::uint32_t f = 0; f < faces.size(); ++f)
    for (VertexId v : faces[f]) r[v].push_back(f);
  return r;
}

double mesh_area(const TriangleMesh& m) {
  double a = 0;
  for (const Triangle& t : m.faces)
    a += triangle_area(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]);
  return a;
}

// Every rule of a valid layout, checked from the raw output.
void expect_valid_layout(const LayoutInput& in, const PatchLayout& L) {
  const TriangleMesh& cut = L.cut_mesh;
  const std::size_t nb = in.base_faces.size();
  ASSERT_EQ(L.patches.size(), nb);
  ASSERT_EQ(L.face_paths.size(), nb);
  ASSERT_EQ(L.face_patch.size(), cut.face_count());
  EXPECT_EQ(L.stats.non_disk_patches, 0u);
  EXPECT_EQ(L.stats.patches, nb);
  EXPECT_EQ(L.stats.paths, L.paths.size());
  EXPECT_EQ(L.stats.geodesic_paths + L.stats.fallback_paths + L.stats.boundary_paths, L.paths.size());
  EXPECT_EQ(L.stats.points_inserted, cut.vertex_count() - in.original->vertex_count());
  // The cut keeps the original vertices (ids and positions) and the area.
  for (VertexId v = 0; v < in.original->vertex_count(); ++v)
    ASSERT_EQ(cut.positions[v], in.original->positions[v]);
  const double area = mesh_area(*in.original);
  EXPECT_LE(std::abs(mesh_area(cut) - area) / area, kAreaTolerance);
  EXPECT_LE(L.stats.area_relative_error, kAreaTolerance);

  std::set<VertexId> base;
  for (const Triangle& f : in.base_faces) base.insert(f.begin(), f.end());
  std::set<std::pair<VertexId, VertexId>> base_edges;
  for (const Triangle& f : in.base_faces)
    for (int k = 0; k < 3; ++k)
      base_edges.insert({std::min(f[k], f[(k + 1) % 3]), std::max(f[k], f[(k + 1) % 3])});
  ASSERT_EQ(L.paths.size(), base_edges.size());

  // Paths: simple, along cut-mesh edges, meeting only at base vertices, one per base edge.
  std::set<std::pair<VertexId, VertexId>> cut_edges;
  for (const Triangle& t : cut.faces)
    for (int k = 0; k < 3; ++k)
      cut_edges.insert({std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3])});
  std::set<std::pair<VertexId, VertexId>> seen_paths;
  std::map<VertexId, int> interior_use;
  for (const LayoutPath& p : L.paths) {
    ASSERT_LT(p.base_a, p.base_b);
    EXPECT_TRUE(base_edges.count({p.base_a, p.base_b}));
    EXPECT_TRUE(seen_paths.insert({p.base_a, p.base_b}).second);
    ASSERT_GE(p.vertices.size(), 2u);
    ASSERT_EQ(p.arc_fraction.size(), p.vertices.size());
    EXPECT_EQ(p.vertices.front(), p.base_a);
    EXPECT_EQ(p.vertices.back(), p.base_b);
    EXPECT_EQ(p.arc_fraction.front(), 0.0);
    EXPECT_EQ(p.arc_fraction.back(), 1.0);
    for (std::size_t i = 1; i < p.vertices.size(); ++i) {
      EXPECT_GE(p.arc_fraction[i], p.arc_fraction[i - 1]);
      const VertexId u = p.vertices[i - 1], v = p.vertices[i];
      EXPECT_TRUE(cut_edges.count({std::min(u, v), std::max(u, v)})) << "path step is not an edge";
    }
    for (std::size_t i = 1; i + 1 < p.vertices.size(); ++i) {
      EXPECT_FALSE(base.count(p.vertices[i])) << "path passes through another base vertex";
      ++interior_use[p.vertices[i]];
    }
  }
  for (const auto& [v, n] : interior_use) EXPECT_EQ(n, 1) << "vertex " << v << " is on " << n << " paths";

  // Cyclic order: around each base vertex, the paths leave in the base rotation's order.
  const auto cut_faces_of = faces_around(cut.faces, cut.vertex_count());
  const auto base_faces_of = faces_around(in.base_faces, in.original->vertex_count());
  std::map<std::pair<VertexId, VertexId>, const LayoutPath*> path_of;
  for (const LayoutPath& p : L.paths) path_of[{p.base_a, p.base_b}] = &p;
  for (VertexId b : base) {
    const auto bsucc = rotation(in.base_faces, b, base_faces_of);
    const auto csucc = rotation(cut.faces, b, cut_faces_of);
    // First cut-mesh neighbour along each path -> base neighbour.
    std::set<VertexId> nbrs;
    std::set<VertexId> succ_values;
    for (const auto& [x, y] : bsucc) {
      nbrs.insert(x);
      nbrs.insert(y);
    }
    for (const auto& [x, y] : csucc) succ_values.insert(y);
    std::map<VertexId, VertexId> departs;
    for (VertexId y : nbrs) {
      const LayoutPath* p = path_of[{std::min(b, y), std::max(b, y)}];
      ASSERT_NE(p, nullptr);
      departs[p->base_a == b ? p->vertices[1] : p->vertices[p->vertices.size() - 2]] = y;
    }
    // Walk the cut-mesh rotation (from the start of the fan on a boundary) and record the base
    // neighbours in the order their paths leave.
    VertexId start = departs.begin()->first;
    for (const auto& [x, y] : csucc)
      if (!succ_values.count(x)) start = x;
    VertexId x = start;
    std::vector<VertexId> order;
    for (std::size_t guard = 0; guard <= csucc.size() + 1; ++guard) {
      if (departs.count(x)) order.push_back(departs[x]);
      auto it = csucc.find(x);
      if (it == csucc.end()) break;
      x = it->second;
      if (x == start) break;
    }
    ASSERT_EQ(order.size(), departs.size()) << "at base vertex " << b;
    for (std::size_t i = 0; i + 1 < order.size(); ++i) {
      auto it = bsucc.find(order[i]);
      ASSERT_NE(it, bsucc.end());
      EXPECT_EQ(it->second, order[i + 1]) << "paths leave base vertex " << b << " out of order";
    }
  }

  // Patches: partition the cut faces, are disks bounded by exactly their three sides, corners right.
  std::vector<std::size_t> faces_per_patch(nb, 0);
  for (FaceId f : L.face_patch) {
    ASSERT_LT(f, nb);
    ++faces_per_patch[f];
  }
  std::size_t total_faces = 0;
  double patch_area = 0;
  for (std::size_t k = 0; k < nb; ++k) {
    const PatchDisk& P = L.patches[k];
    EXPECT_EQ(P.faces.size(), faces_per_patch[k]);
    total_faces += P.faces.size();
    ASSERT_EQ(P.source_vertex.size(), P.positions.size());
    for (int s = 0; s < 3; ++s) {
      ASSERT_GE(P.sides[s].size(), 2u);
      EXPECT_EQ(P.source_vertex[P.sides[s].front()], in.base_faces[k][s])
          << "corner " << s << " of patch " << k;
      EXPECT_EQ(P.sides[s].back(), P.sides[(s + 1) % 3].front());
      ASSERT_EQ(P.side_fractions[s].size(), P.sides[s].size());
      EXPECT_EQ(P.side_fractions[s].front(), 0.0);
      EXPECT_EQ(P.side_fractions[s].back(), 1.0);
      // The side is the shared path, in base-face order.
      const LayoutPath& p = L.paths[L.face_paths[k][s]];
      EXPECT_EQ(std::min(p.base_a, p.base_b), std::min(in.base_faces[k][s], in.base_faces[k][(s + 1) % 3]));
      EXPECT_EQ(std::max(p.base_a, p.base_b), std::max(in.base_faces[k][s], in.base_faces[k][(s + 1) % 3]));
      ASSERT_EQ(p.vertices.size(), P.sides[s].size());
    }
    // Directed boundary half-edges (those without a twin inside the patch) must be exactly the
    // sides, walked in order: interior on the left, one loop.
    std::map<std::pair<VertexId, VertexId>, int> halfedges;
    for (const Triangle& t : P.faces) {
      patch_area += triangle_area(P.positions[t[0]], P.positions[t[1]], P.positions[t[2]]);
      for (int i = 0; i < 3; ++i) ++halfedges[{t[i], t[(i + 1) % 3]}];
    }
    std::set<std::pair<VertexId, VertexId>> boundary;
    std::size_t undirected = 0;
    for (const auto& [h, n] : halfedges) {
      EXPECT_EQ(n, 1) << "patch " << k << " is not manifold";
      if (!halfedges.count({h.second, h.first})) {
        boundary.insert(h);
        ++undirected;
      } else if (h.first < h.second) {
        ++undirected;
      }
    }
    std::set<std::pair<VertexId, VertexId>> sides;
    for (int s = 0; s < 3; ++s)
      for (std::size_t i = 0; i + 1 < P.sides[s].size(); ++i)
        sides.insert({P.sides[s][i], P.sides[s][i + 1]});
    EXPECT_EQ(boundary, sides) << "patch " << k << " is not bounded by exactly its three paths";
    const long long chi = static_cast<long long>(P.positions.size()) - static_cast<long long>(undirected) +
                          static_cast<long long>(P.faces.size());
    EXPECT_EQ(chi, 1) << "patch " << k << " is not a disk";
  }
  EXPECT_EQ(total_faces, cut.face_count());
  EXPECT_LE(std::abs(patch_area - area) / area, kAreaTolerance);
}

LayoutOptions edge_paths_only() {
  LayoutOptions o;
  o.use_geodesics = false;
  return o;
}

// Exact answer: on a once-subdivided octahedron the shortest path of every base edge is the two
// half-edges through its midpoint; the inner triangle of each octant has three edges joining
// blocked vertices, each split once by the refinement invariant (24 points, 32 + 48 faces).
TEST(LayoutTest, OctahedronPathsThroughMidpoints) {
  const TriangleMesh base = octahedron();
  const TriangleMesh fine = subdivide(base, true);
  LayoutInput in{&fine, base.faces, {}};
  LayoutOptions options = edge_paths_only();
  options.recut_fallbacks = false;  // the exact answer is about the edge paths themselves
  Result<PatchLayout> r = build_layout(in, options);
  ASSERT_TRUE(r.ok()) << r.error().message;
  expect_valid_layout(in, *r);
  EXPECT_EQ(r->stats.points_inserted, 24u);
  EXPECT_EQ(r->cut_mesh.face_count(), 80u);
  for (const LayoutPath& p : r->paths) {
    ASSERT_EQ(p.vertices.size(), 3u);
    EXPECT_GE(p.vertices[1], 6u);
    EXPECT_LT(p.vertices[1], 18u);
    EXPECT_NEAR(p.arc_fraction[1], 0.5, 1e-12);
    EXPECT_EQ(p.kind, LayoutPath::Kind::fallback);
  }
  for (const PatchDisk& P : r->patches) EXPECT_EQ(P.faces.size(), 10u);
  EXPECT_EQ(r->stats.fallback_paths, 12u);
}

TEST(LayoutTest, IcosphereWithIcosahedronBase) {
  const TriangleMesh base = icosahedron();
  TriangleMesh fine = subdivide(subdivide(subdivide(base, true), true), true);
  LayoutInput in{&fine, base.faces, nearest_forest(fine, base.faces)};
  for (bool geodesics : {false, true}) {
    LayoutOptions o;
    o.use_geodesics = geodesics;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    EXPECT_EQ(r->paths.size(), 30u);
    EXPECT_EQ(r->stats.boundary_paths, 0u);
  }
}

TEST(LayoutTest, TorusWithCoarseTorusBase) {
  const GridSurface g = grid_surface(24, 18, 6, true);  // base: 4 x 3 torus grid, 24 faces
  LayoutInput in{&g.mesh, g.base_faces, nearest_forest(g.mesh, g.base_faces)};
  for (bool geodesics : {false, true}) {
    LayoutOptions o;
    o.use_geodesics = geodesics;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    EXPECT_EQ(r->paths.size(), 36u);
    EXPECT_GT(r->stats.topology_checks, 0u);  // genus 1: the cut is not forced until the handle is cut
  }
}

TEST(LayoutTest, PlanarGridWithBoundary) {
  const GridSurface g = grid_surface(12, 12, 4, false);  // base: 3 x 3 quads, 18 faces
  LayoutInput in{&g.mesh, g.base_faces, nearest_forest(g.mesh, g.base_faces)};
  Result<PatchLayout> r = build_layout(in, edge_paths_only());
  ASSERT_TRUE(r.ok()) << r.error().message;
  expect_valid_layout(in, *r);
  EXPECT_EQ(r->stats.boundary_paths, 12u);
  for (const LayoutPath& p : r->paths) {
    if (p.kind != LayoutPath::Kind::boundary) continue;
    EXPECT_EQ(p.vertices.size(), 5u);  // 4 grid steps along the boundary
  }
}

// Analytic: on a flat grid the exact geodesic between two base vertices is the straight segment,
// so every accepted geodesic path has the Euclidean length of its base edge.
TEST(LayoutTest, FlatGridGeodesicsAreStraight) {
  GridSurface g = grid_surface(12, 12, 4, false);
  for (Vec3& p : g.mesh.positions) p.z = 0;
  LayoutInput in{&g.mesh, g.base_faces, nearest_forest(g.mesh, g.base_faces)};
  Result<PatchLayout> r = build_layout(in);
  ASSERT_TRUE(r.ok()) << r.error().message;
  expect_valid_layout(in, *r);
  EXPECT_EQ(r->stats.geodesic_paths, r->paths.size() - r->stats.boundary_paths);
  for (const LayoutPath& p : r->paths) {
    if (p.kind != LayoutPath::Kind::geodesic) continue;
    double length = 0;
    for (std::size_t i = 1; i < p.vertices.size(); ++i)
      length += distance(r->cut_mesh.positions[p.vertices[i - 1]], r->cut_mesh.positions[p.vertices[i]]);
    const double straight = distance(r->cut_mesh.positions[p.base_a], r->cut_mesh.positions[p.base_b]);
    // Crossings snapped onto a vertex within snap_fraction of an edge move the path by at most
    // that fraction of a grid edge (1/12) at each snapped crossing.
    EXPECT_NEAR(length, straight, 1e-6) << p.base_a << "-" << p.base_b;
  }
}

// The fallback: a flat square whose base mesh is combinatorially fine but geometrically twisted
// (the two interior base vertices swapped left for right, so two base faces are inverted in the
// plane). The straight geodesics A-P and B-Q cross and leave P and Q in the wrong cyclic order;
// the layout must still be valid, with the refused geodesics replaced by fallbacks.
TEST(LayoutTest, TwistedBaseForcesFallback) {
  GridSurface g = grid_surface(20, 20, 20, false);
  for (Vec3& p : g.mesh.positions) p.z = 0;
  auto id = [](int i, int j) { return static_cast<VertexId>(i * 21 + j); };
  const VertexId A = id(0, 0), B = id(20, 0), C = id(20, 20), D = id(0, 20);
  const VertexId P = id(14, 10), Q = id(6, 10);  // P belongs left, Q right: swapped
  const std::vector<Triangle> base = {{A, B, Q}, {B, C, Q}, {C, D, P}, {D, A, P}, {A, Q, P}, {Q, C, P}};
  LayoutInput in{&g.mesh, base, nearest_forest(g.mesh, base)};
  Result<PatchLayout> r = build_layout(in);
  ASSERT_TRUE(r.ok()) << r.error().message;
  expect_valid_layout(in, *r);
  EXPECT_EQ(r->paths.size(), 11u);
  EXPECT_EQ(r->stats.boundary_paths, 4u);
  EXPECT_GT(r->stats.fallback_paths, 0u);
  EXPECT_GT(
      r->stats.geodesic_refused_cut + r->stats.geodesic_refused_sector + r->stats.geodesic_refused_topology,
      0u);
  EXPECT_GT(r->stats.geodesic_paths, 0u);
}

// A tangled genus-1 base: the coarse torus grid with two of its rings of base vertices swapped
// around the big circle (ring order 0, 2, 1, 3), so base edges join rings half-way round the torus
// and the shortest paths go round the handles in ways the base does not. The layout must stay
// valid; the topology comparison is what refuses the wrong ways round.
TEST(LayoutTest, TangledTorusBase) {
  GridSurface g = grid_surface(24, 18, 6, true);
  const int ring[4] = {0, 2, 1, 3};
  auto id = [&](int i, int j) {
    return static_cast<VertexId>(((6 * ring[i % 4]) % 24) * 18 + (6 * (j % 3)) % 18);
  };
  std::vector<Triangle> base;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 3; ++j) {
      base.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      base.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  LayoutInput in{&g.mesh, base, nearest_forest(g.mesh, base)};
  for (bool geodesics : {false, true}) {
    LayoutOptions o;
    o.use_geodesics = geodesics;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    EXPECT_GT(r->stats.topology_rejections, 0u);
    EXPECT_GT(r->stats.fallback_paths, 0u);
  }
}

TEST(LayoutTest, RejectsBadInput) {
  const TriangleMesh base = octahedron();
  const TriangleMesh fine = subdivide(base, true);
  {
    LayoutInput in{nullptr, base.faces, {}};
    Result<PatchLayout> r = build_layout(in);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "layout_bad_input");
  }
  {
    std::vector<Triangle> faces = base.faces;
    faces[0] = {0, 2, 99};
    LayoutInput in{&fine, faces, {}};
    Result<PatchLayout> r = build_layout(in);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "layout_bad_input");
  }
  {
    std::vector<Triangle> faces = base.faces;
    std::swap(faces[0][0], faces[0][1]);  // one base face against the others
    LayoutInput in{&fine, faces, {}};
    Result<PatchLayout> r = build_layout(in);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "layout_non_manifold");
  }
  {
    // A base boundary edge whose chain does not exist: the planar grid with half the base.
    GridSurface g = grid_surface(8, 8, 4, false);
    g.base_faces.resize(4);  // 2 x 1 quads: their lower boundary edges are not mesh boundary
    LayoutInput in{&g.mesh, g.base_faces, {}};
    Result<PatchLayout> r = build_layout(in);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "layout_boundary_mismatch");
  }
}

// ---- real meshes --------------------------------------------------------------------------------

struct Decimated {
  TriangleMesh original;
  std::vector<Triangle> base_faces;
  std::vector<VertexId> collapsed_into;
};

std::optional<Decimated> load_and_decimate(const std::string& path, std::size_t target_faces,
                                           DecimateOptions dopt = {}) {
  Result<ReadResult> read = read_mesh_file(path);
  if (!read.ok()) {
    ADD_FAILURE() << read.error().message;
    return std::nullopt;
  }
  Result<CleanResult> clean = clean_mesh(read->mesh);
  if (!clean.ok()) {
    ADD_FAILURE() << clean.error().message;
    return std::nullopt;
  }
  dopt.target_faces = target_faces;
  Result<DecimateResult> dec = decimate(clean->mesh, dopt);
  if (!dec.ok()) {
    ADD_FAILURE() << dec.error().message;
    return std::nullopt;
  }
  Decimated d;
  d.original = std::move(clean->mesh);
  for (const Triangle& f : dec->base_mesh.faces)
    d.base_faces.push_back(
        {dec->base_to_original[f[0]], dec->base_to_original[f[1]], dec->base_to_original[f[2]]});
  d.collapsed_into = dec->collapsed_into;
  return d;
}

// The base the pipeline lays out up to its geodesic face limit (PipelineOptions::improve_base).
DecimateOptions improved_base_options() {
  DecimateOptions o;
  o.flip_between_levels = true;
  o.move_within_trees = true;
  return o;
}

void check_real(const std::string& relative, std::size_t target_faces, bool geodesics = true) {
  PDEMESH_SHARED_OR_SKIP(path, relative);
  std::optional<Decimated> d = load_and_decimate(path, target_faces);
  ASSERT_TRUE(d.has_value());
  LayoutInput in{&d->original, d->base_faces, d->collapsed_into};
  LayoutOptions options;
  options.use_geodesics = geodesics;
  Result<PatchLayout> r = build_layout(in, options);
  ASSERT_TRUE(r.ok()) << relative << ": " << r.error().code << ": " << r.error().message;
  expect_valid_layout(in, *r);
  const LayoutStats& s = r->stats;
  std::cout << relative << ": " << s.patches << " patches, " << s.paths << " paths (" << s.geodesic_paths
            << " geodesic, " << s.fallback_paths << " fallback, " << s.boundary_paths << " boundary), "
            << s.points_inserted << " points, " << s.topology_checks
            << " topology checks; geodesics refused: " << s.geodesic_refused_cut << " cut, "
            << s.geodesic_refused_sector << " sector, " << s.geodesic_refused_topology << " topology, "
            << s.geodesic_unavailable << " unavailable; " << s.seconds << " s (geodesics "
            << s.geodesic_seconds << " s)\n";
}

// Fallback paths are edge-graph paths (they zigzag, and the fine levels turn the zigzag into
// slivers); with straighten_fallbacks they are replaced, where every layout rule still holds, by
// the geodesic inside a corridor around them, which is shorter than any path along the edges.
TEST(LayoutRealTest, BunnyHrFallbackPathsAreStraightened) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  std::optional<Decimated> d = load_and_decimate(path, 200);
  ASSERT_TRUE(d.has_value());
  LayoutInput in{&d->original, d->base_faces, d->collapsed_into};
  for (bool straighten : {false, true}) {
    LayoutOptions o;
    o.straighten_fallbacks = straighten;
    o.recut_fallbacks = false;  // what is measured here is the straightened path itself
    o.recut_thin_corners = false;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    ASSERT_GT(r->stats.fallback_paths, 0u) << "bunny_hr no longer needs a fallback: pick another mesh";
    std::size_t shorter_than_graph = 0;
    for (const LayoutPath& p : r->paths) {
      if (p.kind != LayoutPath::Kind::fallback) continue;
      double length = 0;
      for (std::size_t i = 1; i < p.vertices.size(); ++i)
        length += norm(r->cut_mesh.positions[p.vertices[i]] - r->cut_mesh.positions[p.vertices[i - 1]]);
      if (length < test::edge_graph_distances(d->original, p.base_a)[p.base_b] * (1 - 1e-9))
        ++shorter_than_graph;
    }
    if (straighten) {
      EXPECT_GT(r->stats.straightened_paths, 0u);
      EXPECT_LE(r->stats.straightened_paths, r->stats.fallback_paths);
      EXPECT_GE(shorter_than_graph, r->stats.straightened_paths);
    } else {
      EXPECT_EQ(r->stats.straightened_paths, 0u);
    }
  }
}

// Smallest angle at a base vertex between two consecutive paths of one patch, at the scale of
// the levels' corner triangles: chords to the points at 1/32, 1/8 and 1/4 of each path's length.
// Smallest and widest angle between the chords from a patch corner to its two sides' points at
// 1/32, 1/8 and 1/4 of their lengths (the corner triangles of levels 5, 3 and 2).
struct CornerExtremes {
  double smallest = 180, widest = 0;  // degrees
};
CornerExtremes patch_corner_extremes(const PatchLayout& L) {
  const std::vector<Vec3>& P = L.cut_mesh.positions;
  auto point_at = [&](const LayoutPath& p, VertexId from, double fraction) {
    std::vector<VertexId> vs = p.vertices;
    if (vs.front() != from) std::reverse(vs.begin(), vs.end());
    double total = 0;
    for (std::size_t i = 1; i < vs.size(); ++i) total += norm(P[vs[i]] - P[vs[i - 1]]);
    double run = 0;
    for (std::size_t i = 1; i < vs.size(); ++i) {
      const double step = norm(P[vs[i]] - P[vs[i - 1]]);
      if (run + step >= fraction * total && step > 0)
        return P[vs[i - 1]] + ((fraction * total - run) / step) * (P[vs[i]] - P[vs[i - 1]]);
      run += step;
    }
    return P[vs.back()];
  };
  CornerExtremes x;
  for (std::size_t f = 0; f < L.face_paths.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      // Sides k (corner k -> k+1) and k+2 (corner k+2 -> k) meet at corner k.
      const LayoutPath& p1 = L.paths[L.face_paths[f][k]];
      const LayoutPath& p2 = L.paths[L.face_paths[f][(k + 2) % 3]];
      const VertexId v = (p1.base_a == p2.base_a || p1.base_a == p2.base_b) ? p1.base_a : p1.base_b;
      for (double fraction : {1.0 / 32, 1.0 / 8, 1.0 / 4}) {
        const Vec3 d1 = point_at(p1, v, fraction) - P[v], d2 = point_at(p2, v, fraction) - P[v];
        const double c = std::clamp(dot(d1, d2) / (norm(d1) * norm(d2)), -1.0, 1.0);
        const double a = std::acos(c) * 180 / 3.14159265358979323846;
        x.smallest = std::min(x.smallest, a);
        x.widest = std::max(x.widest, a);
      }
    }
  return x;
}
double smallest_patch_corner_deg(const PatchLayout& L) { return patch_corner_extremes(L).smallest; }

// With a tree-moved, flipped base, bunny_hr has a fallback path running beside the neighbour whose
// geodesic it could not cross (a 4-degree patch corner) and fandisk two geodesics side by side up
// to a crease (1.4 degrees); every level has slivers there. Re-cutting opens those corners and
// the layout stays valid.
TEST(LayoutRealTest, ThinPatchCornersAreRecut) {
  for (const char* relative : {"original/stanford-bunny/bunny_hr.obj", "original/fandisk/fandisk.obj"}) {
    PDEMESH_SHARED_OR_SKIP(path, relative);
    std::optional<Decimated> d = load_and_decimate(path, 200, improved_base_options());
    ASSERT_TRUE(d.has_value());
    LayoutInput in{&d->original, d->base_faces, d->collapsed_into};
    double corner[2] = {0, 0};
    for (bool recut : {false, true}) {
      LayoutOptions o;
      o.recut_fallbacks = recut;
      o.recut_thin_corners = recut;
      Result<PatchLayout> r = build_layout(in, o);
      ASSERT_TRUE(r.ok()) << relative << ": " << r.error().message;
      expect_valid_layout(in, *r);
      corner[recut] = smallest_patch_corner_deg(*r);
      if (recut) {
        EXPECT_GT(r->stats.recut_paths, 0u) << relative;
      } else {
        EXPECT_EQ(r->stats.recut_paths, 0u) << relative;
      }
    }
    std::cout << relative << ": smallest patch corner " << corner[0] << " -> " << corner[1] << " deg\n";
    EXPECT_LT(corner[0], 5) << relative << ": no thin corner without re-cutting: pick another base";
    EXPECT_GT(corner[1], corner[0] + 3) << relative;
  }
}

// The Draco copy of bunny_hr (quantized positions) with the pipeline's base: two paths leave a
// base vertex almost in opposite directions (a 171-degree patch corner, whose corner triangle is a
// cap in every level: level-3 min Q 0.086). Re-cutting narrows it and the layout stays valid.
TEST(LayoutRealTest, WidePatchCornersAreRecut) {
  PDEMESH_SHARED_OR_SKIP(path, "converted/bunny_hr.draco.glb");
  std::optional<Decimated> d = load_and_decimate(path, 200, improved_base_options());
  ASSERT_TRUE(d.has_value());
  LayoutInput in{&d->original, d->base_faces, d->collapsed_into};
  CornerExtremes corners[2];
  for (bool recut : {false, true}) {
    LayoutOptions o;
    o.recut_wide_corners = recut;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    corners[recut] = patch_corner_extremes(*r);
    EXPECT_EQ(r->stats.recut_wide_corners > 0, recut);
  }
  std::cout << "widest patch corner " << corners[0].widest << " -> " << corners[1].widest << " deg (smallest "
            << corners[0].smallest << " -> " << corners[1].smallest << ")\n";
  EXPECT_GT(corners[0].widest, 165) << "no wide corner without re-cutting: pick another base";
  EXPECT_LT(corners[1].widest, corners[0].widest - 3);
  EXPECT_GE(corners[1].smallest, std::min(corners[0].smallest, 12.0));
}

// Level 1's middle triangle joins the arc-length midpoints of a patch's three sides.
double worst_middle_triangle_quality(const PatchLayout& L) {
  const std::vector<Vec3>& P = L.cut_mesh.positions;
  auto midpoint = [&](const LayoutPath& p) {
    double total = 0;
    for (std::size_t i = 1; i < p.vertices.size(); ++i)
      total += norm(P[p.vertices[i]] - P[p.vertices[i - 1]]);
    double run = 0;
    for (std::size_t i = 1; i < p.vertices.size(); ++i) {
      const Vec3 a = P[p.vertices[i - 1]], b = P[p.vertices[i]];
      const double step = norm(b - a);
      if (step > 0 && run + step >= 0.5 * total) return a + ((0.5 * total - run) / step) * (b - a);
      run += step;
    }
    return P[p.vertices.back()];
  };
  double worst = 1;
  for (const auto& sides : L.face_paths) {
    const Vec3 m0 = midpoint(L.paths[sides[0]]), m1 = midpoint(L.paths[sides[1]]),
               m2 = midpoint(L.paths[sides[2]]);
    worst = std::min(worst, triangle_quality(m0, m1, m2));
  }
  return worst;
}

// rocker-arm with the pipeline's base (150 faces: its default for genus 1): one path bulges so far
// from its chord that level 1's middle triangle there is flat (Q 0.07); re-cutting it along the
// diagonal of its two patches straightens it (pipeline: level-1 min Q 0.072 -> 0.384, level-3
// Hausdorff 1.54 -> 1.13 %).
TEST(LayoutRealTest, BulgingSidesAreRecut) {
  PDEMESH_SHARED_OR_SKIP(path, "original/rocker-arm/rocker-arm.obj");
  std::optional<Decimated> d = load_and_decimate(path, 150, improved_base_options());
  ASSERT_TRUE(d.has_value());
  LayoutInput in{&d->original, d->base_faces, d->collapsed_into};
  double worst[2] = {0, 0};
  for (bool recut : {false, true}) {
    LayoutOptions o;
    o.recut_bulging_sides = recut;
    Result<PatchLayout> r = build_layout(in, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_valid_layout(in, *r);
    worst[recut] = worst_middle_triangle_quality(*r);
    EXPECT_EQ(r->stats.recut_bulging_sides > 0, recut);
  }
  std::cout << "worst level-1 middle triangle Q " << worst[0] << " -> " << worst[1] << "\n";
  EXPECT_LT(worst[0], 0.15) << "no bulging side without re-cutting: pick another base";
  EXPECT_GT(worst[1], worst[0] + 0.1);
}

TEST(LayoutRealTest, Torus) { check_real("original/torus/torus.obj", 150); }
TEST(LayoutRealTest, BunnyHr) { check_real("original/stanford-bunny/bunny_hr.obj", 200); }
TEST(LayoutRealTest, BunnyHrEdgePaths) { check_real("original/stanford-bunny/bunny_hr.obj", 200, false); }
TEST(LayoutRealTest, Fandisk) { check_real("original/fandisk/fandisk.obj", 200); }
TEST(LayoutRealTest, RockerArm) { check_real("original/rocker-arm/rocker-arm.obj", 200); }
TEST(LayoutRealTest, ThreeHoles) { check_real("original/3holes/3holes.off", 200); }
TEST(LayoutRealTest, Camelhead) { check_real("original/camelhead/camelhead.off", 200); }
// Five scanner holes: several boundary loops in one component, so arcs between loops and the
// separation of pieces with holes are exercised.
// Edge paths only for test time (its geodesics take tens of seconds at present).
TEST(LayoutRealTest, BunZipperWithHoles) { check_real("original/stanford-bunny/bun_zipper.ply", 300, false); }
// Inputs too small to decimate: the base mesh is (nearly) the original, every base edge an
// original edge.
TEST(LayoutRealTest, CubeAndSmallSphere) {
  check_real("original/cube/cube.obj", 12);
  check_real("original/test-sphere/test_sphere.obj", 100);
}

}  // namespace
}  // namespace pdemesh
