// Topological noise removal: a cheap Euler screen of Euclidean balls over the whole surface, then
// the exact analysis (geodesic balls, their loops, the rest of the surface flooded from each loop)
// where a ball is not a disk; the smallest region or thin band that holds a short loop is cut out
// where that keeps the surface connected, and each hole filled with a faired disk. The method and
// the measurements behind the constants: docs/decisions/handles.md.
#include "core/handles.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <numeric>
#include <queue>
#include <span>
#include <string>
#include <unordered_map>
#include <utility>

#include "core/parallel.h"
#include "core/topology.h"
#include "core/vec3.h"

namespace pdemesh {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// A piece of the complement enclosed by a ball (a bump the edge metric reached late, a finger's tip
// beyond a band around it) is added to the ball when it has at most this many times the ball's
// faces (+ a few); a larger one means the ball separates the surface: no cut.
constexpr std::size_t kAbsorbFactor = 2;
constexpr std::size_t kAbsorbSlack = 32;
constexpr int kMaxRegionRounds = 8;  // pinch fixes and absorptions before a ball is given up
constexpr int kFillRounds = 3;       // split, flip, smooth
// A piece behind one loop shorter than the size is a pocket (removed, its loop filled) when its area
// is over this many times that of a flat disk on the loop. Measured: docs/decisions/handles.md.
constexpr double kPocketAreaRatio = 4;
// The exact analysis of a screened seed grows a geodesic ball of this many sizes: the loop is
// within half a size of a point at most half a size (Euclidean) from the seed; edge paths are longer.
constexpr double kCandidateRadius = 1.25;

enum class Verdict { trivial, handle, separating, boundary };

struct Region {
  std::vector<FaceId> faces;
  // Each loop as the region's boundary half-edges v[i] -> v[i + 1] (cyclic), in the orientation of
  // the region's faces: the fill faces take these half-edges over.
  std::vector<std::vector<VertexId>> loops;
  int genus = 0;  // of the region itself (> 0: it holds a whole handle)
  int delta_genus = 0;
  // A pocket the region encloses: a piece of the surface behind one short loop, much larger than
  // a disk on that loop (a bubble on a thin neck). Its faces, its loop as the pocket's own boundary
  // half-edges, its genus.
  std::vector<FaceId> pocket;
  std::vector<VertexId> pocket_loop;
  int pocket_genus = 0;
};

// The alive faces around each vertex: the input's in one array, with room for as many as each vertex
// had; a list that outgrows it moves to a vector of its own (rim vertices of fills, a few thousand).
class VertexFaces {
 public:
  VertexFaces(std::size_t vertices, const std::vector<Triangle>& faces)
      : begin_(vertices + 1, 0), size_(vertices, 0), moved_(vertices, -1) {
    for (const Triangle& t : faces) {
      for (VertexId v : t) ++begin_[v + 1];
    }
    for (std::size_t v = 0; v < vertices; ++v) begin_[v + 1] += begin_[v];
    data_.resize(begin_.back());
    for (FaceId f = 0; f < faces.size(); ++f) {
      for (VertexId v : faces[f]) data_[begin_[v] + size_[v]++] = f;
    }
  }
  std::span<const FaceId> operator[](VertexId v) const {
    if (moved_[v] >= 0) return side_[static_cast<std::size_t>(moved_[v])];
    return {data_.data() + begin_[v], size_[v]};
  }
  void add(VertexId v, FaceId f) {
    if (moved_[v] < 0 && v + 1 < begin_.size() && begin_[v] + size_[v] < begin_[v + 1]) {
      data_[begin_[v] + size_[v]++] = f;
      return;
    }
    if (moved_[v] < 0) {
      const FaceId* first = data_.data() + begin_[v];
      side_.emplace_back(first, first + size_[v]);
      moved_[v] = static_cast<std::int32_t>(side_.size() - 1);
      size_[v] = 0;
    }
    side_[static_cast<std::size_t>(moved_[v])].push_back(f);
  }
  void remove(VertexId v, FaceId f) {
    if (moved_[v] >= 0) {
      std::vector<FaceId>& list = side_[static_cast<std::size_t>(moved_[v])];
      const auto it = std::find(list.begin(), list.end(), f);
      if (it != list.end()) {
        *it = list.back();
        list.pop_back();
      }
      return;
    }
    FaceId* first = data_.data() + begin_[v];
    FaceId* last = first + size_[v];
    FaceId* it = std::find(first, last, f);
    if (it != last) {
      *it = *(last - 1);
      --size_[v];
    }
  }
  // A new vertex (a fill's): its list lives on the side from the start.
  void add_vertex() {
    moved_.push_back(static_cast<std::int32_t>(side_.size()));
    side_.emplace_back();
  }

 private:
  std::vector<std::size_t> begin_;  // input vertices: their room in data_
  std::vector<FaceId> data_;
  std::vector<std::uint32_t> size_;
  std::vector<std::int32_t> moved_;  // index into side_, or -1
  std::vector<std::vector<FaceId>> side_;
};

// The screen: which seeds' balls are not disks, on the input as given. A ball here is the
// edge-connected part around the seed of the vertices within a Euclidean radius, and its faces
// those with all three corners in it. A loop of length L through a point p lies in the Euclidean
// ball of radius L / 2 around p, connected to a seed near p: such a ball holds it and cannot be a
// disk (a loop in a disk bounds). A ball is a disk exactly when its Euler characteristic is 1
// (2 - 2g - b = 1 only for g = 0, b = 1), which a pass over its vertices' rings counts; the few
// balls that fail go to the exact analysis of Repair (geodesic balls, loops, the complement).
class Screen {
 public:
  Screen(const TriangleMesh& mesh, const VertexFaces& vertex_faces)
      : positions_(mesh.positions),
        ring_begin_(mesh.positions.size() + 1, 0),
        open_(mesh.positions.size(), 0) {
    // Each vertex's neighbours in the cyclic order of its fan: face i is (v, ring[i], ring[i + 1]).
    std::vector<std::pair<VertexId, VertexId>> fan;
    ring_.reserve(3 * mesh.faces.size());
    for (VertexId v = 0; v < mesh.positions.size(); ++v) {
      fan.clear();
      for (FaceId f : vertex_faces[v]) {
        const Triangle& t = mesh.faces[f];
        const int k = t[0] == v ? 0 : (t[1] == v ? 1 : 2);
        fan.push_back({t[(k + 1) % 3], t[(k + 2) % 3]});
      }
      ring_begin_[v] = ring_.size();
      if (fan.empty()) continue;
      VertexId at = fan[0].first;
      for (std::size_t n = 0; n < fan.size(); ++n) {
        ring_.push_back(at);
        const auto it = std::find_if(fan.begin(), fan.end(), [&](const auto& e) { return e.first == at; });
        if (it == fan.end()) {
          open_[v] = 1;
          break;
        }
        at = it->second;
      }
      if (at != fan[0].first) open_[v] = 1;
    }
    ring_begin_[mesh.positions.size()] = ring_.size();
  }

