// The CLI's one argument parser. A subcommand declares its flags, values and positional
// arguments, then parse() fills them and prints --help (generated from the declarations) or a
// usage error ("pdemesh: error [usage]: ..." + the usage line). Job options come from the table
// in proto/job_options.h, so `remesh` and `submit` accept exactly what the API accepts, and a bad
// value gets the same stable code as from the API (e.g. [invalid_levels]).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "proto/job_options.h"

namespace pdemesh::cli {

class ArgParser {
 public:
  // `synopsis`: the usage line after "usage: ", e.g. "pdemesh info INPUT [--json]".
  explicit ArgParser(std::string synopsis);

  void flag(const std::string& name, bool* out, const std::string& help);
  // A flag with a value ("--server URL"); `alias` is a short form ("-o").
  void value(const std::string& name, const std::string& metavar, std::string* out, const std::string& help,
             const std::string& alias = {});
  // An integer value, range-checked; its error names the flag and the range.
  void integer(const std::string& name, const std::string& metavar, int* out, int minimum, int maximum,
               const std::string& help);
  // A positive number of seconds (or any positive real).
  void positive_number(const std::string& name, const std::string& metavar, double* out,
                       const std::string& help);
  // Every job option of proto/job_options.h as a flag (--levels L, ...), validated into *out.
  void job_options(wire::JobOptions* out);
  // Positional arguments: `names` as shown in errors ("INPUT"), at least `min`, at most `max`.
  void positionals(std::vector<std::string>* out, std::size_t min, std::size_t max, const std::string& names);
  // Free text appended to --help (examples, notes).
  void epilog(const std::string& text) { epilog_ = text; }

  enum class Outcome { run, help, usage_error };
  Outcome parse(int argc, char** argv);
  // After parse(): kExitOk for help, kExitUsage for an error; meaningless for run.
  int exit_code() const;

  void print_help() const;
  void print_usage_error(const std::string& message, const std::string& code = "usage") const;

 private:
  struct Option {
    std::string name, alias, metavar, help;
    bool takes_value = false;
    // On a bad value: false, with the message and the error code ("usage" unless set).
    std::function<bool(const std::string& value, std::string& error, std::string& code)> set;
  };
  const Option* find(const std::string& arg) const;

  std::string synopsis_;
  std::string epilog_;
  std::vector<Option> options_;
  std::vector<std::string>* positionals_ = nullptr;
  std::size_t min_positionals_ = 0, max_positionals_ = 0;
  std::string positional_names_;
  Outcome outcome_ = Outcome::run;
};

}  // namespace pdemesh::cli
