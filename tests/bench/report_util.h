#pragma once
/// \file report_util.h
/// Small helpers of report_tradeoffs: wall clock, error norms, medians, the
/// Pareto front, float files, and running one measurement in a forked child so
/// that its peak RSS is its own.

#include <nlohmann/json.hpp>

#include <sys/resource.h>
#include <sys/time.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace report {

using Json = nlohmann::json;

/// Seconds since an arbitrary origin (steady clock).
inline double now_seconds()
{
    using namespace std::chrono;
    return duration<double>(steady_clock::now().time_since_epoch()).count();
}

/// Relative RMS difference sqrt(Σ(a-b)² / Σb²) in double; NaN if sizes differ
/// or the reference is all zero.
inline double relative_rms(const float* a, const float* b, std::size_t n)
{
    double num = 0, den = 0;
    for (std::size_t i = 0; i < n; ++i) {
        double d = double(a[i]) - double(b[i]);
        num += d * d;
        den += double(b[i]) * double(b[i]);
    }
    if (!(den > 0))
        return std::numeric_limits<double>::quiet_NaN();
    return std::sqrt(num / den);
}

inline double relative_rms(const std::vector<float>& a, const std::vector<float>& b)
{
    if (a.size() != b.size())
        return std::numeric_limits<double>::quiet_NaN();
    return relative_rms(a.data(), b.data(), a.size());
}

/// Median of finite values (NaN if none; a NaN input makes the result NaN so
/// that a failed measurement is never hidden).
inline double median(std::vector<double> v)
{
    if (v.empty())
        return std::numeric_limits<double>::quiet_NaN();
    for (double x : v)
        if (!std::isfinite(x))
            return std::numeric_limits<double>::quiet_NaN();
    std::sort(v.begin(), v.end());
    std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// Indices of the points not dominated in (cost, error): no other point is at
/// most as costly and at most as wrong with one of the two strictly smaller.
/// Points with a non-finite coordinate are never on the front.
inline std::vector<bool> pareto_front(
    const std::vector<double>& cost, const std::vector<double>& error)
{
    std::size_t n = cost.size();
    std::vector<bool> on(n, false);
    for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(cost[i]) || !std::isfinite(error[i]))
            continue;
        bool dominated = false;
        for (std::size_t j = 0; j < n && !dominated; ++j) {
            if (j == i || !std::isfinite(cost[j]) || !std::isfinite(error[j]))
                continue;
            bool no_worse = cost[j] <= cost[i] && error[j] <= error[i];
            bool better = cost[j] < cost[i] || error[j] < error[i];
            dominated = no_worse && better;
        }
        on[i] = !dominated;
    }
    return on;
}

/// Least-squares fit of log y = a + b log x over positive pairs; returns b
/// (the scaling exponent) and sets a. NaN with fewer than two points.
inline double fit_power_law(const std::vector<double>& x, const std::vector<double>& y, double& a)
{
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int n = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        if (!(x[i] > 0) || !(y[i] > 0))
            continue;
        double lx = std::log(x[i]), ly = std::log(y[i]);
        sx += lx, sy += ly, sxx += lx * lx, sxy += lx * ly;
        ++n;
    }
    a = std::numeric_limits<double>::quiet_NaN();
    if (n < 2 || std::fabs(n * sxx - sx * sx) < 1e-12)
        return std::numeric_limits<double>::quiet_NaN();
    double b = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    a = (sy - b * sx) / n;
    return b;
}

/// Writes raw little-endian floats; throws on failure (only used in children).
inline void write_floats(const std::string& path, const std::vector<float>& v)
{
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(float)));
    if (!f)
        throw std::runtime_error("cannot write \"" + path + "\"");
}

inline std::vector<float> read_floats(const std::string& path)
{
    std::ifstream f(path, std::ios::binary | std::ios::ate);
    if (!f)
        throw std::runtime_error("cannot read \"" + path + "\"");
    std::streamsize bytes = f.tellg();
    f.seekg(0);
    std::vector<float> v(std::size_t(bytes) / sizeof(float));
    f.read(reinterpret_cast<char*>(v.data()), std::streamsize(v.size() * sizeof(float)));
    if (!f)
        throw std::runtime_error("short read of \"" + path + "\"");
    return v;
}

inline void write_text(const std::string& path, const std::string& text)
{
    std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::binary);
        f << text;
        if (!f)
            throw std::runtime_error("cannot write \"" + tmp + "\"");
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0)
        throw std::runtime_error("cannot rename \"" + tmp + "\" to \"" + path + "\"");
}

inline std::string read_text(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot read \"" + path + "\"");
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

/// Peak resident set size of this process so far, MB (Linux reports KB).
inline double self_peak_rss_mb()
{
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_maxrss / 1024.0;
}