  // Greedy: a vertex no earlier seed's ball of `spacing` reached is a seed.
  std::vector<VertexId> seeds(double spacing) const {
    std::vector<char> covered(positions_.size(), 0);
    std::vector<VertexId> out, stack;
    const double r2 = spacing * spacing;
    for (VertexId s = 0; s < positions_.size(); ++s) {
      if (covered[s] || ring_begin_[s] == ring_begin_[s + 1]) continue;
      out.push_back(s);
      covered[s] = 1;
      stack.assign(1, s);
      while (!stack.empty()) {
        const VertexId v = stack.back();
        stack.pop_back();
        for (std::size_t i = ring_begin_[v]; i < ring_begin_[v + 1]; ++i) {
          const VertexId w = ring_[i];
          if (covered[w] || squared_norm(positions_[w] - positions_[s]) > r2) continue;
          covered[w] = 1;
          stack.push_back(w);
        }
      }
    }
    return out;
  }

  // The seeds whose ball of `radius` is not a disk (or reaches an open boundary), in seed order.
  std::vector<VertexId> candidates(const std::vector<VertexId>& seeds, double radius, int threads) const {
    std::vector<char> flagged(seeds.size(), 0);
    const int workers = resolve_thread_count(threads);
    constexpr std::size_t kChunk = 256;
    const std::size_t chunks = (seeds.size() + kChunk - 1) / kChunk;
    // One stripe of chunks per worker, each with its own marks.
    parallel_for(static_cast<std::size_t>(workers), workers, [&](std::size_t w) {
      std::vector<std::uint32_t> mark(positions_.size(), 0);
      std::uint32_t stamp = 0;
      std::vector<VertexId> ball;
      for (std::size_t c = w; c < chunks; c += static_cast<std::size_t>(workers)) {
        const std::size_t end = std::min(seeds.size(), (c + 1) * kChunk);
        for (std::size_t i = c * kChunk; i < end; ++i)
          flagged[i] = !is_disk(seeds[i], radius, mark, ++stamp, ball);
      }
    });
    std::vector<VertexId> out;
    for (std::size_t i = 0; i < seeds.size(); ++i) {
      if (flagged[i]) out.push_back(seeds[i]);
    }
    return out;
  }

 private:
  bool is_disk(VertexId seed, double radius, std::vector<std::uint32_t>& mark, std::uint32_t stamp,
               std::vector<VertexId>& ball) const {
    const double r2 = radius * radius;
    const Vec3 centre = positions_[seed];
    ball.assign(1, seed);
    mark[seed] = stamp;
    for (std::size_t k = 0; k < ball.size(); ++k) {
      const VertexId v = ball[k];
      if (open_[v]) return false;
      for (std::size_t i = ring_begin_[v]; i < ring_begin_[v + 1]; ++i) {
        const VertexId w = ring_[i];
        if (mark[w] == stamp || squared_norm(positions_[w] - centre) > r2) continue;
        mark[w] = stamp;
        ball.push_back(w);
      }
    }
    // 6 chi = sum over vertices of 6 [in some face] - 3 (edges at v) + 2 (faces at v).
    long long six_chi = 0;
    for (VertexId v : ball) {
      const std::size_t b = ring_begin_[v], d = ring_begin_[v + 1] - b;
      int faces = 0, edges = 0;
      bool previous = mark[ring_[b + d - 1]] == stamp && mark[ring_[b]] == stamp;  // face d - 1
      for (std::size_t i = 0; i < d; ++i) {
        const bool face = mark[ring_[b + i]] == stamp && mark[ring_[b + (i + 1) % d]] == stamp;
        faces += face;
        edges += face || previous;  // edge (v, ring[i]) lies between faces i - 1 and i
        previous = face;
      }
      six_chi += (faces > 0 ? 6 : 0) - 3 * edges + 2 * faces;
    }
    return six_chi == 6;
  }

  const std::vector<Vec3>& positions_;
  std::vector<std::size_t> ring_begin_;
  std::vector<VertexId> ring_;
  std::vector<char> open_;
};

class Repair {
 public:
  Repair(const TriangleMesh& mesh, const HandleOptions& options, double size)
      : positions_(mesh.positions),
        faces_(mesh.faces),
        alive_(mesh.faces.size(), 1),
        vertex_faces_(mesh.positions.size(), mesh.faces),
        donor_(mesh.faces.size()),
        input_faces_(mesh.faces.size()),
        input_vertices_(mesh.positions.size()),
        options_(options),
        spacing_(size / 4),
        radius_(size / 2 + size / 4),
        size_(size) {
    for (FaceId f = 0; f < faces_.size(); ++f) {
      donor_[f] = f;
    }
    distance_.assign(positions_.size(), kInf);
    parent_.assign(positions_.size(), kInvalidId);
    vertex_mark_.assign(positions_.size(), 0);
    face_mark_.assign(faces_.size(), 0);
    covered_.assign(positions_.size(), 0);
  }

  // First the screen over the whole input (read only, on all threads), then the candidates it
  // found, then zone passes around the cuts until one finds nothing.
  void run(const TriangleMesh& mesh, double size, int threads, HandleResult& result) {
    {
      std::vector<VertexId> candidates;
      {
        const Screen screen(mesh, vertex_faces_);
        const std::vector<VertexId> seeds = screen.seeds(size / 2);
        result.seeds += seeds.size();
        candidates = screen.candidates(seeds, size, threads);
        result.candidates = candidates.size();
      }
      result.passes = 1;
      run_candidates(candidates, kCandidateRadius * size, result);
    }
    for (int pass = 1; pass < options_.max_passes && !rims_.empty(); ++pass) {
      result.passes = pass + 1;
      const std::vector<VertexId> order = zone_around(rims_, radius_ + spacing_);
      rims_.clear();
      run_pass(order, result);
    }
  }

