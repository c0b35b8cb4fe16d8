// Jobs run in child processes: the server re-executes itself (/proc/self/exe) in a hidden worker
// mode, so a crash, an out-of-memory or a hang in a third-party decoder or in the pipeline ends that
// child only. Limits: address space and CPU time by setrlimit in the child, wall clock by the
// parent, which kills the child's whole process group. PR_SET_PDEATHSIG ties every child to the
// server thread that started it, so kill -9 of the server leaves no orphan writing results.
//
// The child speaks JSON lines on stdout (its only channel to the parent):
//   {"event":"progress","stage":"decimate","percent":12.5}
//   {"event":"textures","textures":[{"file":..,"media_type":..,"role":..,"bytes":..}]}  (before any level)
//   {"event":"level","level":0,"vertices":..,"faces":..,"bytes":..}
//   {"event":"valid","format":"glb","vertices":..,"faces":..}      (validation mode)
//   {"event":"done","pipeline_seconds":1.23}
//   {"event":"error","error":{"kind":..,"code":..,"message":..}}
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace pdemesh::server {

struct ChildLimits {
  std::uint64_t memory_bytes = 4ull << 30;  // RLIMIT_AS of the child; 0 = unlimited
  std::uint64_t cpu_seconds = 0;            // RLIMIT_CPU of the child; 0 = unlimited
  double wall_seconds = 600;                // parent kills the process group after this
  int nice = 0;                             // added to the child's niceness (lower CPU priority)
};

struct ChildOutcome {
  enum class End { exited, signaled, timed_out, stopped, spawn_failed };
  End end = End::spawn_failed;
  int exit_code = -1;  // when exited
  int signal = 0;      // when signaled
  double seconds = 0;  // spawn to reap
};

// Runs this executable with `args` (argv[1..]) in its own process group. `on_line` gets every
// stdout line (lines over 1 MiB are dropped); `should_stop` is polled about every 50 ms and a true
// answer stops the child (SIGTERM, then SIGKILL after a grace period). Never throws.
ChildOutcome run_child(const std::vector<std::string>& args, const ChildLimits& limits,
                       const std::function<void(const std::string& line)>& on_line,
                       const std::function<bool()>& should_stop);

// Worker modes (called from main before anything else starts).
// --run-job JOBDIR [--out OUTDIR]: reads JOBDIR/input and JOBDIR/job.json, writes the textures (if
// the job bakes any) and then the levels to OUTDIR/partial/ as they finish, and the whole result to
// OUTDIR/result.tmp/ (the parent renames it into place). OUTDIR defaults to JOBDIR.
int run_job_main(const std::string& job_dir, bool test_hooks, const std::string& out_dir = {});
// --validate FILE: reads the upload exactly as a job will and reports its counts or the error.
int validate_main(const std::string& input_path, bool test_hooks, const std::string& test_hook);

}  // namespace pdemesh::server
