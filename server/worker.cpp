#include "server/worker.h"

#include <fcntl.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <new>
#include <nlohmann/json.hpp>
#include <span>
#include <thread>

#include "core/image_io.h"
#include "core/level_encoder.h"
#include "core/mesh_io.h"
#include "core/output_dir.h"
#include "core/pipeline.h"
#include "proto/wire.h"
#include "server/util.h"

namespace pdemesh::server {
namespace {

using nlohmann::json;

// Time a stopped child gets to exit on its own after SIGTERM before SIGKILL: enough for
// run_pipeline to notice the cancel flag between patches, short enough for a prompt DELETE.
constexpr double kStopGraceSeconds = 2.0;
constexpr std::size_t kMaxLineBytes = 1 << 20;
// AddressSanitizer reserves terabytes of address space for its shadow memory, so an RLIMIT_AS
// child could not even start; sanitizer builds rely on the wall clock and CPU limits only.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif

void kill_group(pid_t pid, int sig) {
  if (::kill(-pid, sig) != 0) ::kill(pid, sig);
}

// ---- child side ------------------------------------------------------------------------------

std::atomic<bool> g_cancel{false};

extern "C" void on_sigterm(int) { g_cancel.store(true); }

void emit(const json& j) {
  const std::string line = j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
  std::fwrite(line.data(), 1, line.size(), stdout);
  std::fflush(stdout);
}

int emit_error(const Error& e) {
  emit({{"event", "error"}, {"error", json::parse(wire::error_to_json(e))}});
  return 1;
}

void pause_ms(int ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end && !g_cancel.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

// Hooks exist only for the tests (--enable-test-hooks): they make a worker crash, hang, spin, run
// out of memory or run slowly on purpose, which is the only way to test that the server survives
// it. A hook string is a comma-separated list; the pacing ones (slow_levels=, slow_result=) are
// read where the levels and the result are written.
void apply_hook(const std::string& hook) {
  std::size_t at = 0;
  while (at <= hook.size()) {
    const std::size_t comma = std::min(hook.find(',', at), hook.size());
    const std::string h = hook.substr(at, comma - at);
    at = comma + 1;
    if (h == "crash") std::abort();
    if (h == "segv") {
      volatile int* nowhere = nullptr;
      *nowhere = 1;
    }
    if (h == "hang") {
      while (true) std::this_thread::sleep_for(std::chrono::seconds(1));
    }
    if (h == "spin") {
      // Busy on the CPU and deaf to SIGTERM, like a runaway loop in a decoder.
      volatile std::uint64_t x = 0;
      while (true) x = x + 1;
    }
    if (h == "oom") {
      // Touches memory until the address-space limit refuses more (bad_alloc below).
      std::vector<std::unique_ptr<char[]>> hoard;
      while (true) {
        hoard.emplace_back(new char[64 << 20]);
        std::memset(hoard.back().get(), 1, 64 << 20);
      }
    }
    if (h.rfind("sleep=", 0) == 0) pause_ms(std::atoi(h.c_str() + 6));
  }
}

// The milliseconds of a pacing hook ("slow_levels=200" in the list), 0 when absent.
int hook_ms(const std::string& hook, const std::string& name) {
  const std::string key = name + "=";
  for (std::size_t at = hook.find(key); at != std::string::npos; at = hook.find(key, at + 1)) {
    if (at == 0 || hook[at - 1] == ',') return std::atoi(hook.c_str() + at + key.size());
  }
  return 0;
}

// The server's own code for a full data folder (507 for uploads, the reason of a failed job).
Error storage_error(const Error& e) {
  if (e.code != "disk_full") return e;
  return make_error(ErrorKind::internal, "insufficient_storage",
                    "the data folder ran out of space while the job wrote its results (" + e.message +
                        "); the job can be submitted again once space is freed");
}

// "fake_texture": the job announces, stores and keeps one small texture, as a baking run would,
// so the server's handling of textures is tested whatever the pipeline bakes.
SharedFile fake_texture_file() {
  Image im;
  im.width = im.height = 4;
  im.channels = 3;
  im.pixels.assign(4 * 4 * 3, 200);
  SharedFile f;
  f.role = "base_color";
  f.media_type = "image/png";
  f.file = texture_file_name(f.role, f.media_type);
  if (auto png = encode_png(im)) f.bytes = std::move(*png);
  return f;
}
void fake_texture(PipelineContext& ctx) {
  if (ctx.on_textures_ready) ctx.on_textures_ready({fake_texture_file()});
}

// The stored upload, mapped rather than read: the readers take a span, and copying a large upload
// into a growing string cost most of a validation (memmove and the page faults of each regrowth,
// measured 0.05 of 0.08 s for 5 MB). Nothing writes the file while a child reads it.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    struct stat st {};
    if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) {
      size_ = static_cast<std::size_t>(st.st_size);
      if (size_ == 0) {
        ok_ = true;
      } else {
        void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
        if (p != MAP_FAILED) {
          data_ = p;
          ok_ = true;
        }
      }
    }
    ::close(fd);
  }
  ~MappedFile() {
    if (data_) ::munmap(data_, size_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  bool ok() const { return ok_; }
  std::span<const std::uint8_t> bytes() const {
    return {static_cast<const std::uint8_t*>(data_), data_ ? size_ : 0};
  }

 private:
  void* data_ = nullptr;
  std::size_t size_ = 0;
  bool ok_ = false;
};

Result<ReadResult> read_upload(const std::string& path) {
  const MappedFile file(path);
  if (!file.ok())
    return make_error(ErrorKind::internal, "input_unreadable", "the stored upload cannot be read");
  ReadOptions ro;  // resource_dir empty: every external URI is refused
  auto r = read_mesh(file.bytes(), ro);
  if (r.ok() && r->mesh.faces.empty()) {
    return make_error(ErrorKind::invalid_input, "model_has_no_triangles", "the model holds no triangles");
  }
  return r;
}

void install_child_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_sigterm;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGTERM, &sa, nullptr);
  ::signal(SIGPIPE, SIG_IGN);
}

}  // namespace