  // The repaired surface as the counts see it, from the adjacency itself: false when an edge has
  // more than one face on a side or two faces the same way, or a closed vertex fan is not one cycle.
  struct Counts {
    long long vertices = 0, faces = 0, boundary_half_edges = 0;
    std::size_t components = 0;
  };
  bool verify(Counts& counts) const {
    std::vector<VertexId> parent(positions_.size());
    std::iota(parent.begin(), parent.end(), VertexId{0});
    auto root = [&](VertexId v) {
      while (parent[v] != v) v = parent[v] = parent[parent[v]];
      return v;
    };
    for (FaceId f = 0; f < faces_.size(); ++f) {
      if (!alive_[f]) continue;
      ++counts.faces;
      const Triangle& t = faces_[f];
      for (int k = 0; k < 3; ++k) {
        const VertexId a = t[k], b = t[(k + 1) % 3];
        int twins = 0;
        for (FaceId g : vertex_faces_[a]) {
          if (g == f || !has(g, b)) continue;
          const Triangle& u = faces_[g];
          const int j = u[0] == b ? 0 : (u[1] == b ? 1 : 2);
          if (u[(j + 1) % 3] != a) return false;  // same direction: orientation conflict
          ++twins;
        }
        if (twins > 1) return false;
        if (twins == 0) ++counts.boundary_half_edges;
        const VertexId ra = root(a), rb = root(b);
        if (ra != rb) parent[ra] = rb;
      }
    }
    for (VertexId v = 0; v < positions_.size(); ++v) {
      const std::span<const FaceId> around = vertex_faces_[v];
      if (around.empty()) continue;
      ++counts.vertices;
      if (root(v) == v) ++counts.components;
      // Walk the fan: from a face (v, a, b) to the one holding (v, b) as its edge into v.
      std::size_t steps = 0;
      FaceId f = around[0];
      bool closed = true;
      do {
        const Triangle& t = faces_[f];
        const int k = t[0] == v ? 0 : (t[1] == v ? 1 : 2);
        const VertexId b = t[(k + 2) % 3];
        const FaceId g = across(f, v, b);
        if (g == kInvalidId) {
          closed = false;
          break;
        }
        f = g;
        ++steps;
      } while (f != around[0] && steps <= around.size());
      if (closed && steps != around.size()) return false;
    }
    return true;
  }

  void write(HandleResult& result) const {
    std::vector<VertexId> remap(positions_.size(), kInvalidId);
    TriangleMesh& out = result.mesh;
    for (FaceId f = 0; f < faces_.size(); ++f) {
      if (!alive_[f]) continue;
      for (VertexId v : faces_[f]) remap[v] = 0;
    }
    for (VertexId v = 0; v < positions_.size(); ++v) {
      if (remap[v] == kInvalidId) continue;
      remap[v] = static_cast<VertexId>(out.positions.size());
      out.positions.push_back(positions_[v]);
      result.vertex_origin.push_back(v < input_vertices_ ? v : kInvalidId);
    }
    // Kept input faces first, in input order (face ids below input_faces_ are never reused).
    for (FaceId f = 0; f < faces_.size(); ++f) {
      if (f == input_faces_) result.fill_face_begin = out.faces.size();
      if (!alive_[f]) continue;
      const Triangle& t = faces_[f];
      out.faces.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
      result.face_origin.push_back(donor_[f]);
    }
    if (faces_.size() == input_faces_) result.fill_face_begin = out.faces.size();
  }

 private:
  bool has(FaceId f, VertexId v) const {
    const Triangle& t = faces_[f];
    return t[0] == v || t[1] == v || t[2] == v;
  }

  // The other alive face on edge (a, b), kInvalidId on an open boundary.
  FaceId across(FaceId f, VertexId a, VertexId b) const {
    for (FaceId g : vertex_faces_[a]) {
      if (g != f && has(g, b)) return g;
    }
    return kInvalidId;
  }

  bool edge_exists(VertexId a, VertexId b) const {
    for (FaceId g : vertex_faces_[a]) {
      if (has(g, b)) return true;
    }
    return false;
  }

  void attach(FaceId f) {
    for (VertexId v : faces_[f]) vertex_faces_.add(v, f);
  }
  void detach(FaceId f, VertexId v) { vertex_faces_.remove(v, f); }

  FaceId add_face(const Triangle& t, FaceId donor) {
    const FaceId f = static_cast<FaceId>(faces_.size());
    faces_.push_back(t);
    alive_.push_back(1);
    donor_.push_back(donor);
    face_mark_.push_back(0);
    attach(f);
    return f;
  }

  VertexId add_vertex(const Vec3& p) {
    const VertexId v = static_cast<VertexId>(positions_.size());
    positions_.push_back(p);
    vertex_faces_.add_vertex();
    distance_.push_back(kInf);
    parent_.push_back(kInvalidId);
    vertex_mark_.push_back(0);
    covered_.push_back(1);  // fill vertices are near a seed by construction
    return v;
  }

  // Dijkstra on edges from seed up to `radius`; settled_ gets the vertices in order, distance_
  // their distances (reset by the next call).
  void reset_distances() {
    for (VertexId v : reached_) distance_[v] = kInf;
    settled_.clear();
    reached_.clear();
  }

  void grow(VertexId seed, double radius) {
    reset_distances();
    using Item = std::pair<double, VertexId>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
    distance_[seed] = 0;
    parent_[seed] = kInvalidId;
    reached_.push_back(seed);
    heap.push({0.0, seed});
    while (!heap.empty()) {
      const auto [d, v] = heap.top();
      heap.pop();
      if (d > distance_[v]) continue;
      if (vertex_mark_[v] == kSettledMark) continue;
      vertex_mark_[v] = kSettledMark;
      settled_.push_back(v);
      for (FaceId f : vertex_faces_[v]) {
        for (VertexId w : faces_[f]) {
          if (w == v) continue;
          const double nd = d + distance(positions_[v], positions_[w]);
          if (nd <= radius && nd < distance_[w]) {
            if (distance_[w] == kInf) reached_.push_back(w);
            distance_[w] = nd;
            parent_[w] = v;
            heap.push({nd, w});
          }
        }
      }
    }
    for (VertexId v : settled_) vertex_mark_[v] = 0;
  }

