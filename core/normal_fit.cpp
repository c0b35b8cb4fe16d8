#include "core/normal_fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/box3.h"
#include "core/parallel.h"
#include "core/stream_refine.h"

namespace pdemesh {

namespace {

constexpr int kLeafFaces = 4;
constexpr int kFoldSweeps = 4;

using Box = Box3;

// A bounding-volume hierarchy over the original's faces for segment queries (median splits).
class SegmentCaster {
 public:
  explicit SegmentCaster(const TriangleMesh& mesh) : mesh_(mesh) {
    order_.resize(mesh.face_count());
    std::iota(order_.begin(), order_.end(), 0u);
    centroid_.resize(mesh.face_count());
    for (std::size_t f = 0; f < mesh.face_count(); ++f) {
      const Triangle& t = mesh.faces[f];
      centroid_[f] = (mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.0;
    }
    if (!order_.empty()) build(0, order_.size());
  }

  struct Hit {
    double t = std::numeric_limits<double>::infinity();  // signed, along the direction
    bool found = false;
  };

  // The hit on o + t d, |t| <= reach, nearest t = aim, of a face whose normal has a positive dot
  // product with d.
  Hit nearest_facing(const Vec3& o, const Vec3& d, double reach, double aim) const {
    Hit best;
    if (nodes_.empty()) return best;
    std::vector<std::uint32_t> stack{0};
    while (!stack.empty()) {
      const Node& n = nodes_[stack.back()];
      stack.pop_back();
      const double gap = best.found ? std::abs(best.t - aim) : 2 * reach;
      if (!overlaps_segment(n.box, o, d, std::max(-reach, aim - gap), std::min(reach, aim + gap))) continue;
      if (n.count > 0) {
        for (std::uint32_t i = n.first; i < n.first + n.count; ++i)
          intersect(order_[i], o, d, reach, aim, best);
      } else {
        stack.push_back(n.first);
        stack.push_back(n.first + 1);
      }
    }
    return best;
  }

 private:
  struct Node {
    Box box;
    std::uint32_t first = 0, count = 0;  // leaf: faces order_[first..+count); inner: children first, first+1
  };

  void build(std::size_t root_begin, std::size_t root_end) {
    struct Job {
      std::uint32_t node;
      std::size_t begin, end;
    };
    nodes_.push_back({});
    std::vector<Job> jobs{{0, root_begin, root_end}};
    while (!jobs.empty()) {
      const Job j = jobs.back();
      jobs.pop_back();
      Box box, cbox;
      for (std::size_t i = j.begin; i < j.end; ++i) {
        const Triangle& t = mesh_.faces[order_[i]];
        for (int c = 0; c < 3; ++c) box.add(mesh_.positions[t[c]]);
        cbox.add(centroid_[order_[i]]);
      }
      nodes_[j.node].box = box;
      if (j.end - j.begin <= kLeafFaces) {
        nodes_[j.node].first = static_cast<std::uint32_t>(j.begin);
        nodes_[j.node].count = static_cast<std::uint32_t>(j.end - j.begin);
        continue;
      }
      const Vec3 ext = cbox.hi - cbox.lo;
      const int axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : (ext.y >= ext.z ? 1 : 2);
      const std::size_t mid = (j.begin + j.end) / 2;
      std::nth_element(
          order_.begin() + static_cast<std::ptrdiff_t>(j.begin),
          order_.begin() + static_cast<std::ptrdiff_t>(mid),
          order_.begin() + static_cast<std::ptrdiff_t>(j.end),
          [&](std::uint32_t x, std::uint32_t y) { return centroid_[x][axis] < centroid_[y][axis]; });
      const auto left = static_cast<std::uint32_t>(nodes_.size());
      nodes_.push_back({});
      nodes_.push_back({});
      nodes_[j.node].first = left;
      nodes_[j.node].count = 0;
      jobs.push_back({left, j.begin, mid});
      jobs.push_back({left + 1, mid, j.end});
    }
  }

  // Slab test of the segment o + t d, t in [t0, t1], against the box.
  static bool overlaps_segment(const Box& b, const Vec3& o, const Vec3& d, double t0, double t1) {
    if (t0 > t1) return false;
    for (int c = 0; c < 3; ++c) {
      if (std::abs(d[c]) < 1e-300) {
        if (o[c] < b.lo[c] || o[c] > b.hi[c]) return false;
        continue;
      }
      double ta = (b.lo[c] - o[c]) / d[c], tb = (b.hi[c] - o[c]) / d[c];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) return false;
    }
    return true;
  }

