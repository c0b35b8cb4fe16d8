#include "core/resample.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

#include "tests/test_support.h"

namespace pdemesh {
namespace {

std::size_t expected_vertices(std::size_t v, std::size_t e, std::size_t f, int k) {
  const std::size_t g = std::size_t{1} << k;
  return v + e * (g - 1) + f * (g - 1) * (g - 2) / 2;
}

std::size_t undirected_edge_count(const std::vector<Triangle>& faces) {
  std::set<std::pair<VertexId, VertexId>> edges;
  for (const Triangle& t : faces)
    for (int s = 0; s < 3; ++s)
      edges.insert({std::min(t[s], t[(s + 1) % 3]), std::max(t[s], t[(s + 1) % 3])});
  return edges.size();
}

// Topology of a face list: directed-edge multiplicities and boundary loops.
struct Topology {
  std::size_t vertices = 0, edges = 0, faces = 0;
  std::size_t boundary_edges = 0, boundary_loops = 0;
  std::size_t non_manifold_edges = 0;     // > 2 faces
  std::size_t orientation_conflicts = 0;  // a directed edge used twice
  long euler() const {
    return static_cast<long>(vertices) - static_cast<long>(edges) + static_cast<long>(faces);
  }
};

Topology topology(const TriangleMesh& mesh) {
  Topology t;
  t.faces = mesh.faces.size();
  // Directed edges as sorted 64-bit keys: multiplicities by run length (std::map was 5x slower on
  // the real meshes).
  std::vector<std::uint64_t> directed;
  std::vector<char> used(mesh.vertex_count(), 0);
  for (const Triangle& f : mesh.faces)
    for (int s = 0; s < 3; ++s) {
      directed.push_back((std::uint64_t{f[s]} << 32) | f[(s + 1) % 3]);
      used[f[s]] = 1;
    }
  t.vertices = static_cast<std::size_t>(std::count(used.begin(), used.end(), 1));
  std::sort(directed.begin(), directed.end());
  std::vector<std::uint64_t> undirected;
  for (std::size_t i = 0; i < directed.size();) {
    std::size_t j = i;
    while (j < directed.size() && directed[j] == directed[i]) ++j;
    if (j - i > 1) ++t.orientation_conflicts;
    const auto a = static_cast<VertexId>(directed[i] >> 32), b = static_cast<VertexId>(directed[i]);
    for (std::size_t k = i; k < j; ++k)
      undirected.push_back((std::uint64_t{std::min(a, b)} << 32) | std::max(a, b));
    i = j;
  }
  std::sort(undirected.begin(), undirected.end());
  // Boundary loops: components of the boundary-edge graph (union-find over vertices).
  std::vector<VertexId> parent(mesh.vertex_count(), kInvalidId);
  auto find = [&](VertexId v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (std::size_t i = 0; i < undirected.size();) {
    std::size_t j = i;
    while (j < undirected.size() && undirected[j] == undirected[i]) ++j;
    ++t.edges;
    if (j - i > 2) ++t.non_manifold_edges;
    if (j - i == 1) {
      ++t.boundary_edges;
      const auto a = static_cast<VertexId>(undirected[i] >> 32), b = static_cast<VertexId>(undirected[i]);
      for (VertexId v : {a, b})
        if (parent[v] == kInvalidId) parent[v] = v;
      const VertexId ra = find(a), rb = find(b);
      if (ra != rb) parent[ra] = rb;
    }
    i = j;
  }
  for (VertexId v = 0; v < parent.size(); ++v) t.boundary_loops += (parent[v] != kInvalidId && find(v) == v);
  return t;
}

// Flat evaluator: every point on the plane spanned by the base triangle (exact barycentrics).
LevelEvaluator flat_evaluator(const std::vector<Vec3>& base, const std::vector<Triangle>& faces) {
  LevelEvaluator ev;
  ev.vertex = [&base](VertexId v) { return base[v]; };
  ev.edge = [&base](VertexId a, VertexId b, double t) { return base[a] * (1 - t) + base[b] * t; };
  ev.interior = [&base, &faces](FaceId f, const std::array<double, 3>& w) {
    const Triangle& t = faces[f];
    return base[t[0]] * w[0] + base[t[1]] * w[1] + base[t[2]] * w[2];
  };
  return ev;
}

// Sphere-projecting evaluator over a base mesh inscribed in the unit sphere.
LevelEvaluator sphere_evaluator(const std::vector<Vec3>& base, const std::vector<Triangle>& faces) {
  LevelEvaluator flat = flat_evaluator(base, faces);
  LevelEvaluator ev;
  ev.vertex = [flat](VertexId v) { return normalized(flat.vertex(v)); };
  ev.edge = [flat](VertexId a, VertexId b, double t) { return normalized(flat.edge(a, b, t)); };
  ev.interior = [flat](FaceId f, const std::array<double, 3>& w) { return normalized(flat.interior(f, w)); };
  return ev;
}

struct BaseMesh {
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
};

BaseMesh octahedron() {
  BaseMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

BaseMesh icosahedron() {
  const double p = (1 + std::sqrt(5.0)) / 2;
  BaseMesh m;
  m.positions = {{-1, p, 0},  {1, p, 0},  {-1, -p, 0}, {1, -p, 0}, {0, -1, p},  {0, 1, p},
                 {0, -1, -p}, {0, 1, -p}, {p, 0, -1},  {p, 0, 1},  {-p, 0, -1}, {-p, 0, 1}};
  for (Vec3& v : m.positions) v = normalized(v);
  m.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  return m;
}

// A 3x3-quad grid with the centre quad removed: an annulus, two boundary loops.
BaseMesh annulus() {
  BaseMesh m;
  for (int y = 0; y <= 3; ++y)
    for (int x = 0; x <= 3; ++x) m.positions.push_back({double(x), double(y), 0.1 * x * y});
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x) {
      if (x == 1 && y == 1) continue;
      const auto a = static_cast<VertexId>(y * 4 + x), b = a + 1, c = a + 4, d = a + 5;
      m.faces.push_back({a, b, d});
      m.faces.push_back({a, d, c});
    }
  return m;
}

Result<ResampleResult> run(const BaseMesh& m, const LevelEvaluator& ev, int levels, int threads = 2) {
  ResampleOptions o;
  o.levels = levels;
  o.threads = threads;
  return resample_levels(m.positions.size(), m.faces, ev, o);
}

TEST(Resample, SingleTriangleLevelOneIsTheExactFourSplit) {
  BaseMesh m;
  m.positions = {{0, 0, 0}, {4, 0, 0}, {0, 4, 0}};
  m.faces = {{0, 1, 2}};
  auto r = run(m, flat_evaluator(m.positions, m.faces), 1);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->levels.size(), 2u);
  const TriangleMesh& l1 = r->levels[1];
  ASSERT_EQ(l1.vertex_count(), 6u);
  // Edges in order of first appearance: (0,1) -> 3, (1,2) -> 4, (0,2) -> 5.
  EXPECT_EQ(l1.positions[3], (Vec3{2, 0, 0}));
  EXPECT_EQ(l1.positions[4], (Vec3{2, 2, 0}));
  EXPECT_EQ(l1.positions[5], (Vec3{0, 2, 0}));
  const std::vector<Triangle> expected = {{0, 3, 5}, {3, 1, 4}, {5, 4, 2}, {3, 4, 5}};
  EXPECT_EQ(l1.faces, expected);
  EXPECT_EQ(r->base_edges, 3u);
  EXPECT_EQ(r->boundary_edges, 3u);
  EXPECT_EQ(r->origins[4].kind, SurfacePoint::Kind::edge);
  EXPECT_EQ(r->origins[4].edge_a, 1u);
  EXPECT_EQ(r->origins[4].edge_b, 2u);
  EXPECT_EQ(r->origins[4].t, 0.5);
}

TEST(Resample, CountsAtEveryLevel) {
  for (const BaseMesh& m : {octahedron(), icosahedron(), annulus()}) {
    auto r = run(m, flat_evaluator(m.positions, m.faces), 4);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const std::size_t E = undirected_edge_count(m.faces);
    EXPECT_EQ(r->base_edges, E);
    for (int k = 0; k <= 4; ++k) {
      EXPECT_EQ(r->levels[k].face_count(), m.faces.size() << (2 * k));
      EXPECT_EQ(r->levels[k].vertex_count(), expected_vertices(m.positions.size(), E, m.faces.size(), k));
    }
    EXPECT_EQ(r->evaluations, r->levels[4].vertex_count());
    EXPECT_EQ(r->origins.size(), r->levels[4].vertex_count());
  }
}

TEST(Resample, LevelsNest) {
  const BaseMesh m = icosahedron();
  const int L = 4;
  auto r = run(m, sphere_evaluator(m.positions, m.faces), L);
  ASSERT_TRUE(r.ok());
  for (int k = 0; k < L; ++k) {
    const TriangleMesh& coarse = r->levels[k];
    const TriangleMesh& fine = r->levels[k + 1];
    // Prefix at bit-identical positions.
    for (std::size_t v = 0; v < coarse.vertex_count(); ++v) ASSERT_EQ(coarse.positions[v], fine.positions[v]);
    // Face t of level k is split into faces 4t..4t+3: its three corners plus three new vertices that
    // are its edge midpoints in the mesh sense (each shared by exactly two of the children).
    const auto old_count = static_cast<VertexId>(coarse.vertex_count());
    for (std::size_t t = 0; t < coarse.face_count(); ++t) {
      const Triangle& p = coarse.faces[t];
      const Triangle c0 = fine.faces[4 * t], c1 = fine.faces[4 * t + 1], c2 = fine.faces[4 * t + 2],
                     mid = fine.faces[4 * t + 3];
      ASSERT_EQ(c0[0], p[0]);
      ASSERT_EQ(c1[1], p[1]);
      ASSERT_EQ(c2[2], p[2]);
      const VertexId ab = mid[0], bc = mid[1], ca = mid[2];
      for (VertexId v : {ab, bc, ca}) ASSERT_GE(v, old_count);
      ASSERT_EQ(c0, (Triangle{p[0], ab, ca}));
      ASSERT_EQ(c1, (Triangle{ab, p[1], bc}));
      ASSERT_EQ(c2, (Triangle{ca, bc, p[2]}));
    }
  }
  // With the flat evaluator the children tile the parent exactly: areas add up.
  auto flat = run(m, flat_evaluator(m.positions, m.faces), 2);
  ASSERT_TRUE(flat.ok());
  const TriangleMesh& c = flat->levels[1];
  const TriangleMesh& f = flat->levels[2];
  for (std::size_t t = 0; t < c.face_count(); ++t) {
    auto area = [](const TriangleMesh& mm, std::size_t i) {
      const Triangle& tri = mm.faces[i];
      return triangle_area(mm.positions[tri[0]], mm.positions[tri[1]], mm.positions[tri[2]]);
    };
    double sum = 0;
    for (int ch = 0; ch < 4; ++ch) sum += area(f, 4 * t + ch);
    EXPECT_NEAR(sum, area(c, t), 1e-12);
  }
}

TEST(Resample, ClosedInputStaysWatertightAndOriented) {
  for (const BaseMesh& m : {octahedron(), icosahedron()}) {
    auto r = run(m, sphere_evaluator(m.positions, m.faces), 4);
    ASSERT_TRUE(r.ok());
    for (const TriangleMesh& level : r->levels) {
      const Topology t = topology(level);
      EXPECT_EQ(t.boundary_edges, 0u);
      EXPECT_EQ(t.non_manifold_edges, 0u);
      EXPECT_EQ(t.orientation_conflicts, 0u);
      EXPECT_EQ(t.euler(), 2);
      EXPECT_EQ(t.vertices, level.vertex_count());  // no unreferenced vertex
      double min_q = 1;
      for (const Triangle& f : level.faces) {
        const Vec3 &a = level.positions[f[0]], &b = level.positions[f[1]], &c = level.positions[f[2]];
        EXPECT_GT(dot(triangle_normal_unnormalized(a, b, c), a + b + c), 0);  // outward like the base
        min_q = std::min(min_q, triangle_quality(a, b, c));
      }
      EXPECT_GT(min_q, 0.5);
      for (const Vec3& p : level.positions) EXPECT_NEAR(norm(p), 1.0, 1e-12);
    }
  }
}

TEST(Resample, BoundaryLoopsAreKept) {
  const BaseMesh m = annulus();
  auto r = run(m, flat_evaluator(m.positions, m.faces), 3);
  ASSERT_TRUE(r.ok());
  const Topology base = topology(r->levels[0]);
  ASSERT_EQ(base.boundary_loops, 2u);
  EXPECT_EQ(r->boundary_edges, base.boundary_edges);
  for (int k = 0; k <= 3; ++k) {
    const Topology t = topology(r->levels[k]);
    EXPECT_EQ(t.boundary_loops, 2u);
    EXPECT_EQ(t.boundary_edges, base.boundary_edges << k);
    EXPECT_EQ(t.euler(), base.euler());
    EXPECT_EQ(t.orientation_conflicts, 0u);
    EXPECT_EQ(t.non_manifold_edges, 0u);
  }
}

TEST(Resample, EdgePointsAreAskedForFromTheLowerId) {
  const BaseMesh m = octahedron();
  LevelEvaluator ev = sphere_evaluator(m.positions, m.faces);
  std::atomic<int> bad{0};
  std::atomic<int> calls{0};
  auto inner = ev.edge;
  ev.edge = [&, inner](VertexId a, VertexId b, double t) {
    if (!(a < b) || !(t > 0 && t < 1)) ++bad;
    ++calls;
    return inner(a, b, t);
  };
  auto r = run(m, ev, 3);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(bad.load(), 0);
  EXPECT_EQ(calls.load(), 12 * 7);  // each shared edge point evaluated exactly once
  for (std::size_t v = 0; v < r->origins.size(); ++v) {
    const SurfacePoint& o = r->origins[v];
    if (o.kind == SurfacePoint::Kind::edge) {
      EXPECT_LT(o.edge_a, o.edge_b);
      EXPECT_EQ(r->levels[3].positions[v], inner(o.edge_a, o.edge_b, o.t));
    } else if (o.kind == SurfacePoint::Kind::face) {
      EXPECT_EQ(r->levels[3].positions[v], ev.interior(o.face, o.barycentric));
    } else {
      EXPECT_EQ(o.vertex, v);
    }
  }
}

TEST(Resample, EdgeBarycentricFindsTheSideInEitherDirection) {
  const Triangle face = {7, 3, 9};
  EXPECT_EQ(edge_barycentric(face, 3, 7, 0.25), (std::array<double, 3>{0.25, 0.75, 0.0}));
  EXPECT_EQ(edge_barycentric(face, 7, 3, 0.25), (std::array<double, 3>{0.75, 0.25, 0.0}));
  EXPECT_EQ(edge_barycentric(face, 3, 9, 0.5), (std::array<double, 3>{0.0, 0.5, 0.5}));
  EXPECT_EQ(edge_barycentric(face, 7, 9, 0.125), (std::array<double, 3>{0.875, 0.0, 0.125}));
  EXPECT_EQ(edge_barycentric(face, 7, 8, 0.5), (std::array<double, 3>{0.0, 0.0, 0.0}));
  // Through either face of a shared edge the flat evaluator gives the same point as the edge one.
  const BaseMesh m = octahedron();
  const LevelEvaluator flat = flat_evaluator(m.positions, m.faces);
  const Vec3 direct = flat.edge(0, 2, 0.3);
  EXPECT_EQ(flat.interior(0, edge_barycentric(m.faces[0], 0, 2, 0.3)), direct);
  EXPECT_EQ(flat.interior(4, edge_barycentric(m.faces[4], 0, 2, 0.3)), direct);
}

TEST(Resample, SameResultOnOneOrTwoThreads) {
  const BaseMesh m = icosahedron();
  auto one = run(m, sphere_evaluator(m.positions, m.faces), 4, 1);
  auto two = run(m, sphere_evaluator(m.positions, m.faces), 4, 2);
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(one->levels[4].positions, two->levels[4].positions);
  EXPECT_EQ(one->levels[4].faces, two->levels[4].faces);
  EXPECT_EQ(two->threads_used, 2);
}

TEST(Resample, CancellationReturnsPromptly) {
  const BaseMesh m = icosahedron();
  LevelEvaluator ev = sphere_evaluator(m.positions, m.faces);
  std::atomic<bool> cancel{false};
  std::atomic<std::size_t> calls{0};
  auto inner = ev.interior;
  ev.interior = [&, inner](FaceId f, const std::array<double, 3>& w) {
    if (++calls == 1000) cancel.store(true);
    return inner(f, w);
  };
  ResampleOptions o;
  o.levels = 8;  // 20 * 65536 faces, ~650k interior points
  o.threads = 2;
  o.cancel = &cancel;
  auto r = resample_levels(m.positions.size(), m.faces, ev, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().kind, ErrorKind::canceled);
  EXPECT_EQ(r.error().code, "canceled");
  // Work stops at the next face: at most a face's worth (~32k points) per thread after the flag.
  EXPECT_LT(calls.load(), 1000u + 2u * 33000u);
}

TEST(Resample, RejectsBadInput) {
  const BaseMesh oct = octahedron();
  const LevelEvaluator ev = sphere_evaluator(oct.positions, oct.faces);
  auto code = [&](std::size_t n, const std::vector<Triangle>& faces, const LevelEvaluator& e,
                  int levels = 2) {
    ResampleOptions o;
    o.levels = levels;
    auto r = resample_levels(n, faces, e, o);
    return r.ok() ? std::string("ok") : r.error().code;
  };
  EXPECT_EQ(code(6, oct.faces, ev), "ok");
  EXPECT_EQ(code(6, oct.faces, ev, 11), "resample_invalid_levels");
  EXPECT_EQ(code(6, oct.faces, ev, -1), "resample_invalid_levels");
  EXPECT_EQ(code(5, oct.faces, ev), "resample_bad_vertex_id");
  EXPECT_EQ(code(7, oct.faces, ev), "resample_unused_vertex");
  EXPECT_EQ(code(3, {{0, 1, 1}}, ev), "resample_degenerate_face");
  EXPECT_EQ(code(5, {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}}, ev), "resample_non_manifold_edge");
  EXPECT_EQ(code(4, {{0, 1, 2}, {0, 1, 3}}, ev), "resample_inconsistent_orientation");
  LevelEvaluator nan_ev = ev;
  nan_ev.interior = [](FaceId, const std::array<double, 3>&) { return Vec3{NAN, 0, 0}; };
  EXPECT_EQ(code(6, oct.faces, nan_ev), "resample_non_finite_position");
  LevelEvaluator throwing = ev;
  throwing.edge = [](VertexId, VertexId, double) -> Vec3 { throw std::runtime_error("boom"); };
  EXPECT_EQ(code(6, oct.faces, throwing), "resample_evaluator_failed");
  LevelEvaluator missing = ev;
  missing.vertex = nullptr;
  EXPECT_EQ(code(6, oct.faces, missing), "resample_missing_evaluator");
  // Level 0 is the base mesh itself.
  auto r0 = run(oct, ev, 0);
  ASSERT_TRUE(r0.ok());
  EXPECT_EQ(r0->levels.size(), 1u);
  EXPECT_EQ(r0->levels[0].faces, oct.faces);
}

// Minimal OBJ / OFF reader for the real-mesh tests (positions and fan-triangulated faces only).
BaseMesh read_obj_or_off(const std::string& path) {
  BaseMesh m;
  std::ifstream in(path);
  std::string line;
  const bool off = path.size() > 4 && path.substr(path.size() - 4) == ".off";
  if (off) {
    std::string header;
    in >> header;
    std::size_t nv = 0, nf = 0, ne = 0;
    in >> nv >> nf >> ne;
    m.positions.resize(nv);
    for (auto& p : m.positions) in >> p.x >> p.y >> p.z;
    for (std::size_t f = 0; f < nf; ++f) {
      std::size_t k = 0;
      in >> k;
      std::vector<VertexId> poly(k);
      for (auto& v : poly) in >> v;
      for (std::size_t i = 1; i + 1 < k; ++i) m.faces.push_back({poly[0], poly[i], poly[i + 1]});
    }
    return m;
  }
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string tag;
    s >> tag;
    if (tag == "v") {
      Vec3 p;
      s >> p.x >> p.y >> p.z;
      m.positions.push_back(p);
    } else if (tag == "f") {
      std::vector<VertexId> poly;
      std::string tok;
      while (s >> tok) poly.push_back(static_cast<VertexId>(std::stoul(tok.substr(0, tok.find('/'))) - 1));
      for (std::size_t i = 1; i + 1 < poly.size(); ++i) m.faces.push_back({poly[0], poly[i], poly[i + 1]});
    }
  }
  return m;
}