  // The ball's faces (all three corners settled), ordered by the radius at which they enter it.
  void ball_faces(std::vector<FaceId>& out) {
    std::vector<std::pair<double, FaceId>> entries;
    for (VertexId v : settled_) {
      for (FaceId f : vertex_faces_[v]) {
        const Triangle& t = faces_[f];
        double worst = 0;
        VertexId last = v;
        bool inside = true;
        for (VertexId w : t) {
          const double d = distance_[w];
          if (d == kInf) {
            inside = false;
            break;
          }
          if (d > worst || (d == worst && w > last)) {
            worst = d;
            last = w;
          }
        }
        if (inside && last == v) entries.push_back({worst, f});
      }
    }
    std::sort(entries.begin(), entries.end());
    out.clear();
    for (const auto& e : entries) out.push_back(e.second);
  }

  std::uint32_t next_stamp() { return ++stamp_; }

  // The region's boundary half-edges and loops; false when a vertex is pinched (its region faces
  // form more than one fan): then `pinched` lists such vertices.
  bool trace_loops(const std::vector<FaceId>& region, std::uint32_t in,
                   std::vector<std::vector<VertexId>>& loops, std::vector<VertexId>& pinched,
                   std::size_t& boundary_edges, bool& open) {
    std::unordered_map<VertexId, VertexId> next;
    pinched.clear();
    boundary_edges = 0;
    for (FaceId f : region) {
      const Triangle& t = faces_[f];
      for (int k = 0; k < 3; ++k) {
        const VertexId a = t[k], b = t[(k + 1) % 3];
        const FaceId g = across(f, a, b);
        if (g == kInvalidId) open = true;
        if (g != kInvalidId && face_mark_[g] == in) continue;
        ++boundary_edges;
        const auto [it, inserted] = next.emplace(a, b);
        if (!inserted) pinched.push_back(a);
      }
    }
    if (!pinched.empty()) return false;
    loops.clear();
    std::unordered_map<VertexId, bool> used;
    for (const auto& [start, unused] : next) {
      if (used[start]) continue;
      std::vector<VertexId> loop;
      VertexId v = start;
      while (!used[v]) {
        used[v] = true;
        loop.push_back(v);
        v = next.at(v);
      }
      loops.push_back(std::move(loop));
    }
    return true;
  }

  // What the region (a prefix of ball_faces) is. `region` is replaced by the connected region as
  // analysed (pinches opened, enclosed pieces added).
  Verdict analyze(std::vector<FaceId>& region, Region& out) {
    // The edge-connected part around the seed's first face.
    const std::uint32_t candidate = next_stamp();
    for (FaceId f : region) face_mark_[f] = candidate;
    const std::uint32_t in = next_stamp();
    std::vector<FaceId> connected{region.front()};
    face_mark_[region.front()] = in;
    for (std::size_t i = 0; i < connected.size(); ++i) {
      const FaceId f = connected[i];
      const Triangle& t = faces_[f];
      for (int k = 0; k < 3; ++k) {
        const FaceId g = across(f, t[k], t[(k + 1) % 3]);
        if (g == kInvalidId) return Verdict::boundary;
        if (face_mark_[g] == candidate) {
          face_mark_[g] = in;
          connected.push_back(g);
        }
      }
    }
    region = std::move(connected);

    std::vector<VertexId> pinched;
    std::size_t boundary_edges = 0;
    for (int round = 0; round < kMaxRegionRounds; ++round) {
      bool open = false;
      const bool traced = trace_loops(region, in, out.loops, pinched, boundary_edges, open);
      if (open) return Verdict::boundary;
      if (!traced) {
        for (VertexId v : pinched) {
          for (FaceId f : vertex_faces_[v]) {
            if (face_mark_[f] != in) {
              face_mark_[f] = in;
              region.push_back(f);
            }
          }
        }
        continue;
      }
      const std::size_t b = out.loops.size();
      if (b == 0) return Verdict::separating;  // a whole closed component: never removed
      // Euler characteristic of the region: V - E + F with E = (3F + boundary edges) / 2.
      const std::uint32_t vs = next_stamp();
      long long vertices = 0;
      for (FaceId f : region) {
        for (VertexId v : faces_[f]) {
          if (vertex_mark_[v] != vs) {
            vertex_mark_[v] = vs;
            ++vertices;
          }
        }
      }
      const long long faces = static_cast<long long>(region.size());
      const long long edges = (3 * faces + static_cast<long long>(boundary_edges)) / 2;
      const long long euler = vertices - edges + faces;
      const int genus = static_cast<int>((2 - euler - static_cast<long long>(b)) / 2);
      for (FaceId f : region) {
        for (VertexId v : faces_[f]) vertex_mark_[v] = 0;
      }
      if (b == 1) {
        if (genus <= 0) return Verdict::trivial;
        out.faces = region;
        out.genus = genus;
        out.delta_genus = genus;
        return Verdict::handle;
      }
      // Two or more loops: which of them the rest of the surface connects. One flood per loop, in
      // lockstep, so a piece the ball encloses is exhausted (and known small) before the main part.
      std::vector<FaceId> enclosed;
      std::vector<std::size_t> enclosed_loops;
      const Verdict v = split_complement(region, in, out.loops, enclosed, enclosed_loops);
      if (v == Verdict::separating) return v;
      if (!enclosed.empty()) {
        if (out.pocket.empty() && enclosed_loops.size() == 1)
          note_pocket(enclosed, out.loops[enclosed_loops[0]], out);
        for (FaceId f : enclosed) {
          face_mark_[f] = in;
          region.push_back(f);
        }
        continue;
      }
      const int delta = genus + static_cast<int>(b) - 1;
      if (delta <= 0) return Verdict::trivial;
      out.faces = region;
      out.genus = genus;
      out.delta_genus = delta;
      return Verdict::handle;
    }
    return Verdict::separating;  // too tangled to tell: left alone
  }

