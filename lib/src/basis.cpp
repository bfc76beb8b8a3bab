/// \file basis.cpp
/// Basis sources: MERL files (a directory or a list file), tables in memory,
/// the procedural synthetic database (synth.cpp), and exclusion of materials.
///
/// File bases read only the requested bins, through pread of bounded windows
/// (a file truncated while being read is an error, not a fault), so no
/// material is ever held in double precision; the page cache is shared by all
/// threads gathering from the same file.
///
/// Digests (XXH3-128, cache.h):
///  - files: per material its name, file size, modification time (ns) and the
///    first and last 64 KiB of content (header and the start of R, the end of
///    B), in basis order. Cheap at open time and changes with any rewrite that
///    touches the size, the time stamp or either end of the file.
///  - builtin: the generator version string, the count and the material list.
///  - tables in memory: every value of every table.
///  - exclusion: the digest of the full basis and the kept names.

#include <merlfit/basis.h>

#include <OpenImageIO/strutil.h>

#include "basis_nbrdf.h"
#include "basis_subset.h"
#include "cache.h"
#include "file_util.h"
#include "merl_file.h"
#include "simd4.h"
#include "synth.h"

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <dirent.h>
#include <fcntl.h>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <sys/stat.h>
#include <unistd.h>

namespace merlfit {

namespace {

/// A double of a MERL file (little-endian) as this machine's double.
inline double file_double(double v)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    uint64_t u;
    std::memcpy(&u, &v, sizeof u);
    u = __builtin_bswap64(u);
    std::memcpy(&v, &u, sizeof v);
#endif
    return v;
}

/// The value of one bin, scaled by k into a float (missing values, < 0,
/// become −1); `bad` gains 1 when it is NaN, infinite or beyond float.
inline float convert_value(double v, double k, int& bad)
{
    const double p = v * k;
    bad |= !(v < 0 ? v > -HUGE_VAL : p <= FLT_MAX);
    return v < 0 ? -1.0f : float(p);
}

/// The values of n non-decreasing bins from a window of file doubles that starts
/// at bin b0, scaled by k into floats (missing values, < 0, become −1),
/// branch-free; true when one is NaN, infinite or beyond float. Four bins at
/// a time, loaded at once where they are consecutive (most runs of a render
/// are), with convert_value's floats. Not inlined into the gather, so that
/// its loop keeps everything in registers (inlined, it reloaded its
/// pointers from the stack every bin).
__attribute__((noinline)) bool convert_run(const double* __restrict window, uint32_t b0,
    const uint32_t* __restrict bins, std::size_t n, double k, float* __restrict out)
{
    using detail::Double4;
    typedef int64_t Long4 __attribute__((vector_size(32)));
    const Double4 scale = {k, k, k, k}, zero = {};
    const Double4 lowest = zero - HUGE_VAL, highest = zero + FLT_MAX, missing = zero - 1.0;
    Long4 bad4 = {};
    std::size_t q = 0;
#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_BIG_ENDIAN__
    for (; q + 4 <= n; q += 4) {
        const double* at = window + (bins[q] - b0);
        Double4 v;
        // Each one step on (a span of 3 alone lets a repeat hide a gap:
        // b, b, b + 2, b + 3).
        if (bins[q + 1] == bins[q] + 1 && bins[q + 2] == bins[q] + 2 && bins[q + 3] == bins[q] + 3)
            std::memcpy(&v, at, sizeof v);
        else
            v = Double4{
                *at, window[bins[q + 1] - b0], window[bins[q + 2] - b0], window[bins[q + 3] - b0]};
        const Double4 p = v * scale;
        const Long4 negative = v < zero;
        bad4 |= (negative & ~(v > lowest)) | (~negative & ~(p <= highest));
        detail::store4(out + q, negative ? missing : p);
    }
#endif
    int bad = (bad4[0] | bad4[1] | bad4[2] | bad4[3]) != 0;
    for (; q < n; ++q)
        out[q] = convert_value(file_double(window[bins[q] - b0]), k, bad);
    return bad != 0;
}

/// Whether bins are in non-decreasing order: one pass without an early exit,
/// so that it vectorises (a whole table's bins are tested at every gather).
bool ascending(const uint32_t* bins, std::size_t n)
{
    unsigned descents = 0;
    for (std::size_t k = 1; k < n; ++k)
        descents |= unsigned(bins[k] < bins[k - 1]);
    return descents == 0;
}

std::string file_stem(const std::string& path)
{
    std::string s = path;
    std::size_t slash = s.find_last_of('/');
    if (slash != std::string::npos)
        s = s.substr(slash + 1);
    std::size_t dot = s.rfind('.');
    if (dot != std::string::npos && dot > 0)
        s = s.substr(0, dot);
    return s;
}

bool ends_with(const std::string& s, const std::string& suffix)
{
    return s.size() >= suffix.size()
        && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string trim(const std::string& s)
{
    std::size_t b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos)
        return {};
    std::size_t e = s.find_last_not_of(" \t\r\n");
    return s.substr(b, e - b + 1);
}

// ---------------------------------------------------------------------------

class TableBasis final : public Basis {
public:
    explicit TableBasis(std::vector<MerlTable> tables)
        : m_tables(std::move(tables))
    {
        Digest d;
        d.update(std::string("merlfit-tables-1"));
        for (const MerlTable& t : m_tables) {
            m_names.push_back(t.name);
            d.update(t.name);
            d.update_int(int64_t(t.rgb.size()));
            d.update(t.rgb.data(), t.rgb.size() * sizeof(double));
        }
        m_digest = d.hex();
        m_source = "memory";
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (!check_material(m, error))
            return false;
        const MerlTable& t = m_tables[m];
        if (t.rgb.size() != 3 * kMerlBins) {
            error = "Basis::gather: table \"" + t.name + "\" has " + std::to_string(t.rgb.size())
                + " values, expected " + std::to_string(3 * kMerlBins);
            return false;
        }
        for (int c = 0; c < 3; ++c) {
            const double* src = t.rgb.data() + std::size_t(c) * kMerlBins;
            float* dst = out + std::size_t(c) * nbins;
            for (std::size_t k = 0; k < nbins; ++k) {
                uint32_t b = bins[k];
                if (b >= kMerlBins) {
                    error = "Basis::gather: bin " + std::to_string(b) + " out of range";
                    return false;
                }
                double v = src[b];
                dst[k] = v < 0 ? -1.0f : float(v);
            }
        }
        return true;
    }

private:
    std::vector<MerlTable> m_tables;
};

// ---------------------------------------------------------------------------

/// Opens a MERL file and checks its 12-byte header and size; the descriptor
/// or -1 with `error`.
int open_merl_file(const std::string& path, const char* func, struct stat& st, std::string& error)
{
    int fd = open_regular_file(path, func, st, error);
    if (fd < 0)
        return -1;
    bool ok = true;
    if (st.st_size < 12) {
        error = std::string(func) + " \"" + path + "\": file has " + std::to_string(st.st_size)
            + " bytes, shorter than the 12-byte header";
        ok = false;
    } else {
        int32_t dims[3];
        ok = pread_exact(fd, dims, sizeof dims, 0, path, func, error)
            && merl_check_header(path, func, dims, uint64_t(st.st_size), error);
    }
    if (!ok) {
        ::close(fd);
        return -1;
    }
    return fd;
}

class FileBasis final : public Basis {
public:
    bool init(const std::string& source, std::vector<std::string> paths, std::string& error)
    {
        m_source = source;
        m_paths = std::move(paths);
        Digest d;
        d.update(std::string("merlfit-files-1"));
        std::set<std::string> seen;
        std::vector<char> buf(64 * 1024);
        for (const std::string& p : m_paths) {
            struct stat st;
            int fd = open_merl_file(p, "Basis::open", st, error);
            if (fd < 0)
                return false;
            FdCloser closer(fd);
            std::string name = file_stem(p);
            if (!seen.insert(name).second) {
                error = "Basis::open \"" + source + "\": two files give the material name \"" + name
                    + "\" (the second is \"" + p + "\")";
                return false;
            }
            m_names.push_back(name);
            d.update(name);
            d.update_int(int64_t(st.st_size));
            d.update_int(int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec);
            ssize_t n1 = pread(fd, buf.data(), buf.size(), 0);
            if (n1 > 0)
                d.update(buf.data(), std::size_t(n1));
            ssize_t n2 = pread(fd, buf.data(), buf.size(), off_t(st.st_size) - off_t(buf.size()));
            if (n2 > 0)
                d.update(buf.data(), std::size_t(n2));
            if (n1 < 0 || n2 < 0) {
                error = "Basis::open \"" + p + "\": read error: " + std::strerror(errno);
                return false;
            }
        }
        m_digest = d.hex();
        m_open.resize(std::min(m_paths.size(), kKeptOpen));
        for (std::unique_ptr<OpenFile>& f : m_open)
            f = std::make_unique<OpenFile>();
        return true;
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (!check_material(m, error))
            return false;
        const std::string& path = m_paths[m];
        const int fd = material_fd(m, error);
        if (fd < 0)
            return false;
        FdCloser closer(m < m_open.size() ? -1 : fd); // closes a file not kept open
        // Bins in increasing order (callers usually pass them so): others are
        // read in sorted order into a scratch copy, then put in place.
        const uint32_t* sorted = bins;
        float* dst = out;
        std::vector<uint32_t> order, sorted_bins;
        std::vector<float> scratch;
        if (!ascending(bins, nbins)) {
            order.resize(nbins);
            for (std::size_t k = 0; k < nbins; ++k)
                order[k] = uint32_t(k);
            std::sort(order.begin(), order.end(),
                [&](uint32_t a, uint32_t b) { return bins[a] < bins[b]; });
            sorted_bins.resize(nbins);
            for (std::size_t k = 0; k < nbins; ++k)
                sorted_bins[k] = bins[order[k]];
            scratch.resize(3 * nbins);
            sorted = sorted_bins.data();
            dst = scratch.data();
        }
        if (nbins && sorted[nbins - 1] >= kMerlBins) {
            error = "Basis::gather: bin " + std::to_string(sorted[nbins - 1]) + " out of range";
            return false;
        }
        // One read covers a run of bins less than 16 KiB apart within a
        // 512 KiB window: a system call costs microseconds in a virtual
        // machine, as much as copying several pages. The basis images'
        // gather took 0.388 s with these, 0.410 s with gaps of 4 KiB and
        // 0.39–0.40 s in 256 KiB windows (bench_transport, files); gaps of
        // 1 KiB doubled it. The runs are the same in the three channels' planes.
        constexpr std::size_t kWindow = 65536, kGap = 2048;
        // Per thread, reused: a gather of a render's chunk of bins is short,
        // and a fresh window was zeroed at every call.
        thread_local std::vector<std::size_t> run_end; // one past each run's last bin
        thread_local std::vector<double> window;
        run_end.clear();
        std::size_t widest = 0;
        constexpr std::size_t kStride = 64; // bins a dense run takes in one step
        for (std::size_t i = 0; i < nbins;) {
            const uint32_t b0 = sorted[i];
            std::size_t j = i + 1;
            while (j < nbins) {
                // kStride bins spanning at most kGap past the last one taken
                // have no gap wider than kGap: they join at once (the same
                // runs as bin by bin, without a test per bin of a dense run).
                const std::size_t e = j + kStride - 1;
                if (e < nbins && sorted[e] - sorted[j - 1] <= kGap && sorted[e] < b0 + kWindow) {
                    j = e + 1;
                    continue;
                }
                if (sorted[j] >= b0 + kWindow || sorted[j] - sorted[j - 1] > kGap)
                    break;
                ++j;
            }
            run_end.push_back(j);
            widest = std::max<std::size_t>(widest, sorted[j - 1] - b0 + 1);
            i = j;
        }
        if (window.size() < widest)
            window.resize(widest);
        for (int c = 0; c < 3; ++c) {
            const uint64_t plane = 12 + uint64_t(c) * kMerlBins * sizeof(double);
            const double k = kMerlScale[c];
            float* plane_out = dst + std::size_t(c) * nbins;
            std::size_t i = 0;
            for (const std::size_t j : run_end) {
                const uint32_t b0 = sorted[i];
                const std::size_t span = sorted[j - 1] - b0 + 1;
                if (!pread_exact(fd, window.data(), span * sizeof(double),
                        plane + uint64_t(b0) * sizeof(double), path, "Basis::gather", error))
                    return false;
                // A bad value is looked for again only when the run has one.
                if (convert_run(window.data(), b0, sorted + i, j - i, k, plane_out + i))
                    for (std::size_t q = i; q < j; ++q) {
                        const double v = file_double(window[sorted[q] - b0]);
                        int bad = 0;
                        convert_value(v, k, bad);
                        if (bad) {
                            error = "Basis::gather \"" + path
                                + "\": " + merl_check_value(c, sorted[q], v);
                            return false;
                        }
                    }
                i = j;
            }
        }
        for (int c = 0; c < 3 && !order.empty(); ++c)
            for (std::size_t q = 0; q < nbins; ++q)
                out[std::size_t(c) * nbins + order[q]] = scratch[std::size_t(c) * nbins + q];
        return true;
    }

