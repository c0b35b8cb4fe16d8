// The progressive stream (issue 21; format: proto/stream_format.md): the base mesh, then per level
// the details of its new vertices over the butterfly prediction from the level before
// (core/stream_refine.h), in the prediction's local frame, quantized and coded with an adaptive
// binary range coder, context-modelled per level and component. A level below the finest first
// arrives on a coarser step; the next level's section carries the bits below it, so a prefix
// shows a level coarse and the whole stream has every level on the one full step.
// Connectivity is never sent past the base: the levels' faces follow from the base's by the nested
// numbering of core/resample.h. Every level is a section of its own, so any prefix that ends at a
// level boundary decodes to that level (LevelArtifact::stream_end says where).
//
// The step is the bounding-box diagonal times 2^-position_bits, chosen by default from the finest
// level's details so that the quantization error stays small against that level's own distance
// to the original (docs/decisions/stream.md). Tangential components use a coarser step (16x by
// default; each level section says its own): a tangential error slides a vertex along the
// surface, which the distance to the original hardly sees, and with the normal fit the tangential
// detail is zero but for the coarse level's own rounding.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

inline constexpr std::uint16_t kStreamVersion = 2;
inline constexpr int kMinStreamPositionBits = 8;
inline constexpr int kMaxStreamPositionBits = 24;
inline constexpr int kMaxStreamTangentShift = 8;
inline constexpr const char* kStreamFileName = "levels.pdms";
inline constexpr const char* kStreamMediaType = "application/vnd.pdemesh.stream";

struct StreamOptions {
  // step = bbox diagonal * 2^-position_bits (kMin..kMaxStreamPositionBits); 0 = chosen from the
  // finest level's details (stream.cpp, automatic_position_bits: 14-16 on the reference meshes).
  int position_bits = 0;
  // Tangential step = step * 2^tangent_shift (0..kMaxStreamTangentShift), every level.
  int tangent_shift = 4;
  // Levels below the finest arrive on a coarser step chosen from their details, the bits below it
  // with the next level (stream.cpp, coarse_shift); false: every level on the full step at once.
  bool coarse_levels = true;
};

struct EncodedStream {
  std::vector<std::uint8_t> bytes;
  std::vector<std::size_t> level_end;  // per level: the byte count at which that level is complete
  int position_bits = 0;               // as written (the automatic choice resolved)
  double step = 0;                     // quantization step of positions and normal components
  std::vector<double> tangent_steps;   // per level (0 for the base), the full one
  std::vector<int> coarse_shifts;      // per level: its new vertices' normal details first arrive
                                       // on step x 2^shift (tangential: stream.cpp)
};

// levels[0] is the base mesh, levels[k] its k-th nested level (core/resample.h). Errors:
// invalid_input "stream_no_levels", "stream_levels_not_nested" (connectivity or positions that
// are not the nested order), "stream_value_too_large" (a non-finite position or a detail beyond
// 2^30 steps); invalid_option "stream_invalid_options"; the base's own checks as
// "stream_levels_not_nested".
Result<EncodedStream> encode_stream(const std::vector<TriangleMesh>& levels,
                                    const StreamOptions& options = {});

struct StreamInfo {
  int version = 0;
  int levels = 0;  // finest level the stream carries
  int position_bits = 0;
  int tangent_shift = 0;
  std::size_t base_vertices = 0, base_faces = 0;
  double step = 0;
  std::array<double, 3> origin{};
};

struct DecodedStream {
  StreamInfo info;
  std::vector<TriangleMesh> levels;    // 0..the finest complete level (or max_level)
  std::vector<std::size_t> level_end;  // byte offset where each decoded level ended
  // Per decoded level, the steps its new vertices are on in this decode: the full ones but for
  // the last level decoded, whose finer bits come with the next (0 tangential for the base).
  std::vector<double> level_step;
  std::vector<double> level_tangent_step;
};

// Decodes the levels a prefix of a stream holds completely, up to max_level (-1: all). A prefix
// that ends inside a level section gives the levels before it. Errors (invalid_input, stable):
// "stream_bad_magic", "stream_truncated" (the header or the base is incomplete),
// "stream_unsupported_version", "stream_bad_header" (counts or parameters out of range),
// "stream_checksum_mismatch" (a section's CRC-32 is wrong), "stream_corrupt" (a section that
// checks out but does not decode: a coder overrun, a face out of range, leftover bytes),
// "stream_trailing_bytes"; too_large "stream_too_large" (a level beyond 2^31 faces).
Result<DecodedStream> decode_stream(std::span<const std::uint8_t> bytes, int max_level = -1);

// Only the header (first 56 bytes); the same errors for it as decode_stream.
Result<StreamInfo> read_stream_info(std::span<const std::uint8_t> bytes);

}  // namespace pdemesh
