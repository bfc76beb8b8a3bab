/// \file cache_limit.cpp
/// Size limit of a cache directory with least-recently-used eviction. A read
/// that hits sets the entry's modification time to now (cache_read), so the
/// modification time is the time of last use; after each write the oldest
/// entries go until the directory fits the limit.

#include "cache.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <dirent.h>
#include <fcntl.h>
#include <string>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

namespace merlfit {

namespace {

// UINT64_MAX: not set in this process.
std::atomic<uint64_t> g_limit{UINT64_MAX};

bool ends_with(const std::string& s, const char* suffix)
{
    const std::size_t n = std::char_traits<char>::length(suffix);
    return s.size() >= n && s.compare(s.size() - n, n, suffix) == 0;
}

// Removes the build lock of an evicted entry when nobody holds it (a holder
// that opened it before the unlink notices in CacheLock::acquire).
void remove_unheld_lock(const std::string& lock_path)
{
    int fd = open(lock_path.c_str(), O_RDWR | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0)
        return;
    if (flock(fd, LOCK_EX | LOCK_NB) == 0)
        unlink(lock_path.c_str());
    close(fd);
}

} // namespace

bool parse_byte_size(const std::string& text, uint64_t& bytes)
{
    if (text.empty() || !(std::isdigit((unsigned char)text[0]) || text[0] == '.'))
        return false;
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    std::string unit(end);
    if (ends_with(unit, "iB"))
        unit.resize(unit.size() - 2);
    else if (unit.size() == 2 && unit[1] == 'B')
        unit.resize(1);
    double scale = 1;
    if (unit == "K" || unit == "k")
        scale = 1024.0;
    else if (unit == "M")
        scale = 1024.0 * 1024;
    else if (unit == "G")
        scale = 1024.0 * 1024 * 1024;
    else if (unit == "T")
        scale = 1024.0 * 1024 * 1024 * 1024;
    else if (!unit.empty())
        return false;
    const double b = v * scale;
    if (!std::isfinite(b) || b < 0 || b >= 1.8e19)
        return false;
    bytes = uint64_t(std::llround(b));
    return true;
}

uint64_t cache_size_limit()
{
    const uint64_t set = g_limit.load();
    if (set != UINT64_MAX)
        return set;
    uint64_t v = 0;
    const char* env = std::getenv("MERLFIT_CACHE_LIMIT");
    if (env && *env && parse_byte_size(env, v))
        return v;
    return kDefaultCacheSizeLimit;
}

void set_cache_size_limit(uint64_t bytes) { g_limit.store(bytes == UINT64_MAX ? bytes - 1 : bytes); }

uint64_t cache_trim(const std::string& dir, uint64_t limit, const std::string& keep)
{
    struct Entry {
        std::string name;
        uint64_t bytes;
        struct timespec used;
    };
    std::vector<Entry> entries;
    uint64_t total = 0;
    DIR* d = opendir(dir.c_str());
    if (!d)
        return 0;
    const time_t now = std::time(nullptr);
    while (const dirent* e = readdir(d)) {
        const std::string name = e->d_name;
        const std::string path = dir + "/" + name;
        struct stat st;
        if (lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
            continue;
        if (name.find(".bin.tmp.") != std::string::npos || name.rfind(".mft-", 0) == 0) {
            // A write in progress renames its file within seconds; one an
            // hour old belongs to a killed task.
            if (now - st.st_mtime > 3600)
                unlink(path.c_str());
            continue;
        }
        if (!ends_with(name, ".bin"))
            continue;
        entries.push_back({name, uint64_t(st.st_size), st.st_mtim});
        total += uint64_t(st.st_size);
    }
    closedir(d);
    if (limit == 0 || total <= limit)
        return total;
    std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
        if (a.used.tv_sec != b.used.tv_sec)
            return a.used.tv_sec < b.used.tv_sec;
        if (a.used.tv_nsec != b.used.tv_nsec)
            return a.used.tv_nsec < b.used.tv_nsec;
        return a.name < b.name;
    });
    for (const Entry& e : entries) {
        if (total <= limit)
            break;
        if (e.name == keep)
            continue;
        const std::string path = dir + "/" + e.name;
        if (unlink(path.c_str()) == 0 || errno == ENOENT) {
            total -= e.bytes;
            remove_unheld_lock(path.substr(0, path.size() - 4) + ".lock");
        }
    }
    return total;
}

} // namespace merlfit
