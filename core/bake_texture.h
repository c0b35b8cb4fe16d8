// Internal to the baker (core/bake.cpp): a source texture as the baker samples it, a mip pyramid
// filtered in linear light, sampled bilinearly between two mip levels chosen from the footprint
// (glTF sampler wrap modes and magnification filter honoured), and the sRGB transfer functions.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/appearance.h"

namespace pdemesh::bake_detail {

using Rgba = std::array<float, 4>;

// sRGB-encoded 8-bit value -> linear.
float srgb_to_linear(std::uint8_t v);
// Linear [0, 1] (clamped) -> sRGB-encoded 8-bit value, and -> plain 8-bit value.
std::uint8_t linear_to_srgb8(float v);
inline std::uint8_t unorm8(float v) {
  const float c = v < 0 ? 0.0f : (v > 1 ? 1.0f : v);
  return static_cast<std::uint8_t>(c * 255.0f + 0.5f);
}

class SourceTexture {
 public:
  // srgb: the RGB channels are sRGB-encoded (base colour, emissive); alpha is always linear.
  // Grey images give R = G = B; images without alpha give A = 1.
  SourceTexture(const Image& image, bool srgb);

  // Linear RGBA at glTF UV (u, v) ((0, 0) the top-left of the image), filtered over a footprint
  // whose larger side is sqrt(footprint2) source texels.
  Rgba sample(double u, double v, double footprint2, TextureWrap wrap_s, TextureWrap wrap_t,
              TextureFilter mag_filter) const;

  int width() const { return levels_.empty() ? 0 : levels_[0].width; }
  int height() const { return levels_.empty() ? 0 : levels_[0].height; }

 private:
  struct Level {
    int width = 0, height = 0;
    std::vector<std::uint8_t> rgba;  // 4 channels, encoded as the source (sRGB or linear)
  };
  Rgba fetch(const Level& level, int x, int y) const;
  Rgba bilinear(const Level& level, double u, double v, TextureWrap wrap_s, TextureWrap wrap_t) const;
  std::vector<Level> levels_;
  bool srgb_ = false;
};

}  // namespace pdemesh::bake_detail