int validate_main(const std::string& input_path, bool test_hooks, const std::string& test_hook) {
  install_child_signals();
  try {
    if (test_hooks && test_hook.rfind("validate_", 0) == 0) apply_hook(test_hook.substr(9));
    auto r = read_upload(input_path);
    if (!r.ok()) return emit_error(r.error());
    emit({{"event", "valid"},
          {"format", to_string(r->format)},
          {"vertices", r->mesh.positions.size()},
          {"faces", r->mesh.faces.size()}});
    return 0;
  } catch (const std::bad_alloc&) {
    return emit_error(
        make_error(ErrorKind::too_large, "out_of_memory", "reading the model exceeded the memory limit"));
  } catch (...) {
    return emit_error(make_error(ErrorKind::internal, "validation_internal_error",
                                 "an internal error occurred while reading the model"));
  }
}

int run_job_main(const std::string& job_dir, bool test_hooks, const std::string& out_dir) {
  install_child_signals();
  namespace fs = std::filesystem;
  try {
    const auto spec_text = read_file((fs::path(job_dir) / "job.json").string(), 1 << 20);
    if (!spec_text) {
      return emit_error(
          make_error(ErrorKind::internal, "job_spec_unreadable", "the job description cannot be read"));
    }
    const json spec = json::parse(*spec_text, nullptr, false);
    if (!spec.is_object() || !spec.contains("options")) {
      return emit_error(
          make_error(ErrorKind::internal, "job_spec_unreadable", "the job description is corrupt"));
    }
    const std::string hook = test_hooks ? spec.value("test_hook", "") : std::string();
    const bool fake = hook == "fake_texture" || hook.rfind("fake_texture,", 0) == 0;
    if (!fake && !hook.empty() && hook.rfind("validate_", 0) != 0) apply_hook(hook);
    if (g_cancel.load())
      return emit_error(make_error(ErrorKind::canceled, "job_canceled", "the job was canceled"));

    // The options as the API accepted them (proto/job_options.h); a job.json that no longer
    // parses or passes is a store problem, not the user's.
    Result<wire::JobOptions> job_options = wire::job_options_from_json(spec["options"].dump());
    if (!job_options) return emit_error(job_options.error());
    Result<PipelineOptions> pipeline_options = job_options->to_pipeline_options();
    if (!pipeline_options) return emit_error(pipeline_options.error());
    PipelineOptions po = std::move(pipeline_options.value());
    po.threads = spec.value("threads", 1);

    auto input = read_upload((fs::path(job_dir) / "input").string());
    if (!input.ok()) return emit_error(input.error());

    // A cluster's attempts each write into their own folder (out_dir), so a late duplicate of a
    // reclaimed job never writes where the published result is.
    const fs::path out = out_dir.empty() ? fs::path(job_dir) : fs::path(out_dir);
    const fs::path partial = out / "partial";
    std::error_code ec;
    fs::create_directories(partial, ec);
    // A level that cannot be stored stops the run (its error is the job's): the server must not
    // announce a level it cannot serve, nor go on to a result it cannot write.
    std::optional<Error> store_failed;

    std::string last_stage;
    double last_percent = -100;
    PipelineContext ctx;
    ctx.cancel = &g_cancel;
    // The textures go into partial/ and are announced before any level: a level handed out while
    // the job runs names them by relative URI, so they must already be servable.
    bool textures_failed = false;
    ctx.on_textures_ready = [&](const std::vector<SharedFile>& textures) {
      json list = json::array();
      for (const SharedFile& t : textures) {
        const std::string_view bytes(reinterpret_cast<const char*>(t.bytes.data()), t.bytes.size());
        const char* type = texture_media_type(t.file);
        Status st = type && t.media_type == type ? write_file_atomic((partial / t.file).string(), bytes)
                                                 : Status(make_error(ErrorKind::internal, "bad_texture", ""));
        if (!st) {
          if (st.error().code == "disk_full") store_failed = storage_error(st.error());
          textures_failed = true;
          g_cancel.store(true);  // stops the run: its levels would name a file that is not there
          return;
        }
        list.push_back(
            {{"file", t.file}, {"media_type", t.media_type}, {"role", t.role}, {"bytes", t.bytes.size()}});
      }
      emit({{"event", "textures"}, {"textures", list}});
    };
    ctx.on_progress = [&](const std::string& stage, double percent) {
      // One line per stage change or whole percent: enough for a progress bar, cheap for the pipe.
      if (stage == last_stage && percent - last_percent < 1.0) return;
      last_stage = stage;
      last_percent = percent;
      emit({{"event", "progress"}, {"stage", stage}, {"percent", percent}});
    };
    ctx.on_level_ready = [&](const LevelArtifact& level) {
      const std::string_view bytes(reinterpret_cast<const char*>(level.bytes.data()), level.bytes.size());
      if (store_failed) return;
      if (Status st = write_file_atomic((partial / level.file).string(), bytes); !st) {
        store_failed = storage_error(st.error());
        g_cancel.store(true);
        return;
      }
      emit({{"event", "level"},
            {"level", level.level},
            {"vertices", level.vertices},
            {"faces", level.faces},
            {"bytes", level.bytes.size()}});
      if (const int ms = hook_ms(hook, "slow_levels")) pause_ms(ms);
    };
    // "fake_texture" or "fake_texture,sleep=MS" (the texture is then servable while the job runs).
    if (fake) {
      fake_texture(ctx);
      if (hook.size() > 13) apply_hook(hook.substr(13));
    }
    const double t0 = monotonic_seconds();
    auto result = run_pipeline(PipelineInput{&input->mesh, &input->appearance}, po, ctx);
    const double pipeline_seconds = monotonic_seconds() - t0;
    if (store_failed) return emit_error(*store_failed);
    if (textures_failed) {
      return emit_error(
          make_error(ErrorKind::internal, "job_store_failed", "the job's textures could not be stored"));
    }
    if (!result.ok()) return emit_error(result.error());
    if (fake) result->textures.push_back(fake_texture_file());

    const fs::path tmp = out / "result.tmp";
    fs::remove_all(tmp, ec);
    // "slow_result=MS": the result folder is written a level at a time, each step with a manifest
    // of the levels so far, so that a kill -9 lands while the result is half there (and a half
    // result that looks complete would be caught).
    if (const int ms = hook_ms(hook, "slow_result")) {
      for (std::size_t k = 1; k < result->levels.size(); ++k) {
        Status part =
            write_output_dir(tmp.string(), std::span(result->levels).first(k), result->textures, "{}");
        if (!part.ok()) return emit_error(storage_error(part.error()));
        pause_ms(ms);
      }
    }
    Status st = write_output_dir(tmp.string(), *result);
    if (!st.ok()) return emit_error(storage_error(st.error()));
    sync_directory(tmp.string());
    emit({{"event", "done"}, {"pipeline_seconds", pipeline_seconds}});
    return 0;
  } catch (const std::bad_alloc&) {
    return emit_error(make_error(ErrorKind::too_large, "out_of_memory", "the job exceeded its memory limit"));
  } catch (...) {
    return emit_error(make_error(ErrorKind::internal, "worker_internal_error",
                                 "an internal error occurred in the job worker"));
  }
}

