// TBB-backed implementation of raysift/core/parallel.h.
#include "raysift/core/parallel.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

namespace raysift {

void parallel_for(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body) {
    if (n == 0) return;
    if (grain == 0) grain = 1;
    size_t chunks = (n + grain - 1) / grain;
    if (chunks == 1) {
        body(0, n);
        return;
    }
    // simple_partitioner with a grain of one chunk: chunk boundaries are fixed
    // multiples of `grain`, independent of how many workers pick them up. A
    // context of its own, so every chunk runs even inside a cancelled task
    // group (the caller reads what the chunks wrote; see core/parallel_invoke.h).
    tbb::task_group_context own(tbb::task_group_context::isolated);
    tbb::parallel_for(
        tbb::blocked_range<size_t>(0, chunks, 1),
        [&](const tbb::blocked_range<size_t>& r) {
            for (size_t c = r.begin(); c != r.end(); ++c) body(c * grain, std::min(n, (c + 1) * grain));
        },
        tbb::simple_partitioner(), own);
}

void with_threads(unsigned threads, const std::function<void()>& fn) {
    if (threads == 0) {
        fn();
        return;
    }
    tbb::task_arena arena(static_cast<int>(threads));
    arena.execute(fn);
}

unsigned current_threads() { return static_cast<unsigned>(tbb::this_task_arena::max_concurrency()); }

}  // namespace raysift
