// @file finite.h
// @brief Counting NaN and Inf values in arrays, in parallel and deterministically.
//
// Used after every kernel of a step: a non-finite value stops the pass with an error that
// names the step and the kernel (issue: numerical faults are counted, then reported).
#pragma once

#include <cstddef>
#include <span>

namespace decant::kernels {

// Number of entries of `values` that are NaN or +-Inf. Parallel over blocks of
// `grain` entries when `threaded`; the count does not depend on the thread count.
std::size_t count_non_finite(std::span<const float> values, bool threaded = true,
                             std::size_t grain = 1 << 14);
std::size_t count_non_finite(std::span<const double> values, bool threaded = true,
                             std::size_t grain = 1 << 14);

}  // namespace decant::kernels