// ---- parent side -----------------------------------------------------------------------------

namespace {

// What the child needs between clone and exec, all prepared by the parent: the child runs in the
// parent's memory, so it makes system calls only (no allocation, no locks).
struct ChildSetup {
  pid_t parent = 0;
  const struct rlimit* as_limit = nullptr;
  const struct rlimit* cpu_limit = nullptr;
  const struct rlimit* no_core = nullptr;
  const sigset_t* no_signals = nullptr;
  int nice = 0;  // the child's niceness, set when above the parent's
  bool renice = false;
  int out_fd = -1;
  char** argv = nullptr;
};

int child_main(void* arg) {
  const auto* c = static_cast<const ChildSetup*>(arg);
  ::setpgid(0, 0);
  ::sigprocmask(SIG_SETMASK, c->no_signals, nullptr);
  ::signal(SIGPIPE, SIG_DFL);
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != c->parent) ::_exit(127);
  ::setrlimit(RLIMIT_CORE, c->no_core);
  if (c->as_limit) ::setrlimit(RLIMIT_AS, c->as_limit);
  if (c->cpu_limit) ::setrlimit(RLIMIT_CPU, c->cpu_limit);
  if (c->renice) ::setpriority(PRIO_PROCESS, 0, c->nice);
  const int devnull = ::open("/dev/null", O_RDONLY);
  if (devnull >= 0) ::dup2(devnull, 0);
  ::dup2(c->out_fd, 1);
  ::close_range(3, ~0U, 0);
  ::execv("/proc/self/exe", c->argv);
  ::_exit(127);
}

}  // namespace

