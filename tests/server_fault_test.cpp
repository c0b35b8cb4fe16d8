// Faults against the real pdemesh-server (issue 17, item 5): kill -9 at random points with jobs in
// flight, fifty times over on one data folder; workers that segfault, run out of memory or spin;
// and a data folder whose file system fills up (a small tmpfs mounted by the test). Each time
// nothing accepted is lost or stuck, nothing half-written is served, and the server carries on.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/mesh_io.h"
#include "tests/server_support.h"
#include "tests/test_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pdemesh::test::child_processes_of;
using pdemesh::test::connect_raw;
using pdemesh::test::get_json;
using pdemesh::test::make_temp_dir;
using pdemesh::test::now_s;
using pdemesh::test::read_bytes;
using pdemesh::test::ServerProcess;
using pdemesh::test::Upload;
using pdemesh::test::wait_terminal;

// Under AddressSanitizer the worker has no address-space limit (its shadow memory needs terabytes),
// the sanitizer catches SIGSEGV itself (exit 1), and everything runs several times slower.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitizer = true;
#else
constexpr bool kSanitizer = false;
#endif

// The fault tests choose each upload's test hook (empty: none).
Upload post_model(httplib::Client& c, const std::string& bytes, const std::string& hook,
                  const std::string& query = "levels=2") {
  httplib::Headers headers;
  if (!hook.empty()) headers.emplace("X-Pdemesh-Test-Hook", hook);
  return pdemesh::test::post_model(c, bytes, query, "model/gltf-binary", headers);
}

json wait_status(httplib::Client& c, const std::string& id, const std::string& status, double timeout) {
  return pdemesh::test::wait_for(c, id, {status}, timeout, 0.02);
}

// A level file as served must be whole: the byte count the job announced, and a mesh that reads
// back with the counts announced.
std::string check_level(const std::string& body, const json& announced) {
  if (body.size() != announced.value("bytes", std::size_t{0}))
    return "served " + std::to_string(body.size()) + " bytes of " + announced.dump();
  const auto* data = reinterpret_cast<const std::uint8_t*>(body.data());
  auto mesh = pdemesh::read_mesh(std::span<const std::uint8_t>(data, body.size()));
  if (!mesh.ok()) return "level does not read back: " + mesh.error().code;
  if (mesh->mesh.faces.size() != announced.value("faces", std::size_t{0}))
    return "level face count differs from " + announced.dump();
  return {};
}

// Everything the server serves for the job now must be complete and consistent. Answers cut off
// by a kill are no evidence either way; whole answers are. Returns the problems found.
std::vector<std::string> check_served(httplib::Client& c, const std::string& id, int levels) {
  std::vector<std::string> problems;
  int status = 0;
  const json job = get_json(c, "/v1/jobs/" + id, &status);
  if (status == 0) return problems;
  if (status != 200 || !job.is_object()) {
    problems.push_back(id + ": job answered " + std::to_string(status));
    return problems;
  }
  const std::string st = job.value("status", "");
  if (st == "succeeded") {
    const json m = get_json(c, "/v1/jobs/" + id + "/manifest", &status);
    if (status == 0) return problems;
    if (status != 200 || !m.value("complete", false) || m["levels"].size() != std::size_t(levels + 1)) {
      problems.push_back(id + ": succeeded with a manifest that is not complete: " + m.dump());
      return problems;
    }
    for (const json& l : m["levels"]) {
      auto r = c.Get(l["url"].get<std::string>().c_str());
      if (!r) return problems;
      if (r->status != 200)
        problems.push_back(id + ": level of a succeeded job answered " + std::to_string(r->status));
      else if (auto e = check_level(r->body, l); !e.empty())
        problems.push_back(id + ": " + e);
    }
    auto rep = c.Get(("/v1/jobs/" + id + "/report").c_str());
    if (rep && (rep->status != 200 || !json::parse(rep->body, nullptr, false).is_object()))
      problems.push_back(id + ": report of a succeeded job is not whole");
  } else if (st == "running") {
    // Levels announced while running come from partial/: each must be whole too.
    const json m = get_json(c, "/v1/jobs/" + id + "/manifest", &status);
    if (status != 200 || !m.is_object()) return problems;
    if (m.value("complete", false)) {
      // Only a job that has succeeded meanwhile may have a complete manifest.
      const json now = get_json(c, "/v1/jobs/" + id, &status);
      if (status == 200 && now.value("status", "") != "succeeded")
        problems.push_back(id + ": a " + now.value("status", "") + " job with a complete manifest");
      return problems;
    }
    for (const json& l : m["levels"]) {
      if (!l.contains("url")) continue;
      auto r = c.Get(l["url"].get<std::string>().c_str());
      if (!r || r->status != 200) continue;  // gone meanwhile (finished or restarted)
      if (auto e = check_level(r->body, l); !e.empty()) problems.push_back(id + " (running): " + e);
    }
  } else if (st == "failed") {
    if (!job["error"].is_object() || job["error"].value("code", "").empty())
      problems.push_back(id + ": failed without a reason");
  }
  return problems;
}

class ServerFaultTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(pdemesh::test::binary_dir() + "/pdemesh-server"))
      GTEST_SKIP() << "pdemesh-server is not built";
    root_ = make_temp_dir("fault-test");
    ASSERT_FALSE(root_.empty());
  }
  void TearDown() override {
    std::error_code ec;
    if (!root_.empty() && !HasFailure()) fs::remove_all(root_, ec);
  }
  fs::path root_;
};

// Fifty kill -9s at random moments (uploads, runs, levels being stored, the result folder half
// written, the rename, state writes), the server restarted on the same folder each time; a
// checker reads whatever is served meanwhile. In the end every job that got a 202 ends succeeded
// (its levels whole) or failed with a reason, none is stuck, and nothing partial was ever served.
TEST_F(ServerFaultTest, FiftyKillNinesWithJobsInFlightLoseNothingAndServeNothingPartial) {
  constexpr int kCycles = 50;
  constexpr int kLevels = 2;
  ServerProcess s(root_ / "data", root_, {"--workers", "2", "--queue-size", "64", "--max-attempts", "3"});
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  ASSERT_FALSE(torus.empty());
  std::mt19937 rng(1717);
  std::vector<std::string> accepted;
  std::vector<std::string> problems;
  std::mutex mutex;
  int kills_with_running = 0, kills_with_result_tmp = 0, kills_with_partial = 0;
  const char* hooks[] = {"", "slow_levels=120", "slow_result=150", "slow_levels=60,slow_result=80"};

  for (int cycle = 0; cycle < kCycles; ++cycle) {
    ASSERT_TRUE(s.start()) << "cycle " << cycle << "\n" << s.log();
    std::atomic<bool> stop_checker{false};
    std::thread checker([&] {
      auto c = s.client(5);
      std::mt19937 pick(static_cast<unsigned>(cycle));
      while (!stop_checker) {
        std::string id;
        {
          std::lock_guard lock(mutex);
          if (!accepted.empty()) id = accepted[pick() % accepted.size()];
        }
        if (id.empty()) {
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
          continue;
        }
        auto found = check_served(*c, id, kLevels);
        std::lock_guard lock(mutex);
        problems.insert(problems.end(), found.begin(), found.end());
      }
    });
    // Keep a few jobs in flight without flooding the queue; uploads race the kill too.
    std::size_t in_flight = 0;
    {
      auto c = s.client(5);
      std::lock_guard lock(mutex);
      for (const auto& id : accepted) {
        const json j = get_json(*c, "/v1/jobs/" + id);
        const std::string st = j.is_object() ? j.value("status", "") : "";
        if (st == "queued" || st == "running") ++in_flight;
      }
    }
    std::vector<std::thread> uploads;
    for (int k = 0; k < (in_flight < 4 ? 2 : 0); ++k) {
      const std::string hook = hooks[(cycle + k) % 4];
      uploads.emplace_back([&, hook] {
        auto c = s.client(10);
        const Upload a = post_model(*c, torus, hook, "levels=" + std::to_string(kLevels));
        if (a.status == 202) {
          std::lock_guard lock(mutex);
          accepted.push_back(a.body.value("id", ""));
        }
      });
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(150 + rng() % 1500));
    // What the kill is about to interrupt, for the record.
    bool running = false, result_tmp = false, partial = false;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(root_ / "data" / "jobs", ec)) {
      result_tmp |= fs::exists(e.path() / "result.tmp");
      partial |= fs::exists(e.path() / "partial");
      running |= read_bytes((e.path() / "state.json").string()).find("\"running\"") != std::string::npos;
    }
    s.kill9();
    kills_with_running += running;
    kills_with_result_tmp += result_tmp;
    kills_with_partial += partial;
    stop_checker = true;
    checker.join();
    for (auto& t : uploads) t.join();
    // The workers die with the server (PR_SET_PDEATHSIG): nobody writes into the store any more.
    for (const double deadline = now_s() + 5; child_processes_of(root_ / "data") && now_s() < deadline;)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ASSERT_FALSE(child_processes_of(root_ / "data")) << "cycle " << cycle;
  }

  ASSERT_TRUE(s.start()) << s.log();
  auto c = s.client();
  int succeeded = 0, failed = 0, stuck = 0, lost = 0;
  std::map<std::string, int> reasons;
  for (const auto& id : accepted) {
    int status = 0;
    get_json(*c, "/v1/jobs/" + id, &status);
    if (status == 404) {
      ++lost;
      ADD_FAILURE() << "job " << id << " was accepted (202) and is gone";
      continue;
    }
    const json j = wait_terminal(*c, id, 180);
    const std::string st = j.value("status", "");
    if (st == "succeeded") {
      ++succeeded;
    } else if (st == "failed") {
      ++failed;
      ++reasons[j["error"].value("code", "")];
      EXPECT_FALSE(j["error"].value("code", "").empty()) << j.dump();
      EXPECT_FALSE(j["error"].value("detail", "").empty()) << j.dump();
    } else {
      ++stuck;
      ADD_FAILURE() << "job " << id << " is stuck: " << j.dump();
    }
    auto found = check_served(*c, id, kLevels);
    problems.insert(problems.end(), found.begin(), found.end());
  }
  for (const auto& p : problems) ADD_FAILURE() << p;
  std::string why;
  for (const auto& [code, n] : reasons) why += " " + code + "=" + std::to_string(n);
  std::printf(
      "[ kill -9 ] %d kills (with a job running: %d, with partial/: %d, with result.tmp/: %d); %zu jobs "
      "accepted: %d succeeded, %d failed (%s ), %d stuck, %d lost, %zu partial answers\n",
      kCycles, kills_with_running, kills_with_partial, kills_with_result_tmp, accepted.size(), succeeded,
      failed, why.c_str(), stuck, lost, problems.size());
  // How many kills land where depends on speed; a sanitizer build is too slow for the counts (the
  // invariants above still hold there).
  if (!kSanitizer) {
    EXPECT_GE(accepted.size(), 50u);
    EXPECT_GT(succeeded, 0);
    EXPECT_GT(kills_with_result_tmp, 0) << "no kill landed while a result was written";
  }
  // No half-written result or staging folder survives the recovery.
  for (const auto& e : fs::recursive_directory_iterator(root_ / "data")) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name != "partial" && name != "result.tmp" && name.find(".tmp") == std::string::npos)
        << e.path();
  }
}