    /// 2 KB of a channel's plane: measured in render_mixture.cpp.
    uint32_t bins_per_read(std::size_t) const override { return 256; }

    ~FileBasis() override
    {
        for (const std::unique_ptr<OpenFile>& f : m_open)
            if (f->fd >= 0)
                ::close(f->fd);
    }

private:
    /// A material's file, opened and checked (regular, MERL header, size) at
    /// its first gather and kept open: the basis images gather each material
    /// about 50 times (two parts of each range of bins), and opening,
    /// checking and closing it every time cost more system calls than the
    /// reads. Reads go through pread, so a
    /// file truncated meanwhile is an error, where a memory map would fault;
    /// a file replaced meanwhile is still read whole from the one opened.
    struct OpenFile {
        std::mutex mu;
        int fd = -1;
    };

    /// At most this many files are kept open (a process has about a thousand
    /// descriptors); materials past it are opened at each gather.
    static constexpr std::size_t kKeptOpen = 256;

    int material_fd(std::size_t m, std::string& error) const
    {
        struct stat st;
        if (m >= m_open.size())
            return open_merl_file(m_paths[m], "Basis::gather", st, error);
        OpenFile& f = *m_open[m];
        std::lock_guard<std::mutex> lock(f.mu);
        if (f.fd < 0)
            f.fd = open_merl_file(m_paths[m], "Basis::gather", st, error);
        return f.fd;
    }