  // Keeps an enclosed piece as the region's pocket when its loop is short and it is much larger
  // than a disk on that loop: a flat or bumpy patch the edge metric reached late is about that
  // disk's size, a bubble behind a neck many times it.
  void note_pocket(const std::vector<FaceId>& piece, const std::vector<VertexId>& loop, Region& out) {
    double rim = 0, area = 0;
    for (std::size_t k = 0; k < loop.size(); ++k)
      rim += distance(positions_[loop[k]], positions_[loop[(k + 1) % loop.size()]]);
    if (rim > size_) return;
    for (FaceId f : piece) {
      const Triangle& t = faces_[f];
      area += triangle_area(positions_[t[0]], positions_[t[1]], positions_[t[2]]);
    }
    const double disk = rim * rim / (4 * 3.14159265358979323846);
    if (!(area > kPocketAreaRatio * disk)) return;
    const std::uint32_t vs = next_stamp();
    long long vertices = 0;
    for (FaceId f : piece) {
      for (VertexId v : faces_[f]) {
        if (vertex_mark_[v] != vs) {
          vertex_mark_[v] = vs;
          ++vertices;
        }
      }
    }
    for (FaceId f : piece) {
      for (VertexId v : faces_[f]) vertex_mark_[v] = 0;
    }
    const long long faces = static_cast<long long>(piece.size());
    const long long edges = (3 * faces + static_cast<long long>(loop.size())) / 2;
    out.pocket = piece;
    out.pocket_loop.assign(loop.rbegin(), loop.rend());
    out.pocket_genus = static_cast<int>((2 - (vertices - edges + faces) - 1) / 2);
  }

  // Floods the complement from every loop. trivial: all loops are on one piece (enclosed empty);
  // with `enclosed` set: a small piece the ball cuts off (to add to it); separating: a large one.
  Verdict split_complement(const std::vector<FaceId>& region, std::uint32_t in,
                           const std::vector<std::vector<VertexId>>& loops, std::vector<FaceId>& enclosed,
                           std::vector<std::size_t>& enclosed_loops) {
    const std::size_t b = loops.size();
    const std::uint32_t base = stamp_ + 1;
    stamp_ += static_cast<std::uint32_t>(b);  // one label per loop: base + i
    std::vector<std::uint32_t> parent(b);
    std::iota(parent.begin(), parent.end(), 0u);
    auto root = [&](std::uint32_t i) {
      while (parent[i] != i) i = parent[i] = parent[parent[i]];
      return i;
    };
    std::vector<std::vector<FaceId>> visited(b);
    std::vector<std::size_t> head(b, 0);
    for (std::size_t i = 0; i < b; ++i) {
      const std::vector<VertexId>& loop = loops[i];
      for (std::size_t k = 0; k < loop.size(); ++k) {
        const VertexId a = loop[k], c = loop[(k + 1) % loop.size()];
        // The region face on a -> c, then the face across.
        FaceId inner = kInvalidId;
        for (FaceId f : vertex_faces_[a]) {
          if (face_mark_[f] == in && has(f, c)) {
            inner = f;
            break;
          }
        }
        const FaceId g = across(inner, a, c);
        if (g == kInvalidId || face_mark_[g] == in) continue;
        if (face_mark_[g] >= base && face_mark_[g] < base + b) {
          parent[root(face_mark_[g] - base)] = root(static_cast<std::uint32_t>(i));
          continue;
        }
        face_mark_[g] = base + static_cast<std::uint32_t>(i);
        visited[i].push_back(g);
      }
    }
    const std::size_t cap = std::max(kAbsorbFactor * region.size() + kAbsorbSlack, cap_floor_);
    auto finish = [&](Verdict v) {
      for (const std::vector<FaceId>& list : visited) {
        for (FaceId f : list) face_mark_[f] = 0;
      }
      return v;
    };
    std::vector<char> done(b, 0);  // a class already settled as enclosed or main
    while (true) {
      // Classes still open, and whether each can still grow.
      std::vector<std::uint32_t> roots;
      for (std::uint32_t i = 0; i < b; ++i) {
        if (!done[i] && root(i) == i) roots.push_back(i);
      }
      if (roots.size() <= 1) return finish(Verdict::trivial);
      for (std::uint32_t r : roots) {
        bool active = false;
        std::size_t size = 0;
        for (std::uint32_t i = 0; i < b; ++i) {
          if (root(i) != r) continue;
          active = active || head[i] < visited[i].size();
          size += visited[i].size();
        }
        if (active) continue;
        // A closed piece with another class still open: the ball cuts it off.
        if (size > cap) return finish(Verdict::separating);
        for (std::uint32_t i = 0; i < b; ++i) {
          if (root(i) != r) continue;
          enclosed.insert(enclosed.end(), visited[i].begin(), visited[i].end());
          enclosed_loops.push_back(i);
        }
        return finish(Verdict::trivial);
      }
      for (std::uint32_t i = 0; i < b; ++i) {
        if (head[i] >= visited[i].size()) continue;
        const FaceId f = visited[i][head[i]++];
        const Triangle& t = faces_[f];
        for (int k = 0; k < 3; ++k) {
          const FaceId g = across(f, t[k], t[(k + 1) % 3]);
          if (g == kInvalidId || face_mark_[g] == in) continue;
          const std::uint32_t m = face_mark_[g];
          if (m >= base && m < base + b) {
            const std::uint32_t ri = root(i), rj = root(m - base);
            if (ri != rj) parent[rj] = ri;
            continue;
          }
          face_mark_[g] = base + i;
          visited[i].push_back(g);
        }
      }
    }
  }

  // The zone passes: seeds spaced spacing_ over the given vertices, balls of radius_.
  void run_pass(const std::vector<VertexId>& order, HandleResult& result) {
    for (VertexId seed : order) {
      if (covered_[seed] || vertex_faces_[seed].empty()) continue;
      process_seed(seed, radius_, true, result);
    }
  }

  // The screen's candidates, on the mesh as the cuts so far left it. A ball may hold more than
  // one short loop: the seed is taken again after each cut.
  void run_candidates(const std::vector<VertexId>& candidates, double radius, HandleResult& result) {
    for (VertexId seed : candidates) {
      for (int again = 0; again < kMaxRegionRounds; ++again) {
        if (vertex_faces_[seed].empty() || !process_seed(seed, radius, false, result)) break;
      }
    }
  }

