// pdemesh-server: the remeshing service. Also the hidden worker modes (--run-job, --validate) that
// the server starts as child processes of itself (see server/worker.h).
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <httplib.h>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "server/http_api.h"
#include "server/http_guard.h"
#include "server/jobs.h"
#include "server/redis_jobs.h"
#include "server/thread_pool.h"
#include "server/util.h"
#include "server/worker.h"

namespace {

using namespace pdemesh::server;

constexpr const char* kUsage = R"(usage: pdemesh-server [options]

  --listen HOST:PORT       address to bind (default 127.0.0.1:8080; port 0 = ephemeral)
  --data DIR               job store folder (default ./pdemesh-data)
  --workers N              concurrent jobs (default 2)
  --queue-size N           queued jobs accepted beyond the running ones (default 32)
  --max-upload-bytes N     request body limit, suffix K/M/G allowed (default 256M)
  --job-timeout SECONDS    wall clock per job run (default 900)
  --job-memory BYTES       address-space limit per job process, K/M/G (default 8G; 0 = none)
  --job-threads N          pipeline threads per job (default 1)
  --job-nice N             run job processes N steps nicer than the server (default 0)
  --validate-timeout S     wall clock of the upload check (default 30)
  --max-validations N      upload checks (child processes) running at once (default 4)
  --max-active-uploads N   uploads over 256 KiB read and validated at once (default: the number
                           of CPUs); one more is refused at once with 503 server_busy
  --result-ttl SECONDS     finished jobs are deleted after this (default 86400)
  --max-attempts N         runs interrupted by a server stop before a job fails (default 2)
  --max-connections N      connections served at once, one small thread each (default 4096);
                           more wait for a free thread
  --min-upload-rate BYTES  a request still arriving after 10 s must average this many bytes
                           per second, K/M allowed (default 16K; 0 = no minimum): slow uploads
                           are cut off with 408 upload_too_slow
  --token-file PATH        bearer tokens, one per line; jobs are visible only to their token
  --cors-origin ORIGIN     allow this browser origin (repeatable or comma separated; * = any)
  --web-root DIR           the repo's web/ folder: serves DIR/viewer at /viewer/ and
                           DIR/node_modules/three at /viewer/vendor/three/ (default: the
                           web/ folder beside the executable's folder, or ./web)
  --enable-test-hooks      honour X-Pdemesh-Test-Hook (tests only; never in production)

Cluster mode (job state, queue and events in Redis; --data is the blob folder every node mounts):
  --redis redis://HOST:PORT[/DB]  the Redis 7 that holds the cluster's state (no default: without
                           it the server is the single process above)
  --role all|api|worker    api: serves HTTP, runs no jobs; worker: runs --workers jobs, opens no
                           port; all: both (default all)
  --lease-seconds S        a running job whose worker renewed nothing for S seconds is given to
                           another worker (default 15)

Exposure: the server binds to loopback by default; put it behind a reverse proxy that terminates
TLS and limits header sizes before exposing it to a network.
)";

bool parse_size(const std::string& text, std::uint64_t& out) {
  if (text.empty()) return false;
  std::uint64_t mult = 1;
  std::string digits = text;
  const char last = static_cast<char>(std::toupper(static_cast<unsigned char>(text.back())));
  if (last == 'K' || last == 'M' || last == 'G') {
    mult = last == 'K' ? 1ull << 10 : last == 'M' ? 1ull << 20 : 1ull << 30;
    digits.pop_back();
  }
  if (digits.empty() || digits.size() > 15 || digits.find_first_not_of("0123456789") != std::string::npos)
    return false;
  out = std::stoull(digits) * mult;
  return true;
}

bool parse_number(const std::string& text, double& out) {
  char* end = nullptr;
  out = std::strtod(text.c_str(), &end);
  return !text.empty() && end && *end == '\0' && out >= 0;
}

int usage_error(const std::string& message) {
  std::fprintf(stderr, "pdemesh-server: %s\n(see pdemesh-server --help)\n", message.c_str());
  return 2;
}

}  // namespace

