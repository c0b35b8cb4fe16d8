#include "server/http_guard.h"

#include <errno.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "proto/wire.h"
#include "server/util.h"

namespace pdemesh::server {
namespace {

// Limits of one request head. A real client's head is well under 8 KiB; 100 fields is several
// times what browsers send.
constexpr std::size_t kMaxLine = 8 * 1024;
constexpr std::size_t kMaxHead = 64 * 1024;
constexpr int kMaxHeaders = 100;
constexpr int kMaxRangeParts = 16;
// The time a started head may take to arrive.
constexpr double kHeadSeconds = 10;
// After a refusal the server stops sending, then discards what the client still sends for a short
// while, so closing does not reset the connection before the client has read the answer (a client
// that writes its whole body first reads only then). Bounded in bytes and time.
constexpr std::uint64_t kLingerBytes = 64 * 1024;
constexpr std::uint64_t kLingerDeclaredMax = 8ull << 20;
constexpr double kLingerSeconds = 2;
// A client cut off for being slow gets a short linger only: a thousand of them at once must not
// hold a thousand threads for two seconds more.
constexpr double kSlowLingerSeconds = 0.2;

// Set by a handler that refuses a request with its body unread (same thread as the loop below).
thread_local bool t_end = false;
thread_local std::uint64_t t_end_linger = 0;
// Set when the current request was cut off for arriving slower than the minimum rate.
thread_local bool t_too_slow = false;
// A request (head and body) may take this long before the minimum transfer rate applies.
constexpr double kRateGraceSeconds = 10;

struct Refusal {
  int status = 400;
  std::string code;
  std::string detail;
};

struct Verdict {
  bool complete = false;
  std::optional<Refusal> refusal;
  std::string path = "/";
};

bool is_tchar(unsigned char c) {
  return std::isalnum(c) ||
         std::string_view("!#$%&'*+-.^_`|~").find(static_cast<char>(c)) != std::string_view::npos;
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  }
  return true;
}

// cpp-httplib URL-decodes every header value, so %0d%0a, %00 ... would reach the handlers (and any
// echoed header) as control characters.
bool has_encoded_control(std::string_view v) {
  for (std::size_t i = 0; i + 2 < v.size(); ++i) {
    if (v[i] != '%') continue;
    const char h = v[i + 1];
    const char l = static_cast<char>(std::tolower(static_cast<unsigned char>(v[i + 2])));
    if ((h == '0' || h == '1') && std::isxdigit(static_cast<unsigned char>(l))) return true;
    if (h == '7' && l == 'f') return true;
  }
  return false;
}

Verdict refuse(Verdict v, int status, const char* code, std::string detail) {
  v.refusal = Refusal{status, code, std::move(detail)};
  return v;
}

// Looks at the bytes of a request head received so far: a refusal as soon as one is certain, else
// complete once the blank line is there.
Verdict inspect(std::string_view d) {
  Verdict v;
  const auto eol = d.find('\n');
  if (eol == std::string_view::npos || eol + 1 > kMaxLine) {
    if (d.size() > kMaxLine || eol != std::string_view::npos)
      return refuse(v, 414, "uri_too_long", "the request line is longer than 8 KiB");
    return v;
  }
  const std::string_view line = d.substr(0, eol);
  if (line.empty() || line.back() != '\r')
    return refuse(v, 400, "bad_request", "the request line must end with CR LF");
  for (const char c : line.substr(0, line.size() - 1)) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      return refuse(v, 400, "bad_request", "the request line holds a control character");
  }
  const std::string_view method = line.substr(0, line.find(' '));
  const auto p0 = line.find(' ');
  const auto p1 = p0 == std::string_view::npos ? p0 : line.find(' ', p0 + 1);
  if (p1 != std::string_view::npos) {
    const std::string_view target = line.substr(p0 + 1, p1 - p0 - 1);
    v.path = std::string(target.substr(0, std::min(target.find('?'), std::size_t{200})));
  }

