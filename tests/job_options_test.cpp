// The job options' one table (proto/job_options.h): its defaults are core's, its ranges are the
// ones core enforces (every boundary value checked against core's validate()), what it refuses is
// refused with the option's stable code, and stored job options round-trip (also from records of
// older versions).
#include "proto/job_options.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "core/pipeline.h"
#include "proto/wire.h"

namespace pdemesh::wire {
namespace {

// Sets one option straight on PipelineOptions, past the table's own range check, and asks core.
Status core_verdict(const OptionSpec& spec, const std::string& value) {
  PipelineOptions o;
  spec.apply(o, value);
  return validate(o);
}

TEST(JobOptions, DefaultsAreCoresDefaults) {
  const JobOptions defaults;
  Result<PipelineOptions> p = defaults.to_pipeline_options();
  ASSERT_TRUE(p.ok()) << p.error().code;
  const PipelineOptions core;
  EXPECT_EQ(p->levels, core.levels);
  EXPECT_EQ(p->base_faces, core.base_faces);
  EXPECT_EQ(p->fit, core.fit);
  EXPECT_EQ(p->output.format, core.output.format);
  EXPECT_EQ(p->output.glb.compression, core.output.glb.compression);
  EXPECT_EQ(p->output.glb.position_quantization_bits, core.output.glb.position_quantization_bits);
  // Each row reads back what it applies, so the default text is what the job runs with.
  for (const OptionSpec& s : job_option_table()) {
    PipelineOptions o;
    s.apply(o, s.default_value());
    EXPECT_EQ(s.read(o), s.default_value()) << s.name;
    EXPECT_TRUE(s.parse(s.default_value()).ok()) << s.name << ": the default must pass its own range";
  }
}

TEST(JobOptions, IntegerRangesAreExactlyCoresRanges) {
  for (const OptionSpec& s : job_option_table()) {
    if (s.type != OptionType::integer) continue;
    std::vector<int> accepted = {s.minimum, s.maximum};
    if (s.automatic) accepted.push_back(*s.automatic);
    for (int v : accepted) {
      EXPECT_TRUE(s.parse(std::to_string(v)).ok()) << s.name << "=" << v;
      EXPECT_TRUE(core_verdict(s, std::to_string(v)).ok())
          << s.name << "=" << v << " passes the table but core refuses it";
    }
    for (int v : {s.minimum - 1, s.maximum + 1}) {
      if (s.automatic && v == *s.automatic) continue;
      Result<std::string> r = s.parse(std::to_string(v));
      ASSERT_FALSE(r.ok()) << s.name << "=" << v;
      EXPECT_EQ(r.error().code, s.error_code);
      EXPECT_EQ(r.error().kind, ErrorKind::invalid_option);
      Status c = core_verdict(s, std::to_string(v));
      ASSERT_FALSE(c.ok()) << s.name << "=" << v << " is refused by the table but core would run it";
      EXPECT_EQ(c.error().code, s.error_code) << "table and core name the problem alike";
    }
  }
}

TEST(JobOptions, ChoicesAreDistinctPipelineSettings) {
  for (const OptionSpec& s : job_option_table()) {
    if (s.type != OptionType::choice) continue;
    std::set<std::string> read_back;
    for (const std::string& c : s.choices) {
      EXPECT_TRUE(s.parse(c).ok()) << s.name << "=" << c;
      PipelineOptions o;
      s.apply(o, c);
      read_back.insert(s.read(o));
    }
    EXPECT_EQ(read_back.size(), s.choices.size()) << s.name << ": two choices set the same thing";
    Result<std::string> bad = s.parse("nonsense");
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().code, s.error_code);
  }
}

TEST(JobOptions, QueryParsingRefusesWhatCoreWouldRefuse) {
  auto code_of = [](std::multimap<std::string, std::string> params) {
    Result<JobOptions> r = parse_job_options(params);
    return r.ok() ? std::string("ok") : r.error().code;
  };
  EXPECT_EQ(code_of({{"base_faces", "2"}}), "invalid_base_faces");  // was 202, then a failed job
  EXPECT_EQ(code_of({{"base_faces", "0"}}), "ok");
  EXPECT_EQ(code_of({{"base_faces", "4"}}), "ok");
  EXPECT_EQ(code_of({{"levels", "9"}}), "invalid_levels");
  EXPECT_EQ(code_of({{"levels", "+1"}}), "invalid_levels");
  EXPECT_EQ(code_of({{"levels", " 1"}}), "invalid_levels");
  EXPECT_EQ(code_of({{"levels", "1e1"}}), "invalid_levels");
  EXPECT_EQ(code_of({{"level", "2"}}), "unknown_parameter");
  EXPECT_EQ(code_of({{"levels", "1"}, {"levels", "2"}}), "duplicate_parameter");
  EXPECT_EQ(code_of({{"format", "stl"}}), "invalid_format");
  EXPECT_EQ(code_of({{"format", "obj"}}), "ok");
  EXPECT_EQ(code_of({{"format", "obj"}, {"compression", "none"}}), "option_not_applicable");
  EXPECT_EQ(code_of({{"format", "ply"}, {"quantization", "20"}}), "option_not_applicable");
  EXPECT_EQ(code_of({{"format", "glb"}, {"quantization", "20"}}), "ok");
  // Appearance (issue 16): texture sizes are powers of two, 0 means "from the input".
  EXPECT_EQ(code_of({{"texture_size", "0"}}), "ok");
  EXPECT_EQ(code_of({{"texture_size", "64"}}), "ok");
  EXPECT_EQ(code_of({{"texture_size", "4096"}}), "ok");
  EXPECT_EQ(code_of({{"texture_size", "1000"}}), "invalid_texture_size");
  EXPECT_EQ(code_of({{"texture_size", "32"}}), "invalid_texture_size");
  EXPECT_EQ(code_of({{"texture_size", "8192"}}), "invalid_texture_size");
  EXPECT_EQ(code_of({{"textures", "none"}}), "ok");
  EXPECT_EQ(code_of({{"textures", "yes"}}), "invalid_textures");
  EXPECT_EQ(code_of({{"format", "obj"}, {"textures", "none"}}), "option_not_applicable");
  EXPECT_EQ(code_of({{"format", "ply"}, {"texture_size", "512"}}), "option_not_applicable");
  Result<JobOptions> sized = parse_job_options({{"texture_size", "2048"}, {"textures", "none"}});
  ASSERT_TRUE(sized.ok());
  ASSERT_TRUE(sized->to_pipeline_options().ok());
  EXPECT_EQ(sized->to_pipeline_options()->appearance.texture_size, 2048);
  EXPECT_EQ(sized->to_pipeline_options()->appearance.textures, TextureMode::none);
  // Error-driven levels (issue 20): a plain decimal percentage, 0 = off.
  for (const char* ok : {"0", "0.25", "1", "100", "0.001", "2.50"})
    EXPECT_EQ(code_of({{"tolerance", ok}}), "ok") << ok;
  for (const char* bad : {"-1", "1e-1", "101", "0.0001", " 0.2", "0.2.1", ".", "nan", "inf", "+1", "0x1"}) {
    EXPECT_EQ(code_of({{"tolerance", bad}}), "invalid_tolerance") << bad;
  }
  Result<JobOptions> tol = parse_job_options({{"tolerance", "2.50"}});
  ASSERT_TRUE(tol.ok());
  EXPECT_EQ(tol->value("tolerance"), "2.5");  // one spelling per value (idempotency compares them)
  ASSERT_TRUE(tol->to_pipeline_options().ok());
  EXPECT_DOUBLE_EQ(tol->to_pipeline_options()->tolerance_percent, 2.5);
  Result<JobOptions> back = job_options_from_json(tol->to_json());
  ASSERT_TRUE(back.ok()) << back.error().code;
  EXPECT_TRUE(*back == *tol);
  // Sharp features (issue 20): degrees, 0 = off, default kDefaultFeatureAngleDeg.
  EXPECT_EQ(JobOptions().value("feature_angle"), "60");
  for (const char* ok : {"0", "1", "40", "60.5", "180"})
    EXPECT_EQ(code_of({{"feature_angle", ok}}), "ok") << ok;
  for (const char* bad : {"-1", "0.5", "181", "4e1", "", "nan"}) {
    EXPECT_EQ(code_of({{"feature_angle", bad}}), "invalid_feature_angle") << bad;
  }
  Result<JobOptions> off = parse_job_options({{"feature_angle", "0"}});
  ASSERT_TRUE(off.ok());
  ASSERT_TRUE(off->to_pipeline_options().ok());
  EXPECT_EQ(off->to_pipeline_options()->feature_angle_deg, 0.0);
  // Topological noise removal (issue 20): percent of the diagonal, 0 = off (the default).
  EXPECT_EQ(JobOptions().value("remove_handles"), "0");
  for (const char* ok : {"0", "0.01", "1", "1.5", "25"})
    EXPECT_EQ(code_of({{"remove_handles", ok}}), "ok") << ok;
  for (const char* bad : {"-1", "0.001", "26", "1e0", "", "nan", "+1"}) {
    EXPECT_EQ(code_of({{"remove_handles", bad}}), "invalid_remove_handles") << bad;
  }
  Result<JobOptions> handles = parse_job_options({{"remove_handles", "1.50"}});
  ASSERT_TRUE(handles.ok());
  EXPECT_EQ(handles->value("remove_handles"), "1.5");
  ASSERT_TRUE(handles->to_pipeline_options().ok());
  EXPECT_DOUBLE_EQ(handles->to_pipeline_options()->remove_handles_percent, 1.5);
  // The base's error weight (docs/decisions/decimate.md, "quadric_weight"): 0..1, 0 (the paper's
  // priority) by default; its 0 is in the range, not an extra "off" value.
  const OptionSpec* ew = find_job_option("error_weight");
  ASSERT_NE(ew, nullptr);
  EXPECT_STREQ(ew->flag, "--error-weight");
  EXPECT_EQ(ew->default_value(), "0");
  EXPECT_EQ(ew->range_text(), "0..1");
  EXPECT_EQ(JobOptions().value("error_weight"), "0");
  for (const char* ok : {"0", "0.0", "0.5", "0.90", "1", "1.0", "0.001"})
    EXPECT_EQ(code_of({{"error_weight", ok}}), "ok") << ok;
  for (const char* bad : {"-0.1", "1.01", "2", "9e-1", "", " 0.9", "nan", "inf", "+0.5", ".", "0.9.1"}) {
    EXPECT_EQ(code_of({{"error_weight", bad}}), "invalid_error_weight") << bad;
  }
  Result<JobOptions> weighted = parse_job_options({{"error_weight", "0.90"}});
  ASSERT_TRUE(weighted.ok());
  EXPECT_EQ(weighted->value("error_weight"), "0.9");
  ASSERT_TRUE(weighted->to_pipeline_options().ok());
  EXPECT_DOUBLE_EQ(weighted->to_pipeline_options()->decimation.quadric_weight, 0.9);
  EXPECT_EQ(weighted->to_pipeline_options()->decimation.quadric_level_share,
            DecimateOptions{}.quadric_level_share);
  EXPECT_EQ(JobOptions().to_pipeline_options()->decimation.quadric_weight, 0.0);
  Result<JobOptions> stored = job_options_from_json(weighted->to_json());
  ASSERT_TRUE(stored.ok()) << stored.error().code;
  EXPECT_TRUE(*stored == *weighted);
  // Records written before the option existed: run with the paper's weight.
  Result<JobOptions> old_record = job_options_from_json(R"({"levels":4,"tolerance":0.5})");
  ASSERT_TRUE(old_record.ok());
  EXPECT_EQ(old_record->value("error_weight"), "0");
}

// fuzz_job_options: a parameter name that is not UTF-8 (the query arrives percent-decoded, e.g.
// "?%90=1") was echoed into the message, and the problem+json writer threw on it (a 500 instead of
// the 400). The echo is printable ASCII now, cut at 64 bytes.
TEST(JobOptions, UnknownNamesAreEchoedAsPrintableAscii) {
  // The message also lists the known names, so its length is measured against a one-byte name's.
  Result<JobOptions> one = parse_job_options({{"x", "1"}});
  ASSERT_FALSE(one.ok());
  for (const std::string& name :
       {std::string("\x90"), std::string("com\x90\xffsion"), std::string(200, '\xc3')}) {
    Result<JobOptions> r = parse_job_options({{name, "1"}});
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "unknown_parameter");
    for (char c : r.error().message) EXPECT_TRUE(c >= 0x20 && c < 0x7F) << r.error().message;
    EXPECT_LE(r.error().message.size(), one.error().message.size() + 64 + 3) << r.error().message;  // "..."
    EXPECT_NO_THROW(problem_json(problem_from_error(r.error())));
  }
}

