// Reading appearance (issue 16): the PNG/JPEG codec (core/image_io.h) and what every reader now
// finds besides the geometry (core/appearance.h, core/mesh_io.h): materials, textures and their
// images, per-vertex attributes, per-face materials, and warnings for what could not be carried.
// Real files from ../shared/data (Duck, BoxTextured, 2CylinderEngine, car.drc, the converted GLBs),
// hand-built files with exact answers for what those lack, and the hostile cases: corrupt and
// truncated images, a PNG header that claims 10^10 pixels (refused without allocating, checked
// under a small address-space limit), a wrong MIME type, missing and forbidden external files.
#include <gtest/gtest.h>

#include <draco/compression/encode.h>
#include <draco/mesh/triangle_soup_mesh_builder.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/appearance.h"
#include "core/clean.h"
#include "core/image_io.h"
#include "core/mesh_io.h"
#include "test_support.h"

namespace pdemesh {
namespace {

using json = nlohmann::json;
using Bytes = std::vector<std::uint8_t>;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

// Float32 storage and the sRGB curve: values read back within this of what was written.
constexpr double kFloatTolerance = 1e-6;
// JPEG at quality 95 on smooth gradients: mean absolute error per channel, in 8-bit steps.
constexpr double kJpegMeanError = 2.0;

Bytes bytes_of(const std::string& s) { return Bytes(s.begin(), s.end()); }

Bytes read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void write_file(const std::filesystem::path& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}
void write_file(const std::filesystem::path& path, const std::string& text) {
  write_file(path, bytes_of(text));
}

Result<ReadResult> read(const Bytes& b, ReadOptions options = {}) {
  return read_mesh(std::span<const std::uint8_t>(b.data(), b.size()), options);
}

bool has_warning(const Appearance& a, const std::string& text) {
  return std::any_of(a.warnings.begin(), a.warnings.end(),
                     [&](const std::string& w) { return w.find(text) != std::string::npos; });
}
std::string all_warnings(const Appearance& a) {
  std::string s;
  for (const std::string& w : a.warnings) s += "\n  " + w;
  return s;
}

// A fresh folder under the system temp folder, removed at the end of the test.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = std::filesystem::temp_directory_path() /
           ("pdemesh_appearance_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
            std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
};

// ---- images made here ---------------------------------------------------------------------------

Image gradient(int w, int h, int channels) {
  Image im;
  im.width = w;
  im.height = h;
  im.channels = channels;
  im.pixels.resize(static_cast<std::size_t>(w * h * channels));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < channels; ++c) {
        im.pixels[static_cast<std::size_t>((y * w + x) * channels + c)] =
            static_cast<std::uint8_t>((x * 255 / std::max(1, w - 1) + c * 60 + y * 3) % 256);
      }
    }
  }
  return im;
}

Bytes png_of(const Image& im) {
  Result<Bytes> png = encode_png(im);
  EXPECT_TRUE(png) << png.error().code;
  return png ? *png : Bytes{};
}
Bytes jpeg_of(const Image& im, int quality = 95) {
  Result<Bytes> jpg = encode_jpeg(im, quality);
  EXPECT_TRUE(jpg) << jpg.error().code;
  return jpg ? *jpg : Bytes{};
}

// A PNG written by hand (zlib "stored" blocks, so no compressor is needed) for what encode_png
// does not write: 16-bit samples, palettes, tRNS, any IHDR.
std::uint32_t crc32(const std::uint8_t* p, std::size_t n, std::uint32_t crc = 0) {
  crc = ~crc;
  for (std::size_t i = 0; i < n; ++i) {
    crc ^= p[i];
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}
void put_be32(Bytes& out, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<std::uint8_t>(v >> s));
}
void png_chunk(Bytes& out, const char* type, const Bytes& data) {
  put_be32(out, static_cast<std::uint32_t>(data.size()));
  Bytes typed(type, type + 4);
  typed.insert(typed.end(), data.begin(), data.end());
  out.insert(out.end(), typed.begin(), typed.end());
  put_be32(out, crc32(typed.data(), typed.size()));
}
Bytes zlib_stored(const Bytes& raw) {
  Bytes z = {0x78, 0x01};
  std::size_t pos = 0;
  do {
    const std::size_t n = std::min<std::size_t>(65535, raw.size() - pos);
    z.push_back(pos + n == raw.size() ? 1 : 0);
    z.push_back(static_cast<std::uint8_t>(n));
    z.push_back(static_cast<std::uint8_t>(n >> 8));
    z.push_back(static_cast<std::uint8_t>(~n));
    z.push_back(static_cast<std::uint8_t>(~n >> 8));
    z.insert(z.end(), raw.begin() + static_cast<std::ptrdiff_t>(pos),
             raw.begin() + static_cast<std::ptrdiff_t>(pos + n));
    pos += n;
  } while (pos < raw.size());
  std::uint32_t a = 1, b = 0;
  for (std::uint8_t x : raw) {
    a = (a + x) % 65521;
    b = (b + a) % 65521;
  }
  put_be32(z, b << 16 | a);
  return z;
}
// `rows`: the filtered scanlines (a 0 filter byte, then the samples), all rows concatenated.
Bytes raw_png(std::uint32_t w, std::uint32_t h, int depth, int color_type, const Bytes& rows,
              const std::vector<std::pair<const char*, Bytes>>& before_idat = {}) {
  Bytes out = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  Bytes ihdr;
  put_be32(ihdr, w);
  put_be32(ihdr, h);
  ihdr.insert(ihdr.end(), {static_cast<std::uint8_t>(depth), static_cast<std::uint8_t>(color_type), 0, 0, 0});
  png_chunk(out, "IHDR", ihdr);
  for (const auto& [type, data] : before_idat) png_chunk(out, type, data);
  png_chunk(out, "IDAT", zlib_stored(rows));
  png_chunk(out, "IEND", {});
  return out;
}
// A valid PNG header that claims w x h RGBA pixels, followed by a few bytes of image data.
Bytes bomb_png(std::uint32_t w, std::uint32_t h) { return raw_png(w, h, 8, 6, Bytes(64, 0)); }

Bytes gif_bytes() { return bytes_of("GIF89a\x01\x00\x01\x00\x00\x00\x00;"); }

// ---- image_io -------------------------------------------------------------------------------------

TEST(ImageIo, PngRoundTripKeepsEveryChannelLayout) {
  for (int channels = 1; channels <= 4; ++channels) {
    const Image im = gradient(37, 11, channels);
    const Bytes png = png_of(im);
    EXPECT_EQ(sniff_image(png), ImageFormat::png);
    Result<ImageInfo> info = read_image_info(png);
    ASSERT_TRUE(info) << info.error().code;
    EXPECT_EQ(info->width, 37u);
    EXPECT_EQ(info->height, 11u);
    EXPECT_EQ(info->channels, channels);
    Result<Image> back = decode_image(png);
    ASSERT_TRUE(back) << back.error().code;
    EXPECT_EQ(back->channels, channels);
    EXPECT_EQ(back->mime_type, "image/png");
    EXPECT_EQ(back->pixels, im.pixels) << channels << " channels";
  }
}

TEST(ImageIo, JpegRoundTripIsClose) {
  for (int channels : {1, 3, 4}) {
    const Image im = gradient(64, 48, channels);
    const Bytes jpg = jpeg_of(im);
    EXPECT_EQ(sniff_image(jpg), ImageFormat::jpeg);
    Result<Image> back = decode_image(jpg);
    ASSERT_TRUE(back) << back.error().code;
    const int expected_channels = channels == 1 ? 1 : 3;  // JPEG has no alpha
    ASSERT_EQ(back->channels, expected_channels);
    EXPECT_EQ(back->mime_type, "image/jpeg");
    double error = 0;
    for (int i = 0; i < 64 * 48; ++i) {
      for (int c = 0; c < expected_channels; ++c) {
        error += std::abs(back->pixels[static_cast<std::size_t>(i * expected_channels + c)] -
                          im.pixels[static_cast<std::size_t>(i * channels + c)]);
      }
    }
    EXPECT_LT(error / (64 * 48 * expected_channels), kJpegMeanError) << channels << " channels";
  }
}

TEST(ImageIo, PaletteSixteenBitAndTransparencyAreExpandedToEightBits) {
  // 2 x 1 palette image with tRNS: RGBA.
  const Bytes plte = {255, 0, 0, 0, 0, 255};
  const Bytes palette = raw_png(2, 1, 8, 3, {0, 0, 1}, {{"PLTE", plte}, {"tRNS", {128, 255}}});
  Result<Image> p = decode_image(palette);
  ASSERT_TRUE(p) << p.error().code;
  ASSERT_EQ(p->channels, 4);
  EXPECT_EQ(p->pixels, (Bytes{255, 0, 0, 128, 0, 0, 255, 255}));
  // The same without tRNS: RGB.
  Result<Image> opaque = decode_image(raw_png(2, 1, 8, 3, {0, 0, 1}, {{"PLTE", plte}}));
  ASSERT_TRUE(opaque) << opaque.error().code;
  EXPECT_EQ(opaque->channels, 3);
  EXPECT_EQ(opaque->pixels, (Bytes{255, 0, 0, 0, 0, 255}));
  // 16-bit RGB: the high byte survives.
  Result<Image> deep = decode_image(raw_png(1, 1, 16, 2, {0, 0x12, 0x34, 0xAB, 0xCD, 0xFF, 0xFF}));
  ASSERT_TRUE(deep) << deep.error().code;
  ASSERT_EQ(deep->channels, 3);
  EXPECT_EQ(deep->pixels[2], 0xFF);
  EXPECT_NEAR(deep->pixels[0], 0x12, 1);
  EXPECT_NEAR(deep->pixels[1], 0xAB, 1);
  // 16-bit grey: one channel; grey with a tRNS key: grey + alpha.
  Result<Image> grey = decode_image(raw_png(2, 1, 16, 0, {0, 0x80, 0x00, 0xFF, 0xFF}));
  ASSERT_TRUE(grey) << grey.error().code;
  EXPECT_EQ(grey->channels, 1);
  EXPECT_NEAR(grey->pixels[0], 0x80, 1);
  EXPECT_EQ(grey->pixels[1], 0xFF);
  Result<Image> keyed = decode_image(raw_png(2, 1, 8, 0, {0, 7, 9}, {{"tRNS", {0, 7}}}));
  ASSERT_TRUE(keyed) << keyed.error().code;
  ASSERT_EQ(keyed->channels, 2);
  EXPECT_EQ(keyed->pixels, (Bytes{7, 0, 9, 255}));
  EXPECT_EQ(texel_rgba(*keyed, 1, 0), (std::array<std::uint8_t, 4>{9, 9, 9, 255}));
}

