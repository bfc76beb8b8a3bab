#pragma once
/// \file file_util.h
/// Private file helpers (files.h is the public part): opening regular files
/// only, without blocking; bounded positional reads; the one atomic writer.

#include <merlfit/files.h>

#include <cstdint>
#include <cstdio>
#include <string>
#include <sys/stat.h>

namespace merlfit {

/// What `st` describes when it is not a regular file ("a directory", "a FIFO
/// (named pipe)", ...), or "" for a regular file.
std::string describe_file_type(const struct stat& st);

/// Opens a regular file read-only; -1 with `error` otherwise. Opened with
/// O_NONBLOCK so that a path swapped for a FIFO after the check cannot block,
/// then fstat-ed to close that race. `st` receives the open file's status.
int open_regular_file(
    const std::string& path, const std::string& func, struct stat& st, std::string& error);

/// Closes a descriptor at scope exit.
class FdCloser {
public:
    explicit FdCloser(int fd)
        : m_fd(fd)
    {
    }
    ~FdCloser();
    FdCloser(const FdCloser&) = delete;
    FdCloser& operator=(const FdCloser&) = delete;

private:
    int m_fd;
};

/// Reads exactly `bytes` bytes at `offset`; a short read (the file shrank
/// while being read) or an I/O error is an error naming the file.
bool pread_exact(int fd, void* data, std::size_t bytes, uint64_t offset, const std::string& path,
    const std::string& func, std::string& error);

/// write_file_atomic with a stdio body writing into the temporary file.
bool write_file_atomic_stdio(const std::string& path, const std::string& func,
    const std::function<bool(std::FILE*)>& body, std::string& error);

} // namespace merlfit
