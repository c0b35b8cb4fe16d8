// Level metrics: sampled two-sided distance (after Metro: P. Cignoni, C. Rocchini, R. Scopigno,
// "Metro: measuring error on simplified surfaces", CGF 17, 1998), exact point-triangle distance
// (the Voronoi-region case analysis of C. Ericson, "Real-Time Collision Detection", §5.1.5) over a
// median-split AABB tree, triangle quality Q (paper eq. 6) and normal deviation.
#include "core/metrics.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <numbers>
#include <optional>
#include <thread>
#include <vector>

#include "core/box3.h"
#include "core/huge_pages.h"

namespace pdemesh {

namespace {

// Triangles per BVH leaf: most leaf triangles are rejected by one plane-distance test, so larger
// leaves than usual pay: 8 was ~20 % faster than 4 and ~7 % faster than 16 (bench_metrics).
constexpr std::uint32_t kLeafSize = 8;

using Box = Box3;

// 48 bytes: the plane (the lower bound most leaf triangles stop at) in place, the corners by
// index. Storing the corners too (112 bytes) cost the dragon's 3.7M-face level 400 MB of fresh
// pages per measurement, and page faults were a third of its build time.
struct Tri {
  Vec3 normal;                // unit; zero when degenerate (a zero plane never rejects)
  double offset;              // dot(normal, corner 0)
  std::array<VertexId, 3> v;  // corners in the mesh
  std::uint32_t degenerate;   // zero area: handled as three segments
};

Vec3 closest_on_segment(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = dot(ab, ab);
  const double t = len2 > 0 ? std::clamp(dot(p - a, ab) / len2, 0.0, 1.0) : 0.0;
  return a + ab * t;
}

// Closest point of triangle (a, b, c) to p, by the region of p (vertex, edge or face region).
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, bool degenerate) {
  if (degenerate) {
    const Vec3 q0 = closest_on_segment(p, a, b), q1 = closest_on_segment(p, b, c),
               q2 = closest_on_segment(p, c, a);
    const double d0 = squared_norm(p - q0), d1 = squared_norm(p - q1), d2 = squared_norm(p - q2);
    return d0 <= d1 && d0 <= d2 ? q0 : (d1 <= d2 ? q1 : q2);
  }
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
    return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  }
  const double inv = 1.0 / (va + vb + vc);
  return a + ab * (vb * inv) + ac * (vc * inv);
}

struct Hit {
  double squared_distance = std::numeric_limits<double>::infinity();
  std::uint32_t triangle = kInvalidId;  // index into Bvh::tris (leaf order)
};

// The trees' arrays are on huge pages from 2 MiB up (core/huge_pages.h): first-touch page faults
// (4 KiB each, slow in this VM) were a third of the dragon level 4's tree build.
template <class T>
using HugeVector = HugePageVector<T, kHugePageBytes>;

// Below this many faces one thread builds a whole tree, overlapped with other queries; above it
// the two halves below the root are built on two threads before any query (bunny_hr's 205k-face
// level 5 and the dragon's levels 2-4).
constexpr std::size_t kParallelBuildFaces = 100000;

class Bvh {
 public:
  // Median split on the longest axis of the centroids' extent (balanced for any mesh), boxes
  // filled bottom-up in one pass. A Morton-order (linear) BVH built 3x faster but made queries
  // ~2x slower on a 240k-face level, a bad trade since queries dominate. The two halves below the
  // root are built on two threads when `threads` > 1 (large levels: the build is then no longer
  // the longest task of a measurement). `mesh` must outlive the tree (corners are read from it).
  Bvh(const TriangleMesh& mesh, double degenerate_doubled_area, int threads = 1)
      : positions_(&mesh.positions) {
    const std::size_t n = mesh.faces.size();
    if (n == 0) return;
    // Centroids travel with their face ids, so the median splits move contiguous records
    // instead of comparing through an index into a centroid array (random reads: on 3.7M faces
    // that made the build 4 s).
    HugeVector<Item> items(n);
    for (std::size_t f = 0; f < n; ++f) {
      const Triangle& t = mesh.faces[f];
      items[f].centre = (mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.0;
      items[f].face = static_cast<std::uint32_t>(f);
    }
    const auto count = static_cast<std::uint32_t>(n);
    if (threads > 1 && n > kParallelBuildFaces) {
      const std::uint32_t half = split(items, 0, count);
      HugeVector<Node> right;
      std::thread helper([&] { right = build_range(items, half, count - half); });
      HugeVector<Node> left = build_range(items, 0, half);
      helper.join();
      nodes_.reserve(1 + left.size() + right.size());
      nodes_.push_back({});
      nodes_[0].first = 1;
      nodes_[0].count = 0;
      // Children must be adjacent (right = left + 1): the two subtree roots go first.
      append_subtree(left, right);
    } else {
      nodes_ = build_range(items, 0, count);
    }
    tris_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Triangle& t = mesh.faces[items[i].face];
      const Vec3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
      const Vec3 normal = cross(b - a, c - a);
      const bool degenerate = !(norm(normal) > degenerate_doubled_area);
      const Vec3 unit_normal = degenerate ? Vec3{} : normalized(normal);
      tris_[i] = {unit_normal, degenerate ? 0.0 : dot(unit_normal, a), t, degenerate ? 1u : 0u};
    }
    fill_boxes();
  }

