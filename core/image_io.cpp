// PNG (libspng) and JPEG (libturbojpeg) decoding and encoding from memory. The PNG header and the
// chunks before the image data are walked here, not by the library, so that the size and the
// channels are known (and the limits checked) before libspng is even started; libspng's own image
// and chunk limits are set as a second guard. For JPEG, the TurboJPEG header call reads the markers
// up to the first scan without allocating the image.
#include "core/image_io.h"

#include <spng.h>
#include <turbojpeg.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <string>

namespace pdemesh {
namespace {

constexpr std::uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
// Ancillary chunk data libspng may keep (text, ICC profiles, decompressed zTXt): none of it is used,
// so a small cap; a file that needs more is refused rather than allowed to grow memory.
constexpr std::size_t kPngChunkCache = 16u << 20;

Error corrupt(const std::string& what) {
  return make_error(ErrorKind::invalid_input, "image_corrupt", "image: " + what);
}
Error unsupported_format(const std::string& what) {
  return make_error(ErrorKind::unsupported, "image_format_unsupported", "image: " + what);
}
Error bad_input(const std::string& what) {
  return make_error(ErrorKind::invalid_option, "image_bad_input", "image: " + what);
}
Error encode_failed(const std::string& what) {
  return make_error(ErrorKind::internal, "image_encode_failed", "image: " + what);
}

std::uint32_t be32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} << 24 | std::uint32_t{p[1]} << 16 | std::uint32_t{p[2]} << 8 |
         std::uint32_t{p[3]};
}

struct PngHeader {
  std::uint32_t width = 0, height = 0;
  int bit_depth = 0;
  int color_type = 0;
  bool has_trns = false;
};

// IHDR and the chunk list up to the first IDAT: enough to know the decoded channels.
Result<PngHeader> png_header(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 8 + 8 + 13 + 4) return corrupt("the PNG is shorter than its header");
  if (be32(bytes.data() + 8) != 13 || std::memcmp(bytes.data() + 12, "IHDR", 4) != 0) {
    return corrupt("the PNG does not start with an IHDR chunk");
  }
  PngHeader h;
  h.width = be32(bytes.data() + 16);
  h.height = be32(bytes.data() + 20);
  h.bit_depth = bytes[24];
  h.color_type = bytes[25];
  if (h.width == 0 || h.height == 0 || h.width > 0x7FFFFFFFu || h.height > 0x7FFFFFFFu) {
    return corrupt("the PNG has an invalid size");
  }
  const bool depth_ok =
      h.bit_depth == 1 || h.bit_depth == 2 || h.bit_depth == 4 || h.bit_depth == 8 || h.bit_depth == 16;
  const bool type_ok =
      h.color_type == 0 || h.color_type == 2 || h.color_type == 3 || h.color_type == 4 || h.color_type == 6;
  if (!depth_ok || !type_ok) return corrupt("the PNG has an invalid bit depth or colour type");
  std::size_t pos = 8;
  while (pos + 8 <= bytes.size()) {
    const std::uint64_t length = be32(bytes.data() + pos);
    const std::uint8_t* type = bytes.data() + pos + 4;
    if (std::memcmp(type, "IDAT", 4) == 0 || std::memcmp(type, "IEND", 4) == 0) break;
    if (std::memcmp(type, "tRNS", 4) == 0) h.has_trns = true;
    const std::uint64_t next = pos + 12 + length;  // header + data + CRC; no overflow in 64 bits
    if (next > bytes.size()) break;                // libspng reports the truncation
    pos = static_cast<std::size_t>(next);
  }
  return h;
}

int png_channels(const PngHeader& h) {
  switch (h.color_type) {
    case 0: return h.has_trns ? 2 : 1;
    case 4: return 2;
    case 2:
    case 3: return h.has_trns ? 4 : 3;
    default: return 4;
  }
}

