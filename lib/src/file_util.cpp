/// \file file_util.cpp
/// Regular-file checks, non-blocking opens, bounded positional reads and the
/// one atomic writer of the library and its front ends.

#include "file_util.h"

#include <atomic>
#include <cerrno>
#include <climits>
#include <cstring>
#include <ctime>
#include <dirent.h>
#include <fcntl.h>
#include <map>
#include <mutex>
#include <signal.h>
#include <unistd.h>

namespace merlfit {

namespace {

std::string quoted(const std::string& func, const std::string& path)
{
    return func + " \"" + path + "\": ";
}

// Why stat/open failed, in words a user acts on.
std::string describe_errno(int err, const std::string& path)
{
    switch (err) {
    case ENOENT:
        return "no such file";
    case ENOTDIR:
        return "a component of the path is not a directory";
    case ELOOP:
        return "a symbolic link loop (or more than 40 links in a row)";
    case ENAMETOOLONG:
        return "name too long (" + std::to_string(path.size())
            + " bytes; a file name may have 255 bytes, a path " + std::to_string(PATH_MAX - 1)
            + ")";
    case EACCES:
        return "permission denied";
    default:
        return std::strerror(err);
    }
}

std::string dir_of(const std::string& path)
{
    std::size_t slash = path.find_last_of('/');
    if (slash == std::string::npos)
        return ".";
    if (slash == 0)
        return "/";
    return path.substr(0, slash);
}

// The file a write to `path` should replace: symbolic links are followed (a
// dangling link gives the file it names), so that the link survives.
bool resolve_write_target(const std::string& path, std::string& target, std::string& why)
{
    target = path;
    for (int hops = 0; hops < 40; ++hops) {
        struct stat st;
        if (lstat(target.c_str(), &st) != 0) {
            if (errno == ENOENT)
                return true;
            why = describe_errno(errno, target);
            return false;
        }
        if (!S_ISLNK(st.st_mode))
            return true;
        std::string link(PATH_MAX, '\0');
        ssize_t n = readlink(target.c_str(), &link[0], link.size());
        if (n < 0 || std::size_t(n) >= link.size()) {
            why = "cannot read the symbolic link \"" + target + "\"";
            return false;
        }
        link.resize(std::size_t(n));
        target = (link[0] == '/' || target.find('/') == std::string::npos)
            ? link
            : dir_of(target) + "/" + link;
    }
    why = describe_errno(ELOOP, path);
    return false;
}

// The file a write to `path` replaces (links followed), its status and
// whether it exists; false with `error` when it is not a regular file to
// replace or cannot be examined.
bool replace_target(const std::string& path, const std::string& func, std::string& target,
    struct stat& st, bool& exists, std::string& error)
{
    if (path.empty()) {
        error = func + ": empty file name";
        return false;
    }
    std::string why;
    if (!resolve_write_target(path, target, why)) {
        error = quoted(func, path) + why;
        return false;
    }
    exists = stat(target.c_str(), &st) == 0;
    if (!exists && errno != ENOENT)
        why = describe_errno(errno, target);
    else if (exists && !S_ISREG(st.st_mode))
        why = "is " + describe_file_type(st) + ", not a regular file to replace";
    if (why.empty())
        return true;
    error = quoted(func, path) + why;
    return false;
}

// Temporaries are ".mft-<host>-<pid>-<n>.tmp": short, so any legal target
// name works, and enough to tell whether the run that made one is gone.
constexpr char kTmpPrefix[] = ".mft-";
constexpr char kTmpSuffix[] = ".tmp";

unsigned host_tag()
{
    char host[256] = {0};
    gethostname(host, sizeof host - 1);
    unsigned h = 2166136261u; // FNV-1a
    for (const char* p = host; *p; ++p)
        h = (h ^ unsigned((unsigned char)*p)) * 16777619u;
    return h;
}

std::string temp_name(unsigned host, unsigned long counter)
{
    char buf[64];
    std::snprintf(
        buf, sizeof buf, "%s%08x-%ld-%lu%s", kTmpPrefix, host, long(getpid()), counter, kTmpSuffix);
    return buf;
}

// Removes temporaries of runs that were killed: made on this host by a
// process that no longer exists, or older than a day (any host).
void clean_stale_temporaries(const std::string& dir, unsigned host)
{
    DIR* d = opendir(dir.c_str());
    if (!d)
        return;
    const std::size_t np = sizeof kTmpPrefix - 1, ns = sizeof kTmpSuffix - 1;
    const time_t now = std::time(nullptr);
    while (dirent* e = readdir(d)) {
        const std::string n = e->d_name;
        if (n.size() <= np + ns || n.compare(0, np, kTmpPrefix) != 0
            || n.compare(n.size() - ns, ns, kTmpSuffix) != 0)
            continue;
        unsigned h = 0;
        long pid = 0;
        unsigned long count = 0;
        const bool parsed = std::sscanf(n.c_str() + np, "%8x-%ld-%lu", &h, &pid, &count) == 3;
        const std::string full = dir + "/" + n;
        bool stale = false;
        if (parsed && h == host && pid > 0 && pid != long(getpid()))
            stale = kill(pid_t(pid), 0) != 0 && errno == ESRCH;
        struct stat st;
        if (!stale && lstat(full.c_str(), &st) == 0 && S_ISREG(st.st_mode))
            stale = now - st.st_mtime > 24 * 3600;
        if (stale)
            unlink(full.c_str());
    }
    closedir(d);
}

/// Whether `dir` is due a sweep for stale temporaries: at a process's first
/// write into it, then at most once a minute. A sweep reads the whole
/// directory, and a batch writing each of thousands of outputs there read
/// it for every one (20 000 entries: 3.9 ms more per output, measured in
/// README.md); a long-lived process still sweeps now and then.
bool sweep_due(const std::string& dir)
{
    constexpr time_t kSweepInterval = 60;
    static std::mutex mu;
    static std::map<std::string, time_t> last;
    const time_t now = std::time(nullptr);
    std::lock_guard<std::mutex> lock(mu);
    auto [at, fresh] = last.try_emplace(dir, now);
    if (fresh)
        return true;
    if (now - at->second < kSweepInterval && now >= at->second)
        return false;
    at->second = now;
    return true;
}

} // namespace

std::string describe_file_type(const struct stat& st)
{
    if (S_ISREG(st.st_mode))
        return "";
    if (S_ISDIR(st.st_mode))
        return "a directory";
    if (S_ISFIFO(st.st_mode))
        return "a FIFO (named pipe)";
    if (S_ISCHR(st.st_mode))
        return "a character device";
    if (S_ISBLK(st.st_mode))
        return "a block device";
    if (S_ISSOCK(st.st_mode))
        return "a socket";
    return "not a regular file";
}

bool check_input_file(const std::string& path, const std::string& func, std::string& error)
{
    if (path.empty()) {
        error = func + ": empty file name";
        return false;
    }
    struct stat st;
    if (stat(path.c_str(), &st) != 0) {
        error = quoted(func, path) + describe_errno(errno, path);
        return false;
    }
    std::string what = describe_file_type(st);
    if (!what.empty()) {
        error = quoted(func, path) + "is " + what + ", not a regular file";
        return false;
    }
    return true;
}

int open_regular_file(
    const std::string& path, const std::string& func, struct stat& st, std::string& error)
{
    if (!check_input_file(path, func, error))
        return -1;
    int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        error = quoted(func, path) + "cannot open: " + describe_errno(errno, path);
        return -1;
    }
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        error = quoted(func, path) + "is " + describe_file_type(st) + ", not a regular file";
        ::close(fd);
        return -1;
    }
    return fd;
}