  bool empty() const { return tris_.empty(); }
  const Tri& triangle(std::uint32_t i) const { return tris_[i]; }

  // The mesh's vertices in the order their faces have in the tree (spatially coherent, so the
  // previous answer is a good hint for the next query); unused vertices are left out.
  std::vector<VertexId> vertex_order(std::size_t vertex_count) const {
    std::vector<VertexId> out;
    out.reserve(vertex_count);
    std::vector<bool> seen(vertex_count, false);
    for (const Tri& t : tris_) {
      for (VertexId v : t.v) {
        if (!seen[v]) {
          seen[v] = true;
          out.push_back(v);
        }
      }
    }
    return out;
  }

  // Nearest triangle to p. `hint` (a previous answer for a nearby point) gives an initial upper
  // bound, which prunes most of the tree when queries come in spatially coherent order.
  Hit closest(const Vec3& p, std::uint32_t hint) const {
    Hit best;
    if (hint < tris_.size()) {
      best.squared_distance = triangle_distance2(p, tris_[hint]);
      best.triangle = hint;
    }
    search<false>(p, best);
    return best;
  }

  // Whether some triangle is closer to p than sqrt(bound2), stopping at the first one found: a
  // point that cannot raise a maximum needs no exact distance. `hint` is tried first and becomes
  // the triangle found.
  bool closer_than(const Vec3& p, double bound2, std::uint32_t& hint) const {
    if (hint < tris_.size() && triangle_distance2(p, tris_[hint]) < bound2) return true;
    Hit best;
    best.squared_distance = bound2;
    search<true>(p, best);
    if (best.triangle == kInvalidId) return false;
    hint = best.triangle;
    return true;
  }

 private:
  struct Node {
    Box box;
    std::uint32_t first = 0;  // leaf: first triangle; inner: left child (right = first + 1)
    std::uint32_t count = 0;  // triangles in a leaf; 0 for an inner node
  };

  double triangle_distance2(const Vec3& p, const Tri& t) const {
    const std::vector<Vec3>& x = *positions_;
    return squared_norm(p - closest_on_triangle(p, x[t.v[0]], x[t.v[1]], x[t.v[2]], t.degenerate != 0));
  }

  struct Item {
    Vec3 centre;
    std::uint32_t face;
  };

  // Partitions items[first, first + count) at the median of the longest centroid axis; returns
  // the size of the lower half.
  static std::uint32_t split(HugeVector<Item>& items, std::uint32_t first, std::uint32_t count) {
    Box centres;
    for (std::uint32_t i = first; i < first + count; ++i) centres.add(items[i].centre);
    int axis = 0;
    const Vec3 extent = centres.hi - centres.lo;
    if (extent.y > extent[axis]) axis = 1;
    if (extent.z > extent[axis]) axis = 2;
    const std::uint32_t half = count / 2;
    const auto begin = items.begin() + first, middle = begin + half, end = begin + count;
    if (axis == 0) {
      std::nth_element(begin, middle, end,
                       [](const Item& x, const Item& y) { return x.centre.x < y.centre.x; });
    } else if (axis == 1) {
      std::nth_element(begin, middle, end,
                       [](const Item& x, const Item& y) { return x.centre.y < y.centre.y; });
    } else {
      std::nth_element(begin, middle, end,
                       [](const Item& x, const Item& y) { return x.centre.z < y.centre.z; });
    }
    return half;
  }