TEST(JobOptions, StoredOptionsRoundTripAndOldRecordsTakeDefaults) {
  Result<JobOptions> given = parse_job_options({{"levels", "2"}, {"fit", "pde"}, {"format", "ply"}});
  ASSERT_TRUE(given.ok());
  Result<JobOptions> back = job_options_from_json(given->to_json());
  ASSERT_TRUE(back.ok()) << back.error().code;
  EXPECT_TRUE(*back == *given);
  EXPECT_EQ(back->integer("levels"), 2);
  EXPECT_EQ(back->format(), OutputFormat::ply);
  // A state.json written before `format` existed.
  Result<JobOptions> old =
      job_options_from_json(R"({"levels": 3, "base_faces": 0, "fit": "surface", "compression": "draco"})");
  ASSERT_TRUE(old.ok()) << old.error().code;
  EXPECT_EQ(old->integer("levels"), 3);
  EXPECT_EQ(old->value("format"), "glb");
  EXPECT_EQ(old->integer("quantization"), 16);
  EXPECT_TRUE(old->check().ok());
  // Corrupt records are the store's problem, never the user's.
  for (const char* bad : {"[]", R"({"levels": "x"})", R"({"nonsense": 1})", R"({"levels": 1.5})"}) {
    Result<JobOptions> r = job_options_from_json(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, "job_options_corrupt");
  }
}

TEST(JobOptions, TableJsonListsEveryOptionWithItsDefault) {
  const nlohmann::json j = nlohmann::json::parse(job_option_table_json());
  ASSERT_EQ(j["options"].size(), job_option_table().size());
  for (const nlohmann::json& o : j["options"]) {
    const OptionSpec* s = find_job_option(o["name"].get<std::string>());
    ASSERT_NE(s, nullptr);
    EXPECT_EQ(find_job_option_by_flag(o["flag"].get<std::string>()), s);
    if (s->type == OptionType::integer)
      EXPECT_EQ(std::to_string(o["default"].get<int>()), s->default_value());
    else if (s->type == OptionType::number)
      EXPECT_EQ(o["default"].get<double>(), std::stod(s->default_value()));
    else
      EXPECT_EQ(o["default"].get<std::string>(), s->default_value());
  }
}

}  // namespace
}  // namespace pdemesh::wire