// Pixels that do not compress, so that a cut lands inside the image data.
Image noise(int w, int h, int channels) {
  Image im = gradient(w, h, channels);
  std::uint32_t state = 12345;
  for (std::uint8_t& p : im.pixels) {
    state = state * 1664525u + 1013904223u;
    p = static_cast<std::uint8_t>(state >> 24);
  }
  return im;
}

TEST(ImageIo, CorruptTruncatedAndUnknownDataAreErrorsNotCrashes) {
  const Bytes png = png_of(noise(40, 30, 3));
  // A flipped byte inside the image data: the chunk's CRC no longer matches.
  Bytes flipped = png;
  flipped[png.size() / 2] ^= 0x5A;
  Result<Image> a = decode_image(flipped);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, "image_corrupt");
  EXPECT_EQ(a.error().kind, ErrorKind::invalid_input);
  // Cut anywhere before the last pixel data: never a crash, always a code. (A file cut only after
  // its pixel data, in the last CRC or IEND, still decodes completely, and that is fine.)
  for (std::size_t cut :
       {std::size_t{4}, std::size_t{20}, std::size_t{40}, png.size() / 2, png.size() - 30}) {
    Result<Image> r = decode_image(std::span<const std::uint8_t>(png.data(), cut));
    ASSERT_FALSE(r) << "cut at " << cut;
    EXPECT_TRUE(r.error().code == "image_corrupt" || r.error().code == "image_format_unsupported")
        << r.error().code;
  }
  const Bytes jpg = jpeg_of(noise(64, 64, 3));
  for (std::size_t cut : {std::size_t{3}, std::size_t{100}, jpg.size() / 2, jpg.size() - 2}) {
    Result<Image> r = decode_image(std::span<const std::uint8_t>(jpg.data(), cut));
    ASSERT_FALSE(r) << "JPEG cut at " << cut;
    EXPECT_EQ(r.error().code, "image_corrupt") << "JPEG cut at " << cut;
  }
  Result<Image> gif = decode_image(gif_bytes());
  ASSERT_FALSE(gif);
  EXPECT_EQ(gif.error().code, "image_format_unsupported");
  EXPECT_EQ(gif.error().kind, ErrorKind::unsupported);
  EXPECT_FALSE(decode_image(Bytes{}));
  // Messages are ours: no library text, which would name its own function or error numbers.
  EXPECT_EQ(a.error().message.rfind("image: ", 0), 0u);
}

TEST(ImageIo, HugeHeaderIsRefusedFromTheHeader) {
  const Bytes bomb = bomb_png(100000, 100000);
  Result<ImageInfo> info = read_image_info(bomb);
  ASSERT_TRUE(info) << info.error().code;
  EXPECT_EQ(info->width, 100000u);
  EXPECT_EQ(info->decoded_bytes(), 100000ull * 100000 * 4);
  Result<Image> r = decode_image(bomb);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "image_too_large");
  EXPECT_EQ(r.error().kind, ErrorKind::too_large);
  // Each limit on its own: the side, then the pixel count.
  ImageLimits limits;
  limits.max_side = 64;
  EXPECT_EQ(decode_image(png_of(gradient(65, 2, 3)), limits).error().code, "image_too_large");
  EXPECT_TRUE(decode_image(png_of(gradient(64, 2, 3)), limits));
  limits = {};
  limits.max_pixels = 100;
  EXPECT_EQ(decode_image(png_of(gradient(11, 10, 1)), limits).error().code, "image_too_large");
  EXPECT_EQ(decode_image(jpeg_of(gradient(11, 10, 3)), limits).error().code, "image_too_large");
  EXPECT_TRUE(decode_image(png_of(gradient(10, 10, 1)), limits));
}

// The bomb under an address-space limit far below what its pixels would need: refused by the
// header check with the default limits, and with the limits raised the allocation fails as a
// too_large error, not a crash. In a child process, so the limit does not outlive the test.
TEST(ImageIo, HugeHeaderAllocatesNothing) {
  if (kAddressSanitizer) GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space";
  const Bytes bomb = bomb_png(100000, 100000);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    long pages = 0;
    std::ifstream statm("/proc/self/statm");
    statm >> pages;
    const rlim_t limit =
        static_cast<rlim_t>(pages) * static_cast<rlim_t>(::sysconf(_SC_PAGESIZE)) + (64u << 20);
    const rlimit rl{limit, limit};
    if (::setrlimit(RLIMIT_AS, &rl) != 0) ::_exit(10);
    int failures = 0;
    try {  // the limit must bite, or this test proves nothing
      std::vector<char> big(std::size_t{1} << 30, 1);
      failures |= 4;
    } catch (const std::bad_alloc&) {
    }
    Result<Image> r = decode_image(bomb);
    if (r || r.error().code != "image_too_large") failures |= 1;
    ImageLimits raised;
    raised.max_side = 1u << 20;
    raised.max_pixels = 1ull << 40;
    Result<Image> r2 = decode_image(bomb, raised);
    if (r2 || r2.error().code != "image_too_large") failures |= 2;
    ::_exit(failures);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status)) << "the child crashed (signal "
                                 << (WIFSIGNALED(status) ? WTERMSIG(status) : 0) << ")";
  EXPECT_EQ(WEXITSTATUS(status), 0)
      << "bit 1: default limits, bit 2: raised limits, bit 4: the limit does not bite, 10: setrlimit";
}

TEST(ImageIo, EncodingRefusesInconsistentImages) {
  Image bad = gradient(4, 4, 3);
  bad.pixels.pop_back();
  EXPECT_EQ(encode_png(bad).error().code, "image_bad_input");
  EXPECT_EQ(encode_jpeg(bad, 90).error().code, "image_bad_input");
  EXPECT_EQ(encode_jpeg(gradient(4, 4, 3), 0).error().code, "image_bad_input");
  EXPECT_EQ(encode_jpeg(gradient(4, 4, 3), 101).error().code, "image_bad_input");
  Image none;
  EXPECT_EQ(encode_png(none).error().code, "image_bad_input");
  // Grey + alpha as JPEG: the grey channel.
  Result<Bytes> ga = encode_jpeg(gradient(8, 8, 2), 95);
  ASSERT_TRUE(ga);
  EXPECT_EQ(decode_image(*ga)->channels, 1);
}

TEST(ImageIo, SrgbCurveRoundTrips) {
  EXPECT_EQ(srgb_to_linear(0), 0);
  EXPECT_EQ(srgb_to_linear(1), 1);
  EXPECT_NEAR(srgb_to_linear(0.5), 0.214041, 1e-6);
  for (double x = 0; x <= 1; x += 1.0 / 64) EXPECT_NEAR(linear_to_srgb(srgb_to_linear(x)), x, 1e-12);
  EXPECT_EQ(srgb_to_linear(-1), 0);
  EXPECT_EQ(srgb_to_linear(std::nan("")), 0);
}

// ---- appearance.cpp -------------------------------------------------------------------------------

TEST(Appearance, DefaultMaterialIsAPlainNonMetallicGrey) {
  const Material m = default_material();
  EXPECT_EQ(m.base_color_factor, (std::array<double, 4>{0.8, 0.8, 0.8, 1}));
  EXPECT_EQ(m.metallic_factor, 0);
  EXPECT_EQ(m.roughness_factor, 0.5);
  EXPECT_FALSE(m.double_sided);
  EXPECT_FALSE(m.base_color_texture.valid());
}

TEST(Appearance, WorthBakingCountsUsedMaterialsTexturesAndColours) {
  Appearance a;
  EXPECT_FALSE(a.worth_baking());
  a.materials = {default_material(), default_material()};
  EXPECT_FALSE(a.worth_baking());  // only materials[0] is used when face_material is empty
  a.face_material = {0, 0, 1};
  EXPECT_TRUE(a.worth_baking());
  a.face_material = {1, 1};
  EXPECT_FALSE(a.worth_baking());
  a.materials[0].base_color_texture.image = 0;  // unused material's texture does not count
  EXPECT_FALSE(a.worth_baking());
  a.materials[1].emissive_texture.image = 0;
  EXPECT_TRUE(a.worth_baking());
  Appearance colours;
  colours.attributes.color0.assign(3, {1, 0, 0, 1});
  EXPECT_TRUE(colours.worth_baking());
}

// ---- glTF: the public assets ---------------------------------------------------------------------

double length(const Vec3& v) { return std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z); }

// Every reader's invariant: attribute vectors empty or one per raw vertex, face_material empty or
// one per raw face naming an existing material, texture images in range.
void check_consistent(const ReadResult& r) {
  const Appearance& a = r.appearance;
  const std::size_t n = r.mesh.positions.size();
  for (std::size_t size : {a.attributes.uv0.size(), a.attributes.uv1.size(), a.attributes.color0.size(),
                           a.attributes.normals.size(), a.attributes.tangents.size()}) {
    EXPECT_TRUE(size == 0 || size == n) << size << " vs " << n << " vertices";
  }
  EXPECT_TRUE(a.face_material.empty() || a.face_material.size() == r.mesh.faces.size());
  for (std::uint32_t m : a.face_material) ASSERT_LT(m, a.materials.size());
  for (const Material& m : a.materials) {
    for (const TextureRef* t : {&m.base_color_texture, &m.metallic_roughness_texture, &m.normal_texture,
                                &m.occlusion_texture, &m.emissive_texture}) {
      EXPECT_GE(t->image, -1);
      EXPECT_LT(t->image, static_cast<int>(a.images.size()));
      EXPECT_TRUE(t->texcoord == 0 || t->texcoord == 1);
    }
  }
  for (const Image& im : a.images) {
    EXPECT_FALSE(im.empty());
    EXPECT_EQ(im.pixels.size(), static_cast<std::size_t>(im.width * im.height * im.channels));
  }
  for (const Vec3& v : a.attributes.normals) {
    const double l = length(v);
    EXPECT_TRUE(l == 0 || std::abs(l - 1) < kFloatTolerance) << l;
  }
  for (const auto& c : a.attributes.color0) {
    for (float x : c) EXPECT_TRUE(x >= 0 && x <= 1);
  }
}