  // The subtree of items[first, first + count), root at index 0 of the result (boxes not filled).
  static HugeVector<Node> build_range(HugeVector<Item>& items, std::uint32_t first, std::uint32_t count) {
    HugeVector<Node> nodes;
    nodes.reserve(2 * (count / kLeafSize) + 2);
    struct Work {
      std::uint32_t node, first, count;
    };
    std::vector<Work> stack = {{0, first, count}};
    nodes.push_back({});
    while (!stack.empty()) {
      const Work w = stack.back();
      stack.pop_back();
      if (w.count <= kLeafSize) {
        nodes[w.node].first = w.first;
        nodes[w.node].count = w.count;
        continue;
      }
      const std::uint32_t half = split(items, w.first, w.count);
      const auto left = static_cast<std::uint32_t>(nodes.size());
      nodes.push_back({});
      nodes.push_back({});
      nodes[w.node].first = left;
      nodes[w.node].count = 0;
      stack.push_back({left, w.first, half});
      stack.push_back({left + 1, w.first + half, w.count - half});
    }
    return nodes;
  }

  // nodes_ = [root]; appends both subtree roots at 1 and 2, then the rest of each subtree, with
  // inner-node child indices moved to their new places.
  void append_subtree(const HugeVector<Node>& left, const HugeVector<Node>& right) {
    // New index of old index i > 0 of the left subtree: 2 + i; of the right: 2 + (left - 1) + i.
    const auto left_base = static_cast<std::uint32_t>(2);
    const auto right_base = static_cast<std::uint32_t>(2 + left.size() - 1);
    auto moved = [](Node node, std::uint32_t base) {
      if (node.count == 0) node.first += base;
      return node;
    };
    nodes_.push_back(moved(left[0], left_base));
    nodes_.push_back(moved(right[0], right_base));
    for (std::size_t i = 1; i < left.size(); ++i) nodes_.push_back(moved(left[i], left_base));
    for (std::size_t i = 1; i < right.size(); ++i) nodes_.push_back(moved(right[i], right_base));
  }

  // Children are always after their parent: fill from the back.
  void fill_boxes() {
    const std::vector<Vec3>& x = *positions_;
    for (std::size_t i = nodes_.size(); i-- > 0;) {
      Node& node = nodes_[i];
      if (node.count > 0) {
        for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
          for (VertexId v : tris_[k].v) node.box.add(x[v]);
        }
      } else {
        node.box.add(nodes_[node.first].box);
        node.box.add(nodes_[node.first + 1].box);
      }
    }
  }

  // Depth-first, nearer child first; with kAny, returns at the first triangle closer than best.
  template <bool kAny>
  void search(const Vec3& p, Hit& best) const {
    // Entries carry their box distance, computed once when pushed.
    struct Entry {
      std::uint32_t node;
      double d2;
    };
    Entry stack[64];
    int top = 0;
    stack[top++] = {0, nodes_[0].box.squared_distance(p)};
    while (top > 0) {
      const Entry e = stack[--top];
      if (e.d2 >= best.squared_distance) continue;
      const Node& node = nodes_[e.node];
      if (node.count > 0) {
        for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
          const Tri& t = tris_[i];
          // The distance to the plane is a lower bound: most leaf triangles stop here.
          const double h = dot(p, t.normal) - t.offset;
          if (h * h >= best.squared_distance) continue;
          const double d2 = triangle_distance2(p, t);
          if (d2 < best.squared_distance) {
            best.squared_distance = d2;
            best.triangle = i;
            if (kAny) return;
          }
        }
        continue;
      }
      const std::uint32_t l = node.first, r = node.first + 1;
      const double dl = nodes_[l].box.squared_distance(p), dr = nodes_[r].box.squared_distance(p);
      // Push the farther child first so the nearer one is searched first.
      if (dl <= dr) {
        if (dr < best.squared_distance) stack[top++] = {r, dr};
        if (dl < best.squared_distance) stack[top++] = {l, dl};
      } else {
        if (dl < best.squared_distance) stack[top++] = {l, dl};
        if (dr < best.squared_distance) stack[top++] = {r, dr};
      }
    }
  }

  const std::vector<Vec3>* positions_ = nullptr;
  HugeVector<Node> nodes_;
  HugeVector<Tri> tris_;
};

