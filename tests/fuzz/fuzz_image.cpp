// libFuzzer target: the PNG and JPEG decoders of core/image_io.h (libspng, libturbojpeg) with the
// readers' limits. What decodes must agree with its header, and small images must survive a PNG
// round trip bit for bit (the baker writes what it read).
#include "core/image_io.h"
#include "tests/fuzz/fuzz_support.h"

using namespace pdemesh;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> in(data, size);
  const ImageFormat format = sniff_image(in);
  Result<ImageInfo> info = read_image_info(in);
  if (!info) fuzz::check_error(info.error());
  Result<Image> image = decode_image(in, ReadLimits{}.image);
  if (!image) {
    fuzz::check_error(image.error());
    return 0;
  }
  PDEMESH_FUZZ_CHECK(format != ImageFormat::unknown && info);
  PDEMESH_FUZZ_CHECK(info->format == format);
  PDEMESH_FUZZ_CHECK(static_cast<std::uint32_t>(image->width) == info->width &&
                     static_cast<std::uint32_t>(image->height) == info->height);
  PDEMESH_FUZZ_CHECK(image->channels == info->channels);
  PDEMESH_FUZZ_CHECK(image->pixels.size() == info->decoded_bytes());
  if (info->decoded_bytes() <= 64 * 1024) {
    Result<std::vector<std::uint8_t>> png = encode_png(*image);
    PDEMESH_FUZZ_CHECK(png.ok());
    Result<Image> back = decode_image(*png);
    PDEMESH_FUZZ_CHECK(back.ok() && back->pixels == image->pixels && back->channels == image->channels);
  }
  return 0;
}