  void intersect(std::uint32_t f, const Vec3& o, const Vec3& d, double reach, double aim, Hit& best) const {
    const Triangle& t = mesh_.faces[f];
    const Vec3& p0 = mesh_.positions[t[0]];
    const Vec3 e1 = mesh_.positions[t[1]] - p0, e2 = mesh_.positions[t[2]] - p0;
    if (!(dot(cross(e1, e2), d) > 0)) return;  // faces away (or degenerate)
    const Vec3 pv = cross(d, e2);
    const double det = dot(e1, pv);
    if (!(std::abs(det) > 0)) return;
    const double inv = 1.0 / det;
    const Vec3 tv = o - p0;
    const double u = dot(tv, pv) * inv;
    // A hair of slack so a line through an edge or vertex is not lost between two faces.
    constexpr double kSlack = 1e-9;
    if (u < -kSlack || u > 1 + kSlack) return;
    const Vec3 qv = cross(tv, e1);
    const double v = dot(d, qv) * inv;
    if (v < -kSlack || u + v > 1 + kSlack) return;
    const double s = dot(e2, qv) * inv;
    if (std::abs(s) > reach || (best.found && std::abs(s - aim) >= std::abs(best.t - aim))) return;
    best.t = s;
    best.found = true;
  }

  const TriangleMesh& mesh_;
  std::vector<std::uint32_t> order_;
  std::vector<Vec3> centroid_;
  std::vector<Node> nodes_;
};

}  // namespace

Result<NormalFitResult> normal_fit_levels(std::vector<TriangleMesh>& levels, const TriangleMesh& original,
                                          const NormalFitOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  NormalFitResult result;
  if (levels.size() < 2) return result;
  const SegmentCaster caster(original);

  std::vector<Vec3> positions = levels.back().positions;
  const std::vector<Vec3> surface = positions;  // the fallbacks
  for (std::size_t k = 1; k < levels.size(); ++k) {
    if (options.cancel && options.cancel->load())
      return make_error(ErrorKind::canceled, "canceled", "canceled");
    const TriangleMesh& coarse = levels[k - 1];
    const TriangleMesh& fine = levels[k];
    const std::size_t nc = coarse.vertex_count(), nf = fine.vertex_count();
    Result<std::vector<RefineStencil>> stencils = refine_stencils(coarse.faces, nc, fine.faces, nf);
    if (!stencils) return stencils.error();
    NormalFitLevel figures;
    figures.level = static_cast<int>(k);
    figures.new_vertices = nf - nc;
    std::vector<char> placed(nf - nc, 0);
    parallel_for(
        nf - nc, options.threads,
        [&](std::size_t i) {
          const RefineStencil& s = (*stencils)[i];
          const PredictedFrame f = predict_refined(s, positions);
          const double reach = options.reach * distance(positions[s.v[0]], positions[s.v[1]]);
          // The hit nearest the surface fit's point along the line: the parameterization keeps the
          // samples spread, where the hit nearest the prediction lets them drift level after level.
          const double aim = dot(surface[nc + i] - f.prediction, f.normal);
          const SegmentCaster::Hit hit = caster.nearest_facing(f.prediction, f.normal, reach, aim);
          if (!hit.found) return;
          const Vec3 p = f.prediction + f.normal * hit.t;
          if (options.max_slide > 0 && distance(p, surface[nc + i]) >
                                           options.max_slide * distance(positions[s.v[0]], positions[s.v[1]]))
            return;
          positions[nc + i] = p;
          placed[i] = 1;
        },
        256);
    // Coarse faces whose children turned: their new vertices back to the surface fit.
    for (int sweep = 0; sweep < kFoldSweeps; ++sweep) {
      std::size_t reverted = 0;
      for (std::size_t t = 0; t < coarse.face_count(); ++t) {
        const Triangle& c = coarse.faces[t];
        const Vec3 n = cross(positions[c[1]] - positions[c[0]], positions[c[2]] - positions[c[0]]);
        bool turned = false;
        for (int child = 0; child < 4 && !turned; ++child) {
          const Triangle& ch = fine.faces[4 * t + child];
          const Vec3 m = cross(positions[ch[1]] - positions[ch[0]], positions[ch[2]] - positions[ch[0]]);
          turned = !(dot(m, n) > 0);
        }
        if (!turned) continue;
        const Triangle& mid = fine.faces[4 * t + 3];
        for (VertexId v : mid) {
          if (placed[v - nc] != 1) continue;
          positions[v] = surface[v];
          placed[v - nc] = 2;
          ++reverted;
        }
      }
      if (reverted == 0) break;
    }
    for (char p : placed) {
      figures.on_line += p == 1;
      figures.missed += p == 0;
      figures.folded += p == 2;
    }
    result.levels.push_back(figures);
  }
  for (TriangleMesh& level : levels) {
    const std::size_t n = level.vertex_count();
    std::copy(positions.begin(), positions.begin() + static_cast<std::ptrdiff_t>(n), level.positions.begin());
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace pdemesh
