// The request-head screen in front of cpp-httplib 0.11.4 (Debian's compiled library: its limits are
// baked in). That library buffers header and request lines of any length, keeps any number of
// headers, URL-decodes header values (%0d%0a becomes CR LF), takes the first of duplicate
// Content-Length headers, reads a POST without one until EOF, and after a refusal keeps the
// connection and parses the unread body as further requests. The screen reads each request head
// with MSG_PEEK before the library does (this class runs each connection's keep-alive loop itself),
// answers the bad ones, and ends a connection whose body was refused once the answer is out.
#pragma once

#include <httplib.h>

#include <cstdint>

namespace pdemesh::server {

class GuardedServer : public httplib::Server {
 public:
  // Linux keeps the listen backlog of cpp-httplib (5) unless listen(2) is called again.
  void raise_backlog();
  // A request still arriving after 10 s must average this many bytes per second since its head
  // was complete, or it is cut off (0 = no minimum). Set before listening.
  void set_min_upload_rate(std::uint64_t bytes_per_second) { min_upload_rate_ = bytes_per_second; }

 private:
  bool process_and_close_socket(socket_t sock) override;
  std::uint64_t min_upload_rate_ = 0;
};

// From a handler: the request's body stopped arriving because it came slower than the minimum
// transfer rate (answer 408).
bool request_cut_for_slowness();

// From a handler: this answer refuses a request whose body is still unread, so the connection
// ends once the answer is written (announced with Connection: close).
void end_connection_after_answer(const httplib::Request& req);

}  // namespace pdemesh::server
