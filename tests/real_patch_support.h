// Real patches for the PDE tests and benchmark: a k-ring disk cut out of a real mesh, split into
// three sides, parameterized by the project's mean value map; plus a brute-force point-to-patch
// distance for measuring how far a fitted surface is from it. Header-only (tests and bench share it).
#pragma once

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include "core/mesh.h"
#include "core/parameterize.h"
#include "core/patch.h"

namespace pdemesh::test {

// Faces within `rings` vertex rings of `seed`, as a PatchDisk, when that region is a disk (one
// boundary loop, Euler characteristic 1); nullopt otherwise.
inline std::optional<PatchDisk> ring_disk(const TriangleMesh& mesh, VertexId seed, int rings) {
  std::vector<std::vector<FaceId>> faces_of(mesh.vertex_count());
  for (FaceId f = 0; f < mesh.face_count(); ++f)
    for (VertexId v : mesh.faces[f]) faces_of[v].push_back(f);
  std::set<VertexId> frontier = {seed}, seen = {seed};
  std::set<FaceId> region;
  for (int r = 0; r < rings; ++r) {
    std::set<VertexId> next;
    for (VertexId v : frontier)
      for (FaceId f : faces_of[v]) {
        region.insert(f);
        for (VertexId w : mesh.faces[f])
          if (seen.insert(w).second) next.insert(w);
      }
    frontier = next;
  }
  std::map<VertexId, VertexId> local;
  PatchDisk disk;
  std::set<std::pair<VertexId, VertexId>> directed;
  for (FaceId f : region) {
    Triangle t;
    for (int i = 0; i < 3; ++i) {
      const VertexId g = mesh.faces[f][i];
      auto [it, inserted] = local.try_emplace(g, static_cast<VertexId>(disk.positions.size()));
      if (inserted) {
        disk.positions.push_back(mesh.positions[g]);
        disk.source_vertex.push_back(g);
      }
      t[i] = it->second;
    }
    disk.faces.push_back(t);
    for (int i = 0; i < 3; ++i) directed.insert({t[i], t[(i + 1) % 3]});
  }
  std::map<VertexId, VertexId> next_on_boundary;
  std::size_t undirected = 0;
  for (const auto& [a, b] : directed) {
    if (!directed.count({b, a})) {
      if (next_on_boundary.count(a)) return std::nullopt;  // boundary pinched at a vertex
      next_on_boundary[a] = b;
      ++undirected;
    } else if (a < b) {
      ++undirected;
    }
  }
  const long euler = static_cast<long>(disk.positions.size()) - static_cast<long>(undirected) +
                     static_cast<long>(disk.faces.size());
  if (euler != 1 || next_on_boundary.size() < 6) return std::nullopt;
  std::vector<VertexId> loop = {next_on_boundary.begin()->first};
  while (true) {
    const VertexId n = next_on_boundary.at(loop.back());
    if (n == loop.front()) break;
    loop.push_back(n);
    if (loop.size() > next_on_boundary.size()) return std::nullopt;
  }
  if (loop.size() != next_on_boundary.size()) return std::nullopt;  // more than one loop
  const std::size_t b = loop.size();
  const std::size_t corner[4] = {0, b / 3, 2 * b / 3, b};
  for (int s = 0; s < 3; ++s)
    for (std::size_t i = corner[s]; i <= corner[s + 1]; ++i) disk.sides[s].push_back(loop[i % b]);
  return disk;
}

inline double point_triangle_distance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  // Closest point by region tests on the barycentric coordinates (vertex, edge, face regions).
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return distance(p, a);
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return distance(p, b);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return distance(p, a + ab * (d1 / (d1 - d3)));
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return distance(p, c);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return distance(p, a + ac * (d2 / (d2 - d6)));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return distance(p, b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
  const double denom = 1.0 / (va + vb + vc);
  return distance(p, a + ab * (vb * denom) + ac * (vc * denom));
}

inline double distance_to_patch(const Vec3& p, const PatchDisk& disk) {
  double best = 1e300;
  for (const Triangle& t : disk.faces)
    best = std::min(
        best, point_triangle_distance(p, disk.positions[t[0]], disk.positions[t[1]], disk.positions[t[2]]));
  return best;
}

inline double patch_diagonal(const PatchDisk& disk) {
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const Vec3& p : disk.positions)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], p[c]);
      hi[c] = std::max(hi[c], p[c]);
    }
  return norm(hi - lo);
}

}  // namespace pdemesh::test