  int fields = 0, lengths = 0;
  bool chunked = false;
  std::string_view length;
  std::size_t pos = eol + 1;
  for (;;) {
    const auto end = d.find('\n', pos);
    if (end == std::string_view::npos) {
      if (d.size() - pos > kMaxLine)
        return refuse(v, 431, "header_too_large", "a header line is longer than 8 KiB");
      if (d.size() > kMaxHead)
        return refuse(v, 431, "header_too_large", "the request head is larger than 64 KiB");
      return v;
    }
    if (end + 1 > kMaxHead)
      return refuse(v, 431, "header_too_large", "the request head is larger than 64 KiB");
    if (end - pos + 1 > kMaxLine)
      return refuse(v, 431, "header_too_large", "a header line is longer than 8 KiB");
    if (end == pos || d[end - 1] != '\r')
      return refuse(v, 400, "bad_header", "a header line holds a bare LF (lines end with CR LF)");
    const std::string_view h = d.substr(pos, end - 1 - pos);
    pos = end + 1;
    if (h.empty()) break;
    if (++fields > kMaxHeaders) return refuse(v, 431, "too_many_headers", "more than 100 header fields");
    const auto colon = h.find(':');
    if (colon == 0 || colon == std::string_view::npos)
      return refuse(v, 400, "bad_header", "a header line is not name: value (folded lines are not accepted)");
    const std::string_view name = h.substr(0, colon);
    for (const char c : name) {
      if (!is_tchar(static_cast<unsigned char>(c)))
        return refuse(v, 400, "bad_header", "a header name holds a character a token cannot");
    }
    std::string_view value = h.substr(colon + 1);
    for (const char c : value) {
      const auto u = static_cast<unsigned char>(c);
      if ((u < 0x20 && c != '\t') || u == 0x7f)
        return refuse(v, 400, "bad_header", "a header value holds a control character (CR, LF, NUL ...)");
    }
    if (has_encoded_control(value))
      return refuse(v, 400, "bad_header", "a header value holds a percent-encoded control character");
    while (!value.empty() && (value.front() == ' ' || value.front() == '\t')) value.remove_prefix(1);
    while (!value.empty() && (value.back() == ' ' || value.back() == '\t')) value.remove_suffix(1);
    if (iequals(name, "Content-Length")) {
      ++lengths;
      length = value;
    } else if (iequals(name, "Transfer-Encoding")) {
      chunked = true;
    } else if (iequals(name, "Range")) {
      int parts = 1;
      for (const char c : value) parts += c == ',';
      if (parts > kMaxRangeParts || value.size() > 1024)
        return refuse(v, 416, "range_not_satisfiable", "only a single byte range is supported");
    }
  }
  v.complete = true;
  if (chunked && lengths > 0)
    return refuse(v, 400, "ambiguous_body_length",
                  "Content-Length and Transfer-Encoding together are refused");
  if (chunked)
    return refuse(v, 411, "chunked_upload_refused",
                  "Transfer-Encoding is not accepted; send the body with a Content-Length");
  if (lengths > 1) return refuse(v, 400, "duplicate_content_length", "more than one Content-Length header");
  if (lengths == 1 && (length.empty() || length.size() > 19 ||
                       length.find_first_not_of("0123456789") != std::string_view::npos))
    return refuse(v, 400, "bad_content_length", "the Content-Length header is not a number");
  if (lengths == 0 && (method == "POST" || method == "PUT" || method == "PATCH"))
    return refuse(v, 411, "length_required", "a request with a body needs a Content-Length header");
  return v;
}

bool send_all(int sock, const std::string& data) {
  std::size_t off = 0;
  const double deadline = monotonic_seconds() + 5;
  while (off < data.size() && monotonic_seconds() < deadline) {
    const ssize_t n = ::send(sock, data.data() + off, data.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      off += static_cast<std::size_t>(n);
    } else if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      pollfd p{sock, POLLOUT, 0};
      ::poll(&p, 1, 100);
    } else {
      return false;
    }
  }
  return off == data.size();
}

