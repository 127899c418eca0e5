// The one way the kernels split a batch of samples over threads.
#pragma once

#include <algorithm>
#include <cstdint>
#include <exception>
#include <thread>
#include <vector>

namespace pd {

// Below this many samples per thread, one more thread costs more than it saves.
constexpr std::int64_t kMinChunk = 16;

// The number of chunks parallel_chunks makes of n samples for `threads` threads.
inline std::int64_t chunk_count(std::int64_t n, int threads) {
  return std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n / kMinChunk));
}

// fn(chunk, begin, end) over [0, n) split in contiguous chunks, one per thread (at most
// `threads`, at least kMinChunk samples each; one chunk runs in the calling thread).
// Every sample is computed alone, so the split changes no bit. The first exception
// of a chunk is rethrown after every thread has joined.
template <class Fn>
void parallel_chunks(std::int64_t n, int threads, Fn&& fn) {
  if (n <= 0) return;
  const std::int64_t t = chunk_count(n, threads);
  if (t == 1) {
    fn(std::int64_t(0), std::int64_t(0), n);
    return;
  }
  std::vector<std::exception_ptr> errors(t);
  std::vector<std::thread> workers;
  const std::int64_t chunk = (n + t - 1) / t;
  for (std::int64_t i = 0; i < t; ++i) {
    const std::int64_t b = i * chunk, e = std::min(n, b + chunk);
    workers.emplace_back([&, i, b, e] {
      try {
        if (b < e) fn(i, b, e);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    });
  }
  for (auto& w : workers) w.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

// fn(begin, end): parallel_chunks without the chunk's index.
template <class Fn>
void for_chunks(std::int64_t n, int threads, Fn&& fn) {
  parallel_chunks(n, threads,
                  [&](std::int64_t, std::int64_t b, std::int64_t e) { fn(b, e); });
}

}  // namespace pd
