// The progressive stream's coder (format: proto/stream_format.md). web/viewer/stream_decoder.js
// is the same decoder in JavaScript; a change here is a change of the format there.
#include "core/stream.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <string>

#include "core/resample.h"
#include "core/stream_refine.h"

namespace pdemesh {

namespace {

constexpr std::uint8_t kMagic[4] = {'P', 'D', 'M', 'S'};
constexpr std::size_t kHeaderBytes = 56;
constexpr std::size_t kMaxBaseElements = std::size_t{1} << 26;
constexpr int kMaxStreamLevels = 10;
constexpr std::int64_t kMaxMagnitude = std::int64_t{1} << 30;

// ---- CRC-32 (IEEE 802.3, reflected, as zlib's crc32) -------------------------------------------

std::uint32_t crc32(const std::uint8_t* data, std::size_t n) {
  static const auto table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) c = table[(c ^ data[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

// ---- adaptive binary range coder (11-bit probabilities, adaptation shift 5) --------------------

constexpr std::uint32_t kProbBits = 11;
constexpr std::uint32_t kProbOne = 1u << kProbBits;
constexpr int kMoveBits = 5;
constexpr std::uint32_t kTop = 1u << 24;

struct BitModel {
  std::uint16_t p = kProbOne / 2;  // probability of a 0, in 1/2048
};

class RangeEncoder {
 public:
  void bit(BitModel& m, int b) {
    const std::uint32_t bound = (range_ >> kProbBits) * m.p;
    if (b == 0) {
      range_ = bound;
      m.p = static_cast<std::uint16_t>(m.p + ((kProbOne - m.p) >> kMoveBits));
    } else {
      low_ += bound;
      range_ -= bound;
      m.p = static_cast<std::uint16_t>(m.p - (m.p >> kMoveBits));
    }
    normalize();
  }
  void direct(std::uint32_t value, int bits) {
    for (int i = bits - 1; i >= 0; --i) {
      range_ >>= 1;
      if ((value >> i) & 1u) low_ += range_;
      normalize();
    }
  }
  std::vector<std::uint8_t> finish() {
    for (int i = 0; i < 5; ++i) shift_low();
    return std::move(out_);
  }

 private:
  void normalize() {
    while (range_ < kTop) {
      range_ <<= 8;
      shift_low();
    }
  }
  void shift_low() {
    if (static_cast<std::uint32_t>(low_) < 0xFF000000u || (low_ >> 32) != 0) {
      const auto carry = static_cast<std::uint8_t>(low_ >> 32);
      std::uint8_t temp = cache_;
      do {
        out_.push_back(static_cast<std::uint8_t>(temp + carry));
        temp = 0xFF;
      } while (--cache_size_ != 0);
      cache_ = static_cast<std::uint8_t>(low_ >> 24);
    }
    ++cache_size_;
    low_ = (low_ & 0x00FFFFFFu) << 8;
  }
  std::uint64_t low_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
  std::uint8_t cache_ = 0;
  std::uint64_t cache_size_ = 1;
  std::vector<std::uint8_t> out_;
};

class RangeDecoder {
 public:
  RangeDecoder(const std::uint8_t* data, std::size_t n) : data_(data), n_(n) {
    for (int i = 0; i < 5; ++i) code_ = (code_ << 8) | next();
  }
  int bit(BitModel& m) {
    const std::uint32_t bound = (range_ >> kProbBits) * m.p;
    int b;
    if (code_ < bound) {
      range_ = bound;
      m.p = static_cast<std::uint16_t>(m.p + ((kProbOne - m.p) >> kMoveBits));
      b = 0;
    } else {
      code_ -= bound;
      range_ -= bound;
      m.p = static_cast<std::uint16_t>(m.p - (m.p >> kMoveBits));
      b = 1;
    }
    normalize();
    return b;
  }
  std::uint32_t direct(int bits) {
    std::uint32_t v = 0;
    for (int i = 0; i < bits; ++i) {
      range_ >>= 1;
      std::uint32_t b = 0;
      if (code_ >= range_) {
        code_ -= range_;
        b = 1;
      }
      v = (v << 1) | b;
      normalize();
    }
    return v;
  }
  // The encoder's flush writes what the decoder reads and at most 4 bytes it does not need.
  bool overrun() const { return pos_ > n_; }
  bool leftover() const { return pos_ + 4 < n_; }

 private:
  std::uint32_t next() {
    const std::uint32_t b = pos_ < n_ ? data_[pos_] : 0;
    ++pos_;
    return b;
  }
  void normalize() {
    while (range_ < kTop) {
      range_ <<= 8;
      code_ = (code_ << 8) | next();
    }
  }
  const std::uint8_t* data_;
  std::size_t n_;
  std::size_t pos_ = 0;
  std::uint32_t code_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
};

// A signed integer: nonzero?, sign, bit length (unary, adaptive), the bit under the leading one
// (adaptive per length), the rest direct.
struct IntModel {
  BitModel zero, sign;
  std::array<BitModel, 24> length;
  std::array<BitModel, 32> mantissa;
};
constexpr int kMaxLengthBits = 31;

void put_int(RangeEncoder& rc, IntModel& m, std::int64_t v) {
  rc.bit(m.zero, v != 0);
  if (v == 0) return;
  rc.bit(m.sign, v < 0);
  const auto mag = static_cast<std::uint32_t>(v < 0 ? -v : v);
  const int nb = std::bit_width(mag);
  for (int i = 0; i < nb - 1; ++i) rc.bit(m.length[std::min(i, 23)], 1);
  rc.bit(m.length[std::min(nb - 1, 23)], 0);
  if (nb >= 2) rc.bit(m.mantissa[nb], static_cast<int>((mag >> (nb - 2)) & 1u));
  if (nb >= 3) rc.direct(mag & ((1u << (nb - 2)) - 1u), nb - 2);
}

// false: more length bits than any value the encoder writes (a corrupt section).
bool get_int(RangeDecoder& rc, IntModel& m, std::int64_t& v) {
  v = 0;
  if (!rc.bit(m.zero)) return true;
  const bool negative = rc.bit(m.sign) != 0;
  int nb = 1;
  while (rc.bit(m.length[std::min(nb - 1, 23)])) {
    if (++nb > kMaxLengthBits) return false;
  }
  std::uint32_t mag = 1;
  if (nb >= 2) mag = (mag << 1) | static_cast<std::uint32_t>(rc.bit(m.mantissa[nb]));
  if (nb >= 3) mag = (mag << (nb - 2)) | rc.direct(nb - 2);
  v = negative ? -static_cast<std::int64_t>(mag) : static_cast<std::int64_t>(mag);
  return true;
}

// ---- little-endian fields ----------------------------------------------------------------------

void put_u16(std::vector<std::uint8_t>& o, std::uint16_t v) {
  o.push_back(static_cast<std::uint8_t>(v));
  o.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_u32(std::vector<std::uint8_t>& o, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) o.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void put_f64(std::vector<std::uint8_t>& o, double v) {
  std::uint64_t u = 0;
  std::memcpy(&u, &v, 8);
  for (int i = 0; i < 8; ++i) o.push_back(static_cast<std::uint8_t>(u >> (8 * i)));
}
std::uint32_t get_u32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
         (std::uint32_t{p[3]} << 24);
}
double get_f64(const std::uint8_t* p) {
  std::uint64_t u = 0;
  for (int i = 7; i >= 0; --i) u = (u << 8) | p[i];
  double v = 0;
  std::memcpy(&v, &u, 8);
  return v;
}

void put_section(std::vector<std::uint8_t>& out, const std::vector<std::uint8_t>& payload) {
  put_u32(out, static_cast<std::uint32_t>(payload.size()));
  out.insert(out.end(), payload.begin(), payload.end());
  put_u32(out, crc32(payload.data(), payload.size()));
}

Error stream_error(const std::string& code, const std::string& message) {
  return make_error(ErrorKind::invalid_input, code, message);
}

// ---- shared by both sides ----------------------------------------------------------------------

// Per component: the context class of a new vertex from its edge's end points' details (0: both
// are base vertices; 1..7: one plus the bit length of the larger magnitude, capped).
// The end points' details are on the full step, the vertex's own on its level's coarse one: the
// magnitude is taken in the latter's units (shifted right by the level's coarse shift).
constexpr int kClasses = 8;
int detail_class(const std::vector<std::array<std::int32_t, 3>>& q, std::size_t base_vertices,
                 const RefineStencil& s, int c, int coarse_shift) {
  std::uint32_t m = 0;
  bool known = false;
  for (int e = 0; e < 2; ++e) {
    const VertexId v = s.v[e];
    if (v < base_vertices) continue;
    known = true;
    const std::int32_t x = q[v][c];
    m = std::max(m, static_cast<std::uint32_t>(x < 0 ? -x : x));
  }
  if (!known) return 0;
  return 1 + std::min(static_cast<int>(std::bit_width(m >> coarse_shift)), 6);
}

struct LevelModels {
  std::array<std::array<IntModel, kClasses>, 3> component;
  // The finer bits of the level before's details, per component: coarse value 0 or not.
  std::array<std::array<IntModel, 2>, 3> refine;
};

struct BaseModels {
  std::array<IntModel, 3> corner;  // first corner from the previous face's; the others from the first
  std::array<std::array<IntModel, 2>, 3> position;  // per axis: with earlier neighbours or not
};

// Earlier neighbours (lower ids) of every base vertex, each once, in order of first mention.
std::vector<std::vector<VertexId>> earlier_neighbours(std::size_t n, const std::vector<Triangle>& faces) {
  std::vector<std::vector<VertexId>> nb(n);
  for (const Triangle& f : faces) {
    for (int s = 0; s < 3; ++s) {
      const VertexId a = f[s], b = f[(s + 1) % 3];
      const VertexId lo = std::min(a, b), hi = std::max(a, b);
      std::vector<VertexId>& list = nb[hi];
      if (std::find(list.begin(), list.end(), lo) == list.end()) list.push_back(lo);
    }
  }
  return nb;
}

std::int64_t base_prediction(const std::vector<std::array<std::int64_t, 3>>& grid,
                             const std::vector<VertexId>& earlier, std::size_t v, int c) {
  if (earlier.empty()) return v == 0 ? 0 : grid[v - 1][c];
  std::int64_t sum = 0;
  for (VertexId u : earlier) sum += grid[u][c];
  const auto count = static_cast<std::int64_t>(earlier.size());
  return (sum + count / 2) / count;
}

// The levels' connectivity from the base's by the nested numbering (core/resample.h).
Result<std::vector<TriangleMesh>> nested_connectivity(std::size_t base_vertices,
                                                      const std::vector<Triangle>& base_faces, int levels) {
  LevelEvaluator zero;
  zero.vertex = [](VertexId) { return Vec3{}; };
  zero.edge = [](VertexId, VertexId, double) { return Vec3{}; };
  zero.interior = [](FaceId, const std::array<double, 3>&) { return Vec3{}; };
  ResampleOptions options;
  options.levels = levels;
  options.threads = 1;
  options.relax_iterations = 0;
  Result<ResampleResult> r = resample_levels(base_vertices, base_faces, zero, options);
  if (!r) return r.error();
  return std::move(r->levels);
}

Vec3 apply_detail(const PredictedFrame& f, double dn, double dt, double db) {
  return {f.prediction.x + ((f.normal.x * dn + f.tangent.x * dt) + f.bitangent.x * db),
          f.prediction.y + ((f.normal.y * dn + f.tangent.y * dt) + f.bitangent.y * db),
          f.prediction.z + ((f.normal.z * dn + f.tangent.z * dt) + f.bitangent.z * db)};
}

// The shift of a level's tangential step over the step, written at the head of its section (so
// the rule is the encoder's alone). One for all levels: a coarser tangential step for the coarse
// levels that is never refined (2x per level, tried in format 1) kept their tangential error in
// every finer level (bunny_hr level 5 RMS 0.0082 instead of 0.0069); coarse_shift below is the
// refined form of that idea (docs/decisions/stream.md).
constexpr int kMaxSectionShift = 24;
constexpr int kMaxCoarseShift = 16;

bool finite(const Vec3& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }

// StreamOptions::position_bits = 0: the step is the largest 2^-B of the diagonal (B in
// kAutoBits) not above half the RMS normal detail of the finest level over its exact
// prediction. The finest level's RMS distance to the original is 0.4-0.6 of that detail (bunny_hr,
// fandisk, rocker-arm at level 5), so the quantization's RMS error, step / sqrt(12), stays below a
// third of it: under +5 % in quadrature (measured: docs/decisions/stream.md).
constexpr int kAutoBitsMin = 10, kAutoBitsMax = 20, kAutoBitsFlat = 16;

// RMS of the normal component of level k's details over their exact prediction (0: none).
double normal_detail_rms(const std::vector<TriangleMesh>& levels, std::size_t k) {
  const TriangleMesh& coarse = levels[k - 1];
  const TriangleMesh& fine = levels[k];
  Result<std::vector<RefineStencil>> stencils =
      refine_stencils(coarse.faces, coarse.vertex_count(), fine.faces, fine.vertex_count());
  if (!stencils || stencils->empty()) return 0;
  double sum = 0;
  for (std::size_t i = 0; i < stencils->size(); ++i) {
    const PredictedFrame f = predict_refined((*stencils)[i], fine.positions);
    const double dn = dot(fine.positions[coarse.vertex_count() + i] - f.prediction, f.normal);
    sum += dn * dn;
  }
  return std::sqrt(sum / static_cast<double>(stencils->size()));
}

int automatic_position_bits(const std::vector<TriangleMesh>& levels, double diagonal) {
  if (levels.size() < 2 || !(diagonal > 0)) return kAutoBitsFlat;
  const double detail = normal_detail_rms(levels, levels.size() - 1);
  if (!(detail > 0)) return kAutoBitsFlat;
  const int bits = static_cast<int>(std::ceil(std::log2(diagonal / (0.5 * detail))));
  return std::clamp(bits, kAutoBitsMin, kAutoBitsMax);
}

// The coarse shift C of level k < L: its new vertices arrive on the step x 2^C (tangents
// x 2^(S + C)), the largest not above kCoarseFraction of the level's own RMS normal detail (the
// finest level's rule for the step, so its quantization error stays as small against that level's
// distance to the original); section k + 1 sends the bits below, before its own details, so
// every level ends on the full step and predicts the next from it. The finest level has C = 0.
constexpr double kCoarseFraction = 0.5;
int coarse_shift(const std::vector<TriangleMesh>& levels, std::size_t k, double step) {
  if (k + 1 >= levels.size()) return 0;
  const double detail = normal_detail_rms(levels, k);
  if (!(detail > step)) return 0;
  const int c = static_cast<int>(std::floor(std::log2(kCoarseFraction * detail / step)));
  return std::clamp(c, 0, kMaxCoarseShift);
}

// The coarse tangential step (shift over the tangential step): 4x the coarse normal step, not
// below the full tangential one. 16x, as on the full steps, slid fandisk's level 1-2 vertices off
// its creases (RMS +28 / +33 % over the levels' own); 4x costs bunny_hr's and rocker-arm's
// prefixes to levels 2-3 some 15-25 % more bytes and keeps fandisk's within +8 %.
int coarse_tangent_shift(int normal_shift) { return std::max(0, normal_shift - 2); }

}  // namespace

Result<EncodedStream> encode_stream(const std::vector<TriangleMesh>& levels, const StreamOptions& options) {
  if (levels.empty()) return stream_error("stream_no_levels", "no levels to stream");
  if ((options.position_bits != 0 &&
       (options.position_bits < kMinStreamPositionBits || options.position_bits > kMaxStreamPositionBits)) ||
      options.tangent_shift < 0 || options.tangent_shift > kMaxStreamTangentShift)
    return make_error(
        ErrorKind::invalid_option, "stream_invalid_options",
        "stream position bits must be 0 (automatic) or in 8..24, and the tangent shift in 0..8");
  const int L = static_cast<int>(levels.size()) - 1;
  if (L > kMaxStreamLevels) return stream_error("stream_levels_not_nested", "more than 10 levels");
  const TriangleMesh& base = levels[0];
  const TriangleMesh& finest = levels.back();
  const std::size_t n0 = base.vertex_count();
  if (n0 == 0 || n0 >= kMaxBaseElements || base.face_count() >= kMaxBaseElements)
    return stream_error("stream_levels_not_nested", "the base mesh is empty or too large to stream");
  try {
    Result<std::vector<TriangleMesh>> topology = nested_connectivity(n0, base.faces, L);
    if (!topology) return stream_error("stream_levels_not_nested", topology.error().message);
    for (int k = 0; k <= L; ++k) {
      const TriangleMesh& mine = levels[k];
      const TriangleMesh& ref = (*topology)[k];
      if (mine.faces != ref.faces || mine.vertex_count() != ref.vertex_count())
        return stream_error("stream_levels_not_nested",
                            "level " + std::to_string(k) + "'s connectivity is not the nested one");
      for (std::size_t i = 0; i < mine.vertex_count(); ++i) {
        if (!(mine.positions[i] == finest.positions[i]))
          return stream_error("stream_levels_not_nested",
                              "level " + std::to_string(k) + " is not a prefix of the finest level");
      }
    }
    Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
            std::numeric_limits<double>::infinity()};
    Vec3 hi = -lo;
    for (const Vec3& p : finest.positions) {
      if (!finite(p)) return stream_error("stream_value_too_large", "a level has a non-finite position");
      for (int c = 0; c < 3; ++c) {
        lo[c] = std::min(lo[c], p[c]);
        hi[c] = std::max(hi[c], p[c]);
      }
    }
    const double diagonal = norm(hi - lo);
    const int bits =
        options.position_bits != 0 ? options.position_bits : automatic_position_bits(levels, diagonal);
    const double step = std::ldexp(diagonal > 0 ? diagonal : 1.0, -bits);

    EncodedStream out;
    out.position_bits = bits;
    out.step = step;
    out.tangent_steps.assign(1, 0.0);
    out.coarse_shifts.assign(1, 0);
    std::vector<std::uint8_t>& bytes = out.bytes;
    bytes.insert(bytes.end(), kMagic, kMagic + 4);
    put_u16(bytes, kStreamVersion);
    put_u16(bytes, 0);
    bytes.push_back(static_cast<std::uint8_t>(L));
    bytes.push_back(static_cast<std::uint8_t>(bits));
    bytes.push_back(static_cast<std::uint8_t>(options.tangent_shift));
    bytes.push_back(0);
    put_u32(bytes, static_cast<std::uint32_t>(n0));
    put_u32(bytes, static_cast<std::uint32_t>(base.face_count()));
    for (int c = 0; c < 3; ++c) put_f64(bytes, lo[c]);
    put_f64(bytes, step);
    put_u32(bytes, crc32(bytes.data(), bytes.size()));

    // Base: connectivity, then positions on the step's grid, each from its earlier neighbours.
    std::vector<Vec3> decoded(finest.vertex_count());
    {
      RangeEncoder rc;
      BaseModels models;
      VertexId previous = 0;
      for (const Triangle& f : base.faces) {
        put_int(rc, models.corner[0], std::int64_t{f[0]} - previous);
        put_int(rc, models.corner[1], std::int64_t{f[1]} - f[0]);
        put_int(rc, models.corner[2], std::int64_t{f[2]} - f[0]);
        previous = f[0];
      }
      const auto earlier = earlier_neighbours(n0, base.faces);
      std::vector<std::array<std::int64_t, 3>> grid(n0);
      for (std::size_t v = 0; v < n0; ++v) {
        for (int c = 0; c < 3; ++c) {
          grid[v][c] = std::llround((finest.positions[v][c] - lo[c]) / step);
          const std::int64_t r = grid[v][c] - base_prediction(grid, earlier[v], v, c);
          if (r >= kMaxMagnitude || r <= -kMaxMagnitude)
            return stream_error("stream_value_too_large", "a base coordinate is beyond the stream's range");
          put_int(rc, models.position[c][earlier[v].empty() ? 1 : 0], r);
          decoded[v][c] = lo[c] + static_cast<double>(grid[v][c]) * step;
        }
      }
      put_section(bytes, rc.finish());
      out.level_end.push_back(bytes.size());
    }

    // Levels: per new vertex, its detail over the prediction from the decoded coarser level, on
    // the level's coarse step; then, in the next section, the bits below it.
    std::vector<std::array<std::int32_t, 3>> q(finest.vertex_count(), {0, 0, 0});
    std::vector<std::array<std::int32_t, 3>> coarse_q;  // the level before's, as sent
    std::array<int, 3> previous_coarse{0, 0, 0};        // per component
    const int shift = options.tangent_shift;
    const double level_tangent_step = std::ldexp(step, shift);
    for (int k = 1; k <= L; ++k) {
      const std::size_t nc = levels[k - 1].vertex_count(), nf = levels[k].vertex_count();
      Result<std::vector<RefineStencil>> stencils =
          refine_stencils(levels[k - 1].faces, nc, levels[k].faces, nf);
      if (!stencils) return stencils.error();
      RangeEncoder rc;
      auto models = std::make_unique<LevelModels>();
      if (previous_coarse[0] > 0 || previous_coarse[1] > 0) {
        const std::size_t first = levels[k - 2].vertex_count();
        for (std::size_t v = first; v < nc; ++v)
          for (int c = 0; c < 3; ++c) {
            const std::int32_t cq = coarse_q[v - first][c];
            put_int(rc, models->refine[c][cq == 0 ? 0 : 1],
                    std::int64_t{q[v][c]} - (std::int64_t{cq} << previous_coarse[c]));
          }
      }
      const int cn = options.coarse_levels ? coarse_shift(levels, static_cast<std::size_t>(k), step) : 0;
      const int ct = coarse_tangent_shift(cn);
      const std::array<int, 3> cs{cn, ct, ct};
      out.tangent_steps.push_back(level_tangent_step);
      out.coarse_shifts.push_back(cn);
      const double steps[3] = {step, level_tangent_step, level_tangent_step};
      coarse_q.assign(nf - nc, {0, 0, 0});
      for (std::size_t i = 0; i < stencils->size(); ++i) {
        const RefineStencil& s = (*stencils)[i];
        const PredictedFrame f = predict_refined(s, decoded);
        const Vec3 d = finest.positions[nc + i] - f.prediction;
        const double local[3] = {dot(d, f.normal), dot(d, f.tangent), dot(d, f.bitangent)};
        std::array<std::int32_t, 3>& qi = q[nc + i];
        for (int c = 0; c < 3; ++c) {
          const double r = std::nearbyint(local[c] / steps[c]);
          const double rc_value = std::nearbyint(local[c] / std::ldexp(steps[c], cs[c]));
          if (!(std::abs(r) < static_cast<double>(kMaxMagnitude)))
            return stream_error("stream_value_too_large", "a detail is beyond 2^30 quantization steps");
          qi[c] = static_cast<std::int32_t>(r);
          coarse_q[i][c] = static_cast<std::int32_t>(rc_value);
          put_int(rc, models->component[c][detail_class(q, n0, s, c, cs[c])], coarse_q[i][c]);
        }
        decoded[nc + i] =
            apply_detail(f, qi[0] * step, qi[1] * level_tangent_step, qi[2] * level_tangent_step);
      }
      previous_coarse = cs;
      std::vector<std::uint8_t> payload{static_cast<std::uint8_t>(shift), static_cast<std::uint8_t>(cn),
                                        static_cast<std::uint8_t>(ct)};
      const std::vector<std::uint8_t> coded = rc.finish();
      payload.insert(payload.end(), coded.begin(), coded.end());
      put_section(bytes, payload);
      out.level_end.push_back(bytes.size());
    }
    return out;
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "out_of_memory", "out of memory while encoding the stream");
  }
}

Result<StreamInfo> read_stream_info(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 4 || std::memcmp(bytes.data(), kMagic, 4) != 0) {
    if (bytes.size() < 4 && std::memcmp(bytes.data(), kMagic, bytes.size()) == 0)
      return stream_error("stream_truncated", "the stream ends inside its header");
    return stream_error("stream_bad_magic", "not a pdemesh stream (no PDMS magic)");
  }
  if (bytes.size() < kHeaderBytes)
    return stream_error("stream_truncated", "the stream ends inside its header");
  const std::uint8_t* h = bytes.data();
  StreamInfo info;
  info.version = h[4] | (h[5] << 8);
  if (info.version != kStreamVersion)
    return make_error(ErrorKind::unsupported, "stream_unsupported_version",
                      "stream format version " + std::to_string(info.version) + " (this reader knows " +
                          std::to_string(kStreamVersion) + ")");
  if (get_u32(h + 52) != crc32(h, 52))
    return stream_error("stream_checksum_mismatch", "the header's CRC-32 is wrong");
  info.levels = h[8];
  info.position_bits = h[9];
  info.tangent_shift = h[10];
  info.base_vertices = get_u32(h + 12);
  info.base_faces = get_u32(h + 16);
  for (int c = 0; c < 3; ++c) info.origin[c] = get_f64(h + 20 + 8 * c);
  info.step = get_f64(h + 44);
  const bool flags_ok = h[6] == 0 && h[7] == 0 && h[11] == 0;
  if (!flags_ok || info.levels > kMaxStreamLevels || info.position_bits < kMinStreamPositionBits ||
      info.position_bits > kMaxStreamPositionBits || info.tangent_shift > kMaxStreamTangentShift ||
      info.base_vertices == 0 || info.base_vertices >= kMaxBaseElements || info.base_faces == 0 ||
      info.base_faces >= kMaxBaseElements || !(info.step > 0) || !std::isfinite(info.step) ||
      !std::isfinite(info.origin[0]) || !std::isfinite(info.origin[1]) || !std::isfinite(info.origin[2]))
    return stream_error("stream_bad_header", "the stream header's counts or parameters are out of range");
  return info;
}

Result<DecodedStream> decode_stream(std::span<const std::uint8_t> bytes, int max_level) {
  Result<StreamInfo> header = read_stream_info(bytes);
  if (!header) return header.error();
  DecodedStream out;
  out.info = *header;
  const StreamInfo& info = out.info;
  const std::size_t n0 = info.base_vertices;
  // Where each section's payload lies; the complete ones only.
  struct Section {
    std::size_t begin = 0, size = 0;
  };
  std::vector<Section> sections;
  std::size_t at = kHeaderBytes;
  for (int k = 0; k <= info.levels; ++k) {
    if (bytes.size() - at < 4) break;
    const std::size_t size = get_u32(bytes.data() + at);
    if (bytes.size() - at - 4 < size || bytes.size() - at - 4 - size < 4) break;
    const std::uint8_t* payload = bytes.data() + at + 4;
    if (get_u32(payload + size) != crc32(payload, size))
      return stream_error("stream_checksum_mismatch", "section " + std::to_string(k) + " (level " +
                                                          std::to_string(k) + ") has a wrong CRC-32");
    sections.push_back({at + 4, size});
    at += 8 + size;
  }
  if (sections.size() == static_cast<std::size_t>(info.levels) + 1 && at != bytes.size())
    return stream_error("stream_trailing_bytes", "bytes follow the stream's last level");
  if (sections.empty())
    return stream_error("stream_truncated", "the stream ends before its base mesh is complete");
  int complete = static_cast<int>(sections.size()) - 1;
  if (max_level >= 0) complete = std::min(complete, max_level);
  if ((static_cast<std::uint64_t>(info.base_faces) << (2 * complete)) >= (std::uint64_t{1} << 31))
    return make_error(ErrorKind::too_large, "stream_too_large", "the stream's levels exceed 2^31 faces");
  const Error corrupt = stream_error("stream_corrupt", "a stream section does not decode");
  try {
    // Base.
    std::vector<Triangle> faces(info.base_faces);
    std::vector<std::array<std::int64_t, 3>> grid(n0);
    {
      RangeDecoder rc(bytes.data() + sections[0].begin, sections[0].size);
      BaseModels models;
      std::int64_t previous = 0;
      for (Triangle& f : faces) {
        std::int64_t d0 = 0, d1 = 0, d2 = 0;
        if (!get_int(rc, models.corner[0], d0) || !get_int(rc, models.corner[1], d1) ||
            !get_int(rc, models.corner[2], d2))
          return corrupt;
        const std::int64_t v0 = previous + d0, v1 = v0 + d1, v2 = v0 + d2;
        const auto n = static_cast<std::int64_t>(n0);
        if (v0 < 0 || v0 >= n || v1 < 0 || v1 >= n || v2 < 0 || v2 >= n)
          return stream_error("stream_corrupt", "a base face names a vertex out of range");
        f = {static_cast<VertexId>(v0), static_cast<VertexId>(v1), static_cast<VertexId>(v2)};
        previous = v0;
      }
      const auto earlier = earlier_neighbours(n0, faces);
      for (std::size_t v = 0; v < n0; ++v) {
        for (int c = 0; c < 3; ++c) {
          std::int64_t r = 0;
          if (!get_int(rc, models.position[c][earlier[v].empty() ? 1 : 0], r)) return corrupt;
          grid[v][c] = base_prediction(grid, earlier[v], v, c) + r;
          if (grid[v][c] > (std::int64_t{1} << 40) || grid[v][c] < -(std::int64_t{1} << 40)) return corrupt;
        }
      }
      if (rc.overrun() || rc.leftover()) return corrupt;
    }
    Result<std::vector<TriangleMesh>> topology = nested_connectivity(n0, faces, complete);
    if (!topology)
      return stream_error("stream_corrupt",
                          "the stream's base mesh is not a valid base: " + topology.error().message);
    out.levels = std::move(topology.value());
    std::vector<Vec3> decoded(out.levels.back().vertex_count());
    for (std::size_t v = 0; v < n0; ++v)
      for (int c = 0; c < 3; ++c)
        decoded[v][c] = info.origin[c] + static_cast<double>(grid[v][c]) * info.step;
    out.level_end.push_back(sections[0].begin + sections[0].size + 4);
    out.level_step.push_back(info.step);
    out.level_tangent_step.push_back(0.0);

    std::vector<std::array<std::int32_t, 3>> q(decoded.size(), {0, 0, 0});
    std::vector<RefineStencil> previous_stencils;
    std::array<int, 3> previous_coarse{0, 0, 0};
    double previous_tangent_step = 0;
    for (int k = 1; k <= complete; ++k) {
      const std::size_t nc = out.levels[k - 1].vertex_count(), nf = out.levels[k].vertex_count();
      Result<std::vector<RefineStencil>> stencils =
          refine_stencils(out.levels[k - 1].faces, nc, out.levels[k].faces, nf);
      if (!stencils) return make_error(ErrorKind::internal, "stream_internal", stencils.error().message);
      const Section& sec = sections[k];
      if (sec.size < 3) return corrupt;
      const int S = bytes[sec.begin], cn = bytes[sec.begin + 1], ct = bytes[sec.begin + 2];
      if (S + ct > kMaxSectionShift || cn > kMaxCoarseShift || ct > kMaxCoarseShift ||
          (k == info.levels && (cn != 0 || ct != 0)))
        return corrupt;
      const double tangent_step = std::ldexp(info.step, S);
      const std::array<int, 3> cs{cn, ct, ct};
      RangeDecoder rc(bytes.data() + sec.begin + 3, sec.size - 3);
      auto models = std::make_unique<LevelModels>();
      // The level before's details to the full step, and its vertices placed again from them.
      if (previous_coarse[0] > 0 || previous_coarse[1] > 0) {
        const std::size_t first = out.levels[k - 2].vertex_count();
        for (std::size_t v = first; v < nc; ++v) {
          std::array<std::int32_t, 3>& qv = q[v];
          for (int c = 0; c < 3; ++c) {
            std::int64_t r = 0;
            if (!get_int(rc, models->refine[c][qv[c] == 0 ? 0 : 1], r)) return corrupt;
            const std::int64_t full = (std::int64_t{qv[c]} << previous_coarse[c]) + r;
            if (full >= kMaxMagnitude || full <= -kMaxMagnitude) return corrupt;
            qv[c] = static_cast<std::int32_t>(full);
          }
          const PredictedFrame f = predict_refined(previous_stencils[v - first], decoded);
          decoded[v] = apply_detail(f, qv[0] * info.step, qv[1] * previous_tangent_step,
                                    qv[2] * previous_tangent_step);
        }
        out.level_step[k - 1] = info.step;
        out.level_tangent_step[k - 1] = previous_tangent_step;
      }
      const double coarse_step = std::ldexp(info.step, cn),
                   coarse_tangent_step = std::ldexp(tangent_step, ct);
      out.level_step.push_back(coarse_step);
      out.level_tangent_step.push_back(coarse_tangent_step);
      for (std::size_t i = 0; i < stencils->size(); ++i) {
        const RefineStencil& s = (*stencils)[i];
        std::array<std::int32_t, 3>& qi = q[nc + i];
        for (int c = 0; c < 3; ++c) {
          std::int64_t v = 0;
          if (!get_int(rc, models->component[c][detail_class(q, n0, s, c, cs[c])], v) || v >= kMaxMagnitude ||
              v <= -kMaxMagnitude)
            return corrupt;
          qi[c] = static_cast<std::int32_t>(v);
        }
        const PredictedFrame f = predict_refined(s, decoded);
        decoded[nc + i] =
            apply_detail(f, qi[0] * coarse_step, qi[1] * coarse_tangent_step, qi[2] * coarse_tangent_step);
      }
      if (rc.overrun() || rc.leftover()) return corrupt;
      out.level_end.push_back(sec.begin + sec.size + 4);
      previous_stencils = std::move(stencils.value());
      previous_coarse = cs;
      previous_tangent_step = tangent_step;
    }
    for (TriangleMesh& level : out.levels) {
      const std::size_t n = level.vertex_count();
      level.positions.assign(decoded.begin(), decoded.begin() + static_cast<std::ptrdiff_t>(n));
    }
    return out;
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "out_of_memory", "out of memory while decoding the stream");
  }
}

}  // namespace pdemesh