// Deterministic per-sample random numbers (splitmix64 of seed and index): the samples do not
// depend on the number of threads.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
double unit(std::uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

// Area-weighted samples of one mesh, generated on demand: sample i (of n) lies in the face whose
// cumulative-area interval holds (i + jitter) / n of the total (stratified, so faces are visited
// in order and consecutive samples are close), uniformly inside that face.
class Sampler {
 public:
  Sampler(const TriangleMesh& mesh, std::size_t count, std::uint64_t seed)
      : mesh_(mesh), count_(count), seed_(seed) {
    cumulative_.resize(mesh.faces.size() + 1, 0.0);
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      const Triangle& t = mesh.faces[f];
      cumulative_[f + 1] =
          cumulative_[f] + triangle_area(mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]]);
    }
    if (!(cumulative_.back() > 0)) count_ = 0;  // no area to sample: vertices only
  }
  std::size_t count() const { return count_; }

  // Face holding the cumulative area `target`, searching forward from `face`.
  std::size_t face_at(double target, std::size_t face) const {
    if (face >= mesh_.faces.size() || cumulative_[face] > target) {
      face = static_cast<std::size_t>(std::upper_bound(cumulative_.begin(), cumulative_.end(), target) -
                                      cumulative_.begin());
      face = face > 0 ? face - 1 : 0;
    }
    while (face + 1 < mesh_.faces.size() && cumulative_[face + 1] <= target) ++face;
    return std::min(face, mesh_.faces.size() - 1);
  }

  // Sample i: its face (searched from the given one) and barycentric weights of corners 1 and 2.
  void locate(std::size_t i, std::size_t& face, double& w1, double& w2) const {
    const std::uint64_t h = mix(seed_ ^ mix(i));
    const double jitter = unit(h), r1 = unit(mix(h)), r2 = unit(mix(h ^ 0x5851F42D4C957F2Dull));
    const double target =
        (static_cast<double>(i) + jitter) / static_cast<double>(count_) * cumulative_.back();
    face = face_at(target, face);
    const double s = std::sqrt(r1);
    w1 = s * (1.0 - r2);
    w2 = s * r2;
  }

  Vec3 point(std::size_t face, double w1, double w2) const {
    const Triangle& t = mesh_.faces[face];
    return mesh_.positions[t[0]] * (1.0 - w1 - w2) + mesh_.positions[t[1]] * w1 + mesh_.positions[t[2]] * w2;
  }

 private:
  const TriangleMesh& mesh_;
  std::size_t count_;
  std::uint64_t seed_;
  std::vector<double> cumulative_;
};

struct SideStats {
  double max = 0;          // squared until finished
  double sum_squares = 0;  // over the area-weighted samples
  std::size_t samples = 0;
  std::size_t vertices = 0;
};

struct NormalStats {
  double sum = 0, max = 0;
  std::size_t count = 0;
};

// Queries are cut into chunks of consecutive points (consecutive points are close, so each
// chunk keeps the BVH hint warm) that the threads take in order from a shared counter: threads
// stay balanced whatever each query costs. Per-chunk results are reduced in chunk order, so the
// figures do not depend on the thread count or on timing.
constexpr std::size_t kChunk = 4096;

struct Job {
  std::size_t count = 0;  // queries (or work items)
  std::function<void(std::size_t chunk, std::size_t begin, std::size_t end)> run;
  std::size_t chunk_size = kChunk;
  std::size_t chunks() const { return (count + chunk_size - 1) / chunk_size; }
};

// Runs all chunks of `jobs` on `threads` threads; `helper_first` runs first on the second thread
// (work that can overlap the first queries).
void run_jobs(const std::vector<Job>& jobs, int threads, const std::function<void()>& helper_first) {
  std::vector<std::size_t> first_chunk(jobs.size() + 1, 0);
  for (std::size_t j = 0; j < jobs.size(); ++j) first_chunk[j + 1] = first_chunk[j] + jobs[j].chunks();
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    std::size_t job = 0;
    for (std::size_t c = next++; c < first_chunk.back(); c = next++) {
      while (c >= first_chunk[job + 1]) ++job;
      const std::size_t local = c - first_chunk[job];
      const std::size_t begin = local * jobs[job].chunk_size;
      jobs[job].run(local, begin, std::min(begin + jobs[job].chunk_size, jobs[job].count));
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) {
    pool.emplace_back([&, w] {
      if (w == 1 && helper_first) helper_first();
      work();
    });
  }
  if (threads == 1 && helper_first) helper_first();
  work();
  for (auto& t : pool) t.join();
}

// A sample with a large distance, kept as a starting point for the local search of the maximum.
struct TopSample {
  double squared_distance = -1;
  std::size_t index = 0;
  std::size_t face = 0;
  double w1 = 0, w2 = 0;
};
// Largest samples kept per chunk of kSampleChunk samples (on distinct faces): enough to give each
// chunk's separate peaks a start; the global pick then takes MetricsOptions::refine_maxima of them.
// Smaller chunks than kChunk so that even 10k samples offer ~80 starts.
constexpr std::size_t kSampleChunk = 1024;
constexpr std::size_t kTopPerChunk = 8;
// Pattern search in barycentric coordinates: the first step is 1/8 of the face, halved until
// 1/4096 (a position error below 0.03 % of the face, which bounds the distance error the same).
constexpr double kClimbFirstStep = 0.125;
constexpr double kClimbLastStep = 1.0 / 4096;
constexpr int kClimbMaxIterations = 64;

