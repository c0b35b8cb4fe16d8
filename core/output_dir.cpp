#include "core/output_dir.h"

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "core/atomic_file.h"
#include "core/stream.h"

namespace pdemesh {
namespace {

// -1 marks "not measured": written as null so consumers can tell it from a real 0.
nlohmann::json figure(double v) { return v < 0 ? nlohmann::json(nullptr) : nlohmann::json(v); }

bool is_level_file_name(const std::string& name) {
  for (OutputFormat f : {OutputFormat::glb, OutputFormat::obj, OutputFormat::ply}) {
    if (level_from_file_name(name, f)) return true;
  }
  return false;
}

Error bad_name(const std::string& what) {
  return make_error(ErrorKind::invalid_input, "output_bad_file_name", what);
}

Status check_names(std::span<const LevelArtifact> levels, std::span<const SharedFile> textures) {
  std::set<std::string> seen;
  for (const LevelArtifact& l : levels) {
    if (!is_level_file_name(l.file))
      return bad_name("a level has no valid file name (level_<k>.glb|obj|ply)");
    if (!seen.insert(l.file).second) return bad_name("two levels have the same file name");
  }
  for (const SharedFile& t : textures) {
    const char* type = texture_media_type(t.file);
    if (!type) return bad_name("a texture has no valid file name (texture_<role>.png|jpg)");
    if (t.media_type != type) return bad_name("a texture's media type is not the one its file name says");
    if (!seen.insert(t.file).second) return bad_name("two textures have the same file name");
  }
  return Status::success();
}

Status write_bytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  return write_file_atomic(path.string(),
                           std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace

std::string manifest_json(std::span<const LevelArtifact> levels, std::span<const SharedFile> textures,
                          const StreamArtifact* stream) {
  const bool streamed = stream && !stream->file.empty();
  nlohmann::json list = nlohmann::json::array();
  for (const LevelArtifact& l : levels) {
    list.push_back({{"level", l.level},
                    {"file", l.file},
                    {"vertices", l.vertices},
                    {"faces", l.faces},
                    {"bytes", l.bytes.size()},
                    {"hausdorff_percent", figure(l.hausdorff_percent)},
                    {"rms_percent", figure(l.rms_percent)},
                    {"min_quality", figure(l.min_quality)},
                    {"mean_quality", figure(l.mean_quality)},
                    {"stream_end",
                     streamed && l.stream_end > 0 ? nlohmann::json(l.stream_end) : nlohmann::json(nullptr)}});
  }
  nlohmann::json files = nlohmann::json::array();
  for (const SharedFile& t : textures) {
    files.push_back(
        {{"file", t.file}, {"media_type", t.media_type}, {"role", t.role}, {"bytes", t.bytes.size()}});
  }
  const nlohmann::json stream_entry =
      streamed ? nlohmann::json{{"file", stream->file}, {"bytes", stream->bytes.size()}}
               : nlohmann::json(nullptr);
  return nlohmann::json{{"levels", list}, {"textures", files}, {"stream", stream_entry}}.dump(
             2, ' ', false, nlohmann::json::error_handler_t::replace) +
         "\n";
}

Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                        std::span<const SharedFile> textures, const std::string& report_json,
                        const StreamArtifact* stream) {
  if (Status s = check_names(levels, textures); !s) return s;
  const bool streamed = stream && !stream->file.empty();
  if (streamed && stream->file != kStreamFileName) return bad_name("the stream is not named levels.pdms");
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir, ec)) {
    return make_error(ErrorKind::invalid_option, "output_dir_unusable",
                      "the output folder cannot be created");
  }
  const std::filesystem::path dir(out_dir);
  // Textures before the levels that name them: a reader that finds a level finds its textures.
  for (const SharedFile& t : textures) {
    if (Status s = write_bytes(dir / t.file, t.bytes); !s) return s;
  }
  for (const LevelArtifact& l : levels) {
    if (Status s = write_bytes(dir / l.file, l.bytes); !s) return s;
  }
  if (streamed) {
    if (Status s = write_bytes(dir / stream->file, stream->bytes); !s) return s;
  }
  if (Status s = write_file_atomic((dir / "report.json").string(), report_json); !s) return s;
  return write_file_atomic((dir / "manifest.json").string(), manifest_json(levels, textures, stream));
}

}  // namespace pdemesh
