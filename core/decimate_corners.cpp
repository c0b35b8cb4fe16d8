// Corners of the boundary that the base keeps (DecimateOptions::boundary_feature_deg): where an open
// boundary turns sharply at the scale of the shape, not of its triangles. The local turn between a
// vertex's two boundary edges (boundary_corner_deg) cannot tell a plane's corner from a scan's
// jagged hole; measured between chords reaching `scale` along the loop on either side, a corner
// keeps its angle while the jags average out, and of the vertices near one corner only the sharpest
// is kept.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "core/decimate_internal.h"

namespace pdemesh::decimate_detail {
namespace {

// The point at arc length s of a closed polyline with cumulative lengths `arc` (arc[0] = 0,
// arc[n] = the loop's length, the last segment closing the loop).
Vec3 point_at(const std::vector<Vec3>& p, const std::vector<double>& arc, double s) {
  const std::size_t n = p.size();
  const double length = arc[n];
  s = std::fmod(s, length);
  if (s < 0) s += length;
  const std::size_t i =
      static_cast<std::size_t>(std::upper_bound(arc.begin(), arc.end(), s) - arc.begin()) - 1;
  const std::size_t a = std::min(i, n - 1), b = (a + 1) % n;
  const double span = arc[a + 1] - arc[a];
  const double t = span > 0 ? (s - arc[a]) / span : 0.0;
  return p[a] * (1 - t) + p[b] * t;
}

}  // namespace

std::vector<std::uint8_t> boundary_feature_corners(const TriangleMesh& mesh, double turn_deg, double scale) {
  const std::size_t nv = mesh.positions.size();
  std::vector<std::uint8_t> keep;
  if (!(turn_deg > 0) || nv == 0 || !(scale >= 0)) return keep;
  // Runs before the Decimator checks its input: a face naming a vertex that does not exist leaves
  // the corners empty, and build() reports it.
  for (const Triangle& t : mesh.faces) {
    if (t[0] >= nv || t[1] >= nv || t[2] >= nv) return keep;
  }
  // Directed boundary edges: a face edge a -> b whose reverse no face has.
  std::unordered_map<std::uint64_t, std::uint32_t> directed;
  directed.reserve(mesh.faces.size() * 3);
  for (const Triangle& t : mesh.faces)
    for (int i = 0; i < 3; ++i) ++directed[(std::uint64_t{t[i]} << 32) | t[(i + 1) % 3]];
  constexpr VertexId kNone = kInvalidId;
  std::vector<VertexId> next(nv, kNone);
  std::vector<std::uint8_t> several(nv, 0);
  for (const Triangle& t : mesh.faces) {
    for (int i = 0; i < 3; ++i) {
      const VertexId a = t[i], b = t[(i + 1) % 3];
      if (directed.count((std::uint64_t{b} << 32) | a)) continue;
      if (next[a] != kNone) several[a] = 1;  // a non-manifold boundary vertex: left alone
      next[a] = b;
    }
  }
  const double cos_turn = std::cos(turn_deg * 3.14159265358979323846 / 180.0);
  std::vector<std::uint8_t> visited(nv, 0);
  std::vector<VertexId> loop;
  std::vector<Vec3> p;
  std::vector<double> arc, turn;
  for (VertexId s = 0; s < nv; ++s) {
    if (next[s] == kNone || visited[s] || several[s]) continue;
    loop.clear();
    bool closed = false;
    for (VertexId x = s; x != kNone && !visited[x] && !several[x]; x = next[x]) {
      visited[x] = 1;
      loop.push_back(x);
      if (next[x] == s) {
        closed = true;
        break;
      }
    }
    const std::size_t n = loop.size();
    if (!closed || n < 3) continue;
    p.resize(n);
    arc.assign(n + 1, 0.0);
    for (std::size_t i = 0; i < n; ++i) p[i] = mesh.positions[loop[i]];
    for (std::size_t i = 0; i < n; ++i) arc[i + 1] = arc[i] + distance(p[i], p[(i + 1) % n]);
    const double length = arc[n];
    if (!(length > 0)) continue;
    // At least two of the loop's mean edges, so a vertex's own edges never decide alone (a UV
    // sphere's open seam zigzags between pole copies at every segment: checker_sphere had 96
    // "corners"); at most an eighth of the loop, so a round hole turns by ~45 degrees over it while
    // a polygonal one keeps its corners' angles.
    const double reach = std::min(std::max(scale, 2 * length / static_cast<double>(n)), length / 8);
    turn.assign(n, 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 in = p[i] - point_at(p, arc, arc[i] - reach);
      const Vec3 out = point_at(p, arc, arc[i] + reach) - p[i];
      // A chord much shorter than its arc means the loop folds back there (a slit, or copies of a
      // UV sphere's pole vertex a rounding error apart): its direction says nothing.
      const double li = norm(in), lo = norm(out);
      if (!(li > 0.5 * reach && lo > 0.5 * reach)) continue;
      turn[i] = dot(in, out) / (li * lo);  // cosine: smaller is sharper
    }
    // The sharpest vertex within `reach` along the loop on either side (ties: the first).
    for (std::size_t i = 0; i < n; ++i) {
      if (turn[i] > cos_turn) continue;
      bool sharpest = true;
      for (int dir : {-1, 1}) {
        for (std::size_t k = 1; k < n && sharpest; ++k) {
          const std::size_t j = (i + n + static_cast<std::size_t>(dir) * k) % n;
          const double along = dir > 0 ? std::fmod(arc[j] - arc[i] + length, length)
                                       : std::fmod(arc[i] - arc[j] + length, length);
          if (along > reach) break;
          if (turn[j] < turn[i] || (turn[j] == turn[i] && j < i)) sharpest = false;
        }
      }
      if (!sharpest) continue;
      if (keep.empty()) keep.assign(nv, 0);
      keep[loop[i]] = 1;
    }
  }
  return keep;
}

}  // namespace pdemesh::decimate_detail
