// HTTP abuse against the real pdemesh-server on loopback (issue 17, item 4): framing tricks, header
// floods, compression bombs, range floods and injected line breaks, sent as exact bytes on a raw
// socket. Each must be refused with a 4xx problem+json before 64 KiB of its body is read, the
// connection must end instead of the server reading on, and the server must serve the next
// legitimate requests.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/server_support.h"
#include "tests/test_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pdemesh::test::make_temp_dir;
using pdemesh::test::now_s;
using pdemesh::test::read_bytes;
using pdemesh::test::ServerProcess;

constexpr std::uint64_t kBodyBudget = 64 * 1024;

// The server binary as a child process: ephemeral port, its own temporary folder, no test hooks.
class Server {
 public:
  explicit Server(std::vector<std::string> extra)
      : dir_(make_temp_dir("abuse")), process_(dir_ / "data", dir_, std::move(extra), /*test_hooks=*/false) {
    process_.start();
  }
  ~Server() {
    process_.stop();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  int port() const { return process_.port(); }
  bool alive() const { return process_.alive(); }
  std::string log() const { return process_.log(); }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", process_.port());
    c.set_read_timeout(30, 0);
    c.set_write_timeout(30, 0);
    return c;
  }

 private:
  fs::path dir_;
  ServerProcess process_;
};

// What one raw exchange did: the server's bytes, how much of the request had been sent when the
// first byte of the answer arrived, how much the server took in all, and whether it ended the
// connection (rather than stalling or reading on).
struct Outcome {
  std::string answer;
  std::uint64_t sent_before_answer = 0;
  std::uint64_t sent_total = 0;
  bool answered = false;
  bool ended = false;
  int status = 0;
  std::string content_type;
  json problem;
};

// Produces the request's bytes from `offset` on (a piece of at most `max` bytes; empty = done).
using Source = std::function<std::string(std::uint64_t offset, std::size_t max)>;

Source bytes_of(std::string head, std::uint64_t body_bytes, char fill = 'x') {
  return [head = std::move(head), body_bytes, fill](std::uint64_t off, std::size_t max) {
    const std::uint64_t total = head.size() + body_bytes;
    if (off >= total) return std::string();
    std::string out;
    if (off < head.size()) out = head.substr(static_cast<std::size_t>(off), max);
    const std::uint64_t room = max - out.size();
    const std::uint64_t body_off = off + out.size() - head.size();
    if (off + out.size() >= head.size() && room > 0)
      out.append(static_cast<std::size_t>(std::min<std::uint64_t>(room, body_bytes - body_off)), fill);
    return out;
  };
}

void parse_answer(Outcome& o) {
  const auto end = o.answer.find("\r\n\r\n");
  if (o.answer.rfind("HTTP/1.1 ", 0) != 0 || end == std::string::npos) return;
  o.status = std::atoi(o.answer.c_str() + 9);
  std::istringstream lines(o.answer.substr(0, end));
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("Content-Type: ", 0) == 0) o.content_type = line.substr(14, line.size() - 15);
  }
  o.problem = json::parse(o.answer.substr(end + 4), nullptr, false);
}

// Sends the request slowly (4 KiB pieces, a pause between them) until the server answers, then as
// fast as the server takes it (up to `after_cap` more bytes) to see whether it reads on.
Outcome exchange(int port, const Source& source, std::uint64_t after_cap = 64ull << 20) {
  Outcome o;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return o;
  const int small = 16 * 1024;
  ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &small, sizeof small);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return o;
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  char buf[65536];
  auto take = [&](int wait_ms) {
    pollfd p{fd, POLLIN, 0};
    while (::poll(&p, 1, wait_ms) > 0) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) {
        o.ended = true;
        return;
      }
      if (!o.answered) o.sent_before_answer = o.sent_total;
      o.answered = true;
      o.answer.append(buf, static_cast<std::size_t>(n));
      wait_ms = 0;
    }
  };
  std::uint64_t after = 0;
  bool stalled = false;
  while (!o.ended && !stalled && after < after_cap) {
    const std::string piece = source(o.sent_total, o.answered ? sizeof buf : 4096);
    if (piece.empty()) break;
    std::size_t off = 0;
    while (off < piece.size() && !o.ended) {
      pollfd p{fd, POLLOUT, 0};
      if (::poll(&p, 1, 3000) <= 0) {
        stalled = true;  // the server stopped reading: it neither takes more nor closes
        break;
      }
      const ssize_t n = ::send(fd, piece.data() + off, piece.size() - off, MSG_NOSIGNAL);
      if (n < 0) {
        if (errno == EAGAIN) continue;
        o.ended = true;
        break;
      }
      off += static_cast<std::size_t>(n);
      o.sent_total += static_cast<std::uint64_t>(n);
      if (o.answered) after += static_cast<std::uint64_t>(n);
    }
    take(o.answered ? 0 : 2);
  }
  // Everything sent (or the server stopped taking it): the rest of the answer, then the end.
  for (const double deadline = now_s() + 12; !o.ended && now_s() < deadline;) take(100);
  ::close(fd);
  parse_answer(o);
  return o;
}