void check_duck(const ReadResult& r) {
  check_consistent(r);
  const Appearance& a = r.appearance;
  EXPECT_TRUE(a.warnings.empty()) << all_warnings(a);
  ASSERT_EQ(a.materials.size(), 1u);
  const Material& m = a.materials[0];
  EXPECT_EQ(m.name, "blinn3-fx");
  EXPECT_EQ(m.metallic_factor, 0);
  EXPECT_EQ(m.roughness_factor, 1);  // not given: glTF's default
  EXPECT_EQ(m.base_color_factor, (std::array<double, 4>{1, 1, 1, 1}));
  ASSERT_TRUE(m.base_color_texture.valid());
  EXPECT_EQ(m.base_color_texture.texcoord, 0);
  EXPECT_EQ(m.base_color_texture.wrap_s, TextureWrap::repeat);
  EXPECT_EQ(m.base_color_texture.mag_filter, TextureFilter::linear);
  EXPECT_EQ(m.base_color_texture.min_filter, TextureFilter::nearest);  // NEAREST_MIPMAP_LINEAR
  EXPECT_FALSE(m.normal_texture.valid());
  ASSERT_EQ(a.images.size(), 1u);
  const Image& im = a.images[0];
  EXPECT_EQ(im.width, 512);
  EXPECT_EQ(im.height, 512);
  EXPECT_EQ(im.channels, 3);  // an opaque palette PNG
  EXPECT_EQ(im.mime_type, "image/png");
  EXPECT_EQ(a.attributes.uv0.size(), r.mesh.positions.size());
  EXPECT_EQ(a.attributes.normals.size(), r.mesh.positions.size());
  EXPECT_TRUE(a.attributes.uv1.empty());
  EXPECT_TRUE(a.attributes.color0.empty());
  EXPECT_TRUE(a.attributes.tangents.empty());
  EXPECT_EQ(a.face_material, std::vector<std::uint32_t>(r.mesh.faces.size(), 0));
  for (const Vec2& uv : a.attributes.uv0) {
    EXPECT_TRUE(uv.x >= 0 && uv.x <= 1 && uv.y >= 0 && uv.y <= 1) << uv.x << " " << uv.y;
  }
  EXPECT_TRUE(a.worth_baking());
}

TEST(GltfAssets, DuckGlbAndGltfCarryTheSameMaterialTextureAndUvs) {
  PDEMESH_SHARED_OR_SKIP(glb_path, "gltf/Duck/glTF-Binary/Duck.glb");
  PDEMESH_SHARED_OR_SKIP(gltf_path, "gltf/Duck/glTF/Duck.gltf");
  Result<ReadResult> glb = read_mesh_file(glb_path);
  ASSERT_TRUE(glb) << glb.error().code;
  check_duck(*glb);
  Result<ReadResult> gltf = read_mesh_file(gltf_path);
  ASSERT_TRUE(gltf) << gltf.error().code;
  check_duck(*gltf);
  EXPECT_EQ(glb->appearance.attributes.uv0, gltf->appearance.attributes.uv0);
  EXPECT_EQ(glb->appearance.images[0].pixels, gltf->appearance.images[0].pixels);
  // The PNG file decoded alone gives the same pixels.
  const Bytes png = read_file(std::filesystem::path(gltf_path).parent_path() / "DuckCM.png");
  Result<Image> alone = decode_image(png);
  ASSERT_TRUE(alone);
  EXPECT_EQ(alone->pixels, gltf->appearance.images[0].pixels);
}

TEST(GltfAssets, DuckGltfWithoutItsImageReadsUntexturedWithAWarning) {
  PDEMESH_SHARED_OR_SKIP(gltf_path, "gltf/Duck/glTF/Duck.gltf");
  TempDir dir;
  const std::filesystem::path src = std::filesystem::path(gltf_path).parent_path();
  std::filesystem::copy_file(src / "Duck.gltf", dir.path / "Duck.gltf");
  std::filesystem::copy_file(src / "Duck0.bin", dir.path / "Duck0.bin");
  Result<ReadResult> r = read_mesh_file((dir.path / "Duck.gltf").string());
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  EXPECT_EQ(r->mesh.faces.size(), 4212u);
  ASSERT_EQ(r->appearance.materials.size(), 1u);
  EXPECT_FALSE(r->appearance.materials[0].base_color_texture.valid());
  EXPECT_TRUE(r->appearance.images.empty());
  ASSERT_EQ(r->appearance.warnings.size(), 1u);
  EXPECT_EQ(r->appearance.warnings[0], "baseColorTexture of material 0: image 0 [gltf_image_missing]");
  EXPECT_FALSE(r->appearance.worth_baking());
  // A cut-off file in its place: the same, with the decoder's code.
  const Bytes png = png_of(gradient(64, 64, 3));
  write_file(dir.path / "DuckCM.png",
             Bytes(png.begin(), png.begin() + static_cast<std::ptrdiff_t>(png.size() / 2)));
  r = read_mesh_file((dir.path / "Duck.gltf").string());
  ASSERT_TRUE(r) << r.error().code;
  ASSERT_EQ(r->appearance.warnings.size(), 1u);
  EXPECT_EQ(r->appearance.warnings[0], "baseColorTexture of material 0: image 0 [image_corrupt]");
  // And a bomb: the whole read fails with 413's error.
  write_file(dir.path / "DuckCM.png", bomb_png(100000, 100000));
  r = read_mesh_file((dir.path / "Duck.gltf").string());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "image_too_large");
  EXPECT_EQ(r.error().kind, ErrorKind::too_large);
  // Geometry only: the image is not even looked at.
  ReadOptions geometry_only;
  geometry_only.appearance = false;
  r = read_mesh_file((dir.path / "Duck.gltf").string(), geometry_only);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(r->appearance.materials.empty());
  EXPECT_TRUE(r->appearance.attributes.uv0.empty());
  EXPECT_TRUE(r->appearance.warnings.empty());
}

TEST(GltfAssets, BoxTexturedDecodesItsDataUriImage) {
  PDEMESH_SHARED_OR_SKIP(path, "gltf/BoxTextured/glTF-Embedded/BoxTextured.gltf");
  // Through bytes alone (no resource folder), as the server reads it: everything is embedded.
  Result<ReadResult> r = read(read_file(path));
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  const Appearance& a = r->appearance;
  EXPECT_TRUE(a.warnings.empty()) << all_warnings(a);
  ASSERT_EQ(a.materials.size(), 1u);
  EXPECT_EQ(a.materials[0].name, "Texture");
  ASSERT_TRUE(a.materials[0].base_color_texture.valid());
  ASSERT_EQ(a.images.size(), 1u);
  EXPECT_GT(a.images[0].width, 0);
  EXPECT_EQ(a.attributes.uv0.size(), 24u);
  EXPECT_EQ(a.attributes.normals.size(), 24u);
  EXPECT_EQ(a.face_material.size(), 12u);
  EXPECT_TRUE(a.worth_baking());
  std::cout << "[appearance] BoxTextured image " << a.images[0].width << " x " << a.images[0].height << ", "
            << a.images[0].channels << " channels\n";
}

TEST(GltfAssets, TwoCylinderEngineHasManyMaterialsAndNoTextures) {
  for (const char* file : {"gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb",
                           "gltf/2CylinderEngine/glTF-Draco/2CylinderEngine.gltf"}) {
    PDEMESH_SHARED_OR_SKIP(path, file);
    Result<ReadResult> r = read_mesh_file(path);
    ASSERT_TRUE(r) << r.error().code;
    check_consistent(*r);
    const Appearance& a = r->appearance;
    EXPECT_TRUE(a.warnings.empty()) << file << all_warnings(a);
    EXPECT_EQ(a.materials.size(), 34u) << file;
    EXPECT_TRUE(a.images.empty());
    std::vector<char> used(a.materials.size(), 0);
    for (std::uint32_t m : a.face_material) used[m] = 1;
    const auto count = std::count(used.begin(), used.end(), 1);
    EXPECT_GT(count, 1) << file;
    EXPECT_EQ(a.attributes.normals.size(), r->mesh.positions.size()) << file;
    EXPECT_TRUE(a.attributes.uv0.empty()) << file;
    EXPECT_TRUE(a.worth_baking());
    EXPECT_EQ(a.materials[0].name, "Material_20");
    EXPECT_EQ(a.materials[0].metallic_factor, 0);
    EXPECT_NEAR(a.materials[0].base_color_factor[0], 0.85, kFloatTolerance);
    std::cout << "[appearance] " << file << ": " << count << " of " << a.materials.size()
              << " materials used\n";
  }
}

TEST(GltfAssets, ConvertedModelsHaveOnePlainMaterial) {
  const std::string dir = test::shared_data_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/data is absent";
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(dir) / "converted")) {
    if (entry.path().extension() != ".glb" || entry.file_size() > (4u << 20)) continue;  // the dragons: time
    Result<ReadResult> r = read_mesh_file(entry.path().string());
    ASSERT_TRUE(r) << entry.path().filename() << ": " << r.error().code;
    check_consistent(*r);
    const Appearance& a = r->appearance;
    EXPECT_TRUE(a.warnings.empty()) << entry.path().filename() << all_warnings(a);
    // obj2gltf wrote one plain material into each: grey, non-metallic, rough, untextured.
    ASSERT_EQ(a.materials.size(), 1u) << entry.path().filename();
    EXPECT_EQ(a.materials[0].metallic_factor, 0);
    EXPECT_EQ(a.materials[0].base_color_factor, (std::array<double, 4>{0.5, 0.5, 0.5, 1}));
    EXPECT_TRUE(a.images.empty());
    EXPECT_EQ(a.face_material, std::vector<std::uint32_t>(r->mesh.faces.size(), 0));
    EXPECT_FALSE(a.worth_baking()) << entry.path().filename();
    ++files;
  }
  EXPECT_GT(files, 20u);
}

TEST(DracoAssets, CarDrcHasNormalsAndTexcoords) {
  PDEMESH_SHARED_OR_SKIP(path, "drc/car.drc");
  Result<ReadResult> r = read_mesh_file(path);
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  const Appearance& a = r->appearance;
  EXPECT_TRUE(a.warnings.empty()) << all_warnings(a);
  EXPECT_TRUE(a.materials.empty());
  EXPECT_EQ(a.attributes.normals.size(), r->mesh.positions.size());
  EXPECT_EQ(a.attributes.uv0.size(), r->mesh.positions.size());
  std::cout << "[appearance] car.drc: " << r->mesh.positions.size() << " points, normals "
            << a.attributes.normals.size() << ", uv0 " << a.attributes.uv0.size() << ", uv1 "
            << a.attributes.uv1.size() << ", colours " << a.attributes.color0.size() << "\n";
}
// ---- glTF: hand-built files with exact answers ------------------------------------------------