    std::vector<std::string> m_paths;
    std::vector<std::unique_ptr<OpenFile>> m_open;
};

// ---------------------------------------------------------------------------

/// A basis with some materials of another one dropped.
class SubsetBasis final : public Basis {
public:
    SubsetBasis(std::shared_ptr<const Basis> inner, std::vector<std::size_t> keep)
        : m_inner(std::move(inner))
        , m_keep(std::move(keep))
    {
        Digest d;
        d.update(std::string("merlfit-subset-1"));
        d.update(m_inner->digest());
        for (std::size_t i : m_keep) {
            m_names.push_back(m_inner->names()[i]);
            d.update(m_names.back());
        }
        m_digest = d.hex();
        m_source = m_inner->source();
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (!check_material(m, error))
            return false;
        return m_inner->gather(m_keep[m], bins, nbins, out, error);
    }

    uint32_t bins_per_read(std::size_t m) const override
    {
        return m < m_keep.size() ? m_inner->bins_per_read(m_keep[m]) : 1;
    }

    const Basis* subset_of(std::vector<std::size_t>& kept) const override
    {
        kept = m_keep;
        return m_inner.get();
    }

private:
    std::shared_ptr<const Basis> m_inner;
    std::vector<std::size_t> m_keep;
};

/// Materials of several bases in order (a list file mixing MERL files,
/// neural-BRDF weight files and builtin or nbrdf sources).
class MixedBasis final : public Basis {
public:
    bool init(const std::string& source,
        std::vector<std::pair<std::shared_ptr<Basis>, std::size_t>> entries, std::string& error)
    {
        m_entries = std::move(entries);
        m_source = source;
        Digest d;
        d.update(std::string("merlfit-mixed-1"));
        std::set<std::string> seen;
        for (const auto& [b, i] : m_entries) {
            const std::string& name = b->names()[i];
            if (!seen.insert(name).second) {
                error = "Basis::open \"" + source + "\": two entries give the material name \""
                    + name + "\"";
                return false;
            }
            m_names.push_back(name);
            d.update(b->digest());
            d.update_int(int64_t(i));
        }
        m_digest = d.hex();
        return true;
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        return check_material(m, error)
            && m_entries[m].first->gather(m_entries[m].second, bins, nbins, out, error);
    }

