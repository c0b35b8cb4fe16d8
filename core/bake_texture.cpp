// Source-texture sampling for the baker (core/bake_texture.h).
#include "core/bake_texture.h"

#include <algorithm>
#include <cmath>

namespace pdemesh::bake_detail {

namespace {

float srgb_decode(float c) { return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f); }
float srgb_encode(float l) {
  return l <= 0.0031308f ? l * 12.92f : 1.055f * std::pow(l, 1.0f / 2.4f) - 0.055f;
}

struct Tables {
  std::array<float, 256> to_linear{};
  // Linear value quantized to kSteps steps -> sRGB 8-bit: 1/16383 of linear light is below a
  // tenth of the smallest sRGB step near black, so the table rounds like the formula.
  static constexpr int kSteps = 16383;
  std::vector<std::uint8_t> to_srgb;
  Tables() {
    for (int i = 0; i < 256; ++i) to_linear[i] = srgb_decode(static_cast<float>(i) / 255.0f);
    to_srgb.resize(kSteps + 1);
    for (int i = 0; i <= kSteps; ++i)
      to_srgb[i] =
          static_cast<std::uint8_t>(std::lround(srgb_encode(static_cast<float>(i) / kSteps) * 255.0f));
  }
};

// Built before main (nothing samples a texture during static initialization), so that the hot
// paths do not test a function-local static's guard.
const Tables kTables;
const Tables& tables() { return kTables; }

int wrap(int i, int n, TextureWrap mode) {
  switch (mode) {
    case TextureWrap::clamp_to_edge: return std::clamp(i, 0, n - 1);
    case TextureWrap::mirrored_repeat: {
      const int period = 2 * n;
      int m = i % period;
      if (m < 0) m += period;
      return m < n ? m : period - 1 - m;
    }
    case TextureWrap::repeat:
    default: {
      int m = i % n;
      return m < 0 ? m + n : m;
    }
  }
}

}  // namespace

float srgb_to_linear(std::uint8_t v) { return tables().to_linear[v]; }

std::uint8_t linear_to_srgb8(float v) {
  const float c = v < 0 ? 0.0f : (v > 1 ? 1.0f : v);
  return tables().to_srgb[static_cast<std::size_t>(c * Tables::kSteps + 0.5f)];
}

SourceTexture::SourceTexture(const Image& image, bool srgb) : srgb_(srgb) {
  if (image.empty() || image.channels < 1 || image.channels > 4 ||
      image.pixels.size() < static_cast<std::size_t>(image.width) * image.height * image.channels)
    return;
  Level base;
  base.width = image.width;
  base.height = image.height;
  const std::size_t n = static_cast<std::size_t>(image.width) * image.height;
  base.rgba.resize(4 * n);
  const int ch = image.channels;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = &image.pixels[i * ch];
    std::uint8_t* q = &base.rgba[4 * i];
    if (ch <= 2) {
      q[0] = q[1] = q[2] = p[0];
      q[3] = ch == 2 ? p[1] : 255;
    } else {
      q[0] = p[0];
      q[1] = p[1];
      q[2] = p[2];
      q[3] = ch == 4 ? p[3] : 255;
    }
  }
  levels_.push_back(std::move(base));
  // Box-filtered halvings (odd sizes round up; the last row / column is reused), averaged in
  // linear light so that sRGB textures do not darken with distance.
  const Tables& tab = tables();
  while (levels_.back().width > 1 || levels_.back().height > 1) {
    const Level& src = levels_.back();
    Level dst;
    dst.width = std::max(1, (src.width + 1) / 2);
    dst.height = std::max(1, (src.height + 1) / 2);
    dst.rgba.resize(4 * static_cast<std::size_t>(dst.width) * dst.height);
    for (int y = 0; y < dst.height; ++y) {
      const int y0 = std::min(2 * y, src.height - 1), y1 = std::min(2 * y + 1, src.height - 1);
      for (int x = 0; x < dst.width; ++x) {
        const int x0 = std::min(2 * x, src.width - 1), x1 = std::min(2 * x + 1, src.width - 1);
        const std::uint8_t* p[4] = {&src.rgba[4 * (static_cast<std::size_t>(y0) * src.width + x0)],
                                    &src.rgba[4 * (static_cast<std::size_t>(y0) * src.width + x1)],
                                    &src.rgba[4 * (static_cast<std::size_t>(y1) * src.width + x0)],
                                    &src.rgba[4 * (static_cast<std::size_t>(y1) * src.width + x1)]};
        std::uint8_t* q = &dst.rgba[4 * (static_cast<std::size_t>(y) * dst.width + x)];
        for (int c = 0; c < 4; ++c) {
          if (srgb_ && c < 3) {
            const float l = 0.25f * (tab.to_linear[p[0][c]] + tab.to_linear[p[1][c]] +
                                     tab.to_linear[p[2][c]] + tab.to_linear[p[3][c]]);
            q[c] = linear_to_srgb8(l);
          } else {
            q[c] = static_cast<std::uint8_t>((p[0][c] + p[1][c] + p[2][c] + p[3][c] + 2) / 4);
          }
        }
      }
    }
    levels_.push_back(std::move(dst));
  }
}