// Real meshes used directly as base meshes (flat evaluator): topology must survive every level.
void check_real_mesh(const std::string& path, long genus, std::size_t loops) {
  const BaseMesh m = read_obj_or_off(path);
  ASSERT_FALSE(m.faces.empty());
  auto r = run(m, flat_evaluator(m.positions, m.faces), 2);
  ASSERT_TRUE(r.ok()) << r.error().message;
  for (const TriangleMesh& level : r->levels) {
    const Topology t = topology(level);
    EXPECT_EQ(t.boundary_loops, loops);
    EXPECT_EQ(t.euler(), 2 - 2 * genus - static_cast<long>(loops));
    EXPECT_EQ(t.non_manifold_edges, 0u);
    EXPECT_EQ(t.orientation_conflicts, 0u);
  }
}

TEST(ResampleRealMeshes, TorusKeepsGenusOne) {
  PDEMESH_SHARED_OR_SKIP(path, "original/torus/torus.obj");
  check_real_mesh(path, 1, 0);
}

TEST(ResampleRealMeshes, ThreeHolesKeepsGenusThree) {
  PDEMESH_SHARED_OR_SKIP(path, "original/3holes/3holes.off");
  check_real_mesh(path, 3, 0);
}

TEST(ResampleRealMeshes, CamelheadKeepsItsBoundary) {
  PDEMESH_SHARED_OR_SKIP(path, "original/camelhead/camelhead.off");
  check_real_mesh(path, 0, 1);
}

}  // namespace

