// The one threading primitive (lib/src/parallel.h) and the worker count.

#include "parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

using namespace merlfit;

TEST(Parallel, ThreadCountClampsAbsurdCounts)
{
    const int hw = std::max(1, int(std::thread::hardware_concurrency()));
    EXPECT_EQ(thread_count(0), hw);
    EXPECT_EQ(thread_count(-3), hw);
    EXPECT_EQ(thread_count(1), 1);
    EXPECT_EQ(thread_count(100000), 4 * hw);
    EXPECT_EQ(detail::worker_count(3, 100000), std::min(3, 4 * hw));
    EXPECT_EQ(detail::worker_count(0, 8), 1);
}

TEST(Parallel, EachIndexOnceWithWorkerIdsInRange)
{
    for (int nthreads : {1, 2, 7, 100000}) {
        const std::size_t n = 1000;
        std::vector<std::atomic<int>> hits(n);
        const int workers = detail::worker_count(n, nthreads);
        std::mutex m;
        std::set<int> ids;
        detail::parallel_for_each(n, nthreads, [&](std::size_t i, int worker) {
            hits[i]++;
            std::lock_guard<std::mutex> lock(m);
            ids.insert(worker);
        });
        for (std::size_t i = 0; i < n; ++i)
            ASSERT_EQ(hits[i].load(), 1) << "i=" << i << " nthreads=" << nthreads;
        EXPECT_GE(*ids.begin(), 0);
        EXPECT_LT(*ids.rbegin(), workers) << "nthreads=" << nthreads;
    }
}

TEST(Parallel, ChunksCoverTheRange)
{
    const std::size_t n = 1001;
    std::vector<std::atomic<int>> hits(n);
    detail::parallel_for_chunks(n, 64, 3, [&](std::size_t b, std::size_t e) {
        EXPECT_LE(e - b, 64u);
        for (std::size_t i = b; i < e; ++i)
            hits[i]++;
    });
    for (std::size_t i = 0; i < n; ++i)
        ASSERT_EQ(hits[i].load(), 1) << "i=" << i;
}