Rgba SourceTexture::fetch(const Level& level, int x, int y) const {
  const std::uint8_t* p = &level.rgba[4 * (static_cast<std::size_t>(y) * level.width + x)];
  if (srgb_) {
    const auto& lin = tables().to_linear;
    return {lin[p[0]], lin[p[1]], lin[p[2]], p[3] / 255.0f};
  }
  return {p[0] / 255.0f, p[1] / 255.0f, p[2] / 255.0f, p[3] / 255.0f};
}

Rgba SourceTexture::bilinear(const Level& level, double u, double v, TextureWrap wrap_s,
                             TextureWrap wrap_t) const {
  const double x = u * level.width - 0.5, y = v * level.height - 0.5;
  const double fx0 = std::floor(x), fy0 = std::floor(y);
  // Coordinates far outside [0, 1] (a repeating texture) stay exact in int after reduction.
  const double big = 1 << 30;
  const int ix = static_cast<int>(std::clamp(fx0, -big, big)),
            iy = static_cast<int>(std::clamp(fy0, -big, big));
  const float ax = static_cast<float>(x - fx0), ay = static_cast<float>(y - fy0);
  // Inside the image no wrap mode changes anything (and wrap() divides).
  int x0 = ix, x1 = ix + 1, y0 = iy, y1 = iy + 1;
  if (ix < 0 || ix + 1 >= level.width)
    x0 = wrap(ix, level.width, wrap_s), x1 = wrap(ix + 1, level.width, wrap_s);
  if (iy < 0 || iy + 1 >= level.height)
    y0 = wrap(iy, level.height, wrap_t), y1 = wrap(iy + 1, level.height, wrap_t);
  const Rgba a = fetch(level, x0, y0), b = fetch(level, x1, y0), c = fetch(level, x0, y1),
             d = fetch(level, x1, y1);
  Rgba r;
  for (int k = 0; k < 4; ++k) {
    const float top = a[k] + (b[k] - a[k]) * ax, bottom = c[k] + (d[k] - c[k]) * ax;
    r[k] = top + (bottom - top) * ay;
  }
  return r;
}

Rgba SourceTexture::sample(double u, double v, double footprint2, TextureWrap wrap_s, TextureWrap wrap_t,
                           TextureFilter mag_filter) const {
  if (levels_.empty()) return {1, 1, 1, 1};
  if (!std::isfinite(u) || !std::isfinite(v)) u = v = 0;
  const double lod = footprint2 > 1 ? 0.5 * std::log2(footprint2) : 0.0;
  if (lod <= 0) {
    const Level& l = levels_[0];
    if (mag_filter == TextureFilter::nearest) {
      const double big = 1 << 30;
      const int x = wrap(static_cast<int>(std::clamp(std::floor(u * l.width), -big, big)), l.width, wrap_s);
      const int y = wrap(static_cast<int>(std::clamp(std::floor(v * l.height), -big, big)), l.height, wrap_t);
      return fetch(l, x, y);
    }
    return bilinear(l, u, v, wrap_s, wrap_t);
  }
  const int last = static_cast<int>(levels_.size()) - 1;
  const int lo = std::min(static_cast<int>(lod), last);
  const int hi = std::min(lo + 1, last);
  const float t = lo == hi ? 0.0f : static_cast<float>(lod - lo);
  const Rgba a = bilinear(levels_[lo], u, v, wrap_s, wrap_t);
  if (t == 0) return a;
  const Rgba b = bilinear(levels_[hi], u, v, wrap_s, wrap_t);
  Rgba r;
  for (int k = 0; k < 4; ++k) r[k] = a[k] + (b[k] - a[k]) * t;
  return r;
}

}  // namespace pdemesh::bake_detail