namespace {

// One flat base face whose interior evaluator is strongly non-uniform (the weight of corner 0 is
// cubed), like a mean-value map next to a kinked side; sides and corners are the plain face.
struct WarpedFace {
  std::vector<Vec3> corners = {{0, 0, 0}, {1, 0, 0}, {0.5, 0.8660254037844386, 0}};
  Vec3 at(const std::array<double, 3>& b) const {
    const double w0 = b[0] * b[0] * b[0], sum = w0 + b[1] + b[2];
    return corners[0] * (w0 / sum) + corners[1] * (b[1] / sum) + corners[2] * (b[2] / sum);
  }
  LevelEvaluator evaluator() const {
    LevelEvaluator e;
    e.vertex = [this](VertexId v) { return corners[v]; };
    e.edge = [this](VertexId a, VertexId b, double t) { return corners[a] * (1 - t) + corners[b] * t; };
    e.interior = [this](FaceId, const std::array<double, 3>& b) { return at(b); };
    return e;
  }
};

double min_quality(const TriangleMesh& m) {
  double q = 1;
  for (const Triangle& t : m.faces)
    q = std::min(q, triangle_quality(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]));
  return q;
}

}  // namespace

TEST(ResampleRelax, KeepsFrameNestingAndParameterOrientationAndRaisesMinQuality) {
  const WarpedFace face;
  const std::vector<Triangle> faces = {{0, 1, 2}};
  ResampleOptions plain;
  plain.levels = 4;
  plain.relax_iterations = 0;
  ResampleOptions relaxed = plain;
  relaxed.relax_iterations = 8;
  auto a = resample_levels(3, faces, face.evaluator(), plain);
  auto b = resample_levels(3, faces, face.evaluator(), relaxed);
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  EXPECT_GT(b->relax_moves, 0u);
  const TriangleMesh& fa = a->levels.back();
  const TriangleMesh& fb = b->levels.back();
  ASSERT_EQ(fa.faces, fb.faces);
  std::size_t interior_moved = 0;
  for (std::size_t v = 0; v < fb.vertex_count(); ++v) {
    if (b->origins[v].kind != SurfacePoint::Kind::face) {
      // Corners and side points are bit-identical to the uniform mask.
      EXPECT_EQ(fa.positions[v].x, fb.positions[v].x);
      EXPECT_EQ(fa.positions[v].y, fb.positions[v].y);
    } else {
      interior_moved += fa.positions[v].x != fb.positions[v].x;
    }
  }
  EXPECT_GT(interior_moved, 0u);
  for (int k = 0; k + 1 < static_cast<int>(b->levels.size()); ++k) {
    const auto& coarse = b->levels[k].positions;
    const auto& fine = b->levels[k + 1].positions;
    ASSERT_LE(coarse.size(), fine.size());
    for (std::size_t v = 0; v < coarse.size(); ++v) EXPECT_EQ(coarse[v].x, fine[v].x);
  }
  // No mask triangle is inverted in the parameter domain at any level.
  for (const TriangleMesh& level : b->levels)
    for (const Triangle& t : level.faces) {
      std::array<std::array<double, 2>, 3> p{};
      for (int c = 0; c < 3; ++c) {
        const SurfacePoint& o = b->origins[t[c]];
        if (o.kind == SurfacePoint::Kind::face)
          p[c] = {o.barycentric[0], o.barycentric[1]};
        else if (o.kind == SurfacePoint::Kind::vertex)
          p[c] = {o.vertex == 0 ? 1.0 : 0.0, o.vertex == 1 ? 1.0 : 0.0};
        else {
          const auto w = edge_barycentric(faces[0], o.edge_a, o.edge_b, o.t);
          p[c] = {w[0], w[1]};
        }
      }
      const double area =
          (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
      EXPECT_GT(area, 0);
    }
  // The warp leaves slivers at the finest levels; relaxation raises them and lets no level's
  // minimum fall (below the 0.15 trigger).
  ASSERT_LT(min_quality(a->levels[4]), 0.15);
  EXPECT_GT(min_quality(b->levels[4]), min_quality(a->levels[4]) + 0.02);
  for (std::size_t k = 0; k < a->levels.size(); ++k)
    EXPECT_GE(min_quality(b->levels[k]), std::min(min_quality(a->levels[k]), 0.15)) << "level " << k;
}

TEST(ResampleRelax, OffIsTheUniformMaskBitForBit) {
  const WarpedFace face;
  const std::vector<Triangle> faces = {{0, 1, 2}};
  ResampleOptions off;
  off.levels = 3;
  off.relax_iterations = 0;
  auto r = resample_levels(3, faces, face.evaluator(), off);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->relax_moves, 0u);
  EXPECT_EQ(r->evaluations, r->levels.back().vertex_count());
  for (std::size_t v = 0; v < r->origins.size(); ++v) {
    const SurfacePoint& o = r->origins[v];
    if (o.kind != SurfacePoint::Kind::face) continue;
    const Vec3 p = face.at(o.barycentric);
    EXPECT_EQ(p.x, r->levels.back().positions[v].x);
    for (double w : o.barycentric) EXPECT_EQ(w * 8, std::round(w * 8));  // on the 1/8 grid
  }
}

}  // namespace pdemesh