  // The smallest prefix of the ball that holds a short loop (0: none), with its region.
  std::size_t smallest_handle(const std::vector<FaceId>& ball, Region& region, Verdict& verdict) {
    std::vector<FaceId> prefix = ball;
    verdict = analyze(prefix, region);
    if (verdict != Verdict::handle) return 0;
    std::size_t lo = 1, hi = ball.size();
    while (lo < hi) {
      const std::size_t mid = lo + (hi - lo) / 2;
      prefix.assign(ball.begin(), ball.begin() + static_cast<std::ptrdiff_t>(mid));
      Region probe;
      if (analyze(prefix, probe) == Verdict::handle)
        hi = mid;
      else
        lo = mid + 1;
    }
    prefix.assign(ball.begin(), ball.begin() + static_cast<std::ptrdiff_t>(hi));
    region = Region{};
    if (analyze(prefix, region) != Verdict::handle) return 0;
    return hi;
  }

  // Grows the ball of `radius` around the seed; cuts the smallest region with a short loop in it.
  // The front closed that loop at the last face of the smallest prefix, so a ball grown from there
  // holds it at about half the loop's length: that one is cut when it is smaller (the seed may be
  // up to a spacing away from the loop). true: a cut was made.
  bool process_seed(VertexId seed, double radius, bool cover, HandleResult& result) {
    ++result.seeds;
    grow(seed, radius);
    if (cover) {
      for (VertexId v : settled_) {
        if (distance_[v] <= spacing_) covered_[v] = 1;
      }
    }
    std::vector<FaceId> ball;
    ball_faces(ball);
    if (ball.empty()) return false;
    cap_floor_ = ball.size();
    Region region;
    Verdict verdict;
    const std::size_t size = smallest_handle(ball, region, verdict);
    if (verdict == Verdict::boundary) ++result.refused_boundary;
    if (verdict == Verdict::separating) ++result.refused_separating;
    if (size == 0) return options_.pockets && !region.pocket.empty() && cut_smallest_pocket(ball, result);
    thin_band(ball, size, region);
    // The closing face's farthest corner: on the loop.
    VertexId closing = faces_[ball[size - 1]][0];
    for (VertexId v : faces_[ball[size - 1]]) {
      if (distance_[v] > distance_[closing]) closing = v;
    }
    if (closing != seed) {
      grow(closing, radius);
      ball_faces(ball);
      Region near;
      Verdict v2;
      const std::size_t near_size = ball.empty() ? 0 : smallest_handle(ball, near, v2);
      if (near_size > 0) {
        thin_band(ball, near_size, near);
        if (near.faces.size() < region.faces.size()) region = std::move(near);
      }
    }
    cut(region, result);
    return true;
  }

  // The loop itself instead of the whole ball: the closing face's edge with the two tree paths
  // from its ends back to where they meet is a loop the front closed; the faces around it are a
  // thin band. Cut that when the analysis agrees it holds a handle: the surface moves by about
  // the band's width instead of the ball's radius (dragon at 1 %: 0.86 % of the diagonal -> see
  // docs/decisions/handles.md).
  void thin_band(const std::vector<FaceId>& ball, std::size_t size, Region& region) {
    const Triangle closing = faces_[ball[size - 1]];
    for (int k = 0; k < 3; ++k) {
      const VertexId a = closing[k], b = closing[(k + 1) % 3];
      const std::uint32_t mark = next_stamp();
      std::vector<VertexId> loop;
      for (VertexId v = a; v != kInvalidId; v = parent_[v]) {
        vertex_mark_[v] = mark;
        loop.push_back(v);
      }
      VertexId meet = b;
      std::vector<VertexId> other;
      while (meet != kInvalidId && vertex_mark_[meet] != mark) {
        other.push_back(meet);
        meet = parent_[meet];
      }
      for (VertexId v : loop) vertex_mark_[v] = 0;
      if (meet == kInvalidId) continue;
      while (!loop.empty() && loop.back() != meet) loop.pop_back();
      loop.insert(loop.end(), other.rbegin(), other.rend());
      if (loop.size() < 3) continue;
      const std::uint32_t in = next_stamp();
      std::vector<FaceId> band;
      band.push_back(ball[size - 1]);
      face_mark_[ball[size - 1]] = in;
      for (VertexId v : loop) {
        for (FaceId f : vertex_faces_[v]) {
          if (face_mark_[f] != in) {
            face_mark_[f] = in;
            band.push_back(f);
          }
        }
      }
      Region thin;
      if (band.size() < region.faces.size() && analyze(band, thin) == Verdict::handle) {
        region = std::move(thin);
        return;
      }
    }
  }

  // The pocket of the smallest prefix that has one (the front has just closed around its neck):
  // removed, its loop filled. The ball's faces stay.
  bool cut_smallest_pocket(const std::vector<FaceId>& ball, HandleResult& result) {
    std::vector<FaceId> prefix;
    std::size_t lo = 1, hi = ball.size();
    while (lo < hi) {
      const std::size_t mid = lo + (hi - lo) / 2;
      prefix.assign(ball.begin(), ball.begin() + static_cast<std::ptrdiff_t>(mid));
      Region probe;
      analyze(prefix, probe);
      if (!probe.pocket.empty())
        hi = mid;
      else
        lo = mid + 1;
    }
    prefix.assign(ball.begin(), ball.begin() + static_cast<std::ptrdiff_t>(hi));
    Region region;
    analyze(prefix, region);
    if (region.pocket.empty()) return false;
    const std::vector<VertexId>& loop = region.pocket_loop;
    FaceId donor = kInvalidId;
    const std::uint32_t in = next_stamp();
    for (FaceId f : region.pocket) face_mark_[f] = in;
    for (FaceId g : vertex_faces_[loop[0]]) {
      if (face_mark_[g] != in && has(g, loop[1])) donor = g;
    }
    for (FaceId f : region.pocket) {
      alive_[f] = 0;
      face_mark_[f] = 0;
      for (VertexId v : faces_[f]) detach(f, v);
    }
    result.faces_removed += region.pocket.size();
    fill(loop, donor_[donor == kInvalidId ? region.pocket.front() : donor], result);
    ++result.pockets_removed;
    result.handles_removed += static_cast<std::size_t>(std::max(region.pocket_genus, 0));
    return true;
  }

