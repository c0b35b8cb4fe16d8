// Benchmark and measurement of stages 5-6: PDE patch fit error per (N, a) on synthetic patches
// (the table behind the PdePatchOptions defaults), then the time to fit 200 patches and to evaluate
// their level-5 grids through resample_levels (200 * 1024 faces).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <vector>

#include "core/mesh_io.h"
#include "core/parameterize.h"
#include "core/pde_patch.h"
#include "core/resample.h"
#include "tests/real_patch_support.h"

namespace pt = pdemesh::parameter_triangle;
using pdemesh::Vec2;
using pdemesh::Vec3;

namespace {

struct Case {
  const char* name;
  pdemesh::PdeSampler sampler;
  // Geometric distance of a 3D point to the analytic surface (an upper bound for height fields).
  std::function<double(const Vec3&)> distance;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Process CPU seconds (all threads): on a shared, loaded machine wall time alone misleads.
double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

}  // namespace

int main() {
  const double radius = 2.0;
  std::vector<Case> cases = {
      {"sphere cap r=2",
       [&](const Vec2& p) {
         return Vec3{p.x, p.y, std::sqrt(radius * radius - p.x * p.x - p.y * p.y)};
       },
       [&](const Vec3& q) { return std::abs(pdemesh::norm(q) - radius); }},
      {"saddle z=0.5(x2-y2)",
       [](const Vec2& p) {
         return Vec3{p.x, p.y, 0.5 * (p.x * p.x - p.y * p.y)};
       },
       [](const Vec3& q) { return std::abs(q.z - 0.5 * (q.x * q.x - q.y * q.y)); }},
      {"bump z=0.3exp(-2r2)",
       [](const Vec2& p) {
         return Vec3{p.x, p.y, 0.3 * std::exp(-2 * (p.x * p.x + p.y * p.y))};
       },
       [](const Vec3& q) { return std::abs(q.z - 0.3 * std::exp(-2 * (q.x * q.x + q.y * q.y))); }},
  };
  std::printf("PDE fit error, %% of the patch diagonal, level-5 grid (561 points), M = 384\n");
  std::printf("geo = distance to the analytic surface, par = |P(p) - S(p)| at the same parameter point\n");
  std::printf("%-22s %3s %5s %10s %10s %10s %5s %6s\n", "case", "N", "a", "geo max", "geo rms", "par max",
              "kept", "w");
  const int kGrid = 32;
  for (const Case& c : cases) {
    for (int n : {0, 1, 2, 3, 4, 8}) {
      for (double a : {0.1, 0.25, 0.5, 1.0, 2.0}) {
        pdemesh::PdePatchOptions o;
        o.modes = n;
        o.a = a;
        o.samples = 384;
        o.residual_test_level = 5;
        auto fit = pdemesh::fit_pde_patch(c.sampler, o);
        if (!fit.ok()) {
          std::printf("%-22s %3d %5.2f error %s\n", c.name, n, a, fit.error().code.c_str());
          continue;
        }
        double geo_max = 0, geo_sq = 0;
        int count = 0;
        for (int i = 0; i <= kGrid; ++i)
          for (int j = 0; i + j <= kGrid; ++j) {
            const Vec2 p =
                pt::from_barycentric({double(i) / kGrid, double(j) / kGrid, double(kGrid - i - j) / kGrid});
            const double d = c.distance(fit->patch.position(p));
            geo_max = std::max(geo_max, d);
            geo_sq += d * d;
            ++count;
          }
        const double diag = fit->patch_diagonal;
        std::printf("%-22s %3d %5.2f %9.4f%% %9.4f%% %9.4f%% %5d %6.2f%s\n", c.name, n, a,
                    100 * geo_max / diag, 100 * std::sqrt(geo_sq / count) / diag, 100 * fit->max_residual,
                    fit->modes_used, fit->remainder_rate, fit->remainder_rate_clamped ? " clamped" : "");
      }
    }
  }
  for (double u1 : {0.25, 1.0 / 3.0, 0.5}) {
    const double u2 = u1 == 0.25 ? 0.5 : (u1 == 0.5 ? 0.8 : 2.0 / 3.0);
    pdemesh::PdePatchOptions o;
    o.u1 = u1;
    o.u2 = u2;
    o.residual_test_level = 5;
    auto fit = pdemesh::fit_pde_patch(cases[0].sampler, o);
    if (fit.ok())
      std::printf("sphere cap, defaults, u1=%.2f u2=%.2f: par max %.4f%%\n", u1, u2, 100 * fit->max_residual);
  }
  for (int m : {48, 96, 192, 384, 768}) {
    pdemesh::PdePatchOptions o;
    o.samples = m;
    o.residual_test_level = 5;
    auto fit = pdemesh::fit_pde_patch(cases[1].sampler, o);
    if (fit.ok()) std::printf("saddle, defaults, M=%d: par max %.4f%%\n", m, 100 * fit->max_residual);
  }

  // Real patches: 7-ring disks of bunny_hr (~300 faces each, the size of a patch of a 200-face base
  // mesh), mean value parameterized; error = distance from the PDE grid points to the patch.
  {
    const std::string path =
        std::string(PDEMESH_SHARED_DATA_DEFAULT) + "/original/stanford-bunny/bunny_hr.obj";
    auto read = pdemesh::read_mesh_file(path);
    if (!read.ok()) {
      std::printf("bunny_hr not readable (%s): real-patch table skipped\n", read.error().code.c_str());
    } else {
      const pdemesh::TriangleMesh& mesh = read->mesh;
      std::vector<pdemesh::PatchDisk> disks;
      std::vector<pdemesh::PatchParameterization> params;
      for (int k = 0; k < 40 && disks.size() < 20; ++k) {
        auto disk = pdemesh::test::ring_disk(
            mesh, static_cast<pdemesh::VertexId>((k * 7919u) % mesh.vertex_count()), 7);
        if (!disk) continue;
        auto param = pdemesh::parameterize_patch(*disk);
        if (!param.ok() || param->inverted_triangles > 0) continue;
        disks.push_back(std::move(*disk));
        params.push_back(std::move(*param));
      }
      pdemesh::PatchDisk whole;
      whole.positions = mesh.positions;
      double mean_diag = 0;
      for (const auto& d : disks) mean_diag += pdemesh::test::patch_diagonal(d) / disks.size();
      std::printf(
          "\nreal patches: %zu 7-ring disks of bunny_hr (mean patch diagonal %.3f of the mesh's)\n"
          "distance PDE -> patch, %% of patch diagonal, level-5 grid\n",
          disks.size(), mean_diag / pdemesh::test::patch_diagonal(whole));
      std::printf("%3s %5s %12s %12s %12s\n", "N", "a", "worst max", "mean max", "mean rms");
      for (int n : {0, 1, 2, 3, 4, 8}) {
        for (double a : {0.1, 0.25, 0.5, 1.0, 2.0}) {
          double worst = 0, mean_max = 0, mean_rms = 0;
          for (std::size_t d = 0; d < disks.size(); ++d) {
            const auto& param = params[d];
            pdemesh::PdePatchOptions po;
            po.modes = n;
            po.a = a;
            po.residual_test_level = -1;
            po.guard_level = -1;  // the series' own error (the guard would blend toward the patch)
            auto fit = pdemesh::fit_pde_patch([&](const Vec2& p) { return param.locate(p).position; }, po);
            if (!fit.ok()) continue;
            const double diag = pdemesh::test::patch_diagonal(disks[d]);
            double mx = 0, sq = 0;
            int count = 0;
            for (int i = 0; i <= kGrid; ++i)
              for (int j = 0; i + j <= kGrid; ++j) {
                const Vec2 p = pt::from_barycentric(
                    {double(i) / kGrid, double(j) / kGrid, double(kGrid - i - j) / kGrid});
                const double e = pdemesh::test::distance_to_patch(fit->patch.position(p), disks[d]) / diag;
                mx = std::max(mx, e);
                sq += e * e;
                ++count;
              }
            worst = std::max(worst, mx);
            mean_max += mx / disks.size();
            mean_rms += std::sqrt(sq / count) / disks.size();
          }
          std::printf("%3d %5.2f %11.4f%% %11.4f%% %11.4f%%\n", n, a, 100 * worst, 100 * mean_max,
                      100 * mean_rms);
        }
      }
    }
  }

  // Fold guard (PdePatchOptions::guard_level): a planar patch with a power singularity
  // |p - corner 0|^k at corner 0, as a mean value map has at a base-vertex corner whose 3D angle is
  // k * 60 degrees. Faces of the level grids folded against the sampled grid, PDE alone / guarded.
  std::printf(
      "\nfold guard: corner power k, folded faces per level (plain / guarded), guard-grid nodes blended\n");
  for (double k : {0.3, 0.4, 0.6, 0.8, 1.5, 2.5}) {
    const Vec2 c0 = pt::kCorners[0];
    const pdemesh::PdeSampler corner = [&](const Vec2& p) {
      const Vec2 d = p - c0;
      const double r = std::sqrt(pdemesh::dot(d, d));
      const double s = r > 0 ? std::pow(r, k - 1.0) : 0.0;
      return Vec3{c0.x + d.x * s, c0.y + d.y * s, 0.0};
    };
    pdemesh::PdePatchOptions off;
    off.guard_level = -1;
    auto plain = pdemesh::fit_pde_patch(corner, off);
    auto guarded = pdemesh::fit_pde_patch(corner);
    if (!plain.ok() || !guarded.ok()) continue;
    std::printf("  k=%.1f:", k);
    for (int level = 3; level <= 8; ++level) {
      const int g = 1 << level;
      int folded[2] = {0, 0};
      for (int which = 0; which < 2; ++which) {
        auto at = [&](int i, int j) {
          const Vec2 p = pt::from_barycentric({double(i) / g, double(j) / g, double(g - i - j) / g});
          if (i == 0 || j == 0 || i + j == g) return corner(p);
          return which == 0 ? plain->patch.position(p) : guarded->patch.position(p, corner);
        };
        auto face = [&](int i0, int j0, int i1, int j1, int i2, int j2) {
          const Vec3 a = at(i0, j0), b = at(i1, j1), c = at(i2, j2);
          folded[which] += pdemesh::cross(b - a, c - a).z <= 0;
        };
        for (int i = 0; i < g; ++i)
          for (int j = 0; i + j < g; ++j) {
            face(i + 1, j, i, j + 1, i, j);
            if (i + j + 2 <= g) face(i + 1, j, i + 1, j + 1, i, j + 1);
          }
      }
      std::printf("  L%d %d/%d", level, folded[0], folded[1]);
    }
    std::printf("   blended %d/%d\n", guarded->guard_blended_nodes, guarded->guard_nodes);
  }

  // Timing: 200 patches (synthetic sampler varied per patch), fit, then level 5 through resample.
  constexpr int kPatches = 200;
  std::vector<pdemesh::PdePatch> patches;
  patches.reserve(kPatches);
  pdemesh::PdePatchOptions o;
  o.residual_test_level = 4;  // as the pipeline reports it
  auto t0 = std::chrono::steady_clock::now();
  double c0 = cpu_seconds();
  for (int k = 0; k < kPatches; ++k) {
    const double s = 0.2 + 0.003 * k;
    auto fit = pdemesh::fit_pde_patch(
        [&](const Vec2& p) {
          return Vec3{p.x, p.y, s * (p.x * p.x - p.y * p.y) + 0.1 * std::sin(3 * p.x + k)};
        },
        o);
    if (!fit.ok()) return 1;
    patches.push_back(fit->patch);
  }
  const double fit_time = seconds_since(t0), fit_cpu = cpu_seconds() - c0;
  {
    pdemesh::PdePatchOptions unguarded = o;
    unguarded.guard_level = -1;
    const double u0 = cpu_seconds();
    for (int k = 0; k < kPatches; ++k) {
      const double s = 0.2 + 0.003 * k;
      auto fit = pdemesh::fit_pde_patch(
          [&](const Vec2& p) {
            return Vec3{p.x, p.y, s * (p.x * p.x - p.y * p.y) + 0.1 * std::sin(3 * p.x + k)};
          },
          unguarded);
      if (!fit.ok()) return 1;
    }
    const double unguarded_cpu = cpu_seconds() - u0;
    std::printf("fit %d patches without the fold guard: %.1f ms CPU (the guard's level-%d grid: +%.1f ms)\n",
                kPatches, 1e3 * unguarded_cpu, o.guard_level, 1e3 * (fit_cpu - unguarded_cpu));
  }

  // A base mesh for the 200 patches: a strip of 100 quads, two triangles each (an open surface),
  // with each face evaluated through its own patch.
  std::vector<pdemesh::Triangle> faces;
  const int columns = 100;
  for (int c = 0; c < columns; ++c) {
    const auto a = static_cast<pdemesh::VertexId>(c), b = a + 1, d = a + columns + 1, e = d + 1;
    faces.push_back({a, b, e});
    faces.push_back({a, e, d});
  }
  pdemesh::LevelEvaluator ev;
  ev.vertex = [&](pdemesh::VertexId v) {
    return Vec3{double(v % (columns + 1)), double(v / (columns + 1)), 0};
  };
  ev.edge = [&](pdemesh::VertexId a, pdemesh::VertexId b, double t) {
    return ev.vertex(a) * (1 - t) + ev.vertex(b) * t;
  };
  ev.interior = [&](pdemesh::FaceId f, const std::array<double, 3>& bary) {
    return patches[f].position(pt::from_barycentric(bary));
  };
  pdemesh::ResampleOptions ro;
  ro.levels = 5;
  ro.threads = 2;
  t0 = std::chrono::steady_clock::now();
  c0 = cpu_seconds();
  auto levels = pdemesh::resample_levels(2 * (columns + 1), faces, ev, ro);
  const double level_time = seconds_since(t0), level_cpu = cpu_seconds() - c0;
  if (!levels.ok()) {
    std::printf("resample failed: %s\n", levels.error().message.c_str());
    return 1;
  }
  ro.threads = 1;
  t0 = std::chrono::steady_clock::now();
  auto levels1 = pdemesh::resample_levels(2 * (columns + 1), faces, ev, ro);
  const double level_time1 = seconds_since(t0);
  std::printf(
      "fit %d patches (N=%d, a=%.2f, M=%d, residual level %d): %.1f ms wall, %.1f ms CPU (%.3f ms per "
      "patch)\n",
      kPatches, o.modes, o.a, o.samples, o.residual_test_level, 1e3 * fit_time, 1e3 * fit_cpu,
      1e3 * fit_cpu / kPatches);
  std::printf(
      "levels 0..5 of %zu base faces (%zu faces, %zu vertices at level 5), PDE evaluated: "
      "%.1f ms wall / %.1f ms CPU on 2 threads, %.1f ms wall on 1\n",
      faces.size(), levels->levels.back().face_count(), levels->levels.back().vertex_count(),
      1e3 * level_time, 1e3 * level_cpu, 1e3 * level_time1);
  // Dragon scale: 2,000 base faces, levels 0..4, cheap evaluator (connectivity and memory cost).
  {
    std::vector<pdemesh::Triangle> big;
    const int cols = 1000;
    for (int c = 0; c < cols; ++c) {
      const auto a = static_cast<pdemesh::VertexId>(c), b = a + 1, d = a + cols + 1, e = d + 1;
      big.push_back({a, b, e});
      big.push_back({a, e, d});
    }
    pdemesh::LevelEvaluator flat;
    flat.vertex = [&](pdemesh::VertexId v) {
      return Vec3{double(v % (cols + 1)), double(v / (cols + 1)), 0};
    };
    flat.edge = [&](pdemesh::VertexId a, pdemesh::VertexId b, double t) {
      return flat.vertex(a) * (1 - t) + flat.vertex(b) * t;
    };
    flat.interior = [&](pdemesh::FaceId f, const std::array<double, 3>& w) {
      return Vec3{w[0] + f, w[1], w[2]};
    };
    pdemesh::ResampleOptions bo;
    bo.levels = 4;
    bo.threads = 2;
    t0 = std::chrono::steady_clock::now();
    c0 = cpu_seconds();
    auto r = pdemesh::resample_levels(2 * (cols + 1), big, flat, bo);
    if (!r.ok()) return 1;
    std::printf("levels 0..4 of %zu base faces (%zu faces at level 4): %.1f ms wall / %.1f ms CPU\n",
                big.size(), r->levels.back().face_count(), 1e3 * seconds_since(t0),
                1e3 * (cpu_seconds() - c0));
  }
  return levels1.ok() ? 0 : 1;
}
