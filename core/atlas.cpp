// The texture atlas of the base mesh and the levels split at its chart seams (core/bake.h).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <numeric>
#include <utility>
#include <vector>

#include "core/bake.h"
#include "core/normals.h"
#include "core/resample.h"

namespace pdemesh {

namespace {

// How far the base triangle is from the right isosceles triangle it becomes in a square chart,
// with side `s` (corner s -> s + 1) as the hypotenuse: the condition number of the affine map
// (1 for a perfect fit; large for a sliver or an obtuse corner opposite the diagonal).
double half_square_distortion(const Vec3& p, const Vec3& q, const Vec3& r) {
  // The 3D triangle in its own plane: p at the origin, q on the x axis.
  const Vec3 e1 = q - p, e2 = r - p;
  const double l1 = norm(e1);
  const double area2 = norm(cross(e1, e2));
  if (!(l1 > 0) || !(area2 > 0)) return 1e30;
  const double sx = dot(e2, e1) / l1, sy = area2 / l1;
  // Target: p (0, 0), q (1, 0), r (1/2, 1/2). M maps the source columns (l1, 0), (sx, sy) onto the
  // target's (1, 0), (1/2, 1/2).
  const double a = 1.0 / l1, c = 0.0;  // first column of M (times l1 = (1, 0))
  const double b = (0.5 - a * sx) / sy, d = 0.5 / sy;
  // Singular values of [[a, b], [c, d]].
  const double s1 = a * a + b * b + c * c + d * d;
  const double det = std::abs(a * d - b * c);
  const double disc = std::sqrt(std::max(0.0, s1 * s1 - 4 * det * det));
  const double big = std::sqrt(0.5 * (s1 + disc)), small = std::sqrt(std::max(0.0, 0.5 * (s1 - disc)));
  return small > 0 ? big / small : 1e30;
}

struct DualEdge {
  FaceId f = 0, g = 0;
  int side_f = 0, side_g = 0;  // the shared edge is side_f of f (corner side_f -> side_f + 1)
  double score = 0;
};

int side_of(const Triangle& t, VertexId a, VertexId b) {
  for (int s = 0; s < 3; ++s)
    if ((t[s] == a && t[(s + 1) % 3] == b) || (t[s] == b && t[(s + 1) % 3] == a)) return s;
  return -1;
}

// Barycentric weights in base face f of a level vertex's origin; false when it names no point of f.
bool origin_in_face(const SurfacePoint& o, FaceId f, const Triangle& face, std::array<double, 3>& w) {
  w = {0, 0, 0};
  switch (o.kind) {
    case SurfacePoint::Kind::vertex:
      for (int k = 0; k < 3; ++k)
        if (face[k] == o.vertex) {
          w[k] = 1;
          return true;
        }
      return false;
    case SurfacePoint::Kind::edge:
      w = edge_barycentric(face, o.edge_a, o.edge_b, o.t);
      return w[0] + w[1] + w[2] > 0.5;
    case SurfacePoint::Kind::face:
      if (o.face != f) return false;
      w = o.barycentric;
      return true;
  }
  return false;
}

}  // namespace

Vec2 Atlas::uv(FaceId f, const std::array<double, 3>& bary) const {
  const ChartPlacement& c = faces[f];
  return c.origin + c.axis_u * bary[1] + c.axis_v * bary[2];
}

Result<Atlas> build_atlas(const TriangleMesh& base, const AtlasOptions& options) {
  const int size = options.size;
  if (size < 64 || size > 4096 || (size & (size - 1)) != 0)
    return make_error(ErrorKind::invalid_option, "bake_bad_option",
                      "the atlas size must be a power of two from 64 to 4096, not " + std::to_string(size));
  if (options.gutter < 0)
    return make_error(ErrorKind::invalid_option, "bake_bad_option", "the atlas gutter must not be negative");
  const std::size_t nf = base.faces.size();
  for (const Triangle& t : base.faces)
    for (VertexId v : t)
      if (v >= base.positions.size())
        return make_error(ErrorKind::invalid_input, "bake_bad_input",
                          "a base face refers to a vertex that does not exist");

  // Dual edges: base edges with exactly two faces.
  std::map<std::pair<VertexId, VertexId>, std::vector<FaceId>> edge_faces;
  for (FaceId f = 0; f < nf; ++f)
    for (int s = 0; s < 3; ++s) {
      const VertexId a = base.faces[f][s], b = base.faces[f][(s + 1) % 3];
      edge_faces[{std::min(a, b), std::max(a, b)}].push_back(f);
    }
  std::vector<DualEdge> dual;
  std::vector<std::vector<std::uint32_t>> dual_of(nf);
  const auto& P = base.positions;
  for (const auto& [e, fs] : edge_faces) {
    if (fs.size() != 2 || fs[0] == fs[1]) continue;
    DualEdge d;
    d.f = fs[0];
    d.g = fs[1];
    d.side_f = side_of(base.faces[d.f], e.first, e.second);
    d.side_g = side_of(base.faces[d.g], e.first, e.second);
    const Triangle& tf = base.faces[d.f];
    const Triangle& tg = base.faces[d.g];
    d.score = std::max(
        half_square_distortion(P[tf[d.side_f]], P[tf[(d.side_f + 1) % 3]], P[tf[(d.side_f + 2) % 3]]),
        half_square_distortion(P[tg[d.side_g]], P[tg[(d.side_g + 1) % 3]], P[tg[(d.side_g + 2) % 3]]));
    dual_of[d.f].push_back(static_cast<std::uint32_t>(dual.size()));
    dual_of[d.g].push_back(static_cast<std::uint32_t>(dual.size()));
    dual.push_back(d);
  }

  // Greedy matching, best-shaped squares first; then augmenting paths of length three (f - g = h -
  // u becomes f = g, h = u) take up most faces greedy left single.
  std::vector<std::uint32_t> order(dual.size());
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return dual[a].score < dual[b].score; });
  constexpr std::uint32_t kNone = kInvalidId;
  std::vector<std::uint32_t> mate(nf, kNone);  // dual edge of the face's pair
  auto other = [&](std::uint32_t e, FaceId f) { return dual[e].f == f ? dual[e].g : dual[e].f; };
  for (std::uint32_t e : order) {
    if (mate[dual[e].f] == kNone && mate[dual[e].g] == kNone) mate[dual[e].f] = mate[dual[e].g] = e;
  }
  for (bool changed = true; changed;) {
    changed = false;
    for (FaceId f = 0; f < nf; ++f) {
      if (mate[f] != kNone) continue;
      bool done = false;
      for (std::uint32_t e1 : dual_of[f]) {
        const FaceId g = other(e1, f);
        if (mate[g] == kNone) {  // (cannot happen after greedy, but keeps the pass self-contained)
          mate[f] = mate[g] = e1;
          done = true;
          break;
        }
        const FaceId h = other(mate[g], g);
        for (std::uint32_t e2 : dual_of[h]) {
          const FaceId u = other(e2, h);
          if (u == f || u == g || mate[u] != kNone) continue;
          mate[f] = mate[g] = e1;
          mate[h] = mate[u] = e2;
          done = true;
          break;
        }
        if (done) break;
      }
      changed |= done;
    }
  }

  // Charts: one per pair (numbered by its lower face), one per single face.
  Atlas atlas;
  atlas.size = size;
  atlas.gutter = options.gutter;
  atlas.faces.resize(nf);
  std::vector<FaceId> chart_first;  // per chart: the face that opened it
  std::vector<std::uint32_t> chart_of(nf, kNone);
  for (FaceId f = 0; f < nf; ++f) {
    if (chart_of[f] != kNone) continue;
    chart_of[f] = static_cast<std::uint32_t>(chart_first.size());
    if (mate[f] != kNone) chart_of[other(mate[f], f)] = chart_of[f];
    chart_first.push_back(f);
  }
  const std::size_t charts = chart_first.size();
  atlas.charts = charts;
  const int columns = std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(charts)))));
  const int pitch = size / columns;
  const int side = pitch - 2 * options.gutter;
  if (side < 2)
    return make_error(ErrorKind::invalid_option, "bake_bad_option",
                      "a " + std::to_string(size) + " atlas has no room for " + std::to_string(charts) +
                          " charts with gutters of " + std::to_string(options.gutter) + " texels");
  const double inv = 1.0 / size;
  std::size_t covered_half_squares = 0;
  for (std::size_t c = 0; c < charts; ++c) {
    const int column = static_cast<int>(c % columns), row = static_cast<int>(c / columns);
    const double x0 = column * pitch + options.gutter, y0 = row * pitch + options.gutter;
    // Square corners in texels: the diagonal runs from the top-left to the bottom-right corner, the
    // first face takes the top-right half and its partner the bottom-left one, both keeping the
    // base face's orientation (clockwise in UV with v down, i.e. unmirrored seen from outside).
    const Vec2 tl{x0 * inv, y0 * inv}, tr{(x0 + side) * inv, y0 * inv},
        br{(x0 + side) * inv, (y0 + side) * inv}, bl{x0 * inv, (y0 + side) * inv};
    auto place = [&](FaceId f, int diagonal_side, const Vec2& from, const Vec2& to, const Vec2& apex) {
      std::array<Vec2, 3> corner;
      corner[diagonal_side] = from;
      corner[(diagonal_side + 1) % 3] = to;
      corner[(diagonal_side + 2) % 3] = apex;
      ChartPlacement& p = atlas.faces[f];
      p.chart = static_cast<std::uint32_t>(c);
      p.origin = corner[0];
      p.axis_u = corner[1] - corner[0];
      p.axis_v = corner[2] - corner[0];
      ++covered_half_squares;
    };
    const FaceId f = chart_first[c];
    if (mate[f] != kNone) {
      const DualEdge& d = dual[mate[f]];
      const FaceId g = other(mate[f], f);
      const int sf = d.f == f ? d.side_f : d.side_g, sg = d.f == f ? d.side_g : d.side_f;
      place(f, sf, tl, br, tr);  // f runs p -> q along the diagonal
      place(g, sg, br, tl, bl);  // g runs q -> p
      atlas.paired_faces += 2;
    } else {
      // A single face: its longest side is the diagonal.
      const Triangle& t = base.faces[f];
      int longest = 0;
      double best = -1;
      for (int s = 0; s < 3; ++s) {
        const double l = squared_norm(P[t[(s + 1) % 3]] - P[t[s]]);
        if (l > best) best = l, longest = s;
      }
      place(f, longest, tl, br, tr);
    }
  }
  atlas.texel_utilisation =
      0.5 * static_cast<double>(covered_half_squares) * side * side / (static_cast<double>(size) * size);
  return atlas;
}

