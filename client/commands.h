// Subcommands of the `pdemesh` CLI. Each lives in its own client/cmd_<name>.cpp and returns the
// process exit code (the table in client/cli_util.h). main.cpp only dispatches and catches what
// escapes.
#pragma once

namespace pdemesh::cli {

// argv[0] is the subcommand name.
int cmd_info(int argc, char** argv);
int cmd_convert(int argc, char** argv);
int cmd_remesh(int argc, char** argv);
// One level of a progressive stream as a mesh file (client/cmd_decode.cpp).
int cmd_decode(int argc, char** argv);
// The job options' table (client/cmd_options.cpp).
int cmd_options(int argc, char** argv);
// Exact geodesic distances and paths from one vertex (client/cmd_geodesic.cpp).
int cmd_geodesic(int argc, char** argv);
// The remeshing service's client (client/cmd_jobs.cpp).
int cmd_submit(int argc, char** argv);
int cmd_status(int argc, char** argv);
int cmd_wait(int argc, char** argv);
int cmd_download(int argc, char** argv);
int cmd_cancel(int argc, char** argv);

}  // namespace pdemesh::cli