  // Removes the region and fills every loop with a disk.
  void cut(const Region& region, HandleResult& result) {
    // The face outside each loop's first edge: the fill's donor for per-face attributes.
    std::vector<FaceId> donors;
    const std::uint32_t in = next_stamp();
    for (FaceId f : region.faces) face_mark_[f] = in;
    for (const std::vector<VertexId>& loop : region.loops) {
      FaceId donor = kInvalidId;
      for (FaceId g : vertex_faces_[loop[0]]) {
        if (face_mark_[g] != in && has(g, loop[1])) donor = g;
      }
      donors.push_back(donor == kInvalidId ? region.faces.front() : donor);
    }
    for (FaceId f : region.faces) {
      alive_[f] = 0;
      face_mark_[f] = 0;
      for (VertexId v : faces_[f]) detach(f, v);
    }
    result.faces_removed += region.faces.size();
    for (std::size_t i = 0; i < region.loops.size(); ++i) fill(region.loops[i], donor_[donors[i]], result);
    ++result.cuts;
    result.handles_removed += static_cast<std::size_t>(region.delta_genus);
    if (region.genus > 0)
      ++result.enclosed_cuts;
    else
      ++result.band_cuts;
  }

  // A disk on the loop: a fan around its centroid, then rounds of splitting long inner edges,
  // flipping to better triangles and smoothing the new vertices.
  void fill(const std::vector<VertexId>& loop, FaceId donor, HandleResult& result) {
    const std::size_t n = loop.size();
    Vec3 centre;
    double rim = 0;
    for (std::size_t k = 0; k < n; ++k) {
      centre += positions_[loop[k]];
      rim += distance(positions_[loop[k]], positions_[loop[(k + 1) % n]]);
      rims_.push_back(loop[k]);
    }
    const double target = rim / static_cast<double>(n);
    std::vector<VertexId> inner{add_vertex(centre / static_cast<double>(n))};
    std::vector<FaceId> patch;
    for (std::size_t k = 0; k < n; ++k)
      patch.push_back(add_face({inner[0], loop[k], loop[(k + 1) % n]}, donor));
    const std::uint32_t mine = next_stamp();
    for (FaceId f : patch) face_mark_[f] = mine;

    auto inner_edge = [&](FaceId f, int k, FaceId& g) {
      const Triangle& t = faces_[f];
      g = across(f, t[k], t[(k + 1) % 3]);
      return g != kInvalidId && face_mark_[g] == mine;
    };
    for (int round = 0; round < kFillRounds; ++round) {
      // Splits, longest first: each a new vertex on the edge's midpoint and two faces more.
      std::vector<std::pair<double, std::pair<VertexId, VertexId>>> longs;
      for (FaceId f : patch) {
        for (int k = 0; k < 3; ++k) {
          FaceId g;
          if (!inner_edge(f, k, g) || g < f) continue;
          const VertexId a = faces_[f][k], b = faces_[f][(k + 1) % 3];
          const double len = distance(positions_[a], positions_[b]);
          if (len > 4.0 / 3.0 * target) longs.push_back({len, {a, b}});
        }
      }
      std::sort(longs.rbegin(), longs.rend());
      for (const auto& [len, e] : longs) split(e.first, e.second, mine, patch, inner, donor);
      for (int sweep = 0; sweep < 4; ++sweep) {
        if (flip_pass(patch, mine) == 0) break;
      }
      smooth(inner);
    }
    for (FaceId f : patch) face_mark_[f] = 0;
    result.faces_added += patch.size();
    result.vertices_added += inner.size();
  }

  // The patch face holding the half-edge a -> b, or kInvalidId.
  FaceId face_with(VertexId a, VertexId b, std::uint32_t mine, int& k_out) const {
    for (FaceId f : vertex_faces_[a]) {
      if (face_mark_[f] != mine) continue;
      const Triangle& t = faces_[f];
      for (int k = 0; k < 3; ++k) {
        if (t[k] == a && t[(k + 1) % 3] == b) {
          k_out = k;
          return f;
        }
      }
    }
    return kInvalidId;
  }

  void split(VertexId a, VertexId b, std::uint32_t mine, std::vector<FaceId>& patch,
             std::vector<VertexId>& inner, FaceId donor) {
    int k1 = 0, k2 = 0;
    const FaceId f1 = face_with(a, b, mine, k1);
    const FaceId f2 = face_with(b, a, mine, k2);
    if (f1 == kInvalidId || f2 == kInvalidId) return;
    const VertexId x = faces_[f1][(k1 + 2) % 3], y = faces_[f2][(k2 + 2) % 3];
    const VertexId m = add_vertex((positions_[a] + positions_[b]) * 0.5);
    inner.push_back(m);
    detach(f1, b);
    detach(f2, a);
    faces_[f1] = {a, m, x};
    faces_[f2] = {b, m, y};
    vertex_faces_.add(m, f1);
    vertex_faces_.add(m, f2);
    const FaceId g1 = add_face({m, b, x}, donor);
    const FaceId g2 = add_face({m, a, y}, donor);
    face_mark_[g1] = face_mark_[g2] = mine;
    patch.push_back(g1);
    patch.push_back(g2);
  }

  static double quality(const Vec3& a, const Vec3& b, const Vec3& c) { return triangle_quality(a, b, c); }

  // Flips inner edges where both new triangles are better than the worse old one and do not fold.
  std::size_t flip_pass(const std::vector<FaceId>& patch, std::uint32_t mine) {
    std::size_t flips = 0;
    for (FaceId f1 : patch) {
      for (int k = 0; k < 3; ++k) {
        const Triangle t1 = faces_[f1];
        const VertexId a = t1[k], b = t1[(k + 1) % 3], x = t1[(k + 2) % 3];
        int k2 = 0;
        const FaceId f2 = face_with(b, a, mine, k2);
        if (f2 == kInvalidId) continue;
        const VertexId y = faces_[f2][(k2 + 2) % 3];
        if (x == y || edge_exists(x, y)) continue;
        const Vec3 &pa = positions_[a], &pb = positions_[b], &px = positions_[x], &py = positions_[y];
        const double before = std::min(quality(pa, pb, px), quality(pb, pa, py));
        const double after = std::min(quality(pa, py, px), quality(pb, px, py));
        if (after <= before + 1e-9) continue;
        if (dot(triangle_normal_unnormalized(pa, py, px), triangle_normal_unnormalized(pb, px, py)) <= 0)
          continue;
        detach(f2, a);
        detach(f1, b);
        faces_[f1] = {a, y, x};
        faces_[f2] = {b, x, y};
        vertex_faces_.add(x, f2);
        vertex_faces_.add(y, f1);
        ++flips;
        break;  // f1 changed: its other edges next sweep
      }
    }
    return flips;
  }