Result<TexturedLevel> texture_level(const TriangleMesh& level, const std::vector<SurfacePoint>& origins,
                                    const TriangleMesh& base, const Atlas& atlas) {
  const std::size_t nb = base.faces.size();
  if (atlas.faces.size() != nb || nb == 0)
    return make_error(ErrorKind::invalid_input, "bake_bad_input", "the atlas is not the base mesh's");
  const std::size_t nf = level.faces.size();
  int k = 0;
  while ((nb << (2 * k)) < nf && k < 15) ++k;
  if ((nb << (2 * k)) != nf)
    return make_error(ErrorKind::invalid_input, "bake_bad_input",
                      "the level's face count is not base faces x 4^k");
  const std::size_t nv = level.positions.size();
  if (origins.size() < nv)
    return make_error(ErrorKind::invalid_input, "bake_bad_input", "fewer origins than level vertices");

  TexturedLevel out;
  out.mesh.faces.resize(nf);
  std::vector<std::uint32_t> first_copy(nv, kInvalidId), next_copy, copy_chart;
  next_copy.reserve(nv + nv / 8);
  copy_chart.reserve(nv + nv / 8);
  out.uv.reserve(nv + nv / 8);
  out.level_vertex.reserve(nv + nv / 8);
  for (FaceId t = 0; t < nf; ++t) {
    const FaceId f = static_cast<FaceId>(t >> (2 * k));
    const std::uint32_t chart = atlas.faces[f].chart;
    for (int i = 0; i < 3; ++i) {
      const VertexId v = level.faces[t][i];
      if (v >= nv)
        return make_error(ErrorKind::invalid_input, "bake_bad_input",
                          "a level face refers to a vertex that does not exist");
      std::uint32_t c = first_copy[v];
      while (c != kInvalidId && copy_chart[c] != chart) c = next_copy[c];
      if (c == kInvalidId) {
        std::array<double, 3> w;
        if (!origin_in_face(origins[v], f, base.faces[f], w))
          return make_error(ErrorKind::internal, "bake_bad_origin",
                            "level vertex " + std::to_string(v) + " has an origin outside its base face " +
                                std::to_string(f));
        c = static_cast<std::uint32_t>(out.uv.size());
        out.uv.push_back(atlas.uv(f, w));
        out.level_vertex.push_back(v);
        copy_chart.push_back(chart);
        next_copy.push_back(first_copy[v]);
        first_copy[v] = c;
      }
      out.mesh.faces[t][i] = c;
    }
  }
  const std::size_t copies = out.uv.size();
  // Normals of the unsplit level, so both sides of a chart seam shade alike.
  const std::vector<Vec3> normals = compute_vertex_normals(level);
  out.mesh.positions.resize(copies);
  out.mesh.normals.resize(copies);
  for (std::size_t c = 0; c < copies; ++c) {
    out.mesh.positions[c] = level.positions[out.level_vertex[c]];
    out.mesh.normals[c] = normals[out.level_vertex[c]];
  }

  // Tangents: the area-weighted dP/du (and dP/dv for the handedness) of the faces around each copy.
  std::vector<Vec3> du(copies), dv(copies);
  for (const Triangle& t : out.mesh.faces) {
    const Vec3 &p0 = out.mesh.positions[t[0]], &p1 = out.mesh.positions[t[1]], &p2 = out.mesh.positions[t[2]];
    const Vec2 &w0 = out.uv[t[0]], &w1 = out.uv[t[1]], &w2 = out.uv[t[2]];
    const Vec3 e1 = p1 - p0, e2 = p2 - p0;
    const Vec2 d1 = w1 - w0, d2 = w2 - w0;
    const double det = cross(d1, d2);
    if (!(std::abs(det) > 0)) continue;
    const Vec3 pu = (e1 * d2.y - e2 * d1.y) / det, pv = (e2 * d1.x - e1 * d2.x) / det;
    const double area = 0.5 * norm(cross(e1, e2));
    const Vec3 tu = normalized(pu) * area, tv = normalized(pv) * area;
    for (VertexId c : t) {
      du[c] += tu;
      dv[c] += tv;
    }
  }
  out.tangents.resize(copies);
  for (std::size_t c = 0; c < copies; ++c) {
    const Vec3 n = out.mesh.normals[c];
    Vec3 t = normalized(du[c] - n * dot(n, du[c]));
    if (squared_norm(t) == 0) {
      // No usable dP/du (isolated or fully degenerate faces): any unit vector perpendicular to n.
      const Vec3 axis = std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
      t = normalized(cross(axis, n));
      if (squared_norm(t) == 0) t = {1, 0, 0};
    }
    // glTF: bitangent = cross(normal, tangent) * w, pointing towards decreasing v (up in the image).
    const float w = dot(cross(n, t), dv[c]) > 0 ? -1.0f : 1.0f;
    out.tangents[c] = {static_cast<float>(t.x), static_cast<float>(t.y), static_cast<float>(t.z), w};
  }
  return out;
}

}  // namespace pdemesh