// A JPEG whose decoder only warned is accepted when its last scan is followed by the end marker:
// then the warning was about something harmless (extra bytes between markers, say), not a cut-off
// file, whose missing rows libjpeg would silently fill with grey. An embedded thumbnail's end
// marker comes before the main image's scans, so it does not count.
bool jpeg_ends_complete(std::span<const std::uint8_t> bytes) {
  std::size_t last_sos = 0, last_eoi = 0;
  for (std::size_t i = 0; i + 1 < bytes.size(); ++i) {
    if (bytes[i] != 0xFF) continue;
    if (bytes[i + 1] == 0xDA) last_sos = i + 1;
    if (bytes[i + 1] == 0xD9) last_eoi = i + 1;
  }
  return last_eoi > last_sos && last_sos > 0;
}

struct SpngFree {
  void operator()(spng_ctx* c) const { spng_ctx_free(c); }
};
struct TjFree {
  void operator()(void* h) const { tjDestroy(h); }
};

}  // namespace

Status check_image_limits(const ImageInfo& info, const ImageLimits& limits) {
  if (info.width > limits.max_side || info.height > limits.max_side ||
      std::uint64_t{info.width} * info.height > limits.max_pixels) {
    return make_error(ErrorKind::too_large, "image_too_large",
                      "image: " + std::to_string(info.width) + " x " + std::to_string(info.height) +
                          " pixels is over the limit of " + std::to_string(limits.max_side) +
                          " per side and " + std::to_string(limits.max_pixels) + " pixels");
  }
  return Status::success();
}

namespace {

Result<Image> decode_png(std::span<const std::uint8_t> bytes, const ImageInfo& info,
                         const ImageLimits& limits) {
  std::unique_ptr<spng_ctx, SpngFree> ctx(spng_ctx_new(0));
  if (!ctx) throw std::bad_alloc();
  spng_set_image_limits(ctx.get(), limits.max_side, limits.max_side);
  spng_set_chunk_limits(ctx.get(), bytes.size(), kPngChunkCache);
  if (spng_set_png_buffer(ctx.get(), bytes.data(), bytes.size()) != 0)
    return corrupt("the PNG cannot be read");
  spng_ihdr ihdr{};
  if (spng_get_ihdr(ctx.get(), &ihdr) != 0 || ihdr.width != info.width || ihdr.height != info.height) {
    return corrupt("the PNG header does not decode");
  }
  // RGB8 and RGBA8 are the two outputs libspng converts every PNG type and depth to; grey images
  // are decoded as RGB(A) and narrowed below (a transient 3-4x of a grey image, within the limits).
  const bool alpha = info.channels == 2 || info.channels == 4;
  const int fmt = alpha ? SPNG_FMT_RGBA8 : SPNG_FMT_RGB8;
  const int wide = alpha ? 4 : 3;
  std::size_t size = 0;
  if (spng_decoded_image_size(ctx.get(), fmt, &size) != 0 ||
      size != std::uint64_t{info.width} * info.height * static_cast<std::uint64_t>(wide)) {
    return corrupt("the PNG size is inconsistent");
  }
  Image image;
  image.width = static_cast<int>(info.width);
  image.height = static_cast<int>(info.height);
  image.channels = info.channels;
  image.mime_type = "image/png";
  image.pixels.resize(size);
  if (spng_decode_image(ctx.get(), image.pixels.data(), size, fmt, alpha ? SPNG_DECODE_TRNS : 0) != 0) {
    return corrupt("the PNG data does not decode");
  }
  if (info.channels < 3) {
    const std::size_t n = std::size_t{info.width} * info.height;
    std::uint8_t* p = image.pixels.data();
    for (std::size_t i = 0; i < n; ++i) {
      if (info.channels == 1) {
        p[i] = p[3 * i];
      } else {
        p[2 * i] = p[4 * i];
        p[2 * i + 1] = p[4 * i + 3];
      }
    }
    image.pixels.resize(n * static_cast<std::size_t>(info.channels));
    image.pixels.shrink_to_fit();
  }
  return image;
}

Result<ImageInfo> jpeg_info(std::span<const std::uint8_t> bytes, tjhandle handle) {
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(handle, bytes.data(), static_cast<unsigned long>(bytes.size()), &w, &h, &subsamp,
                          &colorspace) != 0 ||
      w <= 0 || h <= 0) {
    return corrupt("the JPEG header does not decode");
  }
  if (colorspace == TJCS_CMYK || colorspace == TJCS_YCCK) {
    return unsupported_format("CMYK JPEG images are not supported");
  }
  ImageInfo info;
  info.format = ImageFormat::jpeg;
  info.width = static_cast<std::uint32_t>(w);
  info.height = static_cast<std::uint32_t>(h);
  info.channels = colorspace == TJCS_GRAY ? 1 : 3;
  return info;
}

