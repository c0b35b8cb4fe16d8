// Job options: the one table every spelling of an option is derived from (issue 19). The CLI's
// flags (`pdemesh remesh`, `pdemesh submit`), the query parameters of POST /v1/jobs, the `options`
// object of job.json and of the job document, the worker's PipelineOptions, GET /v1/options and
// the OpenAPI parameters (checked against it by tests/js/options.test.mjs) all come from here.
// Defaults are read off core's PipelineOptions{} and ranges are core's constants, so nothing
// passes here that run_pipeline would refuse.
//
// Adding an option: one row in kTable (proto/job_options.cpp) with how it sets PipelineOptions
// and reads its default back, plus its test; its parameter in proto/openapi.yaml.
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "core/pipeline.h"
#include "core/status.h"

namespace pdemesh::wire {

enum class OptionType { integer, choice, number };

struct OptionSpec {
  const char* name;  // query parameter and JSON key, snake_case
  const char* flag;  // CLI flag, e.g. "--base-faces"
  OptionType type;
  // integer: the accepted range, inclusive; `automatic` is one more accepted value outside it that
  // means "chosen from the input" (base_faces = 0).
  int minimum = 0;
  int maximum = 0;
  std::optional<int> automatic;
  std::vector<std::string> choices;  // choice: the accepted values
  bool power_of_two = false;         // integer: only powers of two in minimum..maximum (texture_size)
  const char* unit;                  // "" when none
  const char* doc;                   // one sentence for --help, GET /v1/options and OpenAPI
  const char* error_code;            // invalid_option code of a bad value, e.g. "invalid_levels"
  // Only meaningful with this output format (e.g. Draco settings with "glb"); nullptr = always.
  // Given explicitly with another format, it is refused (option_not_applicable).
  const char* only_with_format;
  void (*apply)(PipelineOptions& options, const std::string& value);
  std::string (*read)(const PipelineOptions& options);  // the value PipelineOptions holds, as text
  // number: the accepted range, inclusive (decimal text such as "0.25", no sign or exponent);
  // `automatic` (0) is the one more value, meaning off (tolerance); none when the range holds the
  // off value itself (error_weight, 0..1).
  double number_minimum = 0;
  double number_maximum = 0;

  std::string default_value() const;  // read(PipelineOptions{})
  // The value text if it is acceptable, else the option's error (invalid_option, error_code).
  Result<std::string> parse(std::string_view text) const;
  std::string range_text() const;  // "0..8", "0 (automatic) or 4..100000", "pde|surface"
};

const std::vector<OptionSpec>& job_option_table();
const OptionSpec* find_job_option(std::string_view name);
const OptionSpec* find_job_option_by_flag(std::string_view flag);

// The table as JSON: {"options": [{name, flag, type, default, minimum, maximum, automatic,
// choices, unit, description, error_code, only_with_format}]} (GET /v1/options, `pdemesh options`).
std::string job_option_table_json();

// One job's options: every option of the table with a value (given or default), and which ones
// were given. Values are kept as validated text (integers in decimal).
class JobOptions {
 public:
  JobOptions();  // every option at its default

  // Parses, range-checks and stores one value. Errors: unknown_parameter, or the option's code.
  Status set(std::string_view name, std::string_view value);
  const std::string& value(std::string_view name) const;
  int integer(std::string_view name) const;
  bool given(std::string_view name) const { return given_.count(std::string(name)) > 0; }
  const std::set<std::string>& given_names() const { return given_; }

  // Rules between options and core's own validation: option_not_applicable (a GLB-only option
  // given with format obj/ply) or core's invalid_option codes. What passes here, core runs.
  Status check() const;
  // The pipeline's options for these (check() first; threads and metrics are the caller's).
  Result<PipelineOptions> to_pipeline_options() const;
  OutputFormat format() const;

  // {"levels": 4, "fit": "surface", ...}: every option, integers as numbers.
  std::string to_json() const;
  // The given options and their values only (the query string a client sends, the key that
  // idempotency compares).
  std::map<std::string, std::string> given_values() const;

  bool operator==(const JobOptions& other) const { return values_ == other.values_; }

 private:
  friend Result<JobOptions> job_options_from_json(std::string_view json_object);

  std::map<std::string, std::string, std::less<>> values_;
  std::set<std::string> given_;
};

// From the query parameters of POST /v1/jobs: unknown names and repeated names are errors
// (unknown_parameter, duplicate_parameter), so a typo ("level=2") is not silently ignored.
Result<JobOptions> parse_job_options(const std::multimap<std::string, std::string>& params);
// From an `options` JSON object (job.json, state.json): keys missing in records written by
// older versions take their defaults; a key that is not an option, or a bad value, is an error
// (job_options_corrupt, internal).
Result<JobOptions> job_options_from_json(std::string_view json_object);

}  // namespace pdemesh::wire