std::string tetra_obj(int i) {
  const double s = 1.0 + i * 0.125;
  std::ostringstream o;
  o << "v 0 0 0\nv " << s << " 0 0\nv 0 " << s << " 0\nv 0 0 " << s << "\n"
    << "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  return o.str();
}

// After each attack: /healthz and a small real upload are answered at once.
void expect_still_serving(const Server& s, int i) {
  auto c = s.client();
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h) << "healthz after case " << i;
  EXPECT_EQ(h->status, 200);
  auto u = c.Post("/v1/jobs?levels=1", tetra_obj(i), "application/octet-stream");
  ASSERT_TRUE(u) << "upload after case " << i;
  EXPECT_EQ(u->status, 202) << u->body;
  EXPECT_TRUE(s.alive());
}

void expect_refused(const Outcome& o, int status, const std::string& code, const std::string& what,
                    std::uint64_t head_bytes) {
  EXPECT_TRUE(o.answered) << what;
  EXPECT_EQ(o.status, status) << what << ": " << o.answer.substr(0, 400);
  EXPECT_EQ(o.content_type, "application/problem+json") << what;
  EXPECT_EQ(o.problem.is_object() ? o.problem.value("code", "") : "", code) << what;
  const std::uint64_t body_before = o.sent_before_answer > head_bytes ? o.sent_before_answer - head_bytes : 0;
  EXPECT_LT(body_before, kBodyBudget) << what;
  EXPECT_TRUE(o.ended) << what << ": the server kept the connection after the refusal";
  std::printf("  %-34s -> %d %-28s sent before answer %8llu B (body %6llu B), taken in all %9llu B%s\n",
              what.c_str(), o.status, (o.problem.is_object() ? o.problem.value("code", "?") : "-").c_str(),
              static_cast<unsigned long long>(o.sent_before_answer),
              static_cast<unsigned long long>(body_before), static_cast<unsigned long long>(o.sent_total),
              o.ended ? ", closed" : "");
}

const std::string kUploadHead =
    "POST /v1/jobs?levels=1 HTTP/1.1\r\nHost: x\r\nContent-Type: model/gltf-binary\r\n";

class ServerAbuseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(pdemesh::test::binary_dir() + "/pdemesh-server"))
      GTEST_SKIP() << "pdemesh-server is not built";
  }
};

