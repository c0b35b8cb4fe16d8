// Reading and writing meshes from byte buffers (STYLE.md habit 4: bytes in, bytes out, so the
// server needs no temporary files and every parser is trivially fuzzable).
//
// Reading accepts untrusted input: .glb, .gltf (data: URIs; external buffers only for local files
// and only inside the file's folder), KHR_draco_mesh_compression, raw Draco .drc, OBJ, PLY (ASCII
// and binary), OFF, STL. All triangle primitives of the default scene are merged into one indexed
// triangle mesh in world space (node transforms applied). Nothing is welded or cleaned here: see
// core/clean.h. Every failure is an Error with a stable code (see the codes listed in mesh_io.cpp).
//
// Appearance (issue 16; core/appearance.h) comes with the geometry, indexed like it (per raw vertex,
// per raw face):
//   glTF/GLB  materials (metallic-roughness, normal, occlusion, emissive, alpha, double-sided,
//             KHR_texture_transform, KHR_materials_emissive_strength), their images (GLB bufferView,
//             data: URI, or a file next to the .gltf under the resource_dir rule of buffers), and
//             TEXCOORD_0/1, COLOR_0, NORMAL, TANGENT per vertex (normals and tangents in world space),
//             also from KHR_draco_mesh_compression. A primitive without a material gets
//             default_material(), appended once; every face has a material index.
//   .drc      NORMAL, TEX_COORD (first two) and COLOR attributes; no materials.
//   OBJ       mtllib (a file next to the .obj, same rule) with newmtl/Kd/d/Tr/map_Kd, usemtl per
//             face, vt (v flipped to glTF's top-down), "v x y z r g b" colours. OBJ indexes v and vt
//             separately: a position used with several vt gets one raw vertex per (v, vt) pair, the
//             first keeping the v index and the others appended after all positions, bit-identical,
//             so cleaning welds them back into the very mesh it made before. vn is not read.
//   PLY, OFF  per-vertex colours (PLY red/green/blue[/alpha]; COFF, or OFF with 3-4 numbers after
//             the coordinates), read as sRGB and stored linear. No materials.
//   STL       nothing.
// Where a file declares no material, materials stay empty: consumers use default_material().
//
// Bad images, decided so: an image over ReadLimits::image (or all images over max_image_bytes)
// fails the whole read with too_large "image_too_large" / "images_too_large" (HTTP 413, exit 2):
// that is an attack or a mistake the user must hear about, and the header check costs nothing. An
// image that is corrupt, of another format, missing, or an external file where none may be read (the
// server passes no resource_dir) does not fail the read: the geometry is fine, so the texture is
// dropped (TextureRef::image = -1) and Appearance::warnings says which texture and why, with the
// code in brackets, e.g. "baseColorTexture of material 0: image 2 [image_corrupt]"; the job then
// runs untextured there. Malformed material or texture JSON and unusable vertex attributes are
// warnings the same way: files that read before issue 16 still read.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/appearance.h"
#include "core/image_io.h"
#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

enum class MeshFormat { automatic, glb, gltf, drc, obj, ply, off, stl };

const char* to_string(MeshFormat format);
// Format from a file name's extension ("automatic" when unknown).
MeshFormat format_from_extension(const std::string& file_name);

struct ReadLimits {
  std::uint64_t max_input_bytes = 512ull << 20;  // whole upload / file
  std::uint64_t max_vertices = 20'000'000;       // after merging all primitives
  std::uint64_t max_faces = 20'000'000;          // triangles after merging all primitives
  std::uint64_t max_decoded_bytes = 2ull << 30;  // Draco output and accessor data, summed
  int max_json_depth = 64;                       // glTF JSON nesting, checked before parsing
  ImageLimits image;                             // each texture image, checked from its header
  std::uint64_t max_image_bytes = 1ull << 30;    // decoded pixels of all images, summed
};

struct ReadOptions {
  MeshFormat format = MeshFormat::automatic;  // automatic: sniff the magic bytes, then the text
  ReadLimits limits;
  // Folder that external glTF URIs may be resolved in (the .gltf file's own folder, or below it).
  // Empty: every external URI is refused ("gltf_external_uri_denied"); this is what the server uses.
  std::string resource_dir;
  // false: geometry only (no materials, images or vertex attributes; nothing decoded), as before
  // issue 16, for callers that only count or convert.
  bool appearance = true;
};

struct ReadResult {
  TriangleMesh mesh;  // raw: as indexed in the file(s), merged, world space
  MeshFormat format = MeshFormat::automatic;
  std::size_t primitives = 0;  // triangle primitives merged (1 for non-glTF formats)
  Appearance appearance;       // indexed like mesh (raw vertices and faces); see the top of this file
};

Result<ReadResult> read_mesh(std::span<const std::uint8_t> bytes, const ReadOptions& options = {});

// Reads a local file; sets resource_dir to the file's folder when options leave it empty, and the
// format from the extension when options say automatic and the bytes are ambiguous.
Result<ReadResult> read_mesh_file(const std::string& path, ReadOptions options = {});

enum class Compression { none, draco };
const char* to_string(Compression compression);

struct WriteOptions {
  Compression compression = Compression::draco;
  int position_quantization_bits = 16;  // Draco: 16 bits keeps ~1e-5 of the bbox (14 gave 1.4e-4)
  int normal_quantization_bits = 10;
  // Draco encoder speed 0 (best) .. 10 (fastest). 6: the bytes of 5 for 25 % less time
  // (bench_encode; docs/decisions/mesh_io.md).
  int draco_speed = 6;
  // Keep vertex and face order (Draco sequential encoding, ~8x larger). Needed when level k's
  // vertex ids must stay level k+1's first ids in the file.
  bool preserve_order = false;
  bool write_normals = true;  // when the mesh has normals
  // Draco bits of the attributes of textured levels (write_level_glb, core/level_encoder.h), over
  // each attribute's own value range. TEXCOORD_0: 14 bits over an atlas's [0, 1] move a UV by at
  // most 1/32766, an eighth of a texel at 4096^2, so a chart's edge keeps sampling its own texels
  // (12 bits: up to half a texel, into the gutter). Tangents: about 0.1 degree, like the normals'.
  // Colours (linear): 10 bits, as 8 bits band dark tones after the sRGB curve.
  int texcoord_quantization_bits = 14;
  int tangent_quantization_bits = 10;
  int color_quantization_bits = 10;
};

// One GLB holding one node+mesh per input mesh (levels coarse to fine, named "level_<k>" by
// index). Uncompressed output must pass the Khronos validator with no errors and no warnings.
Result<std::vector<std::uint8_t>> write_glb(std::span<const TriangleMesh> meshes,
                                            const WriteOptions& options = {});

// Wavefront OBJ text: `v` (and `vn` when the mesh has normals) in the mesh's vertex order, `f`
// 1-based; coordinates are the shortest text that reads back to the same float32, the precision a
// GLB stores. Vertex and face order are kept, so level k's vertices stay level k+1's first ones
// (core/resample.h), which learning pipelines that read semi-regular OBJ rely on.
Result<std::vector<std::uint8_t>> write_obj(const TriangleMesh& mesh, const std::string& comment = {});
// Binary little-endian PLY: float x y z (+ nx ny nz), faces as uchar count + int indices; same
// order guarantee as write_obj.
Result<std::vector<std::uint8_t>> write_ply(const TriangleMesh& mesh, const std::string& comment = {});

}  // namespace pdemesh
