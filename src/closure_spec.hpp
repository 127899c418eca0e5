// The closures as parallel_dyn.kernels.compiled.closure_spec hands them to the bindings
// (module.cpp, simulator_module.cpp, controller_bind.cpp): kinds (c), frames_a,
// frames_b (c) (frame ids, or column indices of a frame batch), E (c, 3, 2) row-major,
// r (c), B (c, 36); the one reading of that format into ClosureSpec (closures.hpp).
// And a task as kernels.compiled.task_parts hands it: (frame, rows, R_ref as 9
// numbers) per frame, read into TaskPart.
#pragma once

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <tuple>
#include <vector>

#include "closures.hpp"

namespace pd {

// The specs, and their total rows into *rows when not null. Throws
// std::invalid_argument on lengths that differ or an unknown kind (closure_rows). E and
// B must hold 6 c and 36 c numbers (the caller checks their shapes).
inline std::vector<ClosureSpec> closure_specs(const std::vector<int>& kinds,
                                              const std::vector<std::int64_t>& frames_a,
                                              const std::vector<std::int64_t>& frames_b,
                                              const double* E, const std::vector<int>& r,
                                              const double* B, std::int64_t* rows = nullptr) {
  const std::size_t c = kinds.size();
  if (frames_a.size() != c || frames_b.size() != c || r.size() != c)
    throw std::invalid_argument("kinds, frames_a, frames_b and r differ in length");
  std::vector<ClosureSpec> loops(c);
  std::int64_t m = 0;
  for (std::size_t i = 0; i < c; ++i) {
    loops[i].kind = kinds[i];
    loops[i].frame_a = frames_a[i];
    loops[i].frame_b = frames_b[i];
    for (int j = 0; j < 6; ++j) loops[i].E[j] = E[i * 6 + j];
    loops[i].r = r[i];
    for (int j = 0; j < 36; ++j) loops[i].B[j] = B[i * 36 + j];
    m += closure_rows(loops[i]);
  }
  if (rows) *rows = m;
  return loops;
}

using PartTuple = std::tuple<std::int64_t, std::vector<int>, std::vector<double>>;

// The parts; throws std::invalid_argument on a reference that is not 9 numbers.
inline std::vector<TaskPart> task_parts(const std::vector<PartTuple>& parts) {
  std::vector<TaskPart> out;
  for (const auto& [frame, rows, ref] : parts) {
    if (ref.size() != 9) throw std::invalid_argument("a task reference has 9 numbers");
    TaskPart part{frame, rows, {}};
    std::copy(ref.begin(), ref.end(), part.reference);
    out.push_back(part);
  }
  return out;
}

}  // namespace pd