Result<Image> decode_jpeg(std::span<const std::uint8_t> bytes, const ImageInfo& info, tjhandle handle) {
  Image image;
  image.width = static_cast<int>(info.width);
  image.height = static_cast<int>(info.height);
  image.channels = info.channels;
  image.mime_type = "image/jpeg";
  image.pixels.resize(static_cast<std::size_t>(info.decoded_bytes()));
  // LIMITSCANS: a progressive JPEG with thousands of tiny scans is the CPU form of a bomb.
  const int rc = tjDecompress2(handle, bytes.data(), static_cast<unsigned long>(bytes.size()),
                               image.pixels.data(), image.width, 0, image.height,
                               info.channels == 1 ? TJPF_GRAY : TJPF_RGB, TJFLAG_LIMITSCANS);
  if (rc != 0 && !(tjGetErrorCode(handle) == TJERR_WARNING && jpeg_ends_complete(bytes))) {
    return corrupt("the JPEG data does not decode");
  }
  return image;
}

bool consistent(const Image& image) {
  return image.width > 0 && image.height > 0 && image.channels >= 1 && image.channels <= 4 &&
         image.pixels.size() == static_cast<std::size_t>(image.width) *
                                    static_cast<std::size_t>(image.height) *
                                    static_cast<std::size_t>(image.channels);
}

}  // namespace

ImageFormat sniff_image(std::span<const std::uint8_t> bytes) {
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), kPngSignature, 8) == 0) return ImageFormat::png;
  if (bytes.size() >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF) return ImageFormat::jpeg;
  return ImageFormat::unknown;
}

Result<ImageInfo> read_image_info(std::span<const std::uint8_t> bytes) {
  switch (sniff_image(bytes)) {
    case ImageFormat::png: {
      Result<PngHeader> h = png_header(bytes);
      if (!h) return h.error();
      ImageInfo info;
      info.format = ImageFormat::png;
      info.width = h->width;
      info.height = h->height;
      info.channels = png_channels(*h);
      return info;
    }
    case ImageFormat::jpeg: {
      std::unique_ptr<void, TjFree> handle(tjInitDecompress());
      if (!handle) throw std::bad_alloc();
      return jpeg_info(bytes, handle.get());
    }
    case ImageFormat::unknown: break;
  }
  return unsupported_format("the data is neither PNG nor JPEG");
}

Result<Image> decode_image(std::span<const std::uint8_t> bytes, const ImageLimits& limits) {
  try {
    const ImageFormat format = sniff_image(bytes);
    if (format == ImageFormat::unknown) return unsupported_format("the data is neither PNG nor JPEG");
    if (format == ImageFormat::png) {
      Result<ImageInfo> info = read_image_info(bytes);
      if (!info) return info.error();
      Status s = check_image_limits(*info, limits);
      if (!s) return s.error();
      return decode_png(bytes, *info, limits);
    }
    std::unique_ptr<void, TjFree> handle(tjInitDecompress());
    if (!handle) throw std::bad_alloc();
    Result<ImageInfo> info = jpeg_info(bytes, handle.get());
    if (!info) return info.error();
    Status s = check_image_limits(*info, limits);
    if (!s) return s.error();
    return decode_jpeg(bytes, *info, handle.get());
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "image_too_large",
                      "image: not enough memory to decode the image");
  }
}