FdCloser::~FdCloser()
{
    if (m_fd >= 0)
        ::close(m_fd);
}

bool pread_exact(int fd, void* data, std::size_t bytes, uint64_t offset, const std::string& path,
    const std::string& func, std::string& error)
{
    char* p = static_cast<char*>(data);
    std::size_t done = 0;
    while (done < bytes) {
        ssize_t n = pread(fd, p + done, bytes - done, off_t(offset + done));
        if (n < 0 && errno == EINTR)
            continue;
        if (n < 0) {
            error = quoted(func, path) + "read error at byte " + std::to_string(offset + done)
                + ": " + std::strerror(errno);
            return false;
        }
        if (n == 0) {
            error = quoted(func, path) + "file ended at byte " + std::to_string(offset + done)
                + " while reading " + std::to_string(bytes) + " bytes at " + std::to_string(offset)
                + " (truncated while being read?)";
            return false;
        }
        done += std::size_t(n);
    }
    return true;
}

bool read_text_file(const std::string& path, const std::string& func, std::size_t max_bytes,
    std::string& content, std::string& error)
{
    struct stat st;
    int fd = open_regular_file(path, func, st, error);
    if (fd < 0)
        return false;
    FdCloser closer(fd);
    if (uint64_t(st.st_size) > max_bytes) {
        error = quoted(func, path) + "file has " + std::to_string(st.st_size)
            + " bytes, more than the " + std::to_string(max_bytes) + " allowed for it";
        return false;
    }
    content.assign(std::size_t(st.st_size), '\0');
    return pread_exact(fd, &content[0], content.size(), 0, path, func, error);
}