TEST_F(ServerAbuseTest, BodyFramingTricksAreRefusedBeforeTheBodyIsRead) {
  Server s({"--cors-origin", "*"});
  ASSERT_GT(s.port(), 0) << s.log();
  const std::uint64_t mib = 1ull << 20;
  int i = 0;
  {
    const std::string head = kUploadHead + "\r\n";
    expect_refused(exchange(s.port(), bytes_of(head, 4 * mib)), 411, "length_required",
                   "POST without Content-Length", head.size());
    expect_still_serving(s, ++i);
  }
  {
    const std::string head = kUploadHead + "Content-Length: 100\r\nContent-Length: 4000000\r\n\r\n";
    expect_refused(exchange(s.port(), bytes_of(head, 4000000)), 400, "duplicate_content_length",
                   "two Content-Length headers", head.size());
    expect_still_serving(s, ++i);
  }
  {
    const std::string head = kUploadHead + "Content-Length: 4000000, 100\r\n\r\n";
    expect_refused(exchange(s.port(), bytes_of(head, 4000000)), 400, "bad_content_length",
                   "Content-Length: 4000000, 100", head.size());
    expect_still_serving(s, ++i);
  }
  {
    const std::string head = kUploadHead + "Content-Length: 4000000\r\nTransfer-Encoding: chunked\r\n\r\n";
    const std::string chunk = "8000\r\n" + std::string(0x8000, 'x') + "\r\n";
    Source src = [head, chunk](std::uint64_t off, std::size_t max) {
      if (off < head.size()) return head.substr(static_cast<std::size_t>(off), max);
      const std::size_t at = static_cast<std::size_t>((off - head.size()) % chunk.size());
      return chunk.substr(at, max);
    };
    expect_refused(exchange(s.port(), src), 400, "ambiguous_body_length",
                   "Content-Length + Transfer-Encoding", head.size());
    expect_still_serving(s, ++i);
  }
  {
    // 1 GiB of chunks: refused from the headers, and the server must not read on.
    const std::string head = kUploadHead + "Transfer-Encoding: chunked\r\n\r\n";
    const std::string chunk = "100000\r\n" + std::string(0x100000, 'x') + "\r\n";
    Source src = [head, chunk](std::uint64_t off, std::size_t max) {
      if (off < head.size()) return head.substr(static_cast<std::size_t>(off), max);
      if (off - head.size() >= (1ull << 30)) return std::string();
      const std::size_t at = static_cast<std::size_t>((off - head.size()) % chunk.size());
      return chunk.substr(at, max);
    };
    const Outcome o = exchange(s.port(), src);
    expect_refused(o, 411, "chunked_upload_refused", "1 GiB chunked body", head.size());
    EXPECT_LT(o.sent_total, 32 * mib) << "the server read on after refusing the chunked body";
    expect_still_serving(s, ++i);
  }
  {
    // A gzip body of 128 MiB of zeros (about 128 KB): the server must not inflate it.
    std::string bomb;
    if (FILE* p = ::popen("head -c 134217728 /dev/zero | gzip -9 -c", "r")) {
      char buf[65536];
      std::size_t n = 0;
      while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) bomb.append(buf, n);
      ::pclose(p);
    }
    ASSERT_GT(bomb.size(), 1000u) << "gzip is needed to build the bomb";
    const std::string head =
        kUploadHead + "Content-Encoding: gzip\r\nContent-Length: " + std::to_string(bomb.size()) + "\r\n\r\n";
    const std::string all = head + bomb;
    Source src = [all](std::uint64_t off, std::size_t max) {
      return off < all.size() ? all.substr(static_cast<std::size_t>(off), max) : std::string();
    };
    expect_refused(exchange(s.port(), src), 415, "content_encoding_unsupported",
                   "gzip bomb (128 MiB inflated)", head.size());
    expect_still_serving(s, ++i);
  }
}

TEST_F(ServerAbuseTest, HeaderFloodsAndInjectedLineBreaksAreRefused) {
  Server s({"--cors-origin", "*"});
  ASSERT_GT(s.port(), 0) << s.log();
  int i = 0;
  {
    std::string head = "GET /healthz HTTP/1.1\r\nHost: x\r\n";
    for (int k = 0; k < 100000; ++k) head += "X-H" + std::to_string(k) + ": v\r\n";
    head += "\r\n";
    const Outcome o = exchange(s.port(), bytes_of(head, 0));
    expect_refused(o, 431, "too_many_headers", "100k headers", 0);
    EXPECT_LT(o.sent_before_answer, kBodyBudget);
    expect_still_serving(s, ++i);
  }
  {
    const std::string head =
        "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(1 << 20, 'a') + "\r\n\r\n";
    const Outcome o = exchange(s.port(), bytes_of(head, 0));
    expect_refused(o, 431, "header_too_large", "1 MiB header line", 0);
    EXPECT_LT(o.sent_before_answer, kBodyBudget);
    expect_still_serving(s, ++i);
  }
  {
    // A request line without an end.
    const std::string head = "GET /" + std::string(1 << 20, 'a');
    const Outcome o = exchange(s.port(), bytes_of(head, 0));
    expect_refused(o, 414, "uri_too_long", "1 MiB request line", 0);
    EXPECT_LT(o.sent_before_answer, kBodyBudget);
    expect_still_serving(s, ++i);
  }
  struct Injection {
    std::string what, header;
  };
  for (const Injection& k :
       {Injection{"Idempotency-Key with %0d%0a", "Idempotency-Key: abc%0d%0aX-Injected: 1\r\n"},
        Injection{"Idempotency-Key with raw CR", "Idempotency-Key: abc\rX-Injected: 1\r\n"},
        Injection{"Idempotency-Key with raw LF", "Idempotency-Key: abc\nX-Injected: 1\r\n"},
        Injection{"Origin with %0d%0a (CORS *)", "Origin: http://a%0d%0aSet-Cookie: x=1\r\n"},
        Injection{"header with a NUL byte", std::string("X-A: a\0b\r\n", 10)},
        Injection{"obsolete line folding", "X-A: a\r\n  folded\r\n"}}) {
    const std::string head = kUploadHead + k.header + "Content-Length: 4000000\r\n\r\n";
    const Outcome o = exchange(s.port(), bytes_of(head, 4000000));
    expect_refused(o, 400, "bad_header", k.what, head.size());
    EXPECT_EQ(o.answer.find("\r\nX-Injected"), std::string::npos) << o.answer;
    EXPECT_EQ(o.answer.find("\r\nSet-Cookie"), std::string::npos) << o.answer;
    expect_still_serving(s, ++i);
  }
}