// Stops sending (FIN after the answer), then discards up to `budget` bytes until the client closes.
void linger(int sock, std::uint64_t budget, double seconds = kLingerSeconds) {
  ::shutdown(sock, SHUT_WR);
  char buf[16384];
  std::uint64_t seen = 0;
  const double deadline = monotonic_seconds() + seconds;
  while (seen < budget) {
    const double left = deadline - monotonic_seconds();
    if (left <= 0) break;
    pollfd p{sock, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left * 1000) + 1) <= 0) break;
    const ssize_t n = ::recv(sock, buf, sizeof buf, MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) break;
    if (n > 0) seen += static_cast<std::uint64_t>(n);
  }
}

const char* reason(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 408: return "Request Timeout";
    case 411: return "Length Required";
    case 414: return "URI Too Long";
    case 416: return "Range Not Satisfiable";
    case 431: return "Request Header Fields Too Large";
    default: return "Error";
  }
}

void answer(int sock, const Verdict& v, double linger_seconds = kLingerSeconds) {
  wire::Problem p;
  p.status = v.refusal->status;
  p.code = v.refusal->code;
  p.detail = v.refusal->detail;
  p.instance = v.path;
  const std::string body = wire::problem_json(p);
  std::string out =
      "HTTP/1.1 " + std::to_string(p.status) + " " + reason(p.status) +
      "\r\nContent-Type: " + wire::kProblemContentType +
      "\r\nContent-Length: " + std::to_string(body.size()) +
      "\r\nCache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n" + body;
  send_all(sock, out);
  log_line("access", "\"path\":" + json_string(v.path) + ",\"status\":" + std::to_string(p.status) +
                         ",\"code\":" + json_string(p.code) + ",\"refused_by\":\"head_screen\"");
  linger(sock, kLingerBytes, linger_seconds);
}

enum class Screen { pass, gone, refused };

// Waits for the next request head on `sock` and judges it from peeked bytes (nothing is consumed
// unless the head is refused).
Screen screen(int sock, std::string_view pending, double idle_seconds, const httplib::Server& server) {
  // Grown as a head needs it: a thousand idle or trickling connections must not hold 64 KiB each.
  thread_local std::string buf;
  if (pending.size() > kMaxHead) pending = pending.substr(0, kMaxHead + 1);
  if (buf.size() < std::max<std::size_t>(4096, pending.size() + 1))
    buf.resize(std::min(kMaxHead + 1, std::max<std::size_t>(4096, 2 * (pending.size() + 1))));
  pending.copy(buf.data(), pending.size());
  const double start = monotonic_seconds();
  double first_byte = 0;
  std::size_t have = 0;
  Screen result = Screen::pass;
  bool peer_closed = false;
  for (;;) {
    ssize_t n = 0;
    if (pending.size() < buf.size()) {
      n = ::recv(sock, buf.data() + pending.size(), buf.size() - pending.size(), MSG_PEEK | MSG_DONTWAIT);
      if (n == 0 && pending.empty()) break;  // EOF: the library sees it too
      if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) break;
      n = std::max<ssize_t>(n, 0);
    }
    n += static_cast<ssize_t>(pending.size());
    const double now = monotonic_seconds();
    if (static_cast<std::size_t>(n) == buf.size() && buf.size() < kMaxHead + 1) {
      buf.resize(std::min(kMaxHead + 1, 2 * buf.size()));  // more may be waiting: look again
      pending.copy(buf.data(), pending.size());
      continue;
    }
    if (n > 0) {
      if (first_byte == 0) first_byte = now;
      const Verdict v = inspect(std::string_view(buf.data(), static_cast<std::size_t>(n)));
      if (v.refusal) {
        answer(sock, v);
        result = Screen::refused;
        break;
      }
      if (v.complete) break;
      have = static_cast<std::size_t>(n);
    }
    // The client stopped sending in mid-head (judged after a last look at what came): the library
    // reads the rest and ends the connection.
    if (peer_closed) break;
    if (!server.is_running()) {
      result = Screen::gone;
      break;
    }
    if (have == 0 && now - start > idle_seconds) {
      result = Screen::gone;  // an idle keep-alive connection
      break;
    }
    if (have > 0 && now - first_byte > kHeadSeconds) {
      Verdict v;
      v.refusal = Refusal{408, "request_timeout", "the request head did not arrive in time"};
      answer(sock, v, kSlowLingerSeconds);
      result = Screen::refused;
      break;
    }
    // Woken only when more bytes than already seen are there; a short pause bounds the re-peeks
    // of a head that trickles in byte by byte.
    const int lowat = static_cast<int>(have - std::min(have, pending.size()) + 1);
    ::setsockopt(sock, SOL_SOCKET, SO_RCVLOWAT, &lowat, sizeof lowat);
    // Up to half a second (a stop is noticed that soon), less when a deadline comes first: a
    // thousand waiting connections must not wake the server ten times a second each.
    const double until = have == 0 ? start + idle_seconds : first_byte + kHeadSeconds;
    const int wait_ms = static_cast<int>(std::clamp((until - now) * 1000 + 1, 1.0, 500.0));
    pollfd p{sock, POLLIN | POLLRDHUP, 0};
    if (::poll(&p, 1, wait_ms) > 0 && (p.revents & (POLLRDHUP | POLLHUP | POLLERR))) peer_closed = true;
    if (have > 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const int one = 1;
  ::setsockopt(sock, SOL_SOCKET, SO_RCVLOWAT, &one, sizeof one);
  return result;
}

}  // namespace

