// raysift's fork-join: tbb::parallel_invoke in a task group context of its
// own. A builder reads what its parallel calls wrote as soon as they return;
// run in the caller's context, a cancelled enclosing group (a sibling task
// that threw, or an application's own task group) would let them return
// without running, and the builder would read unwritten memory. Isolated,
// the calls always run; an exception thrown inside them still propagates.
#pragma once

#include <tbb/parallel_invoke.h>
#include <tbb/task_group.h>

namespace raysift {

template <class... Calls>
void parallel_invoke(const Calls&... calls) {
    tbb::task_group_context own(tbb::task_group_context::isolated);
    tbb::parallel_invoke(calls..., own);
}

}  // namespace raysift