// The viewer is on by default: the project's web/ folder (with viewer/ and node_modules/three)
// next to the executable's folder (build/pdemesh-server -> web/) or beside it, or ./web. Found by
// looking, not compiled in, so a moved build or an installed copy keeps working.
static std::string default_web_root() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  std::vector<std::filesystem::path> candidates;
  if (!ec) {
    candidates.push_back(exe.parent_path().parent_path() / "web");
    candidates.push_back(exe.parent_path() / "web");
  }
  candidates.push_back(std::filesystem::current_path(ec) / "web");
  for (const auto& c : candidates) {
    if (std::filesystem::is_regular_file(c / "viewer" / "index.html", ec)) return c.string();
  }
  return {};
}

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  bool test_hooks = false;
  for (const auto& a : args) test_hooks |= a == "--enable-test-hooks";

  // Worker modes first: they must not start threads or touch the store.
  if (!args.empty() && args[0] == "--run-job") {
    if (args.size() < 2) return usage_error("--run-job needs a job folder");
    std::string out_dir;
    for (std::size_t i = 2; i + 1 < args.size(); ++i) {
      if (args[i] == "--out") out_dir = args[i + 1];
    }
    return run_job_main(args[1], test_hooks, out_dir);
  }
  if (!args.empty() && args[0] == "--validate") {
    if (args.size() < 2) return usage_error("--validate needs a file");
    std::string hook;
    for (std::size_t i = 2; i + 1 < args.size(); ++i) {
      if (args[i] == "--test-hook") hook = args[i + 1];
    }
    return validate_main(args[1], test_hooks, hook);
  }

  try {
    ServiceOptions so;
    ApiOptions ao;
    std::string listen = "127.0.0.1:8080";
    std::string token_file;
    std::string redis_url;
    std::string role = "all";
    ClusterOptions co;
    ThreadPoolOptions pool;
    std::uint64_t min_upload_rate = 16 << 10;
    for (std::size_t i = 0; i < args.size(); ++i) {
      const std::string& a = args[i];
      auto value = [&](std::string& out) {
        if (i + 1 >= args.size()) return false;
        out = args[++i];
        return true;
      };
      std::string v;
      double d = 0;
      std::uint64_t n = 0;
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--enable-test-hooks") {
        so.test_hooks = true;
      } else if (a == "--listen") {
        if (!value(listen)) return usage_error("--listen needs HOST:PORT");
      } else if (a == "--data") {
        if (!value(so.data_dir)) return usage_error("--data needs a folder");
      } else if (a == "--workers" || a == "--queue-size" || a == "--job-threads" || a == "--max-attempts" ||
                 a == "--max-validations" || a == "--max-active-uploads") {
        if (!value(v) || !parse_size(v, n) || n < 1 || n > 1024 ||
            std::isalpha(static_cast<unsigned char>(v.back())))
          return usage_error(a + " needs an integer from 1 to 1024");
        (a == "--workers"              ? so.workers
         : a == "--queue-size"         ? so.queue_size
         : a == "--job-threads"        ? so.job_threads
         : a == "--max-attempts"       ? so.max_attempts
         : a == "--max-active-uploads" ? so.max_active_uploads
                                       : so.max_validations) = static_cast<int>(n);
      } else if (a == "--job-nice") {
        if (!value(v) || !parse_size(v, n) || n > 19 || std::isalpha(static_cast<unsigned char>(v.back())))
          return usage_error("--job-nice needs an integer from 0 to 19");
        so.job_nice = static_cast<int>(n);
      } else if (a == "--max-connections") {
        if (!value(v) || !parse_size(v, n) || n < 16 || n > 1000000 ||
            std::isalpha(static_cast<unsigned char>(v.back())))
          return usage_error("--max-connections needs an integer from 16 to 1000000");
        pool.max_threads = n;
      } else if (a == "--min-upload-rate") {
        if (!value(v) || !parse_size(v, n)) return usage_error("--min-upload-rate needs bytes per second");
        min_upload_rate = n;
      } else if (a == "--max-upload-bytes") {
        if (!value(v) || !parse_size(v, n) || n == 0) return usage_error("--max-upload-bytes needs a size");
        so.max_upload_bytes = n;
      } else if (a == "--job-memory") {
        if (!value(v) || !parse_size(v, n)) return usage_error("--job-memory needs a size");
        so.job_memory_bytes = n;
      } else if (a == "--job-timeout") {
        if (!value(v) || !parse_number(v, d) || d <= 0) return usage_error("--job-timeout needs seconds");
        so.job_timeout_seconds = d;
      } else if (a == "--validate-timeout") {
        if (!value(v) || !parse_number(v, d) || d <= 0)
          return usage_error("--validate-timeout needs seconds");
        so.validate_timeout_seconds = d;
      } else if (a == "--result-ttl") {
        if (!value(v) || !parse_number(v, d) || d <= 0) return usage_error("--result-ttl needs seconds");
        so.result_ttl_seconds = static_cast<std::int64_t>(d);
        if (so.result_ttl_seconds < 1) so.result_ttl_seconds = 1;
      } else if (a == "--token-file") {
        if (!value(token_file)) return usage_error("--token-file needs a path");
      } else if (a == "--cors-origin") {
        if (!value(v)) return usage_error("--cors-origin needs an origin");
        std::stringstream ss(v);
        std::string o;
        while (std::getline(ss, o, ',')) {
          if (!o.empty()) ao.cors_origins.push_back(o);
        }
      } else if (a == "--web-root") {
        if (!value(ao.web_root)) return usage_error("--web-root needs a folder");
      } else if (a == "--redis") {
        if (!value(redis_url)) return usage_error("--redis needs redis://HOST:PORT[/DB]");
      } else if (a == "--role") {
        if (!value(role) || (role != "all" && role != "api" && role != "worker"))
          return usage_error("--role needs all, api or worker");
      } else if (a == "--lease-seconds") {
        // Below half a second the renewals (a third of the lease) would be most of Redis's work.
        if (!value(v) || !parse_number(v, d) || d < 0.5 || d > 3600)
          return usage_error("--lease-seconds needs seconds from 0.5 to 3600");
        co.lease_seconds = d;
      } else {
        return usage_error("unknown option " + a);
      }
    }
    if (ao.web_root.empty()) ao.web_root = default_web_root();
    const bool clustered = !redis_url.empty();
    if (!clustered && role != "all") return usage_error("--role needs --redis");
    if (clustered) {
      auto ep = parse_redis_url(redis_url);
      if (!ep) return usage_error(ep.error().message);
      co.redis = *ep;
      co.serve_api = role != "worker";
      co.run_jobs = role != "api";
    }
    const auto colon = listen.rfind(':');
    if (colon == std::string::npos) return usage_error("--listen needs HOST:PORT");
    const std::string host = listen.substr(0, colon);
    std::uint64_t port = 0;
    if (!parse_size(listen.substr(colon + 1), port) || port > 65535)
      return usage_error("bad port in --listen");

    if (!token_file.empty()) {
      auto text = read_file(token_file, 1 << 20);
      if (!text) return usage_error("cannot read the token file");
      std::stringstream ss(*text);
      std::string line;
      while (std::getline(ss, line)) {
        while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
          line.pop_back();
        const auto b = line.find_first_not_of(" \t");
        if (b == std::string::npos || line[b] == '#') continue;
        ao.token_digests.insert(sha256_hex(line.substr(b)));
      }
      if (ao.token_digests.empty()) return usage_error("the token file holds no token");
    }
    ao.max_upload_bytes = so.max_upload_bytes;
    ao.test_hooks = so.test_hooks;

    ::signal(SIGPIPE, SIG_IGN);
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGINT);
    sigaddset(&stop_signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
    // One of the two job services behind the same HTTP layer (server/job_service.h).
    std::unique_ptr<JobManager> embedded;
    std::unique_ptr<RedisJobService> cluster;
    JobService* service = nullptr;
    pdemesh::Status opened = pdemesh::Status::success();
    if (clustered) {
      cluster = std::make_unique<RedisJobService>(so, co);
      opened = cluster->open();
      service = cluster.get();
    } else {
      embedded = std::make_unique<JobManager>(so);
      opened = embedded->open();
      service = embedded.get();
    }
    if (!opened.ok()) {
      std::fprintf(stderr, "pdemesh-server: error [%s]: %s\n", opened.error().code.c_str(),
                   opened.error().message.c_str());
      return 1;
    }
    auto start_jobs = [&] { clustered ? cluster->start() : embedded->start(); };
    auto stop_jobs = [&] { clustered ? cluster->stop() : embedded->stop(); };

    sigset_t wait_set;
    sigemptyset(&wait_set);
    sigaddset(&wait_set, SIGINT);
    sigaddset(&wait_set, SIGTERM);
    if (clustered && !co.serve_api) {
      // A worker node opens no port: it runs jobs until SIGINT/SIGTERM.
      start_jobs();
      std::fprintf(stderr, "pdemesh-server worker ready (redis %s:%d, %d workers)\n", co.redis.host.c_str(),
                   co.redis.port, so.workers);
      std::fflush(stderr);
      log_line("server", "\"event\":\"worker_ready\",\"pid\":" + std::to_string(::getpid()) +
                             ",\"workers\":" + std::to_string(so.workers));
      int sig = 0;
      sigwait(&wait_set, &sig);
      log_line("server", "\"event\":\"stopping\"");
      stop_jobs();
      return 0;
    }

    // Every connection (an SSE stream too) holds a thread while it is open: the pool grows to
    // --max-connections, and each needs a descriptor beside the job store's.
    struct rlimit files {};
    if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
      files.rlim_cur = files.rlim_max;
      ::setrlimit(RLIMIT_NOFILE, &files);
    }
    GuardedServer server;
    server.new_task_queue = [pool] { return new GrowingThreadPool(pool); };
    server.set_min_upload_rate(min_upload_rate);
    server.set_payload_max_length(so.max_upload_bytes);
    server.set_read_timeout(5, 0);
    server.set_write_timeout(5, 0);
    server.set_keep_alive_max_count(100);
    install_api(server, *service, ao);

    int bound = static_cast<int>(port);
    if (port == 0) {
      bound = server.bind_to_any_port(host);
      if (bound <= 0) return usage_error("cannot bind " + listen);
    } else if (!server.bind_to_port(host, bound)) {
      return usage_error("cannot bind " + listen);
    }
    // cpp-httplib 0.11.4 listens with a backlog of 5: twenty clients connecting at once overflow it
    // and some connections stall for a SYN retransmission and then fail.
    server.raise_backlog();
    start_jobs();

    // SIGINT/SIGTERM are taken by a thread with sigwait (the pool threads inherit the mask), so the
    // stop runs in normal thread context; children unblock them again (worker.cpp).
    std::thread([&server, &stop_jobs, wait_set] {
      int sig = 0;
      sigwait(&wait_set, &sig);
      stop_jobs();  // first: running jobs are re-queued and open event streams end
      server.stop();
    }).detach();

    std::fprintf(stderr, "pdemesh-server listening on http://%s:%d\n", host.c_str(), bound);
    std::fflush(stderr);
    log_line(
        "server",
        "\"event\":\"listening\",\"url\":" + json_string("http://" + host + ":" + std::to_string(bound)) +
            ",\"pid\":" + std::to_string(::getpid()) + ",\"workers\":" + std::to_string(so.workers));
    server.listen_after_bind();
    log_line("server", "\"event\":\"stopping\"");
    stop_jobs();
    return 0;
  } catch (const std::exception&) {
    std::fprintf(stderr, "pdemesh-server: internal error\n");
    return 1;
  } catch (...) {
    std::fprintf(stderr, "pdemesh-server: internal error\n");
    return 1;
  }
}