void end_connection_after_answer(const httplib::Request& req) {
  // The Connection header makes cpp-httplib announce the close (the Request is not const underneath).
  const_cast<httplib::Request&>(req).set_header("Connection", "close");
  t_end = true;
  // A declared body up to kLingerDeclaredMax is taken after the answer, so a client that writes
  // all of it before reading still gets the answer.
  t_end_linger = kLingerBytes;
  const std::string cl = req.get_header_value("Content-Length");
  if (!cl.empty() && cl.size() <= 19 && cl.find_first_not_of("0123456789") == std::string::npos)
    t_end_linger = std::max(t_end_linger, std::min<std::uint64_t>(std::stoull(cl), kLingerDeclaredMax));
}

void GuardedServer::raise_backlog() { ::listen(svr_sock_, SOMAXCONN); }

bool request_cut_for_slowness() { return t_too_slow; }

namespace {

// cpp-httplib's socket stream with its timeouts; reads are buffered, and what is buffered beyond
// the current request is shown to the screen with the next head.
class GuardedStream : public httplib::Stream {
 public:
  GuardedStream(int sock, time_t read_sec, time_t read_usec, time_t write_sec, time_t write_usec,
                std::uint64_t min_rate)
      : sock_(sock),
        read_ms_(static_cast<int>(read_sec * 1000 + read_usec / 1000)),
        write_ms_(static_cast<int>(write_sec * 1000 + write_usec / 1000)),
        min_rate_(min_rate) {}

  // The minimum transfer rate is judged per request, from the moment its head was complete.
  void begin_request() {
    request_start_ = monotonic_seconds();
    request_bytes_ = 0;
  }

  bool is_readable() const override { return wait(POLLIN, read_ms_); }
  bool is_writable() const override { return wait(POLLOUT, write_ms_); }

  ssize_t read(char* ptr, std::size_t size) override {
    if (too_slow()) {
      t_too_slow = true;
      return -1;
    }
    const ssize_t n = buffered_read(ptr, size);
    if (n > 0) request_bytes_ += static_cast<std::uint64_t>(n);
    return n;
  }

