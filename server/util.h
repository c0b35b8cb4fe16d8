// Small helpers of the server: clocks, random ids, digests, file reads, JSON-lines logs.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "core/atomic_file.h"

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

// Durable writes are core's write_file_atomic and sync_directory (core/atomic_file.h).
std::optional<std::string> read_file(const std::string& path, std::uint64_t max_bytes = 1ull << 32);

// Bytes an unprivileged writer may still add to the file system holding `dir` (statvfs), or
// nullopt when it cannot be asked.
std::optional<std::uint64_t> free_bytes(const std::string& dir);

// One JSON object per line on stderr; `json_fields` is the object body without braces, already
// escaped (use json_string for values). Thread-safe, one write(2) per line.
void log_line(const std::string& type, const std::string& json_fields);
std::string json_string(const std::string& text);

}  // namespace pdemesh::server