void keep_top(std::array<TopSample, kTopPerChunk>& top, const TopSample& s) {
  for (TopSample& t : top) {
    if (t.squared_distance >= 0 && t.face == s.face) {
      if (s.squared_distance > t.squared_distance) t = s;
      std::sort(top.begin(), top.end(), [](const TopSample& x, const TopSample& y) {
        return x.squared_distance > y.squared_distance;
      });
      return;
    }
  }
  if (s.squared_distance <= top.back().squared_distance) return;
  top.back() = s;
  std::sort(top.begin(), top.end(),
            [](const TopSample& x, const TopSample& y) { return x.squared_distance > y.squared_distance; });
}

// One-sided distances from `from` to the surface in `to`, in three passes: the area-weighted
// samples (exact distances: RMS and max), a local search for a larger distance around the largest
// samples (max only), and the vertices (max only: a vertex is measured exactly only when the
// tree cannot show it closer than the maximum so far, so the maximum is the same as measuring
// every vertex exactly).
class OneSide {
 public:
  // `vertex_order`: the vertices to measure, in a spatially coherent order (read when the
  // vertices job is made).
  OneSide(const TriangleMesh& from, const MetricsOptions& options, std::uint64_t seed,
          const std::vector<VertexId>* const& vertex_order, bool include_vertices)
      : from_(from),
        sampler_(from, options.samples_per_side, seed),
        samples_(sampler_.count()),
        include_vertices_(include_vertices),
        vertex_order_(vertex_order),
        refine_(options.refine_maxima) {}

  // `to` is read when the job runs, so it may be built after the job is made.
  Job samples_job(const Bvh* const& to) {
    part_.assign((samples_ + kSampleChunk - 1) / kSampleChunk, SideStats{});
    top_.assign(part_.size(), {});
    return Job{samples_,
               [this, &to](std::size_t chunk, std::size_t begin, std::size_t end) {
                 SideStats s;
                 std::array<TopSample, kTopPerChunk> top{};
                 std::uint32_t hint = kInvalidId;
                 std::size_t face = std::numeric_limits<std::size_t>::max();
                 for (std::size_t i = begin; i < end; ++i) {
                   double w1, w2;
                   sampler_.locate(i, face, w1, w2);
                   const Hit hit = to->closest(sampler_.point(face, w1, w2), hint);
                   hint = hit.triangle;
                   s.max = std::max(s.max, hit.squared_distance);
                   s.sum_squares += hit.squared_distance;
                   ++s.samples;
                   keep_top(top, {hit.squared_distance, i, face, w1, w2});
                 }
                 part_[chunk] = s;
                 top_[chunk] = top;
               },
               kSampleChunk};
  }

  // After samples_job: a pattern search of the distance inside the face of each of the largest
  // samples. Every value found is the distance of a real surface point, so the maximum stays a
  // lower bound of the true one-sided Hausdorff distance, only a closer one.
  Job refine_job(const Bvh* const& to) {
    std::vector<TopSample> all;
    for (const auto& chunk_top : top_) {
      for (const TopSample& t : chunk_top) {
        if (t.squared_distance >= 0) all.push_back(t);
      }
    }
    std::sort(all.begin(), all.end(), [](const TopSample& x, const TopSample& y) {
      return x.squared_distance != y.squared_distance ? x.squared_distance > y.squared_distance
                                                      : x.index < y.index;
    });
    starts_.clear();
    for (const TopSample& t : all) {
      if (starts_.size() >= refine_) break;
      const bool seen =
          std::any_of(starts_.begin(), starts_.end(), [&](const TopSample& u) { return u.face == t.face; });
      if (!seen) starts_.push_back(t);
    }
    refined_.assign(starts_.size(), 0.0);
    return Job{starts_.size(),
               [this, &to](std::size_t, std::size_t begin, std::size_t end) {
                 for (std::size_t k = begin; k < end; ++k) refined_[k] = climb(*to, starts_[k]);
               },
               1};
  }

  // After refine_job.
  Job vertices_job(const Bvh* const& to) {
    threshold_ = 0;
    for (const SideStats& s : part_) threshold_ = std::max(threshold_, s.max);
    for (double r : refined_) threshold_ = std::max(threshold_, r);
    const std::size_t vertices = include_vertices_ ? vertex_order_->size() : 0;
    vertex_part_.assign((vertices + kChunk - 1) / kChunk, SideStats{});
    return Job{vertices, [this, &to](std::size_t chunk, std::size_t begin, std::size_t end) {
                 SideStats s;
                 std::uint32_t hint = kInvalidId;
                 for (std::size_t j = begin; j < end; ++j) {
                   const Vec3& p = from_.positions[(*vertex_order_)[j]];
                   ++s.vertices;
                   // Strictly closer than the maximum so far: cannot raise it.
                   if (to->closer_than(p, threshold_, hint)) continue;
                   const Hit hit = to->closest(p, hint);
                   hint = hit.triangle;
                   s.max = std::max(s.max, hit.squared_distance);
                 }
                 vertex_part_[chunk] = s;
               }};
  }

