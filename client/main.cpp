// pdemesh CLI entry point: dispatches to client/cmd_<name>.cpp by subcommand name and catches
// whatever escapes (STYLE.md habit 3), so no exception ever leaves main.
#include <cstdio>
#include <cstring>
#include <exception>
#include <new>

#include "client/cli_util.h"
#include "client/commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int argc, char** argv);
  const char* summary;
};

// One line per subcommand.
constexpr Command kCommands[] = {
    {"info", pdemesh::cli::cmd_info, "INPUT [--json]: counts, topology and what cleaning did"},
    {"convert", pdemesh::cli::cmd_convert,
     "INPUT OUTPUT(.glb|.obj|.ply) [--compression draco|none]: re-encode a mesh"},
    {"remesh", pdemesh::cli::cmd_remesh,
     "INPUT -o OUTDIR [--levels L] [--base-faces N] [--fit pde|surface|normal] [--format glb|obj|ply]: "
     "semi-regular "
     "levels"},
    {"decode", pdemesh::cli::cmd_decode,
     "STREAM [--level K] -o OUTPUT(.glb|.obj|.ply): one level of a progressive stream (levels.pdms)"},
    {"options", pdemesh::cli::cmd_options,
     "[--json]: the job options of remesh and submit, defaults and ranges"},
    {"submit", pdemesh::cli::cmd_submit,
     "INPUT [--levels L] [--wait] [-o OUTDIR]: send a job to pdemesh-server"},
    {"status", pdemesh::cli::cmd_status, "ID [--json]: a server job's status"},
    {"wait", pdemesh::cli::cmd_wait, "ID [--timeout S]: wait for a server job to end"},
    {"download", pdemesh::cli::cmd_download, "ID -o OUTDIR: a finished job's levels, manifest and report"},
    {"cancel", pdemesh::cli::cmd_cancel, "ID: cancel a queued/running job, delete a finished one"},
    {"geodesic", pdemesh::cli::cmd_geodesic,
     "INPUT --source V [--targets a,b,c] [--method auto|windows|front] [--json]: exact geodesic distances "
     "and paths"},
};

void print_help(std::FILE* out) {
  std::fprintf(out, "usage: pdemesh <command> [arguments]\n\ncommands:\n");
  for (const Command& c : kCommands) std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
  std::fprintf(
      out,
      "\n`pdemesh <command> --help` describes a command. Exit codes: %d ok, %d failed, %d usage or bad input,"
      " %d network/HTTP error, %d timeout.\n",
      pdemesh::cli::kExitOk, pdemesh::cli::kExitFailed, pdemesh::cli::kExitUsage, pdemesh::cli::kExitNetwork,
      pdemesh::cli::kExitTimeout);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) {
      print_help(stderr);
      return pdemesh::cli::kExitUsage;
    }
    if (std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0 ||
        std::strcmp(argv[1], "help") == 0) {
      print_help(stdout);
      return pdemesh::cli::kExitOk;
    }
    for (const Command& c : kCommands) {
      if (std::strcmp(argv[1], c.name) == 0) return c.run(argc - 1, argv + 1);
    }
    std::fprintf(stderr, "pdemesh: error [usage]: unknown command '%s'\n", argv[1]);
    print_help(stderr);
    return pdemesh::cli::kExitUsage;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "pdemesh: error [out_of_memory]: not enough memory\n");
    return pdemesh::cli::kExitFailed;
  } catch (const std::exception&) {
    std::fprintf(stderr, "pdemesh: error [internal]: unexpected internal failure\n");
    return pdemesh::cli::kExitFailed;
  } catch (...) {
    std::fprintf(stderr, "pdemesh: error [internal]: unexpected internal failure\n");
    return pdemesh::cli::kExitFailed;
  }
}
