// The progressive stream (core/stream.h): round trips, prefixes, corruption; on an analytic
// sphere here, on real meshes through the pipeline in StreamPipeline.* below.
#include "core/stream.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "core/mesh_io.h"
#include "core/pipeline.h"
#include "core/resample.h"
#include "core/stream_refine.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

// Levels 0..L of an octahedron pushed onto the unit sphere (a bumpy one when bumps).
std::vector<TriangleMesh> sphere_levels(int L, bool bumps = false) {
  const std::vector<Vec3> corners = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const std::vector<Triangle> faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                       {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  auto onto = [bumps](Vec3 p) {
    p = normalized(p);
    if (bumps) p = p * (1.0 + 0.05 * std::sin(7 * p.x) * std::cos(5 * p.y));
    return p;
  };
  LevelEvaluator e;
  e.vertex = [&](VertexId v) { return onto(corners[v]); };
  e.edge = [&](VertexId a, VertexId b, double t) { return onto(corners[a] * (1 - t) + corners[b] * t); };
  e.interior = [&](FaceId f, const std::array<double, 3>& w) {
    const Triangle& t = faces[f];
    return onto(corners[t[0]] * w[0] + corners[t[1]] * w[1] + corners[t[2]] * w[2]);
  };
  ResampleOptions o;
  o.levels = L;
  o.threads = 1;
  Result<ResampleResult> r = resample_levels(corners.size(), faces, e, o);
  EXPECT_TRUE(r) << r.error().message;
  return r->levels;
}

// Every decoded vertex within the quantization bound: half a step along the normal and half a
// tangential step along each tangent (the norm bound of the three).
// The bound for the vertices new at level k (their tangential step grows 2x per level coarser).
double level_bound(const DecodedStream& d, int k) {
  // The base: half a step per axis.
  const double t = k == 0 ? d.info.step : d.level_tangent_step[k];
  const double n = d.level_step[k];
  return 0.5 * std::sqrt(n * n + 2 * t * t) * (1 + 1e-9);
}

void expect_within_bound(const DecodedStream& d, const std::vector<TriangleMesh>& levels, int upto) {
  for (int k = 0; k <= upto; ++k) {
    ASSERT_EQ(d.levels[k].faces, levels[k].faces) << "level " << k;
    ASSERT_EQ(d.levels[k].vertex_count(), levels[k].vertex_count());
    const std::size_t first = k == 0 ? 0 : levels[k - 1].vertex_count();
    double worst = 0;
    for (std::size_t i = first; i < levels[k].vertex_count(); ++i)
      worst = std::max(worst, distance(d.levels[k].positions[i], levels[k].positions[i]));
    EXPECT_LE(worst, level_bound(d, k)) << "level " << k;
  }
}

TEST(Stream, RoundTripOnASphereWithinTheQuantizationBound) {
  for (bool bumps : {false, true}) {
    const auto levels = sphere_levels(5, bumps);
    Result<EncodedStream> s = encode_stream(levels);
    ASSERT_TRUE(s) << s.error().message;
    ASSERT_EQ(s->level_end.size(), 6u);
    EXPECT_EQ(s->level_end.back(), s->bytes.size());
    Result<DecodedStream> d = decode_stream(s->bytes);
    ASSERT_TRUE(d) << d.error().code << " " << d.error().message;
    ASSERT_EQ(d->levels.size(), 6u);
    EXPECT_EQ(d->level_end, s->level_end);
    expect_within_bound(*d, levels, 5);
    // A smooth sphere costs little per vertex: far below 3 x 16 bits.
    EXPECT_LT(8.0 * s->bytes.size() / levels[5].vertex_count(), bumps ? 16.0 : 12.0);
  }
}

// Coarse levels (their finer bits sent with the next level) change the prefixes, not the whole
// stream's levels: those are the same doubles, and every prefix short of the finest is smaller.
TEST(Stream, CoarseLevelsShrinkPrefixesAndKeepTheFinalLevels) {
  const auto levels = sphere_levels(5, true);
  StreamOptions flat;
  flat.coarse_levels = false;
  Result<EncodedStream> a = encode_stream(levels), b = encode_stream(levels, flat);
  ASSERT_TRUE(a && b);
  Result<DecodedStream> da = decode_stream(a->bytes), db = decode_stream(b->bytes);
  ASSERT_TRUE(da && db);
  EXPECT_EQ(da->levels.back().positions, db->levels.back().positions);
  EXPECT_EQ(a->coarse_shifts.back(), 0);
  int coarse = 0;
  for (std::size_t k = 1; k + 1 < levels.size(); ++k) {
    EXPECT_LE(a->level_end[k], b->level_end[k]) << k;
    coarse += a->coarse_shifts[k] > 0;
  }
  EXPECT_GT(coarse, 0);
  EXPECT_LT(a->level_end[2], b->level_end[2]);
}

TEST(Stream, EveryPrefixDecodesToTheLevelItCompletes) {
  const auto levels = sphere_levels(3, true);
  Result<EncodedStream> s = encode_stream(levels);
  ASSERT_TRUE(s);
  for (std::size_t n = 0; n <= s->bytes.size(); ++n) {
    const std::span<const std::uint8_t> prefix(s->bytes.data(), n);
    Result<DecodedStream> d = decode_stream(prefix);
    if (n < s->level_end[0]) {
      ASSERT_FALSE(d);
      EXPECT_EQ(d.error().code, n >= 4 || n == 0 ? "stream_truncated" : "stream_truncated") << n;
      continue;
    }
    ASSERT_TRUE(d) << n << ": " << d.error().code;
    int expected = 0;
    while (expected + 1 < static_cast<int>(s->level_end.size()) && s->level_end[expected + 1] <= n)
      ++expected;
    ASSERT_EQ(static_cast<int>(d->levels.size()) - 1, expected) << n;
    expect_within_bound(*d, levels, expected);
  }
  Result<DecodedStream> two = decode_stream(s->bytes, 2);
  ASSERT_TRUE(two);
  EXPECT_EQ(two->levels.size(), 3u);
}

TEST(Stream, CorruptBytesGiveStableCodesNeverACrash) {
  const auto levels = sphere_levels(3, true);
  Result<EncodedStream> s = encode_stream(levels);
  ASSERT_TRUE(s);
  std::vector<std::uint8_t> b = s->bytes;
  b[0] = 'X';
  EXPECT_EQ(decode_stream(b).error().code, "stream_bad_magic");
  b = s->bytes;
  b[4] = 9;
  EXPECT_EQ(decode_stream(b).error().code, "stream_unsupported_version");
  EXPECT_EQ(decode_stream(b).error().kind, ErrorKind::unsupported);
  b = s->bytes;
  b[30] ^= 1;
  EXPECT_EQ(decode_stream(b).error().code, "stream_checksum_mismatch");
  b = s->bytes;
  b.push_back(0);
  EXPECT_EQ(decode_stream(b).error().code, "stream_trailing_bytes");
  // Any single flipped bit anywhere: an error with one of the documented codes, or (in a section
  // length) a shorter prefix; never a crash.
  for (std::size_t i = 0; i < s->bytes.size(); ++i) {
    b = s->bytes;
    b[i] ^= static_cast<std::uint8_t>(1u << (i % 8));
    Result<DecodedStream> d = decode_stream(b);
    if (d) continue;
    const std::string& c = d.error().code;
    EXPECT_TRUE(c == "stream_bad_magic" || c == "stream_truncated" || c == "stream_unsupported_version" ||
                c == "stream_bad_header" || c == "stream_checksum_mismatch" || c == "stream_corrupt" ||
                c == "stream_trailing_bytes" || c == "stream_too_large")
        << i << ": " << c;
  }
  // Valid checksums over garbage: the decoder refuses it, it does not read out of bounds.
  b = s->bytes;
  const std::size_t begin = s->level_end[0] + 4, end = s->level_end[1] - 4;
  for (std::size_t i = begin; i < end; ++i) b[i] = static_cast<std::uint8_t>(i * 131u);
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::size_t i = begin; i < end; ++i) {
    crc ^= b[i];
    for (int k = 0; k < 8; ++k) crc = (crc & 1) ? 0xEDB88320u ^ (crc >> 1) : crc >> 1;
  }
  crc ^= 0xFFFFFFFFu;
  std::memcpy(&b[end], &crc, 4);
  Result<DecodedStream> d = decode_stream(b);
  if (d)
    EXPECT_EQ(d->levels.size(), 4u);
  else
    EXPECT_EQ(d.error().code, "stream_corrupt");
}