constexpr int kUnsignedByte = 5121, kUnsignedShort = 5123, kFloat = 5126;

struct GlbBuilder {
  Bytes bin;
  json views = json::array(), accessors = json::array();

  int view(const void* data, std::size_t bytes) {
    while (bin.size() % 4) bin.push_back(0);
    views.push_back({{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", bytes}});
    const auto* p = static_cast<const std::uint8_t*>(data);
    bin.insert(bin.end(), p, p + bytes);
    return static_cast<int>(views.size()) - 1;
  }
  int view(const Bytes& b) { return view(b.data(), b.size()); }
  template <class T>
  int accessor(const std::vector<T>& values, int component, const char* type, std::size_t count,
               bool normalized = false) {
    json a = {{"bufferView", view(values.data(), values.size() * sizeof(T))},
              {"componentType", component},
              {"count", count},
              {"type", type}};
    if (normalized) a["normalized"] = true;
    accessors.push_back(a);
    return static_cast<int>(accessors.size()) - 1;
  }
  int floats(const std::vector<float>& v, const char* type, int per) {
    return accessor(v, kFloat, type, v.size() / static_cast<std::size_t>(per));
  }

  Bytes glb(json doc) const {
    if (!doc.contains("asset")) doc["asset"] = {{"version", "2.0"}};
    doc["buffers"] = json::array({{{"byteLength", bin.size()}}});
    doc["bufferViews"] = views;
    doc["accessors"] = accessors;
    std::string text = doc.dump();
    while (text.size() % 4) text.push_back(' ');
    Bytes data = bin;
    while (data.size() % 4) data.push_back(0);
    Bytes out;
    auto u32 = [&](std::size_t v) {
      for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
    };
    u32(0x46546C67);
    u32(2);
    u32(12 + 8 + text.size() + 8 + data.size());
    u32(text.size());
    u32(0x4E4F534A);
    out.insert(out.end(), text.begin(), text.end());
    u32(data.size());
    u32(0x004E4942);
    out.insert(out.end(), data.begin(), data.end());
    return out;
  }
};

std::string base64(const Bytes& b) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string s;
  for (std::size_t i = 0; i < b.size(); i += 3) {
    const std::uint32_t v = std::uint32_t{b[i]} << 16 |
                            (i + 1 < b.size() ? std::uint32_t{b[i + 1]} << 8 : 0) |
                            (i + 2 < b.size() ? b[i + 2] : 0);
    s += k[v >> 18];
    s += k[(v >> 12) & 63];
    s += i + 1 < b.size() ? k[(v >> 6) & 63] : '=';
    s += i + 2 < b.size() ? k[v & 63] : '=';
  }
  return s;
}

// Three primitives under a mirroring, non-uniformly scaling node:
//   0: a quad with NORMAL, TANGENT, TEXCOORD_0 (float), TEXCOORD_1 (normalized ushort), COLOR_0
//      (normalized ubyte VEC3), material 0;
//   1: a triangle with POSITION only and no material;
//   2: a triangle with COLOR_0 (float VEC4), material 1.
// Material 0 uses every texture slot, KHR_texture_transform and KHR_materials_emissive_strength;
// material 1's textures are all broken in a different way. Images: 0 a PNG in a bufferView whose
// mimeType says JPEG, 1 a JPEG in a data: URI, 2 a cut-off PNG, 3 a GIF, 4 a cut-off JPEG.
struct HandBuilt {
  GlbBuilder b;
  json doc;
  Image png_image = gradient(4, 2, 4);
  Image jpeg_image = gradient(8, 8, 3);

  HandBuilt() {
    const int quad_pos = b.floats({0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0}, "VEC3", 3);
    const float s = 1 / std::sqrt(2.0f);
    const int quad_nrm = b.floats({s, s, 0, s, s, 0, 0, 0, 1, 0, 0, 1}, "VEC3", 3);
    const int quad_tan = b.floats({1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, -1, 0, 1, 0, 1}, "VEC4", 4);
    const int quad_uv0 = b.floats({0, 0, 1, 0, 1, 1, 0, 1}, "VEC2", 2);
    const int quad_uv1 = b.accessor(std::vector<std::uint16_t>{0, 65535, 65535, 0, 32768, 16384, 0, 0},
                                    kUnsignedShort, "VEC2", 4, true);
    const int quad_col = b.accessor(std::vector<std::uint8_t>{255, 0, 0, 0, 255, 0, 0, 0, 255, 51, 102, 153},
                                    kUnsignedByte, "VEC3", 4, true);
    const int quad_idx =
        b.accessor(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 3}, kUnsignedShort, "SCALAR", 6);
    const int tri_pos = b.floats({0, 0, 1, 1, 0, 1, 0, 1, 1}, "VEC3", 3);
    const int tri2_pos = b.floats({0, 0, 2, 1, 0, 2, 0, 1, 2}, "VEC3", 3);
    const int tri2_col = b.floats({0.5f, 0.25f, 0.125f, 0.5f, 1, 1, 1, 1, 2.0f, -1.0f, 0, 1}, "VEC4", 4);

    const Bytes png = png_of(png_image);
    const Bytes jpg = jpeg_of(jpeg_image);
    const int png_view = b.view(png);
    const int cut_png_view = b.view(Bytes(png.begin(), png.begin() + 40));
    const int gif_view = b.view(gif_bytes());
    const int cut_jpg_view =
        b.view(Bytes(jpg.begin(), jpg.begin() + static_cast<std::ptrdiff_t>(jpg.size() / 2)));

    doc["extensionsUsed"] = {"KHR_texture_transform", "KHR_materials_emissive_strength"};
    doc["extensionsRequired"] = {"KHR_texture_transform"};
    doc["images"] = json::array({{{"bufferView", png_view}, {"mimeType", "image/jpeg"}},
                                 {{"uri", "data:image/jpeg;base64," + base64(jpg)}},
                                 {{"bufferView", cut_png_view}, {"mimeType", "image/png"}},
                                 {{"bufferView", gif_view}, {"mimeType", "image/gif"}},
                                 {{"bufferView", cut_jpg_view}, {"mimeType", "image/jpeg"}}});
    doc["samplers"] = json::array(
        {{{"wrapS", 33071}, {"wrapT", 33648}, {"magFilter", 9728}, {"minFilter", 9987}}, json::object()});
    doc["textures"] = json::array({{{"sampler", 0}, {"source", 0}},
                                   {{"sampler", 1}, {"source", 1}},
                                   {{"source", 2}},
                                   {{"source", 3}},
                                   {{"source", 4}}});
    doc["materials"] = json::array({
        {{"name", "everything"},
         {"pbrMetallicRoughness",
          {{"baseColorFactor", {0.5, 0.25, 1, 0.75}},
           {"baseColorTexture",
            {{"index", 0},
             {"extensions",
              {{"KHR_texture_transform",
                {{"offset", {0.5, 0.25}}, {"rotation", 0.3}, {"scale", {2, 3}}, {"texCoord", 1}}}}}}},
           {"metallicFactor", 0.2},
           {"roughnessFactor", 0.7},
           {"metallicRoughnessTexture", {{"index", 1}}}}},
         {"normalTexture", {{"index", 1}, {"scale", 0.8}, {"texCoord", 1}}},
         {"occlusionTexture", {{"index", 0}, {"strength", 0.6}}},
         {"emissiveFactor", {1, 0.5, 0}},
         {"emissiveTexture", {{"index", 2}}},
         {"alphaMode", "MASK"},
         {"alphaCutoff", 0.3},
         {"doubleSided", true},
         {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 5}}}}}},
        {{"name", "broken"},
         {"alphaMode", "BLEND"},
         {"pbrMetallicRoughness",
          {{"baseColorTexture", {{"index", 3}}}, {"metallicRoughnessTexture", {{"index", 2}}}}},
         {"occlusionTexture", {{"index", 4}}},
         {"normalTexture", {{"index", 0}, {"texCoord", 2}}},
         {"emissiveTexture", {{"index", 9}}}},
    });
    doc["meshes"] =
        json::array({{{"primitives",
                       json::array({
                           {{"attributes",
                             {{"POSITION", quad_pos},
                              {"NORMAL", quad_nrm},
                              {"TANGENT", quad_tan},
                              {"TEXCOORD_0", quad_uv0},
                              {"TEXCOORD_1", quad_uv1},
                              {"COLOR_0", quad_col}}},
                            {"indices", quad_idx},
                            {"material", 0}},
                           {{"attributes", {{"POSITION", tri_pos}}}},
                           {{"attributes", {{"POSITION", tri2_pos}, {"COLOR_0", tri2_col}}}, {"material", 1}},
                       })}}});
    // x mirrored and doubled, z halved: normals go through the inverse transpose diag(-1/2, 1, 2).
    doc["nodes"] = json::array({{{"mesh", 0}, {"scale", {-2, 1, 0.5}}, {"translation", {0, 0, 3}}}});
    doc["scenes"] = json::array({{{"nodes", {0}}}});
  }
  Bytes glb() const { return b.glb(doc); }
};