bool write_file_atomic(const std::string& path, const std::string& func,
    const std::function<bool(const std::string& tmp_path, std::string& why)>& write,
    std::string& error)
{
    std::string target, why;
    struct stat st;
    bool exists = false;
    if (!replace_target(path, func, target, st, exists, error))
        return false;
    auto fail = [&](const std::string& reason) {
        error = quoted(func, path) + reason;
        return false;
    };

    static std::atomic<unsigned long> counter{0};
    const unsigned host = host_tag();
    const std::string dir = dir_of(target);
    if (sweep_due(dir))
        clean_stale_temporaries(dir, host);
    std::string tmp;
    int fd = -1;
    for (int attempt = 0; attempt < 100 && fd < 0; ++attempt) {
        tmp = dir + "/" + temp_name(host, counter++);
        fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd < 0 && errno != EEXIST)
            return fail(
                "cannot create a temporary file in \"" + dir + "\": " + describe_errno(errno, tmp));
    }
    if (fd < 0)
        return fail("cannot create a temporary file in \"" + dir + "\"");
    ::close(fd);

    auto discard = [&](const std::string& reason) {
        unlink(tmp.c_str());
        return fail(reason);
    };
    if (!write(tmp, why))
        return discard(why.empty() ? "write failed" : why);
    fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return discard("the temporary file vanished: " + describe_errno(errno, tmp));
    bool synced = fsync(fd) == 0;
    int saved = errno;
    if (synced && exists)
        fchmod(fd, st.st_mode & 07777);
    ::close(fd);
    if (!synced)
        return discard(std::string("cannot sync the written data: ") + std::strerror(saved));
    if (std::rename(tmp.c_str(), target.c_str()) != 0)
        return discard(
            std::string("cannot rename the temporary file over it: ") + std::strerror(errno));
    int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
        fsync(dfd); // best effort: the rename survives a crash
        ::close(dfd);
    }
    return true;
}

bool write_file_atomic_stdio(const std::string& path, const std::string& func,
    const std::function<bool(std::FILE*)>& body, std::string& error)
{
    return write_file_atomic(
        path, func,
        [&](const std::string& tmp, std::string& why) {
            std::FILE* f = std::fopen(tmp.c_str(), "wb");
            if (!f) {
                why = std::string("cannot open the temporary file: ") + std::strerror(errno);
                return false;
            }
            errno = 0;
            bool ok = body(f);
            ok = std::fflush(f) == 0 && ok;
            int saved = errno;
            ok = std::fclose(f) == 0 && ok;
            if (!ok)
                why = std::string("write failed: ")
                    + (saved ? std::strerror(saved) : "short write");
            return ok;
        },
        error);
}

bool check_output_file(const std::string& path, const std::string& func, std::string& error)
{
    std::string target;
    struct stat st;
    bool exists = false;
    if (!replace_target(path, func, target, st, exists, error)) {
        // Under a plain file: said below as the directory that cannot be made.
        if (path.empty() || lstat(path.c_str(), &st) == 0 || errno != ENOTDIR)
            return false;
        target = path;
    }
    auto fail = [&](const std::string& why) {
        error = quoted(func, path) + why;
        return false;
    };
    // The nearest existing ancestor of the directory must be a writable
    // directory: the directory itself, or where the missing ones are made.
    const std::string dir = dir_of(target);
    std::string existing = dir;
    while (stat(existing.c_str(), &st) != 0) {
        if (errno != ENOENT && errno != ENOTDIR)
            return fail("cannot use directory \"" + dir + "\": " + describe_errno(errno, dir));
        const std::string up = dir_of(existing);
        if (up == existing)
            break;
        existing = up;
    }
    const bool made = existing != dir;
    if (!S_ISDIR(st.st_mode))
        return fail(
            "cannot create directory \"" + dir + "\": \"" + existing + "\" is not a directory");
    if (access(existing.c_str(), W_OK | X_OK) != 0)
        return fail((made ? "cannot create directory \"" + dir + "\": "
                          : "cannot write in \"" + dir + "\": ")
            + describe_errno(errno, existing));
    return true;
}

} // namespace merlfit
