#include "core/output_dir.h"

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/atomic_file.h"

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

}  // namespace

std::string manifest_json(std::span<const LevelArtifact> levels) {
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
                    {"mean_quality", figure(l.mean_quality)}});
  }
  return nlohmann::json{{"levels", list}}.dump(2) + "\n";
}

Status write_output_dir(const std::string& out_dir, std::span<const LevelArtifact> levels,
                        const std::string& report_json) {
  for (const LevelArtifact& l : levels) {
    if (!is_level_file_name(l.file)) {
      return make_error(ErrorKind::invalid_input, "output_bad_file_name",
                        "a level has no valid file name (level_<k>.glb|obj|ply)");
    }
  }
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir, ec)) {
    return make_error(ErrorKind::invalid_option, "output_dir_unusable",
                      "the output folder cannot be created");
  }
  const std::filesystem::path dir(out_dir);
  for (const LevelArtifact& l : levels) {
    const std::string_view bytes(reinterpret_cast<const char*>(l.bytes.data()), l.bytes.size());
    if (Status s = write_file_atomic((dir / l.file).string(), bytes); !s) return s;
  }
  if (Status s = write_file_atomic((dir / "report.json").string(), report_json); !s) return s;
  return write_file_atomic((dir / "manifest.json").string(), manifest_json(levels));
}

}  // namespace pdemesh