  SideStats result() const {
    SideStats all;
    for (const SideStats& s : part_) {
      all.max = std::max(all.max, s.max);
      all.sum_squares += s.sum_squares;
      all.samples += s.samples;
    }
    for (double r : refined_) all.max = std::max(all.max, r);
    for (const SideStats& s : vertex_part_) {
      all.max = std::max(all.max, s.max);
      all.vertices += s.vertices;
    }
    all.max = std::sqrt(all.max);
    return all;
  }

 private:
  double climb(const Bvh& to, const TopSample& start) const {
    double best = start.squared_distance, w1 = start.w1, w2 = start.w2;
    std::uint32_t hint = kInvalidId;
    double step = kClimbFirstStep;
    static constexpr double kDirections[6][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, -1}, {-1, 1}};
    for (int iteration = 0; iteration < kClimbMaxIterations && step >= kClimbLastStep; ++iteration) {
      bool improved = false;
      for (const auto& d : kDirections) {
        const double u = w1 + step * d[0], v = w2 + step * d[1];
        if (u < 0 || v < 0 || u + v > 1) continue;
        const Hit hit = to.closest(sampler_.point(start.face, u, v), hint);
        hint = hit.triangle;
        if (hit.squared_distance > best) {
          best = hit.squared_distance;
          w1 = u;
          w2 = v;
          improved = true;
        }
      }
      if (!improved) step *= 0.5;
    }
    return best;
  }

  const TriangleMesh& from_;
  Sampler sampler_;
  std::size_t samples_;
  bool include_vertices_;
  const std::vector<VertexId>* const& vertex_order_;
  std::size_t refine_;
  std::vector<SideStats> part_, vertex_part_;
  std::vector<std::array<TopSample, kTopPerChunk>> top_;
  std::vector<TopSample> starts_;
  std::vector<double> refined_;
  double threshold_ = 0;  // squared
};

Vec3 face_normal(const Vec3& a, const Vec3& b, const Vec3& c) { return normalized(cross(b - a, c - a)); }

// Angle between each measured candidate face's normal and the reference face at its centroid's
// closest point; `count` faces spread evenly over the face list (all of them when count >= F).
class NormalDeviation {
 public:
  NormalDeviation(const TriangleMesh& candidate, const Bvh& reference, double degenerate,
                  std::size_t max_faces)
      : candidate_(candidate),
        reference_(reference),
        degenerate_(degenerate),
        count_(max_faces == 0 ? candidate.faces.size() : std::min(max_faces, candidate.faces.size())) {}

  Job job() {
    part_.assign((count_ + kChunk - 1) / kChunk, NormalStats{});
    return Job{count_, [this](std::size_t chunk, std::size_t begin, std::size_t end) {
                 NormalStats s;
                 std::uint32_t hint = kInvalidId;
                 const std::size_t faces = candidate_.faces.size();
                 for (std::size_t j = begin; j < end; ++j) {
                   const std::size_t f = count_ == faces ? j : j * faces / count_;
                   const Triangle& t = candidate_.faces[f];
                   const Vec3 &a = candidate_.positions[t[0]], &b = candidate_.positions[t[1]],
                              &c = candidate_.positions[t[2]];
                   if (!(norm(cross(b - a, c - a)) > degenerate_)) continue;
                   const Hit hit = reference_.closest((a + b + c) / 3.0, hint);
                   hint = hit.triangle;
                   const Tri& r = reference_.triangle(hit.triangle);
                   if (r.degenerate) continue;
                   const double cosine = std::clamp(dot(face_normal(a, b, c), r.normal), -1.0, 1.0);
                   const double degrees = std::acos(cosine) * (180.0 / std::numbers::pi);
                   s.sum += degrees;
                   s.max = std::max(s.max, degrees);
                   ++s.count;
                 }
                 part_[chunk] = s;
               }};
  }

  NormalFigures result() const {
    NormalFigures out;
    double sum = 0;
    for (const NormalStats& s : part_) {
      sum += s.sum;
      out.max_degrees = std::max(out.max_degrees, s.max);
      out.faces_measured += s.count;
    }
    out.mean_degrees = out.faces_measured > 0 ? sum / static_cast<double>(out.faces_measured) : 0.0;
    return out;
  }

