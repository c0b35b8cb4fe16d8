// Small helpers of the server: clocks, random ids, digests, durable file writes, JSON-lines logs.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace pdemesh::server {

std::int64_t now_ms();  // Unix epoch milliseconds (wall clock, for timestamps)
double monotonic_seconds();

// 32 lowercase hex digits from 128 bits of the kernel's CSPRNG (ids must not be guessable: a job
// id is the only thing that protects a job when no tokens are configured).
std::string random_id();
bool is_job_id(const std::string& text);

// SHA-256 as lowercase hex, incrementally.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void update(const void* data, std::size_t size);
  std::string hex_digest();

 private:
  void* ctx_;
};
std::string sha256_hex(const std::string& data);

// Writes `data` to `path` durably: temporary file in the same folder + fsync + rename + fsync of
// the folder, so after kill -9 or a power cut the path holds the old or the new content, never half.
bool write_file_atomic(const std::string& path, const std::string& data);
std::optional<std::string> read_file(const std::string& path, std::uint64_t max_bytes = 1ull << 32);
bool fsync_dir(const std::string& dir);

// One JSON object per line on stderr; `json_fields` is the object body without braces, already
// escaped (use json_string for values). Thread-safe, one write(2) per line.
void log_line(const std::string& type, const std::string& json_fields);
std::string json_string(const std::string& text);

}  // namespace pdemesh::server