Result<std::vector<std::uint8_t>> encode_png(const Image& image) {
  if (!consistent(image)) return bad_input("the image to encode has an inconsistent size or channel count");
  std::unique_ptr<spng_ctx, SpngFree> ctx(spng_ctx_new(SPNG_CTX_ENCODER));
  if (!ctx) return encode_failed("the PNG encoder cannot start");
  static constexpr std::uint8_t kColorType[5] = {0, 0, 4, 2,
                                                 6};  // by channel count: grey, grey+alpha, RGB, RGBA
  spng_ihdr ihdr{};
  ihdr.width = static_cast<std::uint32_t>(image.width);
  ihdr.height = static_cast<std::uint32_t>(image.height);
  ihdr.bit_depth = 8;
  ihdr.color_type = kColorType[image.channels];
  if (spng_set_option(ctx.get(), SPNG_ENCODE_TO_BUFFER, 1) != 0 || spng_set_ihdr(ctx.get(), &ihdr) != 0 ||
      spng_encode_image(ctx.get(), image.pixels.data(), image.pixels.size(), SPNG_FMT_PNG,
                        SPNG_ENCODE_FINALIZE) != 0) {
    return encode_failed("the PNG encoder failed");
  }
  std::size_t size = 0;
  int error = 0;
  void* buffer = spng_get_png_buffer(ctx.get(), &size, &error);
  if (!buffer || error != 0) {
    std::free(buffer);
    return encode_failed("the PNG encoder returned no data");
  }
  std::vector<std::uint8_t> out(static_cast<const std::uint8_t*>(buffer),
                                static_cast<const std::uint8_t*>(buffer) + size);
  std::free(buffer);  // spng_get_png_buffer hands the buffer over, allocated with malloc
  return out;
}

Result<std::vector<std::uint8_t>> encode_jpeg(const Image& image, int quality) {
  if (!consistent(image)) return bad_input("the image to encode has an inconsistent size or channel count");
  if (quality < 1 || quality > 100) return bad_input("JPEG quality must be in 1..100");
  if (image.width > 65535 || image.height > 65535)
    return bad_input("JPEG images are at most 65535 pixels a side");
  std::unique_ptr<void, TjFree> handle(tjInitCompress());
  if (!handle) return encode_failed("the JPEG encoder cannot start");
  const unsigned char* pixels = image.pixels.data();
  std::vector<std::uint8_t> grey;
  int format = TJPF_RGB;
  switch (image.channels) {
    case 1: format = TJPF_GRAY; break;
    case 2:  // grey + alpha: TurboJPEG has no such layout, so the grey channel alone
      grey.resize(image.pixels.size() / 2);
      for (std::size_t i = 0; i < grey.size(); ++i) grey[i] = image.pixels[2 * i];
      pixels = grey.data();
      format = TJPF_GRAY;
      break;
    case 3: format = TJPF_RGB; break;
    default: format = TJPF_RGBA; break;  // the alpha byte is skipped
  }
  // 4:2:0 halves the colour resolution, which shows as colour bleeding across the borders of atlas
  // charts; at quality 90 and up the caller asked for fidelity, so 4:4:4 there despite the bytes.
  const int subsampling = format == TJPF_GRAY ? TJSAMP_GRAY : (quality >= 90 ? TJSAMP_444 : TJSAMP_420);
  unsigned char* out = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(handle.get(), pixels, image.width, 0, image.height, format, &out, &size,
                             subsampling, quality, TJFLAG_ACCURATEDCT);
  if (rc != 0 || !out) {
    tjFree(out);
    return encode_failed("the JPEG encoder failed");
  }
  std::vector<std::uint8_t> bytes(out, out + size);
  tjFree(out);
  return bytes;
}

double srgb_to_linear(double c) {
  if (!(c > 0)) return 0;
  if (c >= 1) return 1;
  return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
}

double linear_to_srgb(double c) {
  if (!(c > 0)) return 0;
  if (c >= 1) return 1;
  return c <= 0.0031308 ? c * 12.92 : 1.055 * std::pow(c, 1 / 2.4) - 0.055;
}

}  // namespace pdemesh