    uint32_t bins_per_read(std::size_t m) const override
    {
        return m < m_entries.size() ? m_entries[m].first->bins_per_read(m_entries[m].second) : 1;
    }

private:
    std::vector<std::pair<std::shared_ptr<Basis>, std::size_t>> m_entries;
};

std::string list_some(const std::vector<std::string>& names)
{
    std::string s;
    std::size_t n = std::min<std::size_t>(names.size(), 6);
    for (std::size_t i = 0; i < n; ++i)
        s += (i ? ", " : "") + names[i];
    if (names.size() > n)
        s += ", ... (" + std::to_string(names.size()) + " materials)";
    return s;
}

bool list_directory(const std::string& dir, std::vector<std::string>& paths, std::string& error)
{
    DIR* d = opendir(dir.c_str());
    if (!d) {
        error = "Basis::open \"" + dir + "\": cannot read directory: " + std::strerror(errno);
        return false;
    }
    std::vector<std::string> files;
    while (dirent* e = readdir(d)) {
        std::string n = e->d_name;
        if (n.size() > 7 && ends_with(n, ".binary") && n[0] != '.')
            files.push_back(n);
    }
    closedir(d);
    std::sort(files.begin(), files.end());
    std::string prefix = ends_with(dir, "/") ? dir : dir + "/";
    for (const std::string& f : files)
        paths.push_back(prefix + f);
    return true;
}

bool read_list_file(const std::string& list, std::vector<std::string>& paths, std::string& error)
{
    std::string text;
    if (!read_text_file(list, "Basis::open", 64u << 20, text, error))
        return false;
    std::istringstream in(text);
    std::string base;
    std::size_t slash = list.find_last_of('/');
    if (slash != std::string::npos)
        base = list.substr(0, slash + 1);
    std::string line;
    int lineno = 0;
    while (std::getline(in, line)) {
        ++lineno;
        std::size_t hash = line.find('#');
        if (hash != std::string::npos)
            line = line.substr(0, hash);
        line = trim(line);
        if (line.empty())
            continue;
        // Basis sources stay as they are (an nbrdf directory is relative to the list).
        if (line.compare(0, 8, "builtin:") == 0)
            paths.push_back(line);
        else if (line.compare(0, 6, "nbrdf:") == 0)
            paths.push_back(
                line.size() > 6 && line[6] == '/' ? line : "nbrdf:" + base + line.substr(6));
        else
            paths.push_back(line[0] == '/' ? line : base + line);
    }
    // A binary file given as a list (e.g. a MERL file without .binary) would
    // give garbage lines; the per-file checks below then name the first one.
    return true;
}

/// True for a list entry that is not a MERL file path: a basis source
/// (builtin:…, nbrdf:DIR) or a neural-BRDF weight file.
bool is_mixed_entry(const std::string& e)
{
    return e.compare(0, 8, "builtin:") == 0 || e.compare(0, 6, "nbrdf:") == 0
        || ends_with(e, ".f32");
}

/// A list file's entries in order: MERL files, *.f32 weight files, whole
/// sources (builtin:synth[:count=N], nbrdf:DIR) and single synthetic
/// materials (builtin:synth:NAME).
std::shared_ptr<Basis> open_mixed(
    const std::string& spec, const std::vector<std::string>& entries, std::string& error)
{
    std::vector<std::pair<std::shared_ptr<Basis>, std::size_t>> all;
    std::shared_ptr<Basis> synth;
    for (const std::string& e : entries) {
        std::shared_ptr<Basis> b;
        std::size_t only = std::size_t(-1);
        if (e.compare(0, 14, "builtin:synth:") == 0 && e.compare(14, 6, "count=") != 0) {
            if (!synth && !(synth = open_builtin_basis("builtin:synth", error)))
                return nullptr;
            const std::vector<std::string>& names = synth->names();
            auto it = std::find(names.begin(), names.end(), e.substr(14));
            if (it == names.end()) {
                error = "Basis::open \"" + spec + "\": entry \"" + e
                    + "\" names no synthetic material (available: " + list_some(names) + ")";
                return nullptr;
            }
            b = synth;
            only = std::size_t(it - names.begin());
        } else if (e.compare(0, 8, "builtin:") == 0 || e.compare(0, 6, "nbrdf:") == 0) {
            b = Basis::open(e, {}, error);
        } else if (ends_with(e, ".f32")) {
            NbrdfWeights w;
            if (read_nbrdf(e, w, error))
                b = nbrdf_basis({w}, e);
        } else {
            auto f = std::make_shared<FileBasis>();
            if (f->init(e, {e}, error))
                b = f;
        }
        if (!b)
            return nullptr;
        for (std::size_t i = 0; i < b->materials(); ++i)
            if (only == std::size_t(-1) || i == only)
                all.emplace_back(b, i);
    }
    auto mixed = std::make_shared<MixedBasis>();
    if (!mixed->init(spec, std::move(all), error))
        return nullptr;
    return mixed;
}

} // namespace