TEST(GltfHandBuilt, MaterialsTexturesAndTransformsAsWritten) {
  HandBuilt h;
  Result<ReadResult> r = read(h.glb());
  ASSERT_TRUE(r) << r.error().code << ": " << r.error().message;
  check_consistent(*r);
  const Appearance& a = r->appearance;
  ASSERT_EQ(a.materials.size(), 3u);  // two of the file's, then the default for primitive 1
  const Material& m = a.materials[0];
  EXPECT_EQ(m.name, "everything");
  EXPECT_EQ(m.base_color_factor, (std::array<double, 4>{0.5, 0.25, 1, 0.75}));
  EXPECT_EQ(m.metallic_factor, 0.2);
  EXPECT_EQ(m.roughness_factor, 0.7);
  EXPECT_EQ(m.normal_scale, 0.8);
  EXPECT_EQ(m.occlusion_strength, 0.6);
  EXPECT_EQ(m.emissive_factor, (std::array<double, 3>{1, 0.5, 0}));
  EXPECT_EQ(m.emissive_strength, 5);
  EXPECT_EQ(m.alpha_mode, AlphaMode::mask);
  EXPECT_EQ(m.alpha_cutoff, 0.3);
  EXPECT_TRUE(m.double_sided);
  // Base colour: image 0 through sampler 0, with the transform and its texCoord override.
  const TextureRef& base = m.base_color_texture;
  ASSERT_TRUE(base.valid());
  EXPECT_EQ(base.texcoord, 1);
  EXPECT_EQ(base.offset, (Vec2{0.5, 0.25}));
  EXPECT_EQ(base.rotation, 0.3);
  EXPECT_EQ(base.scale, (Vec2{2, 3}));
  EXPECT_EQ(base.wrap_s, TextureWrap::clamp_to_edge);
  EXPECT_EQ(base.wrap_t, TextureWrap::mirrored_repeat);
  EXPECT_EQ(base.mag_filter, TextureFilter::nearest);
  EXPECT_EQ(base.min_filter, TextureFilter::linear);
  ASSERT_EQ(a.images.size(), 2u);  // the two good ones, each decoded once
  const Image& png = a.images[static_cast<std::size_t>(base.image)];
  EXPECT_EQ(png.mime_type, "image/png");  // the bytes decide, not the mimeType
  EXPECT_EQ(png.pixels, h.png_image.pixels);
  EXPECT_EQ(m.occlusion_texture.image, base.image);
  EXPECT_EQ(m.occlusion_texture.texcoord, 0);
  EXPECT_EQ(m.occlusion_texture.wrap_s, TextureWrap::clamp_to_edge);
  // Metallic-roughness and normal: image 1 (the data: URI JPEG), sampler 1 = all defaults.
  ASSERT_TRUE(m.metallic_roughness_texture.valid());
  EXPECT_EQ(m.normal_texture.image, m.metallic_roughness_texture.image);
  EXPECT_EQ(m.normal_texture.texcoord, 1);
  EXPECT_EQ(m.metallic_roughness_texture.wrap_s, TextureWrap::repeat);
  const Image& jpg = a.images[static_cast<std::size_t>(m.metallic_roughness_texture.image)];
  EXPECT_EQ(jpg.mime_type, "image/jpeg");
  EXPECT_EQ(jpg.width, 8);
  EXPECT_FALSE(m.emissive_texture.valid());
  // Material 1: nothing usable, each said with its reason.
  const Material& broken = a.materials[1];
  EXPECT_EQ(broken.alpha_mode, AlphaMode::blend);
  EXPECT_EQ(broken.metallic_factor, 1);  // glTF's default, as the file says nothing
  for (const TextureRef* t : {&broken.base_color_texture, &broken.metallic_roughness_texture,
                              &broken.normal_texture, &broken.occlusion_texture, &broken.emissive_texture}) {
    EXPECT_FALSE(t->valid());
  }
  EXPECT_EQ(a.materials[2].metallic_factor, 0);  // default_material()
  const std::vector<std::string> expected = {
      "emissiveTexture of material 0: image 2 [image_corrupt]",
      "baseColorTexture of material 1: image 3 [image_format_unsupported]",
      "metallicRoughnessTexture of material 1: image 2 [image_corrupt]",
      "normalTexture of material 1: TEXCOORD_2 is not read [gltf_texcoord_unsupported]",
      "occlusionTexture of material 1: image 4 [image_corrupt]",
      "emissiveTexture of material 1: texture 9 does not exist [gltf_bad_reference]",
  };
  EXPECT_EQ(a.warnings, expected) << all_warnings(a);
  // Faces: the quad's two, then one each.
  EXPECT_EQ(a.face_material, (std::vector<std::uint32_t>{0, 0, 2, 1}));
  EXPECT_TRUE(a.worth_baking());
}

TEST(GltfHandBuilt, VertexAttributesAreMergedAndInWorldSpace) {
  HandBuilt h;
  Result<ReadResult> r = read(h.glb());
  ASSERT_TRUE(r) << r.error().code;
  const VertexAttributes& v = r->appearance.attributes;
  ASSERT_EQ(r->mesh.positions.size(), 10u);
  ASSERT_EQ(v.uv0.size(), 10u);
  EXPECT_EQ(v.uv0[2], (Vec2{1, 1}));
  EXPECT_EQ(v.uv0[5], (Vec2{0, 0}));  // primitive 1 has none
  ASSERT_EQ(v.uv1.size(), 10u);
  EXPECT_EQ(v.uv1[0], (Vec2{0, 1}));
  EXPECT_NEAR(v.uv1[2].x, 32768 / 65535.0, kFloatTolerance);
  EXPECT_NEAR(v.uv1[2].y, 16384 / 65535.0, kFloatTolerance);
  // Colours: normalized bytes, alpha 1 for VEC3; white where a primitive has none; clamped floats.
  ASSERT_EQ(v.color0.size(), 10u);
  EXPECT_EQ(v.color0[0], (std::array<float, 4>{1, 0, 0, 1}));
  EXPECT_NEAR(v.color0[3][1], 102 / 255.0, kFloatTolerance);
  EXPECT_EQ(v.color0[4], (std::array<float, 4>{1, 1, 1, 1}));
  EXPECT_EQ(v.color0[7], (std::array<float, 4>{0.5f, 0.25f, 0.125f, 0.5f}));
  EXPECT_EQ(v.color0[9], (std::array<float, 4>{1, 0, 0, 1}));
  // Normals through diag(-1/2, 1, 2) (the inverse transpose of the node's scale), normalised.
  ASSERT_EQ(v.normals.size(), 10u);
  const Vec3 n0 = v.normals[0];
  const double l = std::sqrt(0.25 + 1);
  EXPECT_NEAR(n0.x, -0.5 / l, kFloatTolerance);
  EXPECT_NEAR(n0.y, 1 / l, kFloatTolerance);
  EXPECT_NEAR(n0.z, 0, kFloatTolerance);
  EXPECT_NEAR(v.normals[2].z, 1, kFloatTolerance);
  EXPECT_EQ(v.normals[4], (Vec3{0, 0, 0}));  // unknown
  // Tangents through the matrix itself; the mirror flips w.
  ASSERT_EQ(v.tangents.size(), 10u);
  EXPECT_NEAR(v.tangents[0][0], -1, kFloatTolerance);
  EXPECT_EQ(v.tangents[0][3], -1);
  EXPECT_EQ(v.tangents[2][3], 1);  // written -1, flipped
  EXPECT_NEAR(v.tangents[3][1], 1, kFloatTolerance);
  // The mirror flipped the winding of the faces, as before.
  EXPECT_EQ(r->mesh.faces[0], (Triangle{0, 2, 1}));
  // Geometry is as without appearance.
  ReadOptions geometry_only;
  geometry_only.appearance = false;
  Result<ReadResult> g = read(h.glb(), geometry_only);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->mesh.faces, r->mesh.faces);
  EXPECT_EQ(g->mesh.positions, r->mesh.positions);
  EXPECT_TRUE(g->appearance.materials.empty());
  EXPECT_TRUE(g->appearance.attributes.normals.empty());
}

TEST(GltfHandBuilt, ImagesOverTheLimitsFailTheWholeRead) {
  HandBuilt h;
  h.doc["images"][2] = {{"bufferView", h.b.view(bomb_png(100000, 100000))}};
  Result<ReadResult> r = read(h.glb());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "image_too_large");
  EXPECT_EQ(r.error().kind, ErrorKind::too_large);
  // The sum: each image alone is fine, together they are not.
  HandBuilt sum;  // only images 0 and 1 count: the others are not images at all
  for (int i : {2, 3, 4}) sum.doc["images"][i] = {{"bufferView", sum.b.view(gif_bytes())}};
  ReadOptions small;
  small.limits.max_image_bytes = 4 * 2 * 4 + 8 * 8 * 3 - 1;
  r = read(sum.glb(), small);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "images_too_large");
  small.limits.max_image_bytes += 1;
  EXPECT_TRUE(read(sum.glb(), small));
  // The per-image limits come from ReadLimits::image.
  ReadOptions narrow;
  narrow.limits.image.max_side = 7;
  r = read(sum.glb(), narrow);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "image_too_large");
}

TEST(GltfHandBuilt, ExternalImagesFollowTheBufferFolderRule) {
  HandBuilt h;
  h.doc["images"][0] = {{"uri", "texture.png"}};
  h.doc["images"][1] = {{"uri", "../outside.png"}};
  h.doc["images"][2] = {{"uri", "file:///etc/passwd"}};
  const Bytes glb = h.glb();
  // Bytes alone (the server): no folder, so every external image is a warning.
  Result<ReadResult> r = read(glb);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(
      has_warning(r->appearance, "baseColorTexture of material 0: image 0 [gltf_external_uri_denied]"))
      << all_warnings(r->appearance);
  EXPECT_TRUE(r->appearance.images.empty());
  // With the folder: the file next to it is read, the others still refused.
  TempDir dir;
  write_file(dir.path / "texture.png", png_of(h.png_image));
  write_file(dir.path / "model.glb", glb);
  r = read_mesh_file((dir.path / "model.glb").string());
  ASSERT_TRUE(r) << r.error().code;
  ASSERT_TRUE(r->appearance.materials[0].base_color_texture.valid());
  EXPECT_EQ(r->appearance.images[0].pixels, h.png_image.pixels);
  EXPECT_TRUE(
      has_warning(r->appearance, "metallicRoughnessTexture of material 0: image 1 [gltf_uri_outside_folder]"))
      << all_warnings(r->appearance);
  EXPECT_TRUE(has_warning(r->appearance, "emissiveTexture of material 0: image 2 [gltf_external_uri_denied]"))
      << all_warnings(r->appearance);
}

TEST(GltfHandBuilt, RequiredExtensions) {
  HandBuilt h;
  h.doc["extensionsRequired"] = {"KHR_texture_transform", "KHR_materials_emissive_strength",
                                 "KHR_materials_clearcoat"};
  Result<ReadResult> r = read(h.glb());
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(has_warning(r->appearance,
                          "required extension KHR_materials_clearcoat is ignored [gltf_extension_ignored]"));
  EXPECT_FALSE(has_warning(r->appearance, "KHR_texture_transform is ignored"));
  // Geometry extensions we do not know are still errors.
  h.doc["extensionsRequired"] = {"KHR_texture_transform", "EXT_meshopt_compression"};
  r = read(h.glb());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "gltf_unsupported_extension");
}