  void smooth(const std::vector<VertexId>& inner) {
    for (int step = 0; step < options_.fill_smoothing_steps; ++step) {
      for (VertexId v : inner) {
        Vec3 sum;
        double count = 0;
        for (FaceId f : vertex_faces_[v]) {
          for (VertexId w : faces_[f]) {
            if (w == v) continue;
            sum += positions_[w];
            count += 1;
          }
        }
        if (count > 0) positions_[v] = sum / count;
      }
    }
  }

  // Vertices within `radius` of the given ones (multi-source Dijkstra), in index order, uncovered
  // again so the next pass seeds them.
  std::vector<VertexId> zone_around(const std::vector<VertexId>& sources, double radius) {
    reset_distances();
    using Item = std::pair<double, VertexId>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
    std::vector<VertexId> touched;
    for (VertexId s : sources) {
      if (distance_[s] == 0) continue;
      if (distance_[s] == kInf) touched.push_back(s);
      distance_[s] = 0;
      heap.push({0.0, s});
    }
    std::vector<VertexId> zone;
    while (!heap.empty()) {
      const auto [d, v] = heap.top();
      heap.pop();
      if (d > distance_[v] || vertex_mark_[v] == kSettledMark) continue;
      vertex_mark_[v] = kSettledMark;
      zone.push_back(v);
      for (FaceId f : vertex_faces_[v]) {
        for (VertexId w : faces_[f]) {
          const double nd = d + distance(positions_[v], positions_[w]);
          if (nd <= radius && nd < distance_[w]) {
            if (distance_[w] == kInf) touched.push_back(w);
            distance_[w] = nd;
            heap.push({nd, w});
          }
        }
      }
    }
    for (VertexId v : touched) distance_[v] = kInf;
    for (VertexId v : zone) {
      vertex_mark_[v] = 0;
      covered_[v] = 0;
    }
    std::sort(zone.begin(), zone.end());
    return zone;
  }

  static constexpr std::uint32_t kSettledMark = 0xFFFFFFFFu;

  std::vector<Vec3> positions_;
  std::vector<Triangle> faces_;
  std::vector<char> alive_;
  VertexFaces vertex_faces_;
  std::vector<FaceId> donor_;
  const std::size_t input_faces_, input_vertices_;
  const HandleOptions& options_;
  const double spacing_;  // seeds at most this far from every vertex (edge metric)
  // Balls up to this radius: a loop of length L lies in the ball of radius L / 2 around any of its
  // points, and a seed is within spacing_ of that point.
  const double radius_;
  const double size_;          // the longest loop removed
  std::size_t cap_floor_ = 0;  // enclosed pieces up to this many faces are the ball's (its face count)

  std::vector<double> distance_;
  std::vector<VertexId> parent_;  // the last grow()'s shortest-path tree
  std::vector<VertexId> settled_, reached_;
  std::vector<std::uint32_t> vertex_mark_;
  std::vector<std::uint32_t> face_mark_;
  std::vector<char> covered_;
  std::vector<VertexId> rims_;  // loop vertices of this pass's cuts
  std::uint32_t stamp_ = 0;
};

}  // namespace

Result<HandleResult> remove_handles(const TriangleMesh& mesh, const HandleOptions& options,
                                    const MeshTopology* topology) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!std::isfinite(options.size_percent) || options.size_percent < 0 || options.size_percent > 100 ||
      options.max_passes < 1 || options.fill_smoothing_steps < 0) {
    return make_error(
        ErrorKind::invalid_option, "invalid_remove_handles",
        "remove_handles must be 0 (off) or a percentage of the bounding-box diagonal up to 100");
  }
  HandleResult result;
  const MeshTopology before = topology ? *topology : analyze_topology(mesh);
  result.genus_before = before.genus;
  if (options.size_percent > 0 && (before.non_manifold_edges > 0 || before.non_manifold_vertices > 0 ||
                                   before.orientation_conflict_edges > 0)) {
    return make_error(ErrorKind::invalid_input, "not_manifold",
                      "handle removal needs a manifold, consistently oriented mesh (clean it first)");
  }
  auto unchanged = [&]() {
    result.mesh = mesh;
    result.face_origin.resize(mesh.faces.size());
    std::iota(result.face_origin.begin(), result.face_origin.end(), FaceId{0});
    result.vertex_origin.resize(mesh.positions.size());
    std::iota(result.vertex_origin.begin(), result.vertex_origin.end(), VertexId{0});
    result.fill_face_begin = mesh.faces.size();
    result.genus_after = before.genus;
  };
  if (options.size_percent == 0 || before.genus.value_or(0) == 0) {
    unchanged();
    result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return result;
  }
  const double size = options.size_percent / 100.0 * before.bbox_diagonal;
  Repair repair(mesh, options, size);
  repair.run(mesh, size, options.threads, result);
  // The cuts' own count must be the Euler characteristic's, on a manifold with the input's
  // components and boundary: a repair that does not add up is a bug, reported, never passed on.
  Repair::Counts counts;
  const bool manifold = repair.verify(counts);
  const long long euler_before = static_cast<long long>(before.vertices) -
                                 static_cast<long long>(before.edges) + static_cast<long long>(before.faces);
  const long long edges = (3 * counts.faces + counts.boundary_half_edges) / 2;
  const long long euler_after = counts.vertices - edges + counts.faces;
  const int removed = static_cast<int>(result.handles_removed);
  const bool consistent = manifold && counts.components == before.components &&
                          euler_after - euler_before == 2LL * removed && removed <= *before.genus;
  if (!consistent) {
    return make_error(ErrorKind::internal, "handle_removal_inconsistent",
                      "handle removal of " + std::to_string(removed) + " handles from genus " +
                          std::to_string(*before.genus) + " changed the Euler characteristic by " +
                          std::to_string(euler_after - euler_before) +
                          (manifold ? std::string() : std::string(" and left a non-manifold mesh")));
  }
  result.genus_after = *before.genus - removed;
  repair.write(result);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace pdemesh
