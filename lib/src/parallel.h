#pragma once
/// \file parallel.h
/// Private: the library's one threading primitive. Work runs on OIIO's thread
/// pool (shared with OIIO's own image operations) with an explicit worker
/// count: every stage takes its `nthreads` option through thread_count(), so
/// a caller's --threads reaches all of them and an absurd count is clamped.

#include <merlfit/merlfit.h>

#include <OpenImageIO/parallel.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>

namespace merlfit {
namespace detail {

/// Workers of a parallel_for_each over n items: min(n, thread_count(nthreads)), at least 1.
inline int worker_count(std::size_t n, int nthreads)
{
    return int(
        std::max<std::size_t>(1, std::min<std::size_t>(n, std::size_t(thread_count(nthreads)))));
}

/// Runs task(i, worker) for every i in [0, n) on worker_count(n, nthreads)
/// workers that pull indices in ascending order (uneven items balance
/// themselves); worker ∈ [0, worker_count) names the caller's scratch space,
/// used by one thread at a time.
template <class F> void parallel_for_each(std::size_t n, int nthreads, F&& task)
{
    const int workers = worker_count(n, nthreads);
    if (workers == 1) {
        for (std::size_t i = 0; i < n; ++i)
            task(i, 0);
        return;
    }
    std::atomic<std::size_t> next{0};
    OIIO::parallel_for(
        int64_t(0), int64_t(workers),
        [&](int64_t worker) {
            for (std::size_t i; (i = next.fetch_add(1)) < n;)
                task(i, int(worker));
        },
        OIIO::paropt(workers, OIIO::paropt::SplitDir::Y, 1));
}

/// Runs task(begin, end) over consecutive chunks [begin, end) of [0, n), each
/// at most `chunk` long, on up to thread_count(nthreads) threads.
template <class F>
void parallel_for_chunks(std::size_t n, std::size_t chunk, int nthreads, F&& task)
{
    chunk = std::max<std::size_t>(1, chunk);
    parallel_for_each((n + chunk - 1) / chunk, nthreads,
        [&](std::size_t c, int) { task(c * chunk, std::min(n, (c + 1) * chunk)); });
}

} // namespace detail
} // namespace merlfit