TEST(GltfHandBuilt, MalformedAppearanceIsAWarningNeverAnError) {
  // Each edit breaks one thing; the geometry must still read, with a warning.
  const std::vector<std::pair<std::string, std::function<void(HandBuilt&)>>> edits = {
      {"gltf_bad_reference",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["meshes"][0]["primitives"][0]["material"] = 17;
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["meshes"][0]["primitives"][0]["material"] = "zero";
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {2, 0, 0, 1};
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["materials"][0]["alphaMode"] = "MAYBE";
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["materials"][0]["doubleSided"] = 1;
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["materials"][0]["normalTexture"] = 3;
       }},
      {"gltf_bad_material",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["materials"][1] = 5;
       }},
      {"gltf_bad_sampler",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["samplers"][0]["wrapS"] = 1234;
       }},
      {"gltf_bad_reference",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["textures"][0]["sampler"] = 99;
       }},
      {"gltf_bad_reference",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["textures"][0]["source"] = 99;
       }},
      {"image_format_unsupported",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["textures"][0] = {{"extensions", {{"EXT_texture_webp", {{"source", 0}}}}}};
       }},
      {"gltf_bad_structure",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["images"][0] = {{"mimeType", "image/png"}};
       }},
      {"buffer_view_out_of_range",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["images"][0]["bufferView"] = 999;
       }},
      {"gltf_bad_data_uri",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["images"][1]["uri"] = "data:image/png,notbase64";
       }},
      {"accessor_bad_type",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 0;
       }},
      {"gltf_attribute_count",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["meshes"][0]["primitives"][2]["attributes"]["COLOR_0"] = 5;
       }},
      {"gltf_bad_reference",
       [](HandBuilt& h) {
         json& d = h.doc;
         d["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 99;
       }},
      {"accessor_out_of_range", [](HandBuilt& h) { h.b.accessors[1]["byteOffset"] = 4000; }},
  };
  for (const auto& [code, edit] : edits) {
    HandBuilt h;
    edit(h);
    Result<ReadResult> r = read(h.glb());
    ASSERT_TRUE(r) << code << ": " << r.error().code << " " << r.error().message;
    check_consistent(*r);
    EXPECT_EQ(r->mesh.faces.size(), 4u);
    EXPECT_TRUE(has_warning(r->appearance, "[" + code + "]")) << code << all_warnings(r->appearance);
  }
  // The quad's COLOR_0 as a SCALAR accessor: the colour is left out for that primitive only.
  HandBuilt h;
  h.doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = 6;  // the index accessor
  Result<ReadResult> r = read(h.glb());
  ASSERT_TRUE(r);
  ASSERT_EQ(r->appearance.attributes.color0.size(), 10u);
  EXPECT_EQ(r->appearance.attributes.color0[0], (std::array<float, 4>{1, 1, 1, 1}));
  EXPECT_EQ(r->appearance.attributes.color0[7], (std::array<float, 4>{0.5f, 0.25f, 0.125f, 0.5f}));
}

TEST(GltfHandBuilt, TooManyWarningsAreCut) {
  HandBuilt h;
  json prims = json::array();
  for (int i = 0; i < 300; ++i) prims.push_back({{"attributes", {{"POSITION", 7}}}, {"material", 1000 + i}});
  h.doc["meshes"][0]["primitives"] = prims;
  Result<ReadResult> r = read(h.glb());
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_LE(r->appearance.warnings.size(), 101u);
  EXPECT_TRUE(has_warning(r->appearance, "[warnings_truncated]"));
}

// A Draco primitive whose attribute map names NORMAL, TEXCOORD_0 and COLOR_0, while TEXCOORD_1 is
// stored uncompressed beside it (the extension allows that), under a mirroring node.
TEST(GltfHandBuilt, DracoPrimitiveAttributes) {
  draco::TriangleSoupMeshBuilder builder;
  builder.Start(2);
  const int pos = builder.AddAttribute(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32);
  const int nrm = builder.AddAttribute(draco::GeometryAttribute::NORMAL, 3, draco::DT_FLOAT32);
  const int uv = builder.AddAttribute(draco::GeometryAttribute::TEX_COORD, 2, draco::DT_FLOAT32);
  const int col = builder.AddAttribute(draco::GeometryAttribute::COLOR, 4, draco::DT_UINT8, true);
  const float p[6][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}, {3, 0, 0}, {2, 1, 0}};
  const float n[3] = {0, 0, 1};
  const float t[6][2] = {{0, 0}, {0.5f, 0}, {0, 0.5f}, {0.25f, 0.25f}, {0.75f, 0.25f}, {0.25f, 0.75f}};
  const std::uint8_t c[6][4] = {{255, 0, 0, 255},   {0, 255, 0, 255},   {0, 0, 255, 255},
                                {255, 255, 0, 128}, {0, 255, 255, 128}, {255, 0, 255, 128}};
  for (int f = 0; f < 2; ++f) {
    const draco::FaceIndex fi(static_cast<std::uint32_t>(f));
    builder.SetAttributeValuesForFace(pos, fi, p[3 * f], p[3 * f + 1], p[3 * f + 2]);
    builder.SetAttributeValuesForFace(nrm, fi, n, n, n);
    builder.SetAttributeValuesForFace(uv, fi, t[3 * f], t[3 * f + 1], t[3 * f + 2]);
    builder.SetAttributeValuesForFace(col, fi, c[3 * f], c[3 * f + 1], c[3 * f + 2]);
  }
  std::unique_ptr<draco::Mesh> mesh = builder.Finalize();
  ASSERT_TRUE(mesh);
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);  // keeps the point order
  draco::EncoderBuffer encoded;
  ASSERT_TRUE(encoder.EncodeMeshToBuffer(*mesh, &encoded).ok());
  const int id_pos = static_cast<int>(mesh->attribute(pos)->unique_id());
  const int id_nrm = static_cast<int>(mesh->attribute(nrm)->unique_id());
  const int id_uv = static_cast<int>(mesh->attribute(uv)->unique_id());
  const int id_col = static_cast<int>(mesh->attribute(col)->unique_id());

  GlbBuilder b;
  const int draco_view = b.view(encoded.data(), encoded.size());
  auto no_view = [&](const char* type, std::size_t count, int component) {
    b.accessors.push_back({{"componentType", component}, {"count", count}, {"type", type}});
    return static_cast<int>(b.accessors.size()) - 1;
  };
  const int a_pos = no_view("VEC3", 6, kFloat), a_nrm = no_view("VEC3", 6, kFloat),
            a_uv = no_view("VEC2", 6, kFloat);
  const int a_col = no_view("VEC4", 6, kUnsignedByte), a_idx = no_view("SCALAR", 6, kUnsignedShort);
  const int a_uv1 = b.floats({1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6}, "VEC2", 2);
  json doc;
  doc["extensionsUsed"] = {"KHR_draco_mesh_compression"};
  doc["extensionsRequired"] = {"KHR_draco_mesh_compression"};
  doc["meshes"] = json::array({{{"primitives", json::array({{{"attributes",
                                                              {{"POSITION", a_pos},
                                                               {"NORMAL", a_nrm},
                                                               {"TEXCOORD_0", a_uv},
                                                               {"COLOR_0", a_col},
                                                               {"TEXCOORD_1", a_uv1}}},
                                                             {"indices", a_idx},
                                                             {"extensions",
                                                              {{"KHR_draco_mesh_compression",
                                                                {{"bufferView", draco_view},
                                                                 {"attributes",
                                                                  {{"POSITION", id_pos},
                                                                   {"NORMAL", id_nrm},
                                                                   {"TEXCOORD_0", id_uv},
                                                                   {"COLOR_0", id_col}}}}}}}}})}}});
  doc["nodes"] = json::array({{{"mesh", 0}, {"scale", {1, 1, -1}}}});
  doc["scenes"] = json::array({{{"nodes", {0}}}});
  Result<ReadResult> r = read(b.glb(doc));
  ASSERT_TRUE(r) << r.error().code << ": " << r.error().message;
  check_consistent(*r);
  const VertexAttributes& v = r->appearance.attributes;
  EXPECT_TRUE(r->appearance.warnings.empty()) << all_warnings(r->appearance);
  ASSERT_EQ(r->mesh.positions.size(), 6u);
  ASSERT_EQ(v.uv0.size(), 6u);
  ASSERT_EQ(v.uv1.size(), 6u);
  ASSERT_EQ(v.color0.size(), 6u);
  ASSERT_EQ(v.normals.size(), 6u);
  // Draco keeps the point order with sequential encoding: each point's attributes are its own.
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(r->mesh.positions[i], (Vec3{p[i][0], p[i][1], -p[i][2]})) << i;
    EXPECT_EQ(v.uv0[i], (Vec2{t[i][0], t[i][1]})) << i;
    EXPECT_EQ(v.uv1[i], (Vec2{static_cast<double>(i + 1), static_cast<double>(i + 1)})) << i;
    for (std::size_t k = 0; k < 4; ++k) EXPECT_NEAR(v.color0[i][k], c[i][k] / 255.0, kFloatTolerance) << i;
    EXPECT_NEAR(v.normals[i].z, -1, kFloatTolerance) << "the mirror in z turns the normal";
  }
  EXPECT_EQ(r->appearance.materials.size(), 1u);
  EXPECT_TRUE(r->appearance.worth_baking());  // colours
}

// ---- OBJ with mtllib ------------------------------------------------------------------------------

// A unit cube whose six faces are quads with their own UV square (so every corner position is used
// with three different vt), two materials, faces before any usemtl, and a material nobody defines.
const char* const kCubeObj = R"(# cube
mtllib cube.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.25 0.75
f 1/1 4/2 3/3 2/4
usemtl red
f 5/1 6/2 7/3 8/4
f 1/1 2/2 6/3 5/4
usemtl wood
f 2/1 3/2 7/3 6/4
f 3/1 4/2 8/3 7/4
usemtl nowhere
f 4/5 1/1 5/2 8/3
)";

const char* const kCubeMtl = R"(newmtl red
Kd 1 0 0
d 0.5
newmtl wood
Kd 1.0 1.0 1.0
map_Kd -s 2 2 1 -o 0.5 0.25 0 tex\wood.png
newmtl unused
Kd 0 1 0
)";

