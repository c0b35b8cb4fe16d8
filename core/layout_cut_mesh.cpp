// The cut mesh's edits that are not on the hot paths of the searches (layout_internal.h): building
// the adjacency, undoing a candidate path, locating and inserting a split point.
#include "core/layout_internal.h"

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <utility>
#include <vector>

namespace pdemesh::layout_detail {

Status CutMesh::build(std::vector<Vec3> positions, const std::vector<Triangle>& faces) {
  pos = std::move(positions);
  tri = faces;
  const std::size_t nv = pos.size();
  const std::size_t nh = tri.size() * 3;
  opp.assign(nh, kNone);
  label.assign(nh, -1);
  parent.resize(tri.size());
  std::iota(parent.begin(), parent.end(), FaceId{0});
  vface.assign(nv, kNone);
  blocked.assign(nv, 0);
  std::vector<std::uint32_t> start(nv + 1, 0);
  for (std::size_t f = 0; f < tri.size(); ++f) {
    for (int i = 0; i < 3; ++i) {
      const VertexId v = tri[f][i];
      if (v >= nv)
        return make_error(ErrorKind::invalid_input, "layout_bad_input",
                          "a face refers to a vertex that does not exist");
      ++start[v + 1];
    }
    if (tri[f][0] == tri[f][1] || tri[f][1] == tri[f][2] || tri[f][0] == tri[f][2])
      return make_error(ErrorKind::invalid_input, "layout_bad_input", "a face repeats a vertex");
  }
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<std::uint32_t> out(nh);
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (std::uint32_t h = 0; h < nh; ++h) out[fill[src(h)]++] = h;
  for (std::uint32_t h = 0; h < nh; ++h) {
    const VertexId u = src(h), v = dst(h);
    for (std::uint32_t k = start[u]; k < start[u + 1]; ++k) {
      if (out[k] != h && dst(out[k]) == v)
        return make_error(
            ErrorKind::invalid_input, "layout_non_manifold",
            "an edge is used twice in the same direction (non-manifold edge or inconsistent orientation)");
    }
    for (std::uint32_t k = start[v]; k < start[v + 1]; ++k) {
      if (dst(out[k]) == u) {
        opp[h] = out[k];
        break;
      }
    }
    vface[u] = h / 3;
  }
  std::vector<Spoke> sp;
  for (VertexId v = 0; v < nv; ++v) {
    if (vface[v] == kNone) continue;
    bool boundary = false;
    spokes(v, sp, &boundary);
    const std::size_t faces_seen = boundary ? sp.size() - 1 : sp.size();
    if (faces_seen != start[v + 1] - start[v])
      return make_error(ErrorKind::invalid_input, "layout_non_manifold",
                        "a vertex has more than one fan of faces (non-manifold vertex)");
  }
  return Status::success();
}

void CutMesh::rollback() {
  for (auto it = jfaces.rbegin(); it != jfaces.rend(); ++it) {
    tri[it->f] = it->t;
    for (int i = 0; i < 3; ++i) {
      opp[3 * it->f + i] = it->o[i];
      label[3 * it->f + i] = it->l[i];
    }
  }
  for (auto it = jvface.rbegin(); it != jvface.rend(); ++it) vface[it->first] = it->second;
  for (VertexId v : jblocked) blocked[v] = 0;
  for (VertexId v : junblocked) blocked[v] = 1;
  tri.resize(mark_faces);
  opp.resize(3 * mark_faces);
  label.resize(3 * mark_faces);
  parent.resize(mark_faces);
  pos.resize(mark_vertices);
  vface.resize(mark_vertices);
  blocked.resize(mark_vertices);
  if (!loc.empty()) loc.resize(mark_vertices);
  if (!cell.empty()) cell.resize(mark_vertices);
  journal_on = false;
}

Location CutMesh::location_on(std::uint32_t h, double s) const {
  const Location& lu = loc[src(h)];
  const Location& lv = loc[dst(h)];
  VertexId ea = kNone, eb = kNone;
  if (lu.kind == Location::Kind::edge) {
    ea = lu.a;
    eb = lu.b;
  } else if (lv.kind == Location::Kind::edge) {
    ea = lv.a;
    eb = lv.b;
  } else if (lu.kind == Location::Kind::vertex && lv.kind == Location::Kind::vertex) {
    ea = std::min(lu.a, lv.a);
    eb = std::max(lu.a, lv.a);
  }
  auto param = [&](const Location& l) -> double {
    if (l.kind == Location::Kind::vertex) return l.a == ea ? 0.0 : (l.a == eb ? 1.0 : -1.0);
    if (l.kind == Location::Kind::edge && l.a == ea && l.b == eb) return l.t;
    return -1.0;
  };
  Location r;
  if (ea != kNone) {
    const double tu = param(lu), tv = param(lv);
    if (tu >= 0 && tv >= 0) {
      r.kind = Location::Kind::edge;
      r.a = ea;
      r.b = eb;
      r.t = (1 - s) * tu + s * tv;
      return r;
    }
  }
  const FaceId f = parent[h / 3];
  const auto bu = bary_in(f, lu), bv = bary_in(f, lv);
  r.kind = Location::Kind::face;
  r.face = f;
  for (int k = 0; k < 3; ++k) r.bary[k] = (1 - s) * bu[k] + s * bv[k];
  return r;
}

VertexId CutMesh::split_edge(std::uint32_t h, double s) {
  const VertexId m = static_cast<VertexId>(pos.size());
  const VertexId u = src(h), v = dst(h);
  pos.push_back(pos[u] * (1 - s) + pos[v] * s);
  if (!loc.empty()) loc.push_back(location_on(h, s));
  if (!cell.empty()) cell.push_back(s < 0.5 ? cell[u] : cell[v]);
  blocked.push_back(0);
  vface.push_back(kNone);
  const std::uint32_t g = opp[h];
  const std::int32_t lab = label[h];

  const FaceId f1 = h / 3;
  const std::uint32_t i = h % 3;
  const VertexId w = tri[f1][(i + 2) % 3];
  const std::uint32_t h1_vw = 3 * f1 + (i + 1) % 3;
  const std::uint32_t o_vw = opp[h1_vw];
  const std::int32_t l_vw = label[h1_vw];
  touch(f1);
  const FaceId f1n = static_cast<FaceId>(tri.size());
  tri.push_back(Triangle{m, v, w});
  opp.insert(opp.end(), {kNone, o_vw, h1_vw});
  label.insert(label.end(), {lab, l_vw, -1});
  parent.push_back(parent[f1]);
  tri[f1][(i + 1) % 3] = m;  // f1 = (u, m, w)
  opp[h1_vw] = 3 * f1n + 2;
  label[h1_vw] = -1;
  if (o_vw != kNone) {
    touch(o_vw / 3);
    opp[o_vw] = 3 * f1n + 1;
  }
  set_vface(m, f1);
  if (vface[v] == f1) set_vface(v, f1n);

  if (g != kNone) {
    const FaceId f2 = g / 3;
    const std::uint32_t j = g % 3;
    const VertexId z = tri[f2][(j + 2) % 3];
    const std::uint32_t h2_uz = 3 * f2 + (j + 1) % 3;
    const std::uint32_t o_uz = opp[h2_uz];
    const std::int32_t l_uz = label[h2_uz];
    touch(f2);
    const FaceId f2n = static_cast<FaceId>(tri.size());
    tri.push_back(Triangle{m, u, z});
    opp.insert(opp.end(), {h, o_uz, h2_uz});
    label.insert(label.end(), {lab, l_uz, -1});
    parent.push_back(parent[f2]);
    tri[f2][(j + 1) % 3] = m;  // f2 = (v, m, z)
    opp[h2_uz] = 3 * f2n + 2;
    label[h2_uz] = -1;
    if (o_uz != kNone) {
      touch(o_uz / 3);
      opp[o_uz] = 3 * f2n + 1;
    }
    // h (u -> m) pairs with f2n's m -> u; g (v -> m) pairs with f1n's m -> v.
    opp[h] = 3 * f2n;
    opp[g] = 3 * f1n;
    opp[3 * f1n] = g;
    if (vface[u] == f2) set_vface(u, f1);
  } else {
    opp[h] = kNone;
    opp[3 * f1n] = kNone;
  }
  return m;
}

}  // namespace pdemesh::layout_detail