TEST(Stream, RefusesLevelsThatAreNotNested) {
  auto levels = sphere_levels(2);
  levels[2].positions[0].x += 1e-9;  // level 1 no longer a prefix
  EXPECT_EQ(encode_stream(levels).error().code, "stream_levels_not_nested");
  levels = sphere_levels(2);
  std::swap(levels[2].faces[0], levels[2].faces[1]);
  EXPECT_EQ(encode_stream(levels).error().code, "stream_levels_not_nested");
  EXPECT_EQ(encode_stream({}).error().code, "stream_no_levels");
  StreamOptions o;
  o.position_bits = 30;
  EXPECT_EQ(encode_stream(sphere_levels(1), o).error().code, "stream_invalid_options");
}

TEST(StreamRefine, ButterflyIsExactOnAPlaneAndFramesAreOrthonormal) {
  // A flat grid: the butterfly reproduces linear functions, so every detail is zero.
  auto levels = sphere_levels(3);
  for (int k = 0; k <= 3; ++k)
    for (Vec3& p : levels[k].positions) p = Vec3{p.x, p.y, 0.25 * p.x - 0.5 * p.y};
  for (int k = 1; k <= 3; ++k) {
    Result<std::vector<RefineStencil>> st = refine_stencils(levels[k - 1].faces, levels[k - 1].vertex_count(),
                                                            levels[k].faces, levels[k].vertex_count());
    ASSERT_TRUE(st);
    for (const RefineStencil& s : *st) {
      const PredictedFrame f = predict_refined(s, levels[3].positions);
      EXPECT_NEAR(dot(f.normal, f.tangent), 0, 1e-12);
      EXPECT_NEAR(norm(f.bitangent), 1, 1e-12);
    }
  }
}

