#include "proto/job_options.h"

#include <charconv>
#include <cstdlib>
#include <nlohmann/json.hpp>

namespace pdemesh::wire {
namespace {

using nlohmann::json;

// The shortest text that reads back as the same double ("0.25", "1", "0.001").
std::string number_text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

// Plain decimal text: digits with at most one '.', 1 to 12 characters; no sign, exponent or spaces.
std::optional<double> parse_plain_number(std::string_view text) {
  if (text.empty() || text.size() > 12) return std::nullopt;
  int dots = 0, digits = 0;
  for (char c : text) {
    if (c == '.')
      ++dots;
    else if (c >= '0' && c <= '9')
      ++digits;
    else
      return std::nullopt;
  }
  if (dots > 1 || digits == 0) return std::nullopt;
  double v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

int to_int(const std::string& text) {
  int v = 0;
  std::from_chars(text.data(), text.data() + text.size(), v);
  return v;
}

// Decimal integer of at most 9 digits with an optional minus sign; nothing else (no "+", no
// spaces, no "1e3"), so the text a client sends is the value it gets.
std::optional<int> parse_decimal(std::string_view text) {
  if (text.empty() || text.size() > 10) return std::nullopt;
  int v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

std::vector<std::string> fit_choices() { return {"pde", "surface", "normal"}; }
std::vector<std::string> format_choices() { return {"glb", "obj", "ply"}; }
std::vector<std::string> compression_choices() { return {"draco", "none"}; }
std::vector<std::string> texture_choices() { return {"auto", "none"}; }

// The table. Order = order of --help, GET /v1/options and the OpenAPI parameters.
const std::vector<OptionSpec>& table() {
  static const std::vector<OptionSpec> kTable = {
      {"levels",
       "--levels",
       OptionType::integer,
       0,
       kMaxLevels,
       std::nullopt,
       {},
       false,
       "",
       "Finest level L; level k has base_faces * 4^k faces.",
       "invalid_levels",
       nullptr,
       [](PipelineOptions& o, const std::string& v) { o.levels = to_int(v); },
       [](const PipelineOptions& o) { return std::to_string(o.levels); }},
      {"base_faces",
       "--base-faces",
       OptionType::integer,
       kMinBaseFaces,
       kMaxBaseFaces,
       0,
       {},
       false,
       "faces",
       "Target base-mesh faces; 0 = chosen from the input.",
       "invalid_base_faces",
       nullptr,
       [](PipelineOptions& o, const std::string& v) { o.base_faces = to_int(v); },
       [](const PipelineOptions& o) { return std::to_string(o.base_faces); }},
      {"fit", "--fit", OptionType::choice, 0, 0, std::nullopt, fit_choices(), false, "",
       "surface = level points on the original surface (closest); pde = the paper's PDE patches; normal = "
       "each new point on the original along the normal of its prediction from the level before (a normal "
       "mesh: one scalar per detail in the stream).",
       "invalid_fit", nullptr,
       [](PipelineOptions& o, const std::string& v) { o.fit = fit_from_string(v).value_or(Fit::surface); },
       [](const PipelineOptions& o) { return std::string(to_string(o.fit)); }},
      {"format", "--format", OptionType::choice, 0, 0, std::nullopt, format_choices(), false, "",
       "File format of every level: glb (glTF binary, for viewers), obj or ply (vertex order kept, for tools "
       "and learning pipelines).",
       "invalid_format", nullptr,
       [](PipelineOptions& o, const std::string& v) {
         o.output.format = output_format_from_string(v).value_or(OutputFormat::glb);
       },
       [](const PipelineOptions& o) { return std::string(to_string(o.output.format)); }},
      {"compression", "--compression", OptionType::choice, 0, 0, std::nullopt, compression_choices(), false,
       "", "GLB encoding of every level: draco (KHR_draco_mesh_compression) or none.", "invalid_compression",
       "glb",
       [](PipelineOptions& o, const std::string& v) {
         o.output.glb.compression = v == "none" ? Compression::none : Compression::draco;
       },
       [](const PipelineOptions& o) { return std::string(to_string(o.output.glb.compression)); }},
      {"quantization",
       "--quantization",
       OptionType::integer,
       kMinQuantizationBits,
       kMaxQuantizationBits,
       std::nullopt,
       {},
       false,
       "bits",
       "Draco position bits (a grid of 2^bits - 1 steps over the largest bounding-box side); scans whose "
       "levels "
       "have near-coincident vertices need more than 16 to keep them apart for readers that weld by "
       "position.",
       "invalid_quantization",
       "glb",
       [](PipelineOptions& o, const std::string& v) { o.output.glb.position_quantization_bits = to_int(v); },
       [](const PipelineOptions& o) { return std::to_string(o.output.glb.position_quantization_bits); }},
      {"textures", "--textures", OptionType::choice, 0, 0, std::nullopt, texture_choices(), false, "",
       "auto = the input's materials, textures and vertex colours baked into one texture set every level "
       "shares (when it has a texture, colours or more than one material); none = plain levels with a grey "
       "default material.",
       "invalid_textures", "glb",
       [](PipelineOptions& o, const std::string& v) {
         o.appearance.textures = texture_mode_from_string(v).value_or(TextureMode::automatic);
       },
       [](const PipelineOptions& o) { return std::string(to_string(o.appearance.textures)); }},
      {"texture_size",
       "--texture-size",
       OptionType::integer,
       kMinTextureSize,
       kMaxTextureSize,
       0,
       {},
       true,
       "texels",
       "Side of the baked textures, a power of two; 0 = chosen from the input's texture detail and faces.",
       "invalid_texture_size",
       "glb",
       [](PipelineOptions& o, const std::string& v) { o.appearance.texture_size = to_int(v); },
       [](const PipelineOptions& o) { return std::to_string(o.appearance.texture_size); }},
      {"tolerance",
       "--tolerance",
       OptionType::number,
       0,
       0,
       0,
       {},
       false,
       "percent",
       "Stop at the first level whose two-sided Hausdorff distance to the input is at most this "
       "percentage of the bounding-box diagonal (levels is then the most it writes); 0 = off.",
       "invalid_tolerance",
       nullptr,
       [](PipelineOptions& o, const std::string& v) {
         o.tolerance_percent = std::strtod(v.c_str(), nullptr);
       },
       [](const PipelineOptions& o) { return number_text(o.tolerance_percent); },
       kMinTolerancePercent,
       kMaxTolerancePercent},
      {"feature_angle",
       "--feature-angle",
       OptionType::number,
       0,
       0,
       0,
       {},
       false,
       "degrees",
       "Edges whose two faces' normals differ by more than this angle are sharp features: the base keeps "
       "their corners and follows their curves, so every level has vertices on the creases and none "
       "across them; 0 = off.",
       "invalid_feature_angle",
       nullptr,
       [](PipelineOptions& o, const std::string& v) {
         o.feature_angle_deg = std::strtod(v.c_str(), nullptr);
       },
       [](const PipelineOptions& o) { return number_text(o.feature_angle_deg); },
       kMinFeatureAngleDeg,
       kMaxFeatureAngleDeg},
      {"remove_handles",
       "--remove-handles",
       OptionType::number,
       0,
       0,
       0,
       {},
       false,
       "percent",
       "Remove handles and tunnels whose short loop is under this percentage of the bounding-box "
       "diagonal before decimation (scan noise that keeps the base from getting small); 0 = off, the "
       "input's topology is kept.",
       "invalid_remove_handles",
       nullptr,
       [](PipelineOptions& o, const std::string& v) {
         o.remove_handles_percent = std::strtod(v.c_str(), nullptr);
       },
       [](const PipelineOptions& o) { return number_text(o.remove_handles_percent); },
       kMinRemoveHandlesPercent,
       kMaxRemoveHandlesPercent},
      // Beyond the paper (docs/decisions/decimate.md, "quadric_weight"): opt-in, as the measured
      // gain in the coarse levels costs some meshes' quality floors.
      {"error_weight",
       "--error-weight",
       OptionType::number,
       0,
       0,
       std::nullopt,  // 0 is in the range: the paper's weight alone
       {},
       false,
       "",
       "0 = the paper's shape-first collapse priority for the base; above 0 it mixes in the distance to the "
       "original (quadrics): closer coarse levels (0.9: level 1 about 30 % closer on scans) for a lower "
       "minimum triangle quality on some meshes.",
       "invalid_error_weight",
       nullptr,
       [](PipelineOptions& o, const std::string& v) {
         o.decimation.quadric_weight = std::strtod(v.c_str(), nullptr);
       },
       [](const PipelineOptions& o) { return number_text(o.decimation.quadric_weight); },
       kMinQuadricWeight,
       kMaxQuadricWeight},
  };
  return kTable;
}

// A parameter name as the client sent it, for an error message: at most 64 bytes of printable
// ASCII (others become '?'). Query parameters arrive percent-decoded, so any byte may be there, and
// the message ends up in a problem+json body: invalid UTF-8 would make the JSON writer throw.
std::string quoted_name(std::string_view name) {
  std::string out = "\"";
  for (char c : name.substr(0, 64)) out.push_back(c >= 0x20 && c < 0x7F ? c : '?');
  if (name.size() > 64) out += "...";
  return out + "\"";
}

Error option_error(const OptionSpec& spec, const std::string& what) {
  return make_error(ErrorKind::invalid_option, spec.error_code, std::string(spec.name) + " " + what);
}

}  // namespace

std::string OptionSpec::default_value() const { return read(PipelineOptions{}); }

std::string OptionSpec::range_text() const {
  if (type == OptionType::choice) {
    std::string s;
    for (const std::string& c : choices) s += (s.empty() ? "" : "|") + c;
    return s;
  }
  if (type == OptionType::number) {
    const std::string range = number_text(number_minimum) + ".." + number_text(number_maximum);
    return automatic ? number_text(*automatic) + " (off) or " + range : range;
  }
  std::string s = std::to_string(minimum) + ".." + std::to_string(maximum);
  if (power_of_two) s = "a power of two in " + s;
  if (automatic) s = std::to_string(*automatic) + " (automatic) or " + s;
  return s;
}

Result<std::string> OptionSpec::parse(std::string_view text) const {
  if (type == OptionType::choice) {
    for (const std::string& c : choices) {
      if (text == c) return c;
    }
    return option_error(*this, "must be one of " + range_text());
  }
  if (type == OptionType::number) {
    const std::optional<double> v = parse_plain_number(text);
    if (!v || !((automatic && *v == *automatic) || (*v >= number_minimum && *v <= number_maximum))) {
      return option_error(*this, "must be a decimal number, " + range_text());
    }
    return number_text(*v);
  }
  const std::optional<int> v = parse_decimal(text);
  const bool in_range = v && *v >= minimum && *v <= maximum && (!power_of_two || (*v & (*v - 1)) == 0);
  if (!v || (!in_range && v != automatic)) {
    return option_error(*this, "must be an integer, " + range_text());
  }
  return std::to_string(*v);
}

const std::vector<OptionSpec>& job_option_table() { return table(); }

const OptionSpec* find_job_option(std::string_view name) {
  for (const OptionSpec& s : table()) {
    if (name == s.name) return &s;
  }
  return nullptr;
}

const OptionSpec* find_job_option_by_flag(std::string_view flag) {
  for (const OptionSpec& s : table()) {
    if (flag == s.flag) return &s;
  }
  return nullptr;
}

std::string job_option_table_json() {
  json list = json::array();
  for (const OptionSpec& s : table()) {
    json o = {{"name", s.name},
              {"flag", s.flag},
              {"type", s.type == OptionType::integer ? "integer"
                                                     : (s.type == OptionType::number ? "number" : "string")},
              {"unit", s.unit},
              {"description", s.doc},
              {"error_code", s.error_code},
              {"only_with_format", s.only_with_format ? json(s.only_with_format) : json(nullptr)}};
    if (s.type == OptionType::number) {
      o["default"] = std::strtod(s.default_value().c_str(), nullptr);
      o["minimum"] = s.number_minimum;
      o["maximum"] = s.number_maximum;
      o["automatic"] = s.automatic ? json(*s.automatic) : json(nullptr);
    } else if (s.type == OptionType::integer) {
      o["default"] = to_int(s.default_value());
      o["minimum"] = s.minimum;
      o["maximum"] = s.maximum;
      o["automatic"] = s.automatic ? json(*s.automatic) : json(nullptr);
      o["power_of_two"] = s.power_of_two;
    } else {
      o["default"] = s.default_value();
      o["choices"] = s.choices;
    }
    list.push_back(std::move(o));
  }
  return json{{"options", list}}.dump(2) + "\n";
}

JobOptions::JobOptions() {
  for (const OptionSpec& s : table()) values_[s.name] = s.default_value();
}

Status JobOptions::set(std::string_view name, std::string_view value) {
  const OptionSpec* spec = find_job_option(name);
  if (!spec) {
    std::string known;
    for (const OptionSpec& s : table()) known += (known.empty() ? "" : ", ") + std::string(s.name);
    return make_error(ErrorKind::invalid_option, "unknown_parameter",
                      "unknown option " + quoted_name(name) + " (known: " + known + ")");
  }
  Result<std::string> parsed = spec->parse(value);
  if (!parsed) return parsed.error();
  values_[spec->name] = std::move(parsed.value());
  given_.insert(spec->name);
  return Status::success();
}

const std::string& JobOptions::value(std::string_view name) const {
  static const std::string kEmpty;
  const auto it = values_.find(name);
  return it == values_.end() ? kEmpty : it->second;
}

int JobOptions::integer(std::string_view name) const { return to_int(value(name)); }

OutputFormat JobOptions::format() const {
  return output_format_from_string(value("format")).value_or(OutputFormat::glb);
}

Status JobOptions::check() const {
  for (const OptionSpec& s : table()) {
    if (s.only_with_format && given(s.name) && value("format") != s.only_with_format) {
      return make_error(ErrorKind::invalid_option, "option_not_applicable",
                        std::string(s.name) + " applies to format " + s.only_with_format +
                            " only (format is " + value("format") + ")");
    }
  }
  Result<PipelineOptions> p = to_pipeline_options();
  if (!p) return p.error();
  return Status::success();
}

Result<PipelineOptions> JobOptions::to_pipeline_options() const {
  PipelineOptions o;
  for (const OptionSpec& s : table()) s.apply(o, value(s.name));
  if (Status st = validate(o); !st) return st.error();
  return o;
}

std::string JobOptions::to_json() const {
  json j = json::object();
  for (const OptionSpec& s : table()) {
    if (s.type == OptionType::integer)
      j[s.name] = integer(s.name);
    else if (s.type == OptionType::number)
      j[s.name] = std::strtod(value(s.name).c_str(), nullptr);
    else
      j[s.name] = value(s.name);
  }
  return j.dump();
}

std::map<std::string, std::string> JobOptions::given_values() const {
  std::map<std::string, std::string> out;
  for (const std::string& name : given_) out[name] = value(name);
  return out;
}

Result<JobOptions> parse_job_options(const std::multimap<std::string, std::string>& params) {
  JobOptions o;
  for (const auto& [key, value] : params) {
    if (o.given(key)) {
      return make_error(ErrorKind::invalid_option, "duplicate_parameter",
                        "query parameter " + quoted_name(key) + " is given twice");
    }
    if (Status s = o.set(key, value); !s) return s.error();
  }
  if (Status s = o.check(); !s) return s.error();
  return o;
}

Result<JobOptions> job_options_from_json(std::string_view json_object) {
  const Error corrupt =
      make_error(ErrorKind::internal, "job_options_corrupt", "stored job options cannot be read");
  const json j = json::parse(json_object, nullptr, false);
  if (!j.is_object()) return corrupt;
  JobOptions o;
  for (const auto& [key, v] : j.items()) {
    std::string text;
    if (v.is_number_integer())
      text = std::to_string(v.get<long long>());
    else if (v.is_number_float())
      text = number_text(v.get<double>());
    else if (v.is_string())
      text = v.get<std::string>();
    else
      return corrupt;
    if (!o.set(key, text)) return corrupt;
  }
  // Stored values are what the job runs with, not what its client gave.
  o.given_.clear();
  return o;
}

}  // namespace pdemesh::wire