  ssize_t buffered_read(char* ptr, std::size_t size) {
    if (off_ == buf_.size()) {
      buf_.clear();
      off_ = 0;
      if (size >= kFill) return receive(ptr, size);
      char tmp[kFill];
      const ssize_t n = receive(tmp, kFill);
      if (n <= 0) return n;
      buf_.assign(tmp, static_cast<std::size_t>(n));
    }
    const std::size_t n = std::min(size, buf_.size() - off_);
    std::memcpy(ptr, buf_.data() + off_, n);
    off_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    for (;;) {
      if (!is_writable()) return -1;
      const ssize_t n = ::send(sock_, ptr, size, MSG_NOSIGNAL);
      if (n < 0 && errno == EINTR) continue;
      return n;
    }
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { address(false, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { address(true, ip, port); }
  socket_t socket() const override { return sock_; }

  std::string_view pending() const { return std::string_view(buf_).substr(off_); }

 private:
  // cpp-httplib reads a body 4 KiB at a time; filling 64 KiB per recv, and polling only when
  // nothing is waiting, takes a 5 MB upload in ~80 system calls instead of ~2,500 (each costs
  // more in a virtual machine; issue 17, item 6).
  static constexpr std::size_t kFill = 64 * 1024;

  // Below the minimum average rate once the grace period is over (a body trickling in).
  bool too_slow() const {
    if (min_rate_ == 0 || request_start_ == 0) return false;
    const double elapsed = monotonic_seconds() - request_start_;
    return elapsed > kRateGraceSeconds &&
           static_cast<double>(request_bytes_) < elapsed * static_cast<double>(min_rate_);
  }

  bool wait(short events, int ms) const {
    pollfd p{sock_, events, 0};
    for (;;) {
      const int r = ::poll(&p, 1, ms);
      if (r < 0 && errno == EINTR) continue;
      return r > 0;
    }
  }

  ssize_t receive(char* ptr, std::size_t size) {
    for (;;) {
      const ssize_t ready = ::recv(sock_, ptr, size, MSG_DONTWAIT);
      if (ready >= 0) return ready;
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK) return -1;
      // Waits in steps, so that a trickle slower than the minimum rate is cut when it falls behind,
      // not only when a whole read timeout passes without a byte.
      bool readable = false;
      for (int waited = 0; waited < read_ms_ && !readable;) {
        const int step = std::min(read_ms_ - waited, 1000);
        readable = wait(POLLIN, step);
        waited += step;
        if (!readable && too_slow()) {
          t_too_slow = true;
          return -1;
        }
      }
      if (!readable) return -1;
      const ssize_t n = ::recv(sock_, ptr, size, 0);
      if (n < 0 && errno == EINTR) continue;
      return n;
    }
  }

  void address(bool local, std::string& ip, int& port) const {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    const int r = local ? ::getsockname(sock_, reinterpret_cast<sockaddr*>(&a), &len)
                        : ::getpeername(sock_, reinterpret_cast<sockaddr*>(&a), &len);
    if (r != 0) return;
    char text[INET6_ADDRSTRLEN] = {};
    if (a.ss_family == AF_INET) {
      const auto* in = reinterpret_cast<const sockaddr_in*>(&a);
      ::inet_ntop(AF_INET, &in->sin_addr, text, sizeof text);
      port = ntohs(in->sin_port);
    } else if (a.ss_family == AF_INET6) {
      const auto* in = reinterpret_cast<const sockaddr_in6*>(&a);
      ::inet_ntop(AF_INET6, &in->sin6_addr, text, sizeof text);
      port = ntohs(in->sin6_port);
    }
    ip = text;
  }

  int sock_;
  int read_ms_;
  int write_ms_;
  std::uint64_t min_rate_;
  double request_start_ = 0;
  std::uint64_t request_bytes_ = 0;
  std::string buf_;
  std::size_t off_ = 0;
};

}  // namespace

// cpp-httplib's own loop (keep-alive wait, then process_request, up to keep_alive_max_count_
// requests), with every head screened first and a refused body ending the connection.
bool GuardedServer::process_and_close_socket(socket_t sock) {
  GuardedStream strm(sock, read_timeout_sec_, read_timeout_usec_, write_timeout_sec_, write_timeout_usec_,
                     min_upload_rate_);
  bool ret = false;
  for (std::size_t count = keep_alive_max_count_; count > 0 && svr_sock_ != INVALID_SOCKET; --count) {
    if (screen(sock, strm.pending(), static_cast<double>(keep_alive_timeout_sec_), *this) != Screen::pass)
      break;
    t_end = false;
    t_too_slow = false;
    bool connection_closed = false;
    strm.begin_request();
    ret = process_request(strm, count == 1, connection_closed, nullptr);
    if (t_end) {
      t_end = false;
      linger(sock, t_end_linger, t_too_slow ? kSlowLingerSeconds : kLingerSeconds);
      break;
    }
    if (!ret || connection_closed) break;
  }
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ret;
}

}  // namespace pdemesh::server