// A worker that segfaults, runs out of memory or spins deaf to SIGTERM: each job fails with its
// own reason within its limit + 5 s, and the server goes on running jobs.
TEST_F(ServerFaultTest, WorkerSegfaultOutOfMemoryAndLoopFailTheJobWithAReasonWithinTheLimit) {
  if (kSanitizer) GTEST_SKIP() << "AddressSanitizer build: no memory limit and its own SIGSEGV handler";
  constexpr double kTimeout = 8;
  ServerProcess s(root_ / "data", root_, {"--workers", "3", "--job-timeout", "8", "--job-memory", "256M"});
  ASSERT_TRUE(s.start()) << s.log();
  auto c = s.client();
  const std::string torus = read_bytes(pdemesh::test::sample_model());
  struct Case {
    const char* hook;
    const char* code;
    const char* detail;
  };
  const Case cases[] = {{"segv", "worker_crashed", "SIGSEGV"},
                        {"oom", "out_of_memory", "memory"},
                        {"spin", "job_timeout", "limit"}};
  std::vector<std::string> ids;
  for (const Case& k : cases) {
    const Upload a = post_model(*c, torus, k.hook, "levels=1");
    ASSERT_EQ(a.status, 202) << a.body.dump();
    ids.push_back(a.body.value("id", ""));
  }
  for (std::size_t i = 0; i < ids.size(); ++i) {
    // From the moment the job left the queue: the limit is on the run, not on the wait.
    json j;
    for (const double deadline = now_s() + 30; now_s() < deadline;) {
      j = get_json(*c, "/v1/jobs/" + ids[i]);
      if (j.is_object() && j.value("status", "") != "queued") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const double t0 = now_s();
    j = wait_terminal(*c, ids[i], 60);
    const double seconds = now_s() - t0;
    EXPECT_EQ(j.value("status", ""), "failed") << j.dump();
    EXPECT_EQ(j["error"].value("code", ""), cases[i].code) << j.dump();
    EXPECT_NE(j["error"].value("detail", "").find(cases[i].detail), std::string::npos) << j.dump();
    EXPECT_LE(seconds, kTimeout + 5) << cases[i].hook;
    std::printf("[ worker ] %-5s -> %s in %.2f s\n", cases[i].hook, j["error"].value("code", "").c_str(),
                seconds);
  }
  // The same in the upload check: the upload is refused with the reason.
  const Upload v = post_model(*c, torus, "validate_segv", "levels=1");
  EXPECT_EQ(v.status, 422);
  EXPECT_EQ(v.body.value("code", ""), "model_reader_crashed");
  const Upload ok = post_model(*c, torus, "", "levels=1");
  ASSERT_EQ(ok.status, 202);
  EXPECT_EQ(wait_terminal(*c, ok.body.value("id", ""), 120).value("status", ""), "succeeded");
  EXPECT_TRUE(s.alive());
}

// The data folder on a small tmpfs that the test fills: uploads get 507 insufficient_storage, a job
// storing its levels fails with that reason (no half result), and once space is back the same
// server process accepts and finishes jobs again, and writes the state it could not write before.
TEST_F(ServerFaultTest, FullDiskGives507AndFailedJobsAndTheServerRecoversWithoutARestart) {
  const fs::path mnt = root_ / "mnt";
  fs::create_directories(mnt);
  if (::mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=24m") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs for the full-disk test (needs root or CAP_SYS_ADMIN): "
                 << std::strerror(errno);
  }
  struct Unmount {
    fs::path at;
    ~Unmount() { ::umount2(at.c_str(), MNT_DETACH); }
  } unmount{mnt};
  ServerProcess s(mnt / "data", root_, {"--workers", "1"});
  ASSERT_TRUE(s.start()) << s.log();
  auto c = s.client();
  const pid_t pid = s.pid();
  const std::string torus = read_bytes(pdemesh::test::sample_model());

  // A job that will store its levels after the disk is full.
  const Upload running = post_model(*c, torus, "sleep=1500", "levels=2");
  ASSERT_EQ(running.status, 202) << running.body.dump();
  const std::string running_id = running.body.value("id", "");
  ASSERT_EQ(wait_status(*c, running_id, "running", 30).value("status", ""), "running");

  // Fill the file system to the last byte.
  const fs::path filler = mnt / "filler";
  {
    const int fd = ::open(filler.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ASSERT_GE(fd, 0);
    const std::string block(1 << 16, 'f');
    for (std::size_t size = block.size(); size > 0;) {
      if (::write(fd, block.data(), size) < 0) size /= 2;
    }
    ::close(fd);
  }

  const Upload full = post_model(*c, torus, "", "levels=1");
  EXPECT_EQ(full.status, 507) << full.body.dump();
  EXPECT_EQ(full.content_type, "application/problem+json");
  EXPECT_EQ(full.body.value("code", ""), "insufficient_storage");
  EXPECT_FALSE(full.retry_after.empty());

  const json failed = wait_terminal(*c, running_id, 60);
  EXPECT_EQ(failed.value("status", ""), "failed") << failed.dump();
  EXPECT_EQ(failed["error"].value("code", ""), "insufficient_storage") << failed.dump();
  EXPECT_EQ(failed.value("levels_ready", -1), 0) << failed.dump();
  int status = 0;
  get_json(*c, "/v1/jobs/" + running_id + "/levels/0", &status);
  EXPECT_EQ(status, 404);
  EXPECT_FALSE(fs::exists(mnt / "data" / "jobs" / running_id / "partial"));
  EXPECT_FALSE(fs::exists(mnt / "data" / "jobs" / running_id / "result"));
  EXPECT_FALSE(fs::exists(mnt / "data" / "jobs" / running_id / "result.tmp"));

  // Space comes back: same process, new jobs are accepted and finish.
  fs::remove(filler);
  const Upload again = post_model(*c, torus, "", "levels=2");
  ASSERT_EQ(again.status, 202) << again.body.dump();
  const json done = wait_terminal(*c, again.body.value("id", ""), 120);
  EXPECT_EQ(done.value("status", ""), "succeeded") << done.dump();
  EXPECT_TRUE(check_served(*c, again.body.value("id", ""), 2).empty());
  EXPECT_EQ(get_json(*c, "/healthz").value("pid", 0), pid);
  // The failed job's state, which the full disk kept from being written, is on disk now.
  bool stored = false;
  for (const double deadline = now_s() + 10; !stored && now_s() < deadline;) {
    stored = read_bytes((mnt / "data" / "jobs" / running_id / "state.json").string())
                 .find("insufficient_storage") != std::string::npos;
    if (!stored) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(stored);
  s.stop();
}

// An upload whose body trickles is cut once it falls below --min-upload-rate (after the 10 s
// grace) with 408 upload_too_slow, and an idle keep-alive connection is closed after 5 s: neither
// holds the server's resources for longer.
TEST_F(ServerFaultTest, SlowUploadIsCutByTheMinimumRateAndIdleKeepAliveIsClosed) {
  ServerProcess s(root_ / "data", root_, {"--min-upload-rate", "2K"});
  ASSERT_TRUE(s.start()) << s.log();
  const int port = s.port();

  const int slow = connect_raw(port, 0.1);
  ASSERT_GE(slow, 0);
  const std::string head =
      "POST /v1/jobs?levels=1 HTTP/1.1\r\nHost: t\r\nContent-Type: application/octet-stream\r\n"
      "Content-Length: 1000000\r\n\r\n";
  ASSERT_EQ(::send(slow, head.data(), head.size(), MSG_NOSIGNAL), static_cast<ssize_t>(head.size()));
  const double t0 = now_s();
  std::string answer;
  char buf[4096];
  while (now_s() - t0 < 30 && answer.find("\r\n\r\n{") == std::string::npos) {
    ::send(slow, "v", 1, MSG_NOSIGNAL);  // ten bytes a second, far below 2 KiB/s
    const ssize_t n = ::recv(slow, buf, sizeof buf, 0);
    if (n > 0) answer.append(buf, static_cast<std::size_t>(n));
    if (n == 0) break;
  }
  const double cut_after = now_s() - t0;
  ::close(slow);
  EXPECT_NE(answer.find("HTTP/1.1 408"), std::string::npos) << answer;
  EXPECT_NE(answer.find("\"code\":\"upload_too_slow\""), std::string::npos) << answer;
  EXPECT_GE(cut_after, 9.5);
  EXPECT_LE(cut_after, 15.0);

  const int idle = connect_raw(port, 0.1);
  ASSERT_GE(idle, 0);
  const std::string get = "GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n";
  ::send(idle, get.data(), get.size(), MSG_NOSIGNAL);
  const double t1 = now_s();
  bool closed = false;
  answer.clear();
  while (now_s() - t1 < 20 && !closed) {
    const ssize_t n = ::recv(idle, buf, sizeof buf, 0);
    if (n > 0) answer.append(buf, static_cast<std::size_t>(n));
    closed = n == 0;
  }
  const double idle_closed = now_s() - t1;
  ::close(idle);
  EXPECT_NE(answer.find("HTTP/1.1 200"), std::string::npos) << answer;
  EXPECT_TRUE(closed);
  EXPECT_LE(idle_closed, 8.0);
  std::printf("[ slow ] trickled upload cut after %.1f s; idle keep-alive closed after %.1f s\n", cut_after,
              idle_closed);
  EXPECT_TRUE(s.alive());
}

}  // namespace