TEST(Obj, MtllibMaterialsTextureAndSplitVertices) {
  TempDir dir;
  write_file(dir.path / "cube.obj", std::string(kCubeObj));
  write_file(dir.path / "cube.mtl", std::string(kCubeMtl));
  std::filesystem::create_directories(dir.path / "tex");
  const Image wood = gradient(16, 8, 3);
  write_file(dir.path / "tex" / "wood.png", png_of(wood));
  Result<ReadResult> r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  const Appearance& a = r->appearance;
  ASSERT_EQ(r->mesh.faces.size(), 12u);
  // Materials in order of first use, then one default for the faces before any usemtl and for
  // the material no file defines.
  ASSERT_EQ(a.materials.size(), 3u);
  EXPECT_EQ(a.materials[0].name, "red");
  EXPECT_EQ(a.materials[0].base_color_factor, (std::array<double, 4>{1, 0, 0, 0.5}));
  EXPECT_EQ(a.materials[0].alpha_mode, AlphaMode::blend);
  EXPECT_EQ(a.materials[0].metallic_factor, 0);
  EXPECT_EQ(a.materials[1].name, "wood");
  const TextureRef& t = a.materials[1].base_color_texture;
  ASSERT_TRUE(t.valid());
  EXPECT_EQ(a.images[static_cast<std::size_t>(t.image)].pixels, wood.pixels);
  EXPECT_EQ(t.scale, (Vec2{2, 2}));
  EXPECT_EQ(t.offset, (Vec2{0.5, 1 - 2 - 0.25}));  // -o/-s act on OBJ's bottom-up v
  EXPECT_EQ(a.materials[2].name, "default");
  EXPECT_EQ(a.face_material, (std::vector<std::uint32_t>{2, 2, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2}));
  EXPECT_TRUE(has_warning(a, "usemtl nowhere: not defined by any mtllib [obj_material_missing]"))
      << all_warnings(a);
  // vt: v flipped; one raw vertex per (v, vt) pair, the first keeping v's index.
  ASSERT_EQ(a.attributes.uv0.size(), r->mesh.positions.size());
  EXPECT_GT(r->mesh.positions.size(), 8u);
  for (std::size_t v = 8; v < r->mesh.positions.size(); ++v) {
    const bool is_a_copy = std::find(r->mesh.positions.begin(), r->mesh.positions.begin() + 8,
                                     r->mesh.positions[v]) != r->mesh.positions.begin() + 8;
    EXPECT_TRUE(is_a_copy) << v;
  }
  // Face 0 is 1/1 4/2 3/3: vt 0 0, 1 0, 1 1 -> (0, 1), (1, 1), (1, 0).
  const Triangle& f0 = r->mesh.faces[0];
  EXPECT_EQ(f0[0], 0u);
  EXPECT_EQ(a.attributes.uv0[f0[0]], (Vec2{0, 1}));
  EXPECT_EQ(a.attributes.uv0[f0[1]], (Vec2{1, 1}));
  EXPECT_EQ(a.attributes.uv0[f0[2]], (Vec2{1, 0}));
  const Triangle& last = r->mesh.faces[10];  // 4/5 1/1 5/2
  EXPECT_EQ(a.attributes.uv0[last[0]], (Vec2{0.25, 0.25}));
  // Every face corner's raw vertex carries exactly the vt the file gave it.
  std::size_t distinct_pairs = 0;
  {
    std::vector<std::pair<VertexId, Vec2>> pairs;
    for (const Triangle& f : r->mesh.faces) {
      for (VertexId v : f) pairs.push_back({v, a.attributes.uv0[v]});
    }
    std::sort(pairs.begin(), pairs.end(), [](const auto& x, const auto& y) {
      return x.first != y.first
                 ? x.first < y.first
                 : (x.second.x != y.second.x ? x.second.x < y.second.x : x.second.y < y.second.y);
    });
    pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
    distinct_pairs = pairs.size();
    for (std::size_t i = 1; i < pairs.size(); ++i)
      EXPECT_NE(pairs[i].first, pairs[i - 1].first) << "one UV per raw vertex";
  }
  EXPECT_EQ(distinct_pairs, r->mesh.positions.size());
  EXPECT_TRUE(a.worth_baking());

  // Cleaning welds the copies back: the very mesh the same file gives without vt.
  std::string plain = kCubeObj;
  for (std::size_t i = plain.find('/'); i != std::string::npos; i = plain.find('/')) {
    std::size_t end = i;
    while (end < plain.size() && plain[end] != ' ' && plain[end] != '\n') ++end;
    plain.erase(i, end - i);
  }
  Result<ReadResult> bare = read(bytes_of(plain));
  ASSERT_TRUE(bare);
  EXPECT_EQ(bare->mesh.positions.size(), 8u);
  Result<CleanResult> c1 = clean_mesh(r->mesh);
  Result<CleanResult> c2 = clean_mesh(bare->mesh);
  ASSERT_TRUE(c1 && c2);
  EXPECT_EQ(c1->mesh.positions, c2->mesh.positions);
  EXPECT_EQ(c1->mesh.faces, c2->mesh.faces);
  // The cleaned corners lead back to the UVs.
  ASSERT_EQ(c1->raw_corners.size(), c1->mesh.faces.size());
  EXPECT_EQ(a.attributes.uv0[c1->raw_corners[0][0]], (Vec2{0, 1}));
}

TEST(Obj, MissingAndForbiddenFilesAreWarnings) {
  TempDir dir;
  write_file(dir.path / "cube.obj", std::string(kCubeObj));
  // No .mtl at all: every usemtl name is undefined, so all share one default material.
  Result<ReadResult> r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  EXPECT_TRUE(has_warning(r->appearance, "mtllib cube.mtl [obj_file_missing]"))
      << all_warnings(r->appearance);
  ASSERT_EQ(r->appearance.materials.size(), 1u);
  EXPECT_EQ(r->appearance.face_material, std::vector<std::uint32_t>(12, 0));
  EXPECT_FALSE(r->appearance.worth_baking());
  // Bytes alone (the server): the library is not even looked for.
  r = read(bytes_of(kCubeObj));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(has_warning(r->appearance, "mtllib cube.mtl [obj_external_denied]"))
      << all_warnings(r->appearance);
  // The texture is missing, or outside the folder.
  write_file(dir.path / "cube.mtl", std::string(kCubeMtl));
  r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(
      has_warning(r->appearance, "map_Kd of material 1 (wood): image tex/wood.png [obj_file_missing]"))
      << all_warnings(r->appearance);
  EXPECT_FALSE(r->appearance.materials[1].base_color_texture.valid());
  std::string mtl = kCubeMtl;
  mtl.replace(mtl.find("tex\\wood.png"), 12, "../wood.png");
  write_file(dir.path / "cube.mtl", mtl);
  r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(has_warning(r->appearance, "[obj_file_outside_folder]")) << all_warnings(r->appearance);
  // A corrupt texture; then a bomb, which fails the read.
  mtl.replace(mtl.find("../wood.png"), 11, "wood.png");
  write_file(dir.path / "cube.mtl", mtl);
  write_file(dir.path / "wood.png", gif_bytes());
  r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_TRUE(has_warning(r->appearance, "image wood.png [image_format_unsupported]"))
      << all_warnings(r->appearance);
  write_file(dir.path / "wood.png", bomb_png(50000, 50000));
  r = read_mesh_file((dir.path / "cube.obj").string());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "image_too_large");
}

TEST(Obj, VertexColoursAndBadTexcoordIndices) {
  Result<ReadResult> r =
      read(bytes_of("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 1 1 1\nv 0 0 1\nvt 0.5 0.5\n"
                    "f 1/1 2/7 3\nf 1 3 4\n"));
  ASSERT_TRUE(r) << r.error().code;
  check_consistent(*r);
  const VertexAttributes& v = r->appearance.attributes;
  ASSERT_EQ(v.color0.size(), 4u);
  EXPECT_EQ(v.color0[0], (std::array<float, 4>{1, 0, 0, 1}));
  EXPECT_EQ(v.color0[3], (std::array<float, 4>{1, 1, 1, 1}));  // no colour on that line
  EXPECT_TRUE(has_warning(r->appearance, "1 face corners name a vt that does not exist [obj_bad_texcoord]"));
  EXPECT_EQ(r->mesh.positions.size(), 4u);  // corners without vt take the vertex as it is
  EXPECT_EQ(v.uv0[0], (Vec2{0.5, 0.5}));
  EXPECT_TRUE(r->appearance.materials.empty());
}

// ---- PLY and OFF colours ----------------------------------------------------------------------------

