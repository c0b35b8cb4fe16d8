// libFuzzer target: the job options as the API receives them (proto/job_options.h). The input is
// read twice: as a query string (split at '&' and the first '=', as cpp-httplib hands the
// parameters over, already decoded) for parse_job_options, and as a job.json `options` object for
// job_options_from_json. Whatever is accepted must convert to pipeline options core accepts and
// survive the store's round trip unchanged; whatever is refused must become a problem+json body
// (the server's answer), which must not throw.
#include <map>
#include <string>
#include <string_view>

#include "proto/job_options.h"
#include "proto/wire.h"
#include "tests/fuzz/fuzz_support.h"

using namespace pdemesh;

namespace {

std::multimap<std::string, std::string> query_params(std::string_view text) {
  std::multimap<std::string, std::string> params;
  while (!text.empty()) {
    const std::size_t amp = text.find('&');
    const std::string_view pair = text.substr(0, amp);
    const std::size_t eq = pair.find('=');
    params.emplace(std::string(pair.substr(0, eq)),
                   eq == std::string_view::npos ? std::string() : std::string(pair.substr(eq + 1)));
    if (amp == std::string_view::npos) break;
    text.remove_prefix(amp + 1);
  }
  return params;
}

void check_accepted(const wire::JobOptions& options, bool from_query) {
  PDEMESH_FUZZ_CHECK(options.check().ok());
  Result<PipelineOptions> pipeline = options.to_pipeline_options();
  PDEMESH_FUZZ_CHECK(pipeline.ok() && validate(*pipeline).ok());
  Result<wire::JobOptions> stored = wire::job_options_from_json(options.to_json());
  PDEMESH_FUZZ_CHECK(stored.ok() && *stored == options);
  if (!from_query) return;  // stored options keep no record of what was given
  std::multimap<std::string, std::string> again;
  for (const auto& [name, value] : options.given_values()) again.emplace(name, value);
  Result<wire::JobOptions> reparsed = wire::parse_job_options(again);
  PDEMESH_FUZZ_CHECK(reparsed.ok() && *reparsed == options);
}

void check_refused(const Error& e) {
  PDEMESH_FUZZ_CHECK(!e.code.empty());
  const wire::Problem problem = wire::problem_from_error(e, "/v1/jobs");
  PDEMESH_FUZZ_CHECK(problem.status >= 400 && problem.status < 600);
  PDEMESH_FUZZ_CHECK(!wire::problem_json(problem).empty());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  Result<wire::JobOptions> query = wire::parse_job_options(query_params(text));
  if (query) {
    check_accepted(*query, true);
  } else {
    PDEMESH_FUZZ_CHECK(query.error().kind == ErrorKind::invalid_option);
    check_refused(query.error());
  }
  Result<wire::JobOptions> stored = wire::job_options_from_json(text);
  if (stored) {
    check_accepted(*stored, false);
  } else {
    check_refused(stored.error());
  }
  return 0;
}
