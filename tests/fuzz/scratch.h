#pragma once
// The scratch directory of a fuzz target's process: $TMPDIR (or /tmp)
// /merlfit-fuzz-<pid>, made on first use, where inputs are written as files.

#include <cstdlib>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

inline const std::string& fuzz_scratch_dir()
{
    static const std::string dir = [] {
        const char* base = std::getenv("TMPDIR");
        std::string d = std::string(base && *base ? base : "/tmp") + "/merlfit-fuzz-"
            + std::to_string(getpid());
        mkdir(d.c_str(), 0700);
        return d;
    }();
    return dir;
}