/// Current resident set size, MB (VmRSS of /proc/self/status), NaN if unknown.
inline double self_current_rss_mb()
{
    std::ifstream f("/proc/self/status");
    std::string line;
    while (std::getline(f, line))
        if (line.compare(0, 6, "VmRSS:") == 0)
            return std::atof(line.c_str() + 6) / 1024.0;
    return std::numeric_limits<double>::quiet_NaN();
}

/// What a measurement run in a child process gave back.
struct ChildResult {
    bool ok = false;
    std::string failure; ///< why it failed (exit status, signal, message)
    Json result; ///< what the child returned
    double child_peak_rss_mb = 0; ///< ru_maxrss of the child (whole life)
    double seconds = 0;
};

/// Runs `work` in a forked child (when `fork_child`), which returns a JSON value
/// or throws; the value comes back through `result_path`. The parent must not
/// have started any thread pool before (a forked child has only one thread).
inline ChildResult run_measurement(
    bool fork_child, const std::string& result_path, const std::function<Json()>& work)
{
    ChildResult r;
    double t0 = now_seconds();
    if (!fork_child) {
        try {
            r.result = work();
            r.ok = true;
        } catch (const std::exception& e) {
            r.failure = e.what();
        }
        r.child_peak_rss_mb = self_peak_rss_mb();
        r.seconds = now_seconds() - t0;
        return r;
    }
    std::fflush(stdout);
    std::fflush(stderr);
    std::remove(result_path.c_str());
    pid_t pid = fork();
    if (pid < 0) {
        r.failure = std::string("fork failed: ") + std::strerror(errno);
        return r;
    }
    if (pid == 0) {
        int code = 0;
        try {
            Json out = work();
            write_text(result_path, out.dump());
        } catch (const std::exception& e) {
            Json out = {{"error", e.what()}};
            try {
                write_text(result_path, out.dump());
            } catch (...) {
            }
            code = 1;
        }
        std::fflush(stderr);
        // _exit: no static destructors (OIIO's thread pool) in the child.
        _exit(code);
    }
    int status = 0;
    rusage ru{};
    if (wait4(pid, &status, 0, &ru) < 0) {
        r.failure = std::string("wait4 failed: ") + std::strerror(errno);
        return r;
    }
    r.seconds = now_seconds() - t0;
    r.child_peak_rss_mb = ru.ru_maxrss / 1024.0;
    Json out;
    try {
        out = Json::parse(read_text(result_path));
    } catch (const std::exception& e) {
        out = Json();
    }
    if (WIFSIGNALED(status)) {
        r.failure = "child killed by signal " + std::to_string(WTERMSIG(status)) + " ("
            + strsignal(WTERMSIG(status)) + ")";
    } else if (WEXITSTATUS(status) != 0) {
        r.failure = out.is_object() && out.contains("error")
            ? out["error"].get<std::string>()
            : "child exited with status " + std::to_string(WEXITSTATUS(status));
    } else if (out.is_null()) {
        r.failure = "child returned no result";
    } else {
        r.ok = true;
        r.result = std::move(out);
    }
    return r;
}

/// A finite double for JSON (nlohmann writes NaN as null, which a reader must
/// then treat as "not measured").
inline Json num(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

inline double get_num(const Json& j, const char* key)
{
    if (!j.is_object() || !j.contains(key) || !j[key].is_number())
        return std::numeric_limits<double>::quiet_NaN();
    return j[key].get<double>();
}

/// Checks of this file's arithmetic on cases with known answers; returns the
/// failures (run at start-up so that a broken report cannot pass).
inline std::vector<std::string> self_check()
{
    std::vector<std::string> bad;
    auto expect = [&](bool ok, const char* what) {
        if (!ok)
            bad.push_back(what);
    };
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::vector<bool> f = pareto_front({1, 2, 3, 4}, {4, 3, 5, 1});
    expect(f == std::vector<bool>({true, true, false, true}), "pareto_front: simple front");
    f = pareto_front({1, 1, 2}, {2, 2, 2});
    expect(f == std::vector<bool>({true, true, false}), "pareto_front: ties and a dominated point");
    f = pareto_front({nan, 1, 2}, {0.1, 1, nan});
    expect(f == std::vector<bool>({false, true, false}), "pareto_front: non-finite points");
    expect(median({3, 1, 2}) == 2 && median({4, 1, 3, 2}) == 2.5, "median");
    expect(std::isnan(median({1, nan, 2})) && std::isnan(median({})), "median of a failed value");
    double a = 0,
           b = fit_power_law({1, 2, 4, 8}, {3, 3 * std::pow(2, 1.5), 24, 3 * std::pow(8, 1.5)}, a);
    expect(std::fabs(b - 1.5) < 1e-12 && std::fabs(a - std::log(3.0)) < 1e-12, "fit_power_law");
    std::vector<float> x = {1, 2}, y = {2, 4};
    expect(relative_rms(x, x) == 0 && std::fabs(relative_rms(y, x) - 1) < 1e-12, "relative_rms");
    expect(
        std::isnan(relative_rms(x, std::vector<float>{0, 0})), "relative_rms of a zero reference");
    return bad;
}

} // namespace report
