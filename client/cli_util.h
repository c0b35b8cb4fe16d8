// Shared by the CLI subcommands (client/cmd_*.cpp): the one exit-code table and how errors are
// printed. The argument parser is client/args.h.
#pragma once

#include <string>

#include "core/status.h"

namespace pdemesh::cli {

// The exit codes of every subcommand (README, `pdemesh --help`).
enum ExitCode : int {
  kExitOk = 0,
  kExitFailed = 1,   // the job or the run failed, or an internal error
  kExitUsage = 2,    // bad arguments, or an input/option the tool refuses
  kExitNetwork = 3,  // the server could not be reached, or answered with an HTTP error
  kExitTimeout = 4,  // `wait` / `submit --wait` ran out of time (the job keeps running)
};

// Prints "pdemesh: error [code]: message" on stderr.
void print_error(const Error& error);
void print_error(const std::string& code, const std::string& message);
// kExitUsage for bad input/options/limits, kExitFailed for processing, canceled and internal.
int exit_code_for(const Error& error);

}  // namespace pdemesh::cli
