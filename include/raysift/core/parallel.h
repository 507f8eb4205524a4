// Parallel loops: one helper over TBB (as pbrt's ParallelFor), plus a scope
// that caps the worker count. Work is split into fixed chunks, so results
// written per index are the same for any thread count.
#pragma once

#include <cstddef>
#include <functional>

namespace raysift {

/// Calls body(begin, end) over [0, n) in chunks of `grain` indices, in
/// parallel. Each index belongs to exactly one chunk whatever the thread
/// count, and every chunk runs, also inside a cancelled TBB task group of
/// the caller's; an exception from the body propagates.
void parallel_for(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body);

/// Runs fn with at most `threads` workers (0 = every core) for all the
/// raysift and TBB parallel work inside it.
void with_threads(unsigned threads, const std::function<void()>& fn);

/// The number of workers the current scope may use.
unsigned current_threads();

}  // namespace raysift
