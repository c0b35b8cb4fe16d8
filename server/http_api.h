// The HTTP surface of pdemesh-server (proto/openapi.yaml describes exactly this). Each request is
// parse -> authenticate -> validate -> job manager -> render; every error is problem+json with a
// stable code.
#pragma once

#include <cstdint>
#include <set>
#include <string>
#include <vector>

namespace httplib {
class Server;
}

namespace pdemesh::server {

class JobService;

struct ApiOptions {
  std::set<std::string> token_digests;    // SHA-256 hex of the accepted bearer tokens; empty = open
  std::vector<std::string> cors_origins;  // exact origins allowed to read responses; "*" = any
  std::string web_root;                   // web/ folder: its viewer/ at /viewer/ (empty: no viewer)
  std::uint64_t max_upload_bytes = 256ull << 20;
  bool test_hooks = false;
};

void install_api(httplib::Server& server, JobService& jobs, const ApiOptions& options);

}  // namespace pdemesh::server