TEST(PlyOff, VertexColoursAreReadAsSrgbAndStoredLinear) {
  const double half = srgb_to_linear(128 / 255.0);
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\n";
  const std::string faces = "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  Result<ReadResult> u8 =
      read(bytes_of(header + "property uchar red\nproperty uchar green\nproperty uchar blue\n" + faces +
                    "0 0 0 255 0 128\n1 0 0 0 255 0\n0 1 0 0 0 0\n3 0 1 2\n"));
  ASSERT_TRUE(u8) << u8.error().code;
  check_consistent(*u8);
  ASSERT_EQ(u8->appearance.attributes.color0.size(), 3u);
  EXPECT_EQ(u8->appearance.attributes.color0[0][0], 1);
  EXPECT_NEAR(u8->appearance.attributes.color0[0][2], half, kFloatTolerance);
  EXPECT_EQ(u8->appearance.attributes.color0[0][3], 1);
  Result<ReadResult> f =
      read(bytes_of(header +
                    "property float red\nproperty float green\nproperty float blue\n"
                    "property float alpha\n" +
                    faces + "0 0 0 0.5 1 0 0.25\n1 0 0 0 1 0 1\n0 1 0 0 0 0 1\n3 0 1 2\n"));
  ASSERT_TRUE(f) << f.error().code;
  EXPECT_NEAR(f->appearance.attributes.color0[0][0], srgb_to_linear(0.5), kFloatTolerance);
  EXPECT_EQ(f->appearance.attributes.color0[0][3], 0.25f);  // alpha is linear already
  // Binary, with the colours between other properties.
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty uchar red\n"
      "property float y\nproperty uchar green\nproperty uchar blue\nproperty float z\n" +
      faces;
  for (int i = 0; i < 3; ++i) {
    const float x = static_cast<float>(i == 1), y = static_cast<float>(i == 2), z = 0;
    auto put = [&](const void* p, std::size_t n) { bin.append(static_cast<const char*>(p), n); };
    const std::uint8_t rgb[3] = {static_cast<std::uint8_t>(100 * i), 128, 255};
    put(&x, 4);
    put(&rgb[0], 1);
    put(&y, 4);
    put(&rgb[1], 1);
    put(&rgb[2], 1);
    put(&z, 4);
  }
  bin += std::string("\x03\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00", 13);
  Result<ReadResult> b = read(bytes_of(bin));
  ASSERT_TRUE(b) << b.error().code;
  ASSERT_EQ(b->appearance.attributes.color0.size(), 3u);
  EXPECT_NEAR(b->appearance.attributes.color0[2][0], srgb_to_linear(200 / 255.0), kFloatTolerance);
  EXPECT_NEAR(b->appearance.attributes.color0[1][1], half, kFloatTolerance);
  EXPECT_EQ(b->mesh.positions[2], (Vec3{0, 1, 0}));

  // OFF: COFF with 0..255 integers and alpha; OFF with 0..1 floats after the coordinates.
  Result<ReadResult> coff =
      read(bytes_of("COFF\n3 1 0\n0 0 0 255 0 128 255\n1 0 0 0 255 0 128\n0 1 0 0 0 0 0\n3 0 1 2\n"));
  ASSERT_TRUE(coff) << coff.error().code;
  check_consistent(*coff);
  ASSERT_EQ(coff->appearance.attributes.color0.size(), 3u);
  EXPECT_NEAR(coff->appearance.attributes.color0[0][2], half, kFloatTolerance);
  EXPECT_NEAR(coff->appearance.attributes.color0[1][3], 128 / 255.0, kFloatTolerance);
  Result<ReadResult> off = read(bytes_of("OFF\n3 1 0\n0 0 0 0.5 1 0\n1 0 0 0 1 0\n0 1 0 1 1 1\n3 0 1 2\n"));
  ASSERT_TRUE(off) << off.error().code;
  ASSERT_EQ(off->appearance.attributes.color0.size(), 3u);
  EXPECT_NEAR(off->appearance.attributes.color0[0][0], srgb_to_linear(0.5), kFloatTolerance);
  EXPECT_EQ(off->appearance.attributes.color0[0][3], 1);
  // NOFF: the three numbers are a normal, not a colour; CNOFF: the colour after the normal.
  Result<ReadResult> noff = read(bytes_of("NOFF\n3 1\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"));
  ASSERT_TRUE(noff) << noff.error().code;
  EXPECT_TRUE(noff->appearance.attributes.color0.empty());
  Result<ReadResult> cnoff =
      read(bytes_of("CNOFF\n3 1\n0 0 0 0 0 1 1 0 0\n1 0 0 0 0 1 0 1 0\n0 1 0 0 0 1 0 0 1\n3 0 1 2\n"));
  ASSERT_TRUE(cnoff) << cnoff.error().code;
  ASSERT_EQ(cnoff->appearance.attributes.color0.size(), 3u);
  EXPECT_EQ(cnoff->appearance.attributes.color0[2], (std::array<float, 4>{0, 0, 1, 1}));
  // Colours on some vertices only: none, and a warning.
  Result<ReadResult> partial = read(bytes_of("OFF\n3 1 0\n0 0 0 1 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"));
  ASSERT_TRUE(partial) << partial.error().code;
  EXPECT_TRUE(partial->appearance.attributes.color0.empty());
  EXPECT_TRUE(has_warning(partial->appearance, "[off_partial_colors]"));
  EXPECT_TRUE(coff->appearance.materials.empty());
  EXPECT_TRUE(coff->appearance.worth_baking());
}

TEST(PlyOff, SharedModelsWithoutColoursHaveNone) {
  for (const char* file : {"original/stanford-bunny/bun_zipper.ply", "original/stanford-bunny/bunny.off",
                           "original/3holes/3holes.off", "original/camelhead/camelhead.off"}) {
    PDEMESH_SHARED_OR_SKIP(path, file);
    Result<ReadResult> r = read_mesh_file(path);
    ASSERT_TRUE(r) << file << ": " << r.error().code;
    EXPECT_TRUE(r->appearance.attributes.color0.empty()) << file;
    EXPECT_TRUE(r->appearance.warnings.empty()) << file << all_warnings(r->appearance);
    EXPECT_FALSE(r->appearance.worth_baking());
  }
}

TEST(ObjShared, FilesWithMissingLibrariesStillReadTheSameGeometry) {
  for (const char* file :
       {"dirty/beetle.obj", "original/test-sphere/test_sphere.obj", "original/cube/cube.obj"}) {
    PDEMESH_SHARED_OR_SKIP(path, file);
    Result<ReadResult> r = read_mesh_file(path);
    ASSERT_TRUE(r) << file << ": " << r.error().code;
    check_consistent(*r);
    ReadOptions geometry_only;
    geometry_only.appearance = false;
    Result<ReadResult> g = read_mesh_file(path, geometry_only);
    ASSERT_TRUE(g);
    Result<CleanResult> c1 = clean_mesh(r->mesh);
    Result<CleanResult> c2 = clean_mesh(g->mesh);
    ASSERT_TRUE(c1 && c2);
    EXPECT_EQ(c1->mesh.positions, c2->mesh.positions) << file;
    EXPECT_EQ(c1->mesh.faces, c2->mesh.faces) << file;
    std::cout << "[appearance] " << file << ": " << g->mesh.positions.size() << " -> "
              << r->mesh.positions.size() << " raw vertices, " << r->appearance.materials.size()
              << " materials, " << r->appearance.warnings.size() << " warnings\n";
  }
}

// ---- cleaning keeps the way back ------------------------------------------------------------------

// On real inputs with welding, degenerate and duplicate faces, non-manifold repair and flips: every
// cleaned corner names a raw vertex at its place, and the raw face it came from.
TEST(CleanProvenance, RealMeshesLeadBackToTheirRawVertices) {
  for (const char* file :
       {"gltf/Duck/glTF-Binary/Duck.glb", "gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb",
        "dirty/truck.obj", "dirty/beetle.obj", "dirty/teapot.obj", "drc/car.drc"}) {
    PDEMESH_SHARED_OR_SKIP(path, file);
    Result<ReadResult> r = read_mesh_file(path);
    ASSERT_TRUE(r) << file << ": " << r.error().code;
    Result<CleanResult> c = clean_mesh(r->mesh);
    ASSERT_TRUE(c) << file << ": " << c.error().code;
    ASSERT_EQ(c->raw_corners.size(), c->mesh.faces.size());
    ASSERT_EQ(c->raw_face.size(), c->mesh.faces.size());
    std::size_t mismatches = 0, flipped = 0;
    for (std::size_t f = 0; f < c->mesh.faces.size(); ++f) {
      ASSERT_LT(c->raw_face[f], r->mesh.faces.size());
      const Triangle& raw = r->mesh.faces[c->raw_face[f]];
      for (int k = 0; k < 3; ++k) {
        const VertexId rv = c->raw_corners[f][static_cast<std::size_t>(k)];
        ASSERT_LT(rv, r->mesh.positions.size());
        mismatches +=
            c->mesh.positions[c->mesh.faces[f][static_cast<std::size_t>(k)]] == r->mesh.positions[rv] ? 0 : 1;
      }
      const std::array<VertexId, 3>& rc = c->raw_corners[f];
      const bool turned =
          rc == raw || rc == Triangle{raw[1], raw[2], raw[0]} || rc == Triangle{raw[2], raw[0], raw[1]};
      flipped += turned ? 0 : 1;
    }
    EXPECT_EQ(mismatches, 0u) << file;
    EXPECT_EQ(flipped, c->report.faces_flipped) << file;
    if (!r->appearance.attributes.uv0.empty()) {
      // The UV of a cleaned corner is its raw vertex's: the Duck's seams stay seams.
      std::size_t seams = 0;
      for (std::size_t f = 0; f < c->mesh.faces.size(); ++f) {
        for (std::size_t g = f + 1; g < std::min(c->mesh.faces.size(), f + 8); ++g) {
          for (std::size_t k = 0; k < 3; ++k) {
            for (std::size_t l = 0; l < 3; ++l) {
              if (c->mesh.faces[f][k] == c->mesh.faces[g][l] &&
                  r->appearance.attributes.uv0[c->raw_corners[f][k]] !=
                      r->appearance.attributes.uv0[c->raw_corners[g][l]]) {
                ++seams;
              }
            }
          }
        }
      }
      EXPECT_GT(seams, 0u)
          << file << ": welding joins vertices of different UVs, which is why the link is per corner";
      std::cout << "[appearance] " << file << ": " << seams
                << " nearby corner pairs share a cleaned vertex but not a UV\n";
    }
  }
}

// ---- hostile bytes ----------------------------------------------------------------------------------

// Flipped bytes anywhere in images and in a GLB full of them: every outcome is a value (run it
// under the sanitizers: PDEMESH_SANITIZE=ON).
TEST(Hostile, RandomByteFlipsNeverCrash) {
  std::uint32_t state = 2024;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return state >> 8;
  };
  const std::vector<Bytes> images = {
      png_of(noise(23, 17, 4)), png_of(gradient(9, 9, 1)), jpeg_of(noise(32, 24, 3)),
      raw_png(2, 1, 8, 3, {0, 0, 1}, {{"PLTE", {255, 0, 0, 0, 0, 255}}, {"tRNS", {7}}})};
  std::size_t decoded = 0, refused = 0;
  for (const Bytes& original : images) {
    for (int round = 0; round < 300; ++round) {
      Bytes b = original;
      const int flips = 1 + static_cast<int>(next() % 4);
      for (int k = 0; k < flips; ++k) b[next() % b.size()] = static_cast<std::uint8_t>(next());
      if (round % 7 == 0) b.resize(next() % b.size());
      Result<Image> r = decode_image(b);
      if (r) {
        EXPECT_EQ(r->pixels.size(), static_cast<std::size_t>(r->width * r->height * r->channels));
        ++decoded;
      } else {
        EXPECT_TRUE(r.error().code == "image_corrupt" || r.error().code == "image_format_unsupported" ||
                    r.error().code == "image_too_large")
            << r.error().code;
        ++refused;
      }
    }
  }
  const Bytes glb = HandBuilt().glb();
  std::size_t read_ok = 0;
  for (int round = 0; round < 400; ++round) {
    Bytes b = glb;
    b[next() % b.size()] = static_cast<std::uint8_t>(next());
    Result<ReadResult> r = read(b);
    if (r) {
      check_consistent(*r);
      ++read_ok;
    }
  }
  std::cout << "[appearance] flipped images: " << decoded << " decoded, " << refused
            << " refused; flipped GLBs: " << read_ok << " of 400 read\n";
}

}  // namespace
}  // namespace pdemesh