// The screen judges every request of a keep-alive connection, not only the first: pipelined
// requests are both answered, and a flood after a good request is refused like a first one.
TEST_F(ServerAbuseTest, EveryRequestOfAKeepAliveConnectionIsScreened) {
  Server s({});
  ASSERT_GT(s.port(), 0) << s.log();
  const std::string good = "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
  {
    const Outcome o = exchange(
        s.port(), bytes_of(good + good + "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 0));
    std::size_t answers = 0;
    for (auto at = o.answer.find("HTTP/1.1 200 OK"); at != std::string::npos;
         at = o.answer.find("HTTP/1.1 200", at + 1))
      ++answers;
    EXPECT_EQ(answers, 3u) << o.answer;
  }
  std::string flood = good + "GET /healthz HTTP/1.1\r\nHost: x\r\n";
  for (int k = 0; k < 100000; ++k) flood += "X-H" + std::to_string(k) + ": v\r\n";
  flood += "\r\n";
  const Outcome o = exchange(s.port(), bytes_of(flood, 0));
  EXPECT_EQ(o.answer.rfind("HTTP/1.1 200 OK", 0), 0u) << o.answer.substr(0, 200);
  EXPECT_NE(o.answer.find("HTTP/1.1 431 "), std::string::npos) << o.answer;
  EXPECT_NE(o.answer.find("\"code\":\"too_many_headers\""), std::string::npos);
  EXPECT_LT(o.sent_total, 256u * 1024) << "the server read the flood on a kept-alive connection";
  EXPECT_TRUE(o.ended);
  expect_still_serving(s, 1);
}

TEST_F(ServerAbuseTest, TwoHundredOverlappingRangesOnALevelAreRefused) {
  Server s({});
  ASSERT_GT(s.port(), 0) << s.log();
  auto c = s.client();
  auto u = c.Post("/v1/jobs?levels=1", read_bytes(pdemesh::test::sample_model()), "model/gltf-binary");
  ASSERT_TRUE(u);
  ASSERT_EQ(u->status, 202) << u->body;
  const std::string id = json::parse(u->body).value("id", "");
  std::string status;
  for (const double deadline = now_s() + 120;
       now_s() < deadline && status != "succeeded" && status != "failed";) {
    auto r = c.Get(("/v1/jobs/" + id).c_str());
    if (r) status = json::parse(r->body, nullptr, false).value("status", "");
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(status, "succeeded");
  std::string ranges = "bytes=0-";
  for (int k = 1; k < 200; ++k) ranges += "," + std::to_string(k) + "-";
  const std::string head =
      "GET /v1/jobs/" + id + "/levels/1 HTTP/1.1\r\nHost: x\r\nRange: " + ranges + "\r\n\r\n";
  const Outcome o = exchange(s.port(), bytes_of(head, 0));
  EXPECT_EQ(o.status, 416) << o.answer.substr(0, 400);
  EXPECT_EQ(o.content_type, "application/problem+json");
  EXPECT_EQ(o.problem.is_object() ? o.problem.value("code", "") : "", "range_not_satisfiable");
  EXPECT_LT(o.answer.size(), 4096u) << "a range flood must not multiply the level";
  std::printf("  200 overlapping ranges -> %d, %zu answer bytes\n", o.status, o.answer.size());
  // A single range still works.
  auto one = c.Get(("/v1/jobs/" + id + "/levels/1").c_str(), {{"Range", "bytes=0-9"}});
  ASSERT_TRUE(one);
  EXPECT_EQ(one->status, 206);
  EXPECT_EQ(one->body.size(), 10u);
  expect_still_serving(s, 1);
}

}  // namespace