 private:
  const TriangleMesh& candidate_;
  const Bvh& reference_;
  double degenerate_;
  std::size_t count_;
  std::vector<NormalStats> part_;
};

bool indices_valid(const TriangleMesh& mesh) {
  for (const Triangle& t : mesh.faces) {
    for (VertexId v : t) {
      if (v >= mesh.positions.size()) return false;
    }
  }
  return true;
}

double bbox_diagonal(const TriangleMesh& mesh) {
  Box b;
  for (const Vec3& p : mesh.positions) b.add(p);
  return mesh.positions.empty() ? 0.0 : distance(b.lo, b.hi);
}

}  // namespace

MetricsOptions pipeline_level_metrics_options(std::size_t faces, bool finest, int threads) {
  // Samples per side: at least 10k, and as many as the level has faces up to 20k, so that the RMS
  // of a coarse level is within ~1 % of the referee's 200k-sample figure (meshjudge; with 5k, levels
  // 3-4 of bunny_hr came out 2.3-2.5 % high, a sampling standard deviation of 1.3 %); a fine level
  // takes one per 4 faces up to 100k, because its error peak must first be hit by a sample and its
  // heavy-tailed error needs many samples for the RMS (20k on the dragon's level 4 put it 6.8 %
  // low). The local search of the maxima starts inside the faces of the largest samples. The
  // normal deviation on the finest level only, on 20k faces spread over it: mean 2.605 deg vs 2.584
  // over all of bunny_hr level 5's faces, 3.071 vs 3.154 on the dragon's level 4. Figures and their
  // history: docs/decisions/metrics.md.
  MetricsOptions options;
  options.threads = std::clamp(threads, 1, 64);
  options.samples_per_side =
      std::clamp<std::size_t>(std::max(faces / 4, std::min<std::size_t>(faces, 20000)), 10000, 100000);
  options.normals = finest;
  options.max_normal_faces = 20000;
  return options;
}

QualityFigures triangle_quality_figures(const TriangleMesh& mesh, double degenerate_doubled_area) {
  QualityFigures q;
  q.faces = mesh.faces.size();
  if (mesh.faces.empty()) return q;
  double sum = 0;
  q.min_quality = std::numeric_limits<double>::infinity();
  for (const Triangle& t : mesh.faces) {
    const Vec3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
    const double quality = triangle_quality(a, b, c);
    sum += quality;
    q.min_quality = std::min(q.min_quality, quality);
    if (!(norm(cross(b - a, c - a)) > degenerate_doubled_area)) ++q.degenerate_faces;
  }
  q.mean_quality = sum / static_cast<double>(mesh.faces.size());
  return q;
}

struct SurfaceDistance::Impl {
  TriangleMesh reference;
  double diagonal = 0;
  double degenerate_doubled_area = 0;
  bool valid = false;
  Bvh bvh;
  std::vector<VertexId> vertex_order;  // the reference's vertices in tree order

  Impl(const TriangleMesh& mesh, double diag, double degenerate)
      : reference(mesh),
        diagonal(diag),
        degenerate_doubled_area(degenerate),
        valid(!mesh.faces.empty() && indices_valid(mesh)),
        bvh(valid ? reference : empty_mesh(), degenerate),
        vertex_order(bvh.vertex_order(reference.positions.size())) {}

  // The tree keeps a pointer to its mesh's positions: it is built from the copy held here.
  static const TriangleMesh& empty_mesh() {
    static const TriangleMesh empty;
    return empty;
  }
};

namespace {
// The reference BVH flags degenerate triangles with the default relative size; measure() uses the
// same threshold for the candidate unless the options change it.
constexpr double kDefaultDegenerateRelative = MetricsOptions{}.degenerate_relative_size;
}  // namespace

SurfaceDistance::SurfaceDistance(const TriangleMesh& reference) {
  const double diag = bbox_diagonal(reference);
  const double size = kDefaultDegenerateRelative * diag;
  impl_ = std::make_unique<Impl>(reference, diag, size * size);
}
SurfaceDistance::~SurfaceDistance() = default;
SurfaceDistance::SurfaceDistance(SurfaceDistance&&) noexcept = default;
SurfaceDistance& SurfaceDistance::operator=(SurfaceDistance&&) noexcept = default;

double SurfaceDistance::reference_diagonal() const { return impl_ ? impl_->diagonal : 0.0; }

