/// \file cache_lock.cpp
/// Build locks of cache entries: flock(2) on "<kind>-<key>.lock" beside the
/// entry. flock locks belong to an open file description, so they exclude
/// threads of one process as well as other processes, and Linux maps them onto
/// NFS byte-range locks, so tasks on several nodes sharing a cache exclude each
/// other too. The kernel releases them when the holder dies.

#include "cache.h"

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <sys/file.h>
#include <sys/stat.h>
#include <thread>
#include <unistd.h>

namespace merlfit {

double cache_lock_timeout()
{
    const char* env = std::getenv("MERLFIT_CACHE_LOCK_TIMEOUT");
    if (env && *env) {
        char* end = nullptr;
        double v = std::strtod(env, &end);
        if (end && *end == '\0' && v >= 0 && v < 1e9)
            return v;
    }
    return 1800;
}

CacheLock::CacheLock(
    const std::string& dir, const std::string& kind, const std::string& key, double timeout_s)
{
    acquire(dir, kind, key, timeout_s);
}

CacheLock::~CacheLock() { release(); }

void CacheLock::release()
{
    if (m_fd >= 0)
        close(m_fd); // drops the lock
    m_fd = -1;
}

bool CacheLock::acquire(
    const std::string& dir, const std::string& kind, const std::string& key, double timeout_s)
{
    release();
    m_waited = 0;
    if (dir.empty() || kind.empty() || key.empty() || kind.find('/') != std::string::npos
        || key.find('/') != std::string::npos)
        return false;
    if (timeout_s < 0)
        timeout_s = cache_lock_timeout();
    const std::string path = dir + "/" + kind + "-" + key + ".lock";
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    using Clock = std::chrono::steady_clock;
    const auto start = Clock::now();
    auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
    int pause_ms = 5;
    for (;;) {
        int fd = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0666);
        if (fd < 0)
            return false; // unwritable directory: build without the lock
        if (flock(fd, LOCK_EX | LOCK_NB) == 0) {
            // Eviction may have unlinked the file between our open and the
            // lock; a lock on an unlinked file excludes nobody, so retry.
            struct stat held, named;
            if (fstat(fd, &held) == 0 && stat(path.c_str(), &named) == 0
                && held.st_ino == named.st_ino && held.st_dev == named.st_dev) {
                m_fd = fd;
                m_waited = elapsed();
                return true;
            }
            close(fd);
            continue;
        }
        const int err = errno;
        close(fd);
        if (err != EWOULDBLOCK && err != EINTR)
            return false; // no locks on this file system
        if (elapsed() >= timeout_s) {
            m_waited = elapsed();
            return false;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms));
        pause_ms = std::min(pause_ms * 2, 200);
    }
}

} // namespace merlfit
