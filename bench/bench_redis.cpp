// Benchmark of the cluster mode (prints figures; never a test): jobs per minute through one API
// node with 1 and 2 worker nodes (one job process each), beside the embedded server with 1 and 2
// workers, and the Redis round trips per job (a pipeline counts as one), from the counts the nodes
// log when they stop, minus what an idle cluster and the benchmark's polling cost.
// Usage: bench_redis [--jobs N] [--levels L] [--model FILE]   (default: 40 jobs of tests/data/torus.glb
// at 2 levels: a short job, so that the fixed cost per job shows). Needs redis-server on PATH.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pdemesh::bench::Clock;
using pdemesh::bench::seconds_since;

constexpr int kClients = 4;

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void sleep_s(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

struct Child {
  pid_t pid = -1;
  std::string log;
};

// Starts `args` with stdout and stderr in `log`; waits for `marker`; returns the rest of its line.
std::string spawn(Child& c, std::vector<std::string> args, const std::string& log,
                  const std::string& marker) {
  c.log = log;
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  c.pid = ::fork();
  if (c.pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execvp(argv[0], argv.data());
    ::_exit(127);
  }
  for (int i = 0; i < 1000; ++i) {
    const std::string text = read_bytes(log);
    const auto at = text.find(marker);
    if (at != std::string::npos && text.find('\n', at) != std::string::npos)
      return text.substr(at + marker.size(), text.find('\n', at) - at - marker.size());
    sleep_s(0.02);
  }
  std::fprintf(stderr, "bench_redis: %s did not start (see %s)\n", args[0].c_str(), log.c_str());
  std::exit(1);
}

void stop(Child& c) {
  if (c.pid <= 0) return;
  ::kill(c.pid, SIGTERM);
  for (int i = 0; i < 400; ++i) {
    if (::waitpid(c.pid, nullptr, WNOHANG) == c.pid) {
      c.pid = -1;
      return;
    }
    sleep_s(0.025);
  }
  ::kill(c.pid, SIGKILL);
  ::waitpid(c.pid, nullptr, 0);
  c.pid = -1;
}

// The round trips a node made to Redis in its life, from the line it logs when it stops.
long long logged_round_trips(const std::string& log) {
  const std::string text = read_bytes(log);
  const std::string key = "\"redis_round_trips\":";
  const auto at = text.rfind(key);
  return at == std::string::npos ? -1 : std::atoll(text.c_str() + at + key.size());
}

long long succeeded(httplib::Client& c) {
  auto r = c.Get("/metrics");
  if (!r) return -1;
  const std::string key = "pdemesh_jobs{status=\"succeeded\"} ";
  const auto at = r->body.find(key);
  return at == std::string::npos ? -1 : std::atoll(r->body.c_str() + at + key.size());
}

struct Run {
  double jobs_per_minute = 0;
  long long polls = 0;  // GET /metrics while waiting (one Redis round trip each in a cluster)
};

// Submits `jobs` uploads from kClients threads and waits (polling /metrics) until all succeeded.
Run drive(int port, const std::string& model, int jobs, int levels) {
  httplib::Client poll("127.0.0.1", port);
  Run out;
  const long long base = succeeded(poll);
  ++out.polls;
  const auto t0 = Clock::now();
  std::atomic<int> next{0};
  std::vector<std::thread> clients;
  for (int k = 0; k < kClients; ++k) {
    clients.emplace_back([&] {
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(60, 0);
      for (int i = next++; i < jobs; i = next++) {
        auto r = c.Post(("/v1/jobs?levels=" + std::to_string(levels)).c_str(), model, "model/gltf-binary");
        if (!r || r->status != 202) std::fprintf(stderr, "bench_redis: upload refused\n");
      }
    });
  }
  for (auto& t : clients) t.join();
  while (succeeded(poll) - base < jobs) {
    ++out.polls;
    sleep_s(0.1);
  }
  ++out.polls;
  out.jobs_per_minute = jobs * 60.0 / seconds_since(t0);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  int jobs = 40;
  int levels = 2;
  const fs::path exe_dir = fs::read_symlink("/proc/self/exe").parent_path();
  std::string model = (exe_dir.parent_path() / "tests" / "data" / "torus.glb").string();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--jobs") jobs = std::atoi(argv[i + 1]);
    if (a == "--levels") levels = std::atoi(argv[i + 1]);
    if (a == "--model") model = argv[i + 1];
  }
  const std::string bytes = read_bytes(model);
  if (bytes.empty()) {
    std::fprintf(stderr, "bench_redis: cannot read %s\n", model.c_str());
    return 1;
  }
  const std::string server = (exe_dir / "pdemesh-server").string();
  char tmpl[] = "/tmp/pdemesh-bench-redis-XXXXXX";
  const fs::path root = ::mkdtemp(tmpl);
  std::printf("bench_redis: %d jobs of %s at %d levels, %d uploading clients\n", jobs,
              fs::path(model).filename().c_str(), levels, kClients);
  const std::string listening = "pdemesh-server listening on http://127.0.0.1:";

  for (int workers : {1, 2}) {
    const fs::path dir = root / ("embedded" + std::to_string(workers));
    Child s;
    const int port = std::atoi(spawn(s,
                                     {server, "--listen", "127.0.0.1:0", "--data", dir.string(), "--workers",
                                      std::to_string(workers), "--queue-size", std::to_string(jobs + 8)},
                                     dir.string() + ".log", listening)
                                   .c_str());
    const Run r = drive(port, bytes, jobs, levels);
    std::printf("  embedded, %d worker(s):                          %7.1f jobs/min\n", workers,
                r.jobs_per_minute);
    stop(s);
  }

  // A cluster of Redis, one API node and `nodes` worker nodes; `jobs` 0 = idle for a few seconds.
  // Round trips: what all nodes logged when they stopped, per second of their life.
  struct ClusterRun {
    Run run;
    double round_trips = 0;
    double lifetime = 0;
  };
  auto cluster = [&](int nodes, int njobs, const std::string& fsync) {
    const fs::path dir = root / ("cluster" + std::to_string(nodes) + "-" + std::to_string(njobs) + fsync);
    fs::create_directories(dir / "redis");
    const int redis_port = free_port();
    Child redis;
    spawn(redis,
          {"redis-server", "--port", std::to_string(redis_port), "--bind", "127.0.0.1", "--dir",
           (dir / "redis").string(), "--appendonly", "yes", "--appendfsync", fsync, "--save", ""},
          (dir / "redis.log").string(), "Ready to accept connections");
    const std::string url = "redis://127.0.0.1:" + std::to_string(redis_port);
    const auto t0 = Clock::now();
    Child api;
    const int port =
        std::atoi(spawn(api,
                        {server, "--redis", url, "--role", "api", "--listen", "127.0.0.1:0", "--data",
                         (dir / "data").string(), "--queue-size", std::to_string(njobs + 8)},
                        (dir / "api.log").string(), listening)
                      .c_str());
    std::vector<Child> workers(static_cast<std::size_t>(nodes));
    for (int w = 0; w < nodes; ++w) {
      spawn(workers[static_cast<std::size_t>(w)],
            {server, "--redis", url, "--role", "worker", "--workers", "1", "--data", (dir / "data").string()},
            (dir / ("worker" + std::to_string(w) + ".log")).string(), "pdemesh-server worker ready");
    }
    ClusterRun out;
    if (njobs > 0)
      out.run = drive(port, bytes, njobs, levels);
    else
      sleep_s(4.0);
    for (auto& w : workers) {
      stop(w);
      out.round_trips += static_cast<double>(logged_round_trips(w.log));
    }
    stop(api);
    out.round_trips += static_cast<double>(logged_round_trips(api.log));
    out.lifetime = seconds_since(t0);
    stop(redis);
    return out;
  };
  // "always" is the deployment's policy (every accepted job is on disk before its 202); "everysec"
  // shows what that durability costs.
  for (const auto& [nodes, fsync] :
       std::vector<std::pair<int, std::string>>{{1, "always"}, {2, "always"}, {1, "everysec"}}) {
    const ClusterRun idle = cluster(nodes, 0, fsync);
    const ClusterRun busy = cluster(nodes, jobs, fsync);
    // What the idle loops (blocking reads of the queue and the events) would have cost anyway,
    // and the benchmark's own polling, are taken off.
    const double per_job = (busy.round_trips - idle.round_trips / idle.lifetime * busy.lifetime -
                            static_cast<double>(busy.run.polls)) /
                           jobs;
    std::printf(
        "  cluster, %d worker node(s), appendfsync %-8s %7.1f jobs/min, %5.1f Redis round trips per job "
        "(idle cluster: %.1f per second)\n",
        nodes, fsync.c_str(), busy.run.jobs_per_minute, per_job, idle.round_trips / idle.lifetime);
  }
  std::error_code ec;
  fs::remove_all(root, ec);
  return 0;
}
