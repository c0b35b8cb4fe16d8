// Load benchmark of pdemesh-server (issue 17, item 6; prints figures, never a test): C clients
// upload 5 MB models back to back on loopback for S seconds. Once the queue is full the server
// must answer 503 with Retry-After (the clients honour it, up to 5 s); anything else is an error.
// Prints the answers by status, the accept latency (request start to 202) p50/p99/max, the 503
// latency, the server's memory over the run and the jobs it finished.
// The model is the project's torus as OBJ, padded with comment lines to 5 MB: the upload path
// (body, staging, SHA-256, the validation child reading all 5 MB) costs what a 5 MB model costs,
// while each job stays cheap (a test hook holds it 3 s, then the small pipeline runs), so the
// benchmark measures the service, not the pipeline, on a shared machine.
// Usage: bench_load [--seconds S] [--clients C] [--queue-size Q] [--workers W] [--warmup S]
//                   [--server PATH]
// The first burst (every client at once into an empty queue: 32 uploads waiting for 4 validation
// children on 2 cores) takes seconds to accept; accept latency is also shown after --warmup S.
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/mesh_io.h"

namespace {

namespace fs = std::filesystem;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

long proc_rss_kib(pid_t pid) {
  std::istringstream in(read_bytes("/proc/" + std::to_string(pid) + "/status"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return -1;
}

// The 1, 5 and 15 minute load averages: other work on the machine shares its cores.
std::string load_average() {
  std::istringstream in(read_bytes("/proc/loadavg"));
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

// The torus as OBJ text, then comment lines up to `bytes`. The first line is a 12-digit upload
// number, rewritten in place for every upload (each is distinct; the client spends no time
// building 5 MB strings while the server is measured).
std::string padded_obj(const pdemesh::TriangleMesh& m, std::size_t bytes) {
  std::ostringstream o;
  o << "# upload 000000000000\n";
  for (const auto& p : m.positions) o << "v " << p.x << " " << p.y << " " << p.z << "\n";
  for (const auto& f : m.faces) o << "f " << f[0] + 1 << " " << f[1] + 1 << " " << f[2] + 1 << "\n";
  std::string s = o.str();
  const std::string line = "# padding to the size of a real upload ....................................\n";
  while (s.size() + line.size() <= bytes) s += line;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::string server = (fs::path(argv[0]).parent_path() / "pdemesh-server").string();
  double seconds = 300;
  int clients = 50, queue_size = 32, workers = 2;
  double warmup = 30;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--seconds" && i + 1 < argc)
      seconds = std::atof(argv[++i]);
    else if (a == "--clients" && i + 1 < argc)
      clients = std::atoi(argv[++i]);
    else if (a == "--queue-size" && i + 1 < argc)
      queue_size = std::atoi(argv[++i]);
    else if (a == "--workers" && i + 1 < argc)
      workers = std::atoi(argv[++i]);
    else if (a == "--server" && i + 1 < argc)
      server = argv[++i];
    else if (a == "--warmup" && i + 1 < argc)
      warmup = std::atof(argv[++i]);
    else {
      std::fprintf(stderr,
                   "usage: bench_load [--seconds S] [--clients C] [--queue-size Q] [--workers W] [--warmup "
                   "S] [--server PATH]\n");
      return 2;
    }
  }
  const fs::path torus_path = fs::path(PDEMESH_SOURCE_DIR) / "tests" / "data" / "torus.glb";
  const std::string torus_bytes = read_bytes(torus_path.string());
  const auto* data = reinterpret_cast<const std::uint8_t*>(torus_bytes.data());
  auto torus = pdemesh::read_mesh(std::span<const std::uint8_t>(data, torus_bytes.size()));
  if (!torus.ok()) {
    std::fprintf(stderr, "cannot read %s\n", torus_path.c_str());
    return 1;
  }
  constexpr std::size_t kUploadBytes = 5u << 20;

  ::signal(SIGPIPE, SIG_IGN);
  std::string tmpl = (fs::temp_directory_path() / "pdemesh-bench-load-XXXXXX").string();
  if (!::mkdtemp(tmpl.data())) return 1;
  const fs::path dir = tmpl;
  const std::string log = (dir / "server.log").string();
  std::vector<std::string> args = {server,
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--data",
                                   (dir / "data").string(),
                                   "--workers",
                                   std::to_string(workers),
                                   "--queue-size",
                                   std::to_string(queue_size),
                                   "--max-upload-bytes",
                                   "16M",
                                   "--result-ttl",
                                   "20",
                                   "--enable-test-hooks"};
  std::vector<char*> av;
  for (auto& a : args) av.push_back(a.data());
  av.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    // A session of its own: with the kernel's autogroup scheduling, the server then shares the CPU
    // with these 50 client threads as with another machine's, not inside one group where the
    // clients would take the share meant for its jobs (which run at a lower priority than it).
    ::setsid();
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) ::dup2(fd, 2);
    ::execv(av[0], av.data());
    ::_exit(127);
  }
  int port = 0;
  const std::string marker = "pdemesh-server listening on http://127.0.0.1:";
  for (const double deadline = now_s() + 15; now_s() < deadline && port == 0;) {
    const std::string text = read_bytes(log);
    const auto at = text.find(marker);
    if (at != std::string::npos && text.find('\n', at) != std::string::npos)
      port = std::atoi(text.c_str() + at + marker.size());
    else
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (port == 0) {
    std::fprintf(stderr, "server did not start:\n%s\n", read_bytes(log).c_str());
    return 1;
  }
  std::printf(
      "server %s (pid %d); %d clients uploading %.1f MB each, back to back, for %.0f s; queue %d, %d "
      "workers\n",
      server.c_str(), pid, clients, kUploadBytes / 1048576.0, seconds, queue_size, workers);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const long rss0 = proc_rss_kib(pid);
  const std::string load_before = load_average();

  std::mutex mutex;
  std::map<std::string, std::size_t> answers;  // "202", "503", "503 without Retry-After", "transport" ...
  std::vector<double> accept_ms, busy_ms;
  std::vector<std::pair<double, double>> accept_at;  // (seconds since the start, ms)
  double first_full = -1;                            // when the first 503 was answered
  const double start = now_s();
  std::vector<std::string> error_samples;
  std::atomic<bool> done{false};
  const double end = now_s() + seconds;
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      httplib::Client cli("127.0.0.1", port);
      cli.set_connection_timeout(30, 0);
      cli.set_read_timeout(60, 0);
      cli.set_write_timeout(60, 0);
      const httplib::Headers hook = {{"X-Pdemesh-Test-Hook", "sleep=3000"}};
      int n = 0;
      std::string body = padded_obj(torus->mesh, kUploadBytes);
      while (now_s() < end) {
        const std::string number = std::to_string(1000000000000LL + c * 10000000LL + n++).substr(1);
        body.replace(9, number.size(), number);
        const double t0 = now_s();
        auto r = cli.Post("/v1/jobs?levels=1", hook, body, "application/octet-stream");
        const double ms = (now_s() - t0) * 1e3;
        double pause = 0;
        std::unique_lock lock(mutex);
        if (!r) {
          ++answers["transport error: " + httplib::to_string(r.error())];
          continue;
        }
        if (r->status == 202) {
          ++answers["202"];
          accept_ms.push_back(ms);
          accept_at.emplace_back(t0 - start, ms);
        } else if (r->status == 503 && !r->get_header_value("Retry-After").empty()) {
          const auto problem = nlohmann::json::parse(r->body, nullptr, false);
          const std::string code = problem.is_object() ? problem.value("code", "?") : "?";
          ++answers["503 with Retry-After, " + code];
          busy_ms.push_back(ms);
          if (first_full < 0) first_full = now_s() - start;
          pause = std::min(5.0, std::atof(r->get_header_value("Retry-After").c_str()));
        } else {
          ++answers[std::to_string(r->status) + (r->status == 503 ? " without Retry-After" : "")];
          if (error_samples.size() < 5) error_samples.push_back(r->body.substr(0, 300));
        }
        lock.unlock();
        if (pause > 0)
          std::this_thread::sleep_for(std::chrono::duration<double>(std::min(pause, end - now_s())));
      }
    });
  }
  long rss_peak = rss0;
  std::vector<long> rss_samples;
  while (now_s() < end) {
    std::this_thread::sleep_for(std::chrono::seconds(1));
    const long rss = proc_rss_kib(pid);
    rss_peak = std::max(rss_peak, rss);
    rss_samples.push_back(rss);
  }
  done = true;
  for (auto& t : threads) t.join();
  const long rss_end = proc_rss_kib(pid);
  const std::string load_after = load_average();

  // Jobs the server finished, from its log.
  std::size_t succeeded = 0, failed = 0;
  std::istringstream lines(read_bytes(log));
  for (std::string line; std::getline(lines, line);) {
    if (line.find("\"event\":\"finished\"") == std::string::npos) continue;
    if (line.find("\"status\":\"succeeded\"") != std::string::npos)
      ++succeeded;
    else
      ++failed;
  }
  ::kill(pid, SIGTERM);
  int status = 0;
  const double t_stop = now_s();
  while (::waitpid(pid, &status, WNOHANG) == 0 && now_s() - t_stop < 30)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (::waitpid(pid, &status, WNOHANG) == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
  }

  std::size_t total = 0, errors = 0;
  std::printf("load average (1, 5, 15 min): %s before, %s at the end\n", load_before.c_str(),
              load_after.c_str());
  std::printf("answers:\n");
  for (const auto& [what, n] : answers) {
    std::printf("  %-40s %zu\n", what.c_str(), n);
    total += n;
    if (what != "202" && what.rfind("503 with Retry-After", 0) != 0) errors += n;
  }
  std::printf("requests %zu, errors (anything but 202 and 503 with Retry-After): %zu\n", total, errors);
  for (const auto& e : error_samples) std::printf("  error sample: %s\n", e.c_str());
  std::printf("accept latency (POST start to 202): p50 %.0f ms, p99 %.0f ms, max %.0f ms (%zu accepted)\n",
              percentile(accept_ms, 0.5), percentile(accept_ms, 0.99), percentile(accept_ms, 1.0),
              accept_ms.size());
  // Once the queue is full the uploads that get in are those that find a slot freed: the steady
  // state. The first burst (every client at once into an empty queue) is shown apart.
  std::vector<double> steady, late;
  for (const auto& [at, ms] : accept_at) {
    if (first_full >= 0 && at > first_full) steady.push_back(ms);
    if (at > warmup) late.push_back(ms);
  }
  std::printf(
      "  of which after the %.0f s warm-up (the first burst validated): p50 %.0f ms, p99 %.0f ms, max %.0f "
      "ms "
      "(%zu)\n",
      warmup, percentile(late, 0.5), percentile(late, 0.99), percentile(late, 1.0), late.size());
  std::printf(
      "  of which after the queue first filled (%.1f s in): p50 %.0f ms, p99 %.0f ms, max %.0f ms (%zu)\n",
      first_full, percentile(steady, 0.5), percentile(steady, 0.99), percentile(steady, 1.0), steady.size());
  // When the slowest accepts started: the first burst, or spread over the run (the machine).
  std::vector<std::pair<double, double>> slowest = accept_at;
  std::sort(slowest.begin(), slowest.end(), [](const auto& x, const auto& y) { return x.second > y.second; });
  std::printf("  slowest accepts (ms at s into the run):");
  for (std::size_t i = 0; i < std::min<std::size_t>(5, slowest.size()); ++i)
    std::printf(" %.0f at %.1f", slowest[i].second, slowest[i].first);
  std::printf("\n");
  std::printf("503 latency: p50 %.0f ms, p99 %.0f ms (%zu)\n", percentile(busy_ms, 0.5),
              percentile(busy_ms, 0.99), busy_ms.size());
  std::printf(
      "throughput: %.1f MB/s of uploads accepted, %.1f jobs/min finished (%zu succeeded, %zu failed)\n",
      accept_ms.size() * (kUploadBytes / 1048576.0) / seconds, (succeeded + failed) * 60.0 / seconds,
      succeeded, failed);
  std::vector<double> rss_mb;
  for (long r : rss_samples) rss_mb.push_back(r / 1024.0);
  std::printf(
      "server RSS: %.1f MB before, p50 %.1f MB, peak %.1f MB, %.1f MB at the end (queue %d x %.0f MB uploads "
      "= "
      "%.0f MB if they were held in memory)\n",
      rss0 / 1024.0, percentile(rss_mb, 0.5), rss_peak / 1024.0, rss_end / 1024.0, queue_size,
      kUploadBytes / 1048576.0, queue_size * kUploadBytes / 1048576.0);
  // Where an accepted upload's time went, as the server logged it.
  std::vector<double> read_ms, validate_ms, commit_ms;
  std::istringstream uploads(read_bytes(log));
  for (std::string line; std::getline(uploads, line);) {
    if (line.find("\"type\":\"upload\"") == std::string::npos) continue;
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_object()) continue;
    read_ms.push_back(j.value("read_ms", 0.0));
    validate_ms.push_back(j.value("validate_ms", 0.0));
    commit_ms.push_back(j.value("commit_ms", 0.0));
  }
  std::printf(
      "accepted upload phases in the server (p50 / p99 ms): read %.0f / %.0f, validate and sync %.0f / %.0f, "
      "commit "
      "%.0f / %.0f\n",
      percentile(read_ms, 0.5), percentile(read_ms, 0.99), percentile(validate_ms, 0.5),
      percentile(validate_ms, 0.99), percentile(commit_ms, 0.5), percentile(commit_ms, 0.99));
  std::error_code ec;
  if (!std::getenv("PDEMESH_BENCH_KEEP")) fs::remove_all(dir, ec);
  return errors == 0 ? 0 : 1;
}
