/// \file memory.cpp
/// Memory limits of the process (memory.h).

#include "memory.h"

#include <algorithm>
#include <cstdio>
#include <sys/resource.h>
#include <unistd.h>

namespace merlfit {

namespace {

// Bytes mapped by this process now (VmSize of /proc/self/statm).
uint64_t mapped_bytes()
{
    unsigned long pages = 0;
    if (std::FILE* f = std::fopen("/proc/self/statm", "r")) {
        if (std::fscanf(f, "%lu", &pages) != 1)
            pages = 0;
        std::fclose(f);
    }
    return uint64_t(pages) * uint64_t(sysconf(_SC_PAGESIZE));
}

std::string gib(uint64_t bytes)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f", double(bytes) / double(1ull << 30));
    return buf;
}

} // namespace

uint64_t memory_available_bytes()
{
    uint64_t avail = uint64_t(sysconf(_SC_PHYS_PAGES)) * uint64_t(sysconf(_SC_PAGESIZE));
    struct rlimit rl;
    if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) {
        const uint64_t used = mapped_bytes();
        avail = std::min<uint64_t>(avail, rl.rlim_cur > used ? rl.rlim_cur - used : 0);
    }
    if (getrlimit(RLIMIT_DATA, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
        avail = std::min<uint64_t>(avail, rl.rlim_cur);
    return std::max<uint64_t>(avail, 1);
}

bool check_memory(uint64_t bytes, const std::string& what, std::string& error)
{
    const uint64_t avail = memory_available_bytes();
    if (bytes <= avail)
        return true;
    error = what + " needs about " + gib(bytes) + " GiB, more than the " + gib(avail)
        + " GiB this process may use (physical memory and ulimit -v)";
    return false;
}

uint64_t render_memory_bytes(std::size_t pixels, int quality, std::size_t brdfs)
{
    static const uint64_t per_pixel[] = {4500, 7500, 13000, 28000, 62000};
    const int q = std::min(std::max(quality, 0), 4);
    return uint64_t(pixels) * (per_pixel[q] + 12 * uint64_t(brdfs));
}

} // namespace merlfit