bool Basis::check_material(std::size_t m, std::string& error) const
{
    if (m < materials())
        return true;
    error = "Basis::gather: material " + std::to_string(m) + " of " + std::to_string(materials());
    return false;
}

std::shared_ptr<Basis> Basis::from_tables(std::vector<MerlTable> tables)
{
    return std::make_shared<TableBasis>(std::move(tables));
}

std::shared_ptr<Basis> Basis::open(
    const std::string& spec, const std::vector<std::string>& exclude, std::string& error)
{
    std::shared_ptr<Basis> basis;
    if (spec.compare(0, 8, "builtin:") == 0) {
        basis = open_builtin_basis(spec, error);
        if (!basis)
            return nullptr;
    } else if (spec.compare(0, 6, "nbrdf:") == 0) {
        basis = open_nbrdf_basis(spec, error);
        if (!basis)
            return nullptr;
    } else {
        struct stat st;
        if (spec.empty() || stat(spec.c_str(), &st) != 0
            || !(S_ISDIR(st.st_mode) || S_ISREG(st.st_mode))) {
            // Names what the path is: no such file, a FIFO, a link loop, ...
            check_input_file(spec, "Basis::open", error);
            return nullptr;
        }
        std::vector<std::string> paths;
        if (S_ISDIR(st.st_mode)) {
            if (!list_directory(spec, paths, error))
                return nullptr;
        } else if (ends_with(spec, ".binary")) {
            paths.push_back(spec); // one MERL file: a one-material basis
        } else if (!read_list_file(spec, paths, error)) {
            return nullptr;
        }
        if (paths.empty()) {
            error = "Basis::open \"" + spec + "\": empty basis ("
                + (S_ISDIR(st.st_mode) ? "no *.binary files in the directory"
                                       : "no paths in the list file")
                + ")";
            return nullptr;
        }
        if (std::any_of(paths.begin(), paths.end(), is_mixed_entry)) {
            basis = open_mixed(spec, paths, error);
            if (!basis)
                return nullptr;
        } else {
            auto files = std::make_shared<FileBasis>();
            if (!files->init(spec, std::move(paths), error))
                return nullptr;
            basis = files;
        }
    }
    if (exclude.empty())
        return basis;

    const std::vector<std::string>& names = basis->names();
    std::set<std::string> drop;
    for (const std::string& e : exclude) {
        if (std::find(names.begin(), names.end(), e) == names.end()) {
            error = "Basis::open \"" + spec + "\": excluded material \"" + e
                + "\" is not in the basis (available: " + list_some(names) + ")";
            return nullptr;
        }
        drop.insert(e);
    }
    std::vector<std::size_t> keep;
    for (std::size_t i = 0; i < names.size(); ++i)
        if (!drop.count(names[i]))
            keep.push_back(i);
    if (keep.empty()) {
        error = "Basis::open \"" + spec + "\": empty basis: all " + std::to_string(names.size())
            + " materials are excluded";
        return nullptr;
    }
    return detail::subset_basis(basis, std::move(keep));
}

std::shared_ptr<Basis> detail::subset_basis(
    std::shared_ptr<const Basis> whole, std::vector<std::size_t> keep)
{
    return std::make_shared<SubsetBasis>(std::move(whole), std::move(keep));
}

std::vector<std::string> split_names(const std::string& list)
{
    std::vector<std::string> out;
    std::size_t start = 0;
    while (start <= list.size()) {
        std::size_t end = list.find(',', start);
        if (end == std::string::npos)
            end = list.size();
        std::string field = OIIO::Strutil::strip(list.substr(start, end - start));
        if (!field.empty())
            out.push_back(field);
        start = end + 1;
    }
    return out;
}

std::string join_names(const std::vector<std::string>& names)
{
    return OIIO::Strutil::join(names, ",");
}

} // namespace merlfit
