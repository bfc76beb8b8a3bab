// Large arrays in huge pages (lib/src/huge_pages.h): usable, aligned, and
// given back to the system when freed (a process fitting map after map must
// not keep them).

#include "huge_pages.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <unistd.h>
#include <vector>

using namespace merlfit;

namespace {

/// Resident bytes of this process now (/proc/self/statm); 0 when unknown.
std::size_t resident_bytes()
{
    std::size_t size = 0, resident = 0;
    if (std::FILE* f = std::fopen("/proc/self/statm", "r")) {
        if (std::fscanf(f, "%zu %zu", &size, &resident) != 2)
            resident = 0;
        std::fclose(f);
    }
    return resident * std::size_t(::sysconf(_SC_PAGESIZE));
}

} // namespace

TEST(HugePages, SmallAndLargeVectorsHoldTheirValuesThroughGrowth)
{
    detail::HugeVector<uint32_t> v;
    for (uint32_t k = 0; k < 3000000; ++k) // from malloc'd blocks into mapped ones
        v.push_back(k * 7u);
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(v.data()) % detail::kHugePage, 0u);
    for (uint32_t k = 0; k < v.size(); k += 4099)
        ASSERT_EQ(v[k], k * 7u);
    v.resize(10); // shrinking keeps the block; a copy gets a small one
    detail::HugeVector<uint32_t> small(v);
    EXPECT_EQ(small[9], 63u);
}

TEST(HugePages, FreedBlocksLeaveTheProcess)
{
    if (resident_bytes() == 0)
        GTEST_SKIP() << "no /proc/self/statm";
    // A freed 16 MB block raises malloc's threshold for mapping blocks of
    // their own: blocks of 12 MB would then come from its heap, and the small
    // block allocated after them would keep that heap from shrinking.
    std::free(std::malloc(16u << 20));
    const std::size_t before = resident_bytes();
    void* pin = nullptr;
    {
        std::vector<detail::HugeVector<char>> blocks(4);
        for (auto& b : blocks)
            b.assign(12u << 20, 1);
        pin = std::malloc(64);
        EXPECT_GE(resident_bytes(), before + (40u << 20));
    }
    EXPECT_LT(resident_bytes(), before + (8u << 20));
    std::free(pin);
}

TEST(HugePages, ReserveHugeOnlyReservesAnEmptyVector)
{
    std::vector<float> v;
    detail::reserve_huge(v, 1u << 20);
    EXPECT_TRUE(v.empty());
    EXPECT_GE(v.capacity(), 1u << 20);
    const float* at = v.data();
    v.assign(1u << 20, 2.0f); // fills the reserved block
    EXPECT_EQ(v.data(), at);
    detail::reserve_huge(v, 4u << 20); // not empty: left alone
    EXPECT_EQ(v.size(), 1u << 20);
    EXPECT_EQ(v.data(), at);
    EXPECT_EQ(std::accumulate(v.begin(), v.end(), 0.0), 2.0 * (1u << 20));
}
