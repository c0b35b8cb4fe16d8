// Small helpers shared by the CLI subcommands (client/cmd_*.cpp).
#pragma once

#include <string>

#include "core/status.h"

namespace pdemesh::cli {

// Prints "pdemesh: error [code]: message" on stderr.
void print_error(const Error& error);
// Prints "pdemesh: error [usage]: message" and the subcommand's usage line on stderr.
void print_usage_error(const std::string& message, const char* usage);
// CLI exit code for an error: 2 for bad input/options, 1 for internal or processing failures.
int exit_code_for(const Error& error);

}  // namespace pdemesh::cli
