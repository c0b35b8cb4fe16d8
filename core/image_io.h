// PNG and JPEG from and to byte buffers (issue 16), for untrusted input: the format is sniffed from
// the magic bytes (a MIME type or file name is only a hint, so a mismatch does not matter as long
// as the bytes decode), and the limits are checked from the header before any pixel memory is
// allocated, so a decompression bomb (a few bytes claiming 100000 x 100000 pixels) costs nothing.
// Decoding is done by libspng and libturbojpeg (both take byte buffers and report errors as
// values); their error strings are never passed on.
//
// Decoded channels are kept as the file has them, as 8 bits: PNG grey 1, grey + alpha 2 (also grey
// with a tRNS chunk), RGB 3 (also an opaque palette), RGBA 4 (also RGB or palette with tRNS); 16-bit
// PNG samples are reduced to 8 bits; JPEG grey 1, colour 3. texel_rgba() reads any of them as RGBA.
// No gamma, ICC or EXIF handling: glTF says colour-space information in images must be ignored.
//
// Error codes (stable): image_format_unsupported (unsupported: neither PNG nor JPEG, or a CMYK
// JPEG), image_corrupt (invalid_input: the header or the data do not decode), image_too_large
// (too_large: over ImageLimits, from the header), image_bad_input (invalid_option: encoding an
// inconsistent Image), image_encode_failed (internal).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "core/appearance.h"
#include "core/status.h"

namespace pdemesh {

struct ImageLimits {
  std::uint32_t max_side = 16384;          // width and height, each (the largest texture GPUs take)
  std::uint64_t max_pixels = 64ull << 20;  // width * height (64 Mi pixels = 256 MiB as RGBA)
};

enum class ImageFormat : std::uint8_t { unknown, png, jpeg };

// What the header says, without decoding: the size and the channels decode_image will return.
struct ImageInfo {
  ImageFormat format = ImageFormat::unknown;
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  int channels = 0;
  std::uint64_t decoded_bytes() const {
    return std::uint64_t{width} * height * static_cast<std::uint64_t>(channels);
  }
};

// From the magic bytes only (PNG signature, JPEG SOI marker).
ImageFormat sniff_image(std::span<const std::uint8_t> bytes);

// Reads the header only (allocates nothing in proportion to the pixels). Errors:
// image_format_unsupported, image_corrupt. Limits are not checked here.
Result<ImageInfo> read_image_info(std::span<const std::uint8_t> bytes);

// too_large "image_too_large" when the header's size is over `limits` (what decode_image checks
// first; callers that keep a budget over several images check each before adding it up).
Status check_image_limits(const ImageInfo& info, const ImageLimits& limits);

// Errors: image_format_unsupported, image_corrupt, image_too_large (checked before decoding).
Result<Image> decode_image(std::span<const std::uint8_t> bytes, const ImageLimits& limits = {});

// Lossless, 8 bits, the Image's channels (1 grey, 2 grey + alpha, 3 RGB, 4 RGBA).
// Errors: image_bad_input, image_encode_failed.
Result<std::vector<std::uint8_t>> encode_png(const Image& image);
// Baseline JPEG, quality 1..100 (chroma 4:4:4 from 90 up, else 4:2:0). JPEG has no alpha: a second
// or fourth channel is dropped. Errors: image_bad_input (also for a quality outside 1..100),
// image_encode_failed.
Result<std::vector<std::uint8_t>> encode_jpeg(const Image& image, int quality = 90);

// Texel (x, y) of any channel layout as RGBA (grey -> RGB, no alpha -> 255). The caller keeps x, y
// inside the image.
inline std::array<std::uint8_t, 4> texel_rgba(const Image& image, int x, int y) {
  const std::size_t i =
      (static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width) + static_cast<std::size_t>(x)) *
      static_cast<std::size_t>(image.channels);
  const std::uint8_t* p = image.pixels.data() + i;
  switch (image.channels) {
    case 1: return {p[0], p[0], p[0], 255};
    case 2: return {p[0], p[0], p[0], p[1]};
    case 3: return {p[0], p[1], p[2], 255};
    default: return {p[0], p[1], p[2], p[3]};
  }
}

// The sRGB transfer function (IEC 61966-2-1), for 0..1 values: glTF base-colour and emissive
// textures are sRGB-encoded, factors and vertex colours are linear.
double srgb_to_linear(double encoded);
double linear_to_srgb(double linear);

}  // namespace pdemesh