ChildOutcome run_child(const std::vector<std::string>& args, const ChildLimits& limits,
                       const std::function<void(const std::string& line)>& on_line,
                       const std::function<bool()>& should_stop) {
  ChildOutcome out;
  const double t0 = monotonic_seconds();
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return out;
  ::fcntl(fds[0], F_SETFL, ::fcntl(fds[0], F_GETFL) | O_NONBLOCK);

  // Everything the child needs is prepared before fork: after fork only async-signal-safe calls.
  std::vector<std::string> argv_store;
  argv_store.push_back("pdemesh-server");
  argv_store.insert(argv_store.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_store) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t parent = ::getpid();
  struct rlimit as_limit {
    static_cast<rlim_t>(limits.memory_bytes), static_cast<rlim_t>(limits.memory_bytes)
  };
  struct rlimit cpu_limit {
    static_cast<rlim_t>(limits.cpu_seconds), static_cast<rlim_t>(limits.cpu_seconds + 5)
  };
  struct rlimit no_core {
    0, 0
  };
  sigset_t no_signals;
  sigemptyset(&no_signals);

  ChildSetup setup;
  setup.parent = parent;
  setup.as_limit = limits.memory_bytes > 0 && !kAddressSanitizer ? &as_limit : nullptr;
  setup.cpu_limit = limits.cpu_seconds > 0 ? &cpu_limit : nullptr;
  setup.no_core = &no_core;
  setup.no_signals = &no_signals;
  if (limits.nice > 0) {
    setup.nice = std::min(19, ::getpriority(PRIO_PROCESS, 0) + limits.nice);
    setup.renice = true;
  }
  setup.out_fd = fds[1];
  setup.argv = argv.data();
  // The child shares the server's memory until it execs (CLONE_VM | CLONE_VFORK, as posix_spawn
  // does), on a stack of its own: a fork would mark every page of a server holding a thousand
  // connection threads copy-on-write, and each thread's next touch of its stack would fault and
  // flush the TLB of every CPU (measured: upload validation p50 42 ms -> 300 ms under 1,500
  // connections).
  std::vector<char> child_stack(64 << 10);
  const pid_t pid =
      ::clone(child_main, child_stack.data() + child_stack.size(), CLONE_VM | CLONE_VFORK | SIGCHLD, &setup);
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return out;
  }
  ::setpgid(pid, pid);  // also from the parent: no window in which kill(-pid) misses the child
  ::close(fds[1]);

  std::string buffer;
  bool dropping = false;
  bool eof = false;
  bool stop_sent = false;
  double stop_deadline = 0;
  bool timed_out = false;
  bool killed = false;
  int status = 0;
  bool reaped = false;
  char chunk[1 << 16];
  while (!reaped) {
    const double now = monotonic_seconds();
    if (!killed && !timed_out && limits.wall_seconds > 0 && now - t0 > limits.wall_seconds) {
      timed_out = true;
      kill_group(pid, SIGKILL);
      killed = true;
    }
    if (!killed && !stop_sent && should_stop && should_stop()) {
      stop_sent = true;
      stop_deadline = now + kStopGraceSeconds;
      kill_group(pid, SIGTERM);
    }
    if (stop_sent && !killed && now > stop_deadline) {
      kill_group(pid, SIGKILL);
      killed = true;
    }
    if (!eof) {
      struct pollfd p {
        fds[0], POLLIN, 0
      };
      const int r = ::poll(&p, 1, 50);
      if (r > 0) {
        const ssize_t n = ::read(fds[0], chunk, sizeof chunk);
        if (n > 0) {
          for (ssize_t i = 0; i < n; ++i) {
            const char c = chunk[i];
            if (c == '\n') {
              if (!dropping && on_line) on_line(buffer);
              buffer.clear();
              dropping = false;
            } else if (!dropping) {
              buffer += c;
              if (buffer.size() > kMaxLineBytes) {
                buffer.clear();
                dropping = true;
              }
            }
          }
        } else if (n == 0 || (errno != EINTR && errno != EAGAIN)) {
          eof = true;
        }
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid) reaped = true;
  }
  // Drain what the child wrote just before exiting.
  while (true) {
    const ssize_t n = ::read(fds[0], chunk, sizeof chunk);
    if (n <= 0) break;
    for (ssize_t i = 0; i < n; ++i) {
      if (chunk[i] == '\n') {
        if (!dropping && on_line) on_line(buffer);
        buffer.clear();
        dropping = false;
      } else if (!dropping && buffer.size() < kMaxLineBytes) {
        buffer += chunk[i];
      }
    }
  }
  ::close(fds[0]);
  kill_group(pid, SIGKILL);  // grandchildren, if any, go with it
  out.seconds = monotonic_seconds() - t0;
  if (timed_out) {
    out.end = ChildOutcome::End::timed_out;
  } else if (stop_sent) {
    out.end = ChildOutcome::End::stopped;
    if (WIFEXITED(status)) out.exit_code = WEXITSTATUS(status);
  } else if (WIFEXITED(status)) {
    out.end = ChildOutcome::End::exited;
    out.exit_code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    out.end = ChildOutcome::End::signaled;
    out.signal = WTERMSIG(status);
  }
  return out;
}

}  // namespace pdemesh::server
