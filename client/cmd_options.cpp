// `pdemesh options [--json]`: the job options that `remesh`, `submit` and POST /v1/jobs accept,
// with their defaults and ranges, from the one table (proto/job_options.h). --json prints the same
// document as GET /v1/options.
#include <cstdio>
#include <string>

#include "client/args.h"
#include "client/cli_util.h"
#include "client/commands.h"
#include "proto/job_options.h"

namespace pdemesh::cli {

int cmd_options(int argc, char** argv) {
  bool json = false;
  ArgParser args("pdemesh options [--json]");
  args.flag("--json", &json, "the table as JSON (the document GET /v1/options serves)");
  args.positionals(nullptr, 0, 0, "");
  if (args.parse(argc, argv) != ArgParser::Outcome::run) return args.exit_code();
  if (json) {
    std::fputs(wire::job_option_table_json().c_str(), stdout);
    return kExitOk;
  }
  std::printf("%-14s %-16s %-10s %-26s %s\n", "option", "flag", "default", "accepted", "description");
  for (const wire::OptionSpec& s : wire::job_option_table()) {
    std::printf("%-14s %-16s %-10s %-26s %s%s%s\n", s.name, s.flag, s.default_value().c_str(),
                s.range_text().c_str(), s.doc, s.only_with_format ? " Only with format " : "",
                s.only_with_format ? s.only_with_format : "");
  }
  return kExitOk;
}

}  // namespace pdemesh::cli