Result<LevelMetrics> SurfaceDistance::measure(const TriangleMesh& candidate,
                                              const MetricsOptions& options) const {
  const auto start = std::chrono::steady_clock::now();
  if (!impl_ || !impl_->valid) {
    return make_error(ErrorKind::invalid_input, "metrics_empty_reference",
                      "the reference mesh has no usable faces");
  }
  if (candidate.faces.empty()) {
    return make_error(ErrorKind::invalid_input, "metrics_empty_candidate", "the measured mesh has no faces");
  }
  if (!indices_valid(candidate)) {
    return make_error(ErrorKind::invalid_input, "metrics_bad_index",
                      "a face of the measured mesh names a missing vertex");
  }
  if (options.threads < 1 || options.threads > 64 || !(options.degenerate_relative_size >= 0)) {
    return make_error(ErrorKind::invalid_option, "metrics_bad_option",
                      "threads must be 1..64 and degenerate_relative_size >= 0");
  }
  const int threads = options.threads;
  const double size = options.degenerate_relative_size * impl_->diagonal;
  const double degenerate = size * size;

  LevelMetrics out;
  out.reference_diagonal = impl_->diagonal;
  // Everything measured on the reference's tree (forward samples, normals) runs while one thread
  // builds the candidate's tree; then the backward samples with the forward local search, the
  // backward local search with the forward vertices, and the backward vertices.
  std::optional<Bvh> candidate_bvh;
  const Bvh* candidate_tree = nullptr;
  const Bvh* reference_tree = &impl_->bvh;
  std::vector<VertexId> candidate_order;
  const std::vector<VertexId>* candidate_order_ptr = &candidate_order;
  const std::vector<VertexId>* reference_order_ptr = &impl_->vertex_order;
  const bool forward_vertices = options.include_vertices && !options.candidate_vertices_on_reference;
  OneSide forward_side(candidate, options, options.seed, candidate_order_ptr, forward_vertices);
  // Different seeds per side, so the two sample sets are independent.
  OneSide backward_side(impl_->reference, options, mix(options.seed), reference_order_ptr,
                        options.include_vertices);
  NormalDeviation normals(candidate, impl_->bvh, degenerate, options.max_normal_faces);
  // A large candidate's tree is built first on all threads (its build would otherwise be the
  // longest single task); a small one's on one thread while the others start the queries on the
  // reference's tree (forward samples, normals).
  const bool build_first = threads > 1 && candidate.faces.size() > kParallelBuildFaces;
  auto build_candidate = [&] {
    candidate_bvh.emplace(candidate, degenerate, build_first ? threads : 1);
    candidate_tree = &*candidate_bvh;
    if (forward_vertices) candidate_order = candidate_bvh->vertex_order(candidate.positions.size());
    out.quality = triangle_quality_figures(candidate, degenerate);
  };
  std::vector<Job> phase1 = {forward_side.samples_job(reference_tree)};
  if (options.normals) phase1.push_back(normals.job());
  if (build_first) {
    build_candidate();
    phase1.push_back(backward_side.samples_job(candidate_tree));
    run_jobs(phase1, threads, {});
    run_jobs({forward_side.refine_job(reference_tree), backward_side.refine_job(candidate_tree)}, threads,
             {});
    run_jobs({forward_side.vertices_job(reference_tree), backward_side.vertices_job(candidate_tree)}, threads,
             {});
  } else {
    run_jobs(phase1, threads, build_candidate);
    run_jobs({backward_side.samples_job(candidate_tree), forward_side.refine_job(reference_tree)}, threads,
             {});
    run_jobs({backward_side.refine_job(candidate_tree), forward_side.vertices_job(reference_tree)}, threads,
             {});
    run_jobs({backward_side.vertices_job(candidate_tree)}, threads, {});
  }
  const SideStats forward = forward_side.result();
  const SideStats backward = backward_side.result();
  if (options.normals) out.normals = normals.result();
  DistanceFigures& d = out.distance;
  d.forward_max = forward.max;
  d.backward_max = backward.max;
  d.forward_samples = forward.samples;
  d.backward_samples = backward.samples;
  d.forward_vertices = forward.vertices;
  d.backward_vertices = backward.vertices;
  d.forward_rms = forward.samples ? std::sqrt(forward.sum_squares / forward.samples) : 0.0;
  d.backward_rms = backward.samples ? std::sqrt(backward.sum_squares / backward.samples) : 0.0;
  d.hausdorff = std::max(forward.max, backward.max);
  const std::size_t both = forward.samples + backward.samples;
  d.rms = both ? std::sqrt((forward.sum_squares + backward.sum_squares) / both) : 0.0;
  const double percent = impl_->diagonal > 0 ? 100.0 / impl_->diagonal : 0.0;
  d.hausdorff_percent = d.hausdorff * percent;
  d.rms_percent = d.rms * percent;

  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace pdemesh