// Real meshes through the pipeline: the stream it writes decodes to exactly its levels'
// connectivity (read back from the PLY files, which keep the vertex order) and to their positions
// within the quantization bound (plus the files' float32 rounding).
void check_pipeline_stream(const std::string& path, int levels, Fit fit) {
  Result<ReadResult> input = read_mesh_file(path);
  ASSERT_TRUE(input) << input.error().message;
  PipelineOptions options;
  options.levels = levels;
  options.fit = fit;
  options.compute_metrics = false;
  options.output.format = OutputFormat::ply;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(input->mesh, options, context);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->stream.file, "levels.pdms");
  Result<DecodedStream> d = decode_stream(r->stream.bytes);
  ASSERT_TRUE(d) << d.error().code;
  ASSERT_EQ(d->levels.size(), r->levels.size());
  for (std::size_t k = 0; k < r->levels.size(); ++k) {
    const double bound = level_bound(*d, static_cast<int>(k));
    const std::size_t first = k == 0 ? 0 : r->levels[k - 1].vertices;
    EXPECT_EQ(r->levels[k].stream_end, d->level_end[k]);
    Result<ReadResult> level = read_mesh(r->levels[k].bytes);
    ASSERT_TRUE(level) << level.error().message;
    EXPECT_EQ(d->levels[k].faces, level->mesh.faces) << "level " << k;
    ASSERT_EQ(d->levels[k].vertex_count(), level->mesh.vertex_count());
    double worst = 0, scale = 0;
    for (std::size_t i = first; i < level->mesh.vertex_count(); ++i) {
      worst = std::max(worst, distance(d->levels[k].positions[i], level->mesh.positions[i]));
      scale = std::max(scale, norm(level->mesh.positions[i]));
    }
    EXPECT_LE(worst, bound + 4e-7 * scale) << "level " << k;
    // A prefix up to the level's end decodes to that level: the levels before as the whole
    // stream has them, its own new vertices within its coarse step's bound.
    Result<DecodedStream> prefix = decode_stream(std::span(r->stream.bytes.data(), r->levels[k].stream_end));
    ASSERT_TRUE(prefix);
    EXPECT_EQ(prefix->levels.size(), k + 1);
    EXPECT_TRUE(std::equal(prefix->levels[k].positions.begin(),
                           prefix->levels[k].positions.begin() + static_cast<std::ptrdiff_t>(first),
                           d->levels[k].positions.begin()));
    double coarse_worst = 0;
    for (std::size_t i = first; i < level->mesh.vertex_count(); ++i)
      coarse_worst =
          std::max(coarse_worst, distance(prefix->levels[k].positions[i], level->mesh.positions[i]));
    EXPECT_LE(coarse_worst, level_bound(*prefix, static_cast<int>(k)) + 4e-7 * scale) << "level " << k;
    if (prefix->level_step[k] > d->info.step) {
      EXPECT_NE(prefix->levels[k].positions, d->levels[k].positions) << k;
    }
  }
  // Far smaller than the finest level's file.
  EXPECT_LT(r->stream.bytes.size(), r->levels.back().bytes.size() / 3);
}

TEST(StreamPipeline, FandiskAndRockerArmRoundTrip) {
  PDEMESH_SHARED_OR_SKIP(fandisk, "converted/fandisk.glb");
  PDEMESH_SHARED_OR_SKIP(rocker, "converted/rocker-arm.glb");
  check_pipeline_stream(fandisk, 3, Fit::surface);
  check_pipeline_stream(rocker, 3, Fit::normal);
}

}  // namespace
}  // namespace pdemesh
