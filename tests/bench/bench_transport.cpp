// Transport benchmark: basis images of a basis under a probe.
//
//   bench_transport [--quick] [--probe FILE|builtin:NAME[:width=W]] [--count N]
//                   [--basis synth|files|SPEC] [--map W] [--reps R] [--threads T]
//                   [--no-levels] [--no-naive] [--scaling]
//
// --basis synth (default) is the procedural builtin:synth; files is the
// measured-like file basis (the neural BRDFs of ../shared/data/nbrdf-rgl51
// written as MERL files, padded with synthetic files to --count; built once
// under $TMPDIR); any other value is opened as a basis.
//
// Prints the floor (one streaming read of every touched bin of every
// material in the source's layout: a file's doubles, mapped and through
// pread, the faster counting; or float rows),
// wall and CPU time per stage at the default quality (median of R runs) with
// each stage's ratio to the floor, the cache write and hit, peak RSS, the
// error of every quality level against the converged reference (the probe's
// own grid, no adaptivity, on a subset of pixels), and the speed ratio against
// a naive renderer (per material, per pixel, per texel: the reference bin
// lookup of a full table), measured on a subset and extrapolated. --scaling
// adds time and peak RSS against map size, probe width and material count,
// each run in its own process, with the fitted exponent of each.

#include <merlfit/basis.h>
#include <merlfit/color.h>
#include <merlfit/merl.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include "../../lib/src/render_pairs.h"
#include "bench_nbrdf.h"
#include "reference_render.h"
#include "stats.h"

#include <OpenImageIO/timer.h>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

using namespace merlfit;
using merlfit_test::median;
using merlfit_test::percentile;

namespace {

double peak_rss_mb()
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_maxrss / 1024.0;
}

// User + system CPU seconds of the process so far.
double cpu_seconds()
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec
        + 1e-6 * (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

// Every k-th used pixel of a map, keeping the map's width.
ReflectanceMap subset(const ReflectanceMap& map, std::size_t step)
{
    ReflectanceMap out;
    out.width = map.width;
    for (std::size_t p = 0; p < map.size(); p += step) {
        out.pixels.push_back(map.pixels[p]);
        out.normals.push_back(map.normals[p]);
    }
    return out;
}

// Relative RMS of each of the 3·brdfs images of `a` against `ref`.
std::vector<double> image_errors(const BasisImages& a, const BasisImages& ref)
{
    std::vector<double> out;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < a.brdfs; ++k) {
            const float* x = a.column(c, k);
            const float* y = ref.column(c, k);
            double num = 0, den = 0;
            for (std::size_t p = 0; p < a.pixels; ++p) {
                num += (double(x[p]) - y[p]) * (double(x[p]) - y[p]);
                den += double(y[p]) * y[p];
            }
            if (den > 0)
                out.push_back(std::sqrt(num / den));
        }
    return out;
}

void fail(const std::string& what, const std::string& err)
{
    std::fprintf(stderr, "bench_transport: %s: %s\n", what.c_str(), err.c_str());
    std::exit(1);
}

// Directory of the neural-BRDF data set: ../shared/data beside the checkout
// (or beside the directory holding it).
std::string nbrdf_dir()
{
    for (const char* rel : {"/../shared/data/nbrdf-rgl51", "/../../shared/data/nbrdf-rgl51"}) {
        std::string d = std::string(MERLFIT_SOURCE_DIR) + rel;
        if (std::filesystem::is_directory(d))
            return d;
    }
    return std::string(MERLFIT_SOURCE_DIR) + "/../shared/data/nbrdf-rgl51";
}

// Opens the basis of a --basis value (see the file comment).
std::shared_ptr<Basis> open_bench_basis(const std::string& which, int count, std::string& err)
{
    if (which == "synth")
        return Basis::open("builtin:synth:count=" + std::to_string(count), {}, err);
    if (which == "files") {
        const char* tmp = std::getenv("TMPDIR");
        std::string dir = std::string(tmp && *tmp ? tmp : "/tmp") + "/merlfit_bench_files_"
            + std::to_string(count);
        int measured = bench::measured_like_dir(nbrdf_dir(), dir, count, err);
        if (measured < 0)
            return nullptr;
        return Basis::open(dir, {}, err);
    }
    return Basis::open(which, {}, err);
}

// The MERL files of a file basis, in the basis's (sorted) order; empty for
// other bases.
std::vector<std::string> basis_files(const Basis& basis)
{
    const std::string& src = basis.source();
    std::vector<std::string> files;
    if (std::filesystem::is_directory(src))
        for (const auto& e : std::filesystem::directory_iterator(src))
            if (e.path().extension() == ".binary")
                files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    if (files.size() != basis.materials())
        files.clear();
    return files;
}

// The sum of the doubles at bytes + 8 (b − b0) over n bins (any alignment),
// in four chains of additions (one chain would bind the floor to the latency
// of an addition).
double touched_sum(const char* bytes, uint32_t b0, const uint32_t* bins, std::size_t n)
{
    auto at = [&](uint32_t b) {
        double v;
        std::memcpy(&v, bytes + std::size_t(b - b0) * sizeof(double), sizeof v);
        return v;
    };
    double s[4] = {0, 0, 0, 0};
    std::size_t q = 0;
    for (; q + 4 <= n; q += 4)
        for (int k = 0; k < 4; ++k)
            s[k] += at(bins[q + k]);
    for (; q < n; ++q)
        s[0] += at(bins[q]);
    return (s[0] + s[1]) + (s[2] + s[3]);
}

// A file's touched bins read from its mapped doubles (the page cache's pages
// mapped into the process): the sum of their values.
double mapped_sum(const std::string& path, const std::vector<uint32_t>& bins)
{
    int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0)
        return 0;
    std::size_t bytes = 12 + 3 * kMerlBins * sizeof(double);
    void* map = mmap(nullptr, bytes, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (map == MAP_FAILED)
        return 0;
    const char* base = static_cast<const char*>(map) + 12;
    double s = 0;
    for (int c = 0; c < 3; ++c) {
        const char* plane = base + std::size_t(c) * kMerlBins * sizeof(double);
        s += touched_sum(plane, 0, bins.data(), bins.size());
    }
    munmap(map, bytes);
    return s;
}

// A file's touched bins read through pread into one reused 256 KiB window
// (it stays in L2): every window of 32768 bins that holds a touched bin is
// read up to its last touched bin, whole pages, the fewest system calls.
double pread_sum(const std::string& path, const std::vector<uint32_t>& bins, std::vector<double>& window)
{
    constexpr uint32_t kWindowBins = 32768;
    window.resize(kWindowBins);
    int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0)
        return 0;
    double s = 0;
    for (int c = 0; c < 3; ++c) {
        const uint64_t plane = 12 + uint64_t(c) * kMerlBins * sizeof(double);
        for (std::size_t i = 0; i < bins.size();) {
            const uint32_t w0 = bins[i] / kWindowBins * kWindowBins;
            std::size_t j = i;
            while (j < bins.size() && bins[j] < w0 + kWindowBins)
                ++j;
            const std::size_t span = bins[j - 1] - w0 + 1;
            if (::pread(fd, window.data(), span * sizeof(double), off_t(plane + uint64_t(w0) * 8))
                != ssize_t(span * sizeof(double)))
                break;
            s += touched_sum(reinterpret_cast<const char*>(window.data()), w0, bins.data() + i, j - i);
            i = j;
        }
    }
    ::close(fd);
    return s;
}

// Floor: one streaming read of the touched bins of every material, in
// parallel over materials. File bases read their files either mapped or
// through pread (`mapped`); other bases a float table of the same size in
// memory, one block of rows at a time as the product does.
double floor_seconds(const Basis& basis, const std::vector<uint32_t>& bins, int threads,
    bool mapped, double& checksum)
{
    const std::vector<std::string> files = basis_files(basis);
    const int nt = threads > 0 ? threads : int(std::thread::hardware_concurrency());
    std::vector<double> sums(nt, 0.0);
    std::vector<std::vector<double>> windows(nt);
    OIIO::Timer t;
    if (!files.empty()) {
        detail::parallel_for_each(files.size(), nt, [&](std::size_t m, int w) {
            sums[w] += mapped ? mapped_sum(files[m], bins) : pread_sum(files[m], bins, windows[w]);
        });
    } else {
        const std::size_t row = 24, blocks = (basis.materials() + 7) / 8;
        std::vector<float> table(bins.size() * row, 1.0f);
        t.reset();
        t.start();
        for (std::size_t b = 0; b < blocks; ++b)
            detail::parallel_for_each(std::size_t(nt), nt, [&](std::size_t part, int w) {
                std::size_t r0 = bins.size() * part / nt, r1 = bins.size() * (part + 1) / nt;
                float s = 0;
                for (std::size_t k = r0 * row; k < r1 * row; ++k)
                    s += table[k];
                sums[w] += s;
            });
    }
    double secs = t();
    checksum = 0;
    for (double v : sums)
        checksum += v;
    return secs;
}

// Least-squares slope of log(y) against log(x): the exponent of y ∝ x^e.
double fitted_exponent(const std::vector<double>& x, const std::vector<double>& y)
{
    double n = double(x.size()), sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t k = 0; k < x.size(); ++k) {
        double a = std::log(x[k]), b = std::log(std::max(y[k], 1e-9));
        sx += a;
        sy += b;
        sxx += a * a;
        sxy += a * b;
    }
    double d = n * sxx - sx * sx;
    return d > 0 ? (n * sxy - sx * sy) / d : 0.0;
}

// One configuration of the scaling table, in a child process (its own peak
// RSS): returns wall seconds, CPU seconds and peak RSS (MB) of one render.
bool run_one(const std::string& self, const std::string& args, double out[3])
{
    std::string cmd = "\"" + self + "\" --one " + args + " 2>/dev/null";
    FILE* f = popen(cmd.c_str(), "r");
    if (!f)
        return false;
    char line[512];
    bool ok = false;
    while (std::fgets(line, sizeof line, f))
        if (std::sscanf(line, "ONE %lf %lf %lf", &out[0], &out[1], &out[2]) == 3)
            ok = true;
    return pclose(f) == 0 && ok;
}

void scaling_table(const std::string& self, const std::string& which, int count, int map_width,
    int threads, bool quick)
{
    struct Axis {
        const char* name;
        std::vector<int> values;
    };
    std::vector<int> counts
        = quick ? std::vector<int>{12, 25, 50} : std::vector<int>{12, 25, 50, 100};
    if (which == "files" && !quick)
        counts.push_back(300);
    const Axis axes[] = {
        {"map", quick ? std::vector<int>{32, 64, 128} : std::vector<int>{32, 64, 128, 256, 512}},
        {"probe",
            quick ? std::vector<int>{256, 512, 1024}
                  : std::vector<int>{256, 512, 1024, 2048, 4096}},
        {"count", counts},
    };
    const int probe_width = quick ? 512 : 1024;
    std::printf("scaling (basis %s, quality %d, %d threads; one process per row; defaults "
                "map %d, probe builtin:sky %d wide, %d materials):\n",
        which.c_str(), kDefaultQuality, threads, map_width, probe_width, count);
    for (const Axis& ax : axes) {
        std::vector<double> xs, wall, cpu, rss;
        std::printf("  %-6s   wall(s)    cpu(s)   RSS(MB)\n", ax.name);
        for (int v : ax.values) {
            int m = map_width, p = probe_width, n = count;
            (std::string(ax.name) == "map" ? m : std::string(ax.name) == "probe" ? p : n) = v;
            std::string args = "--basis " + which + " --map " + std::to_string(m)
                + " --probe builtin:sky:width=" + std::to_string(p) + " --count "
                + std::to_string(n) + " --threads " + std::to_string(threads);
            double r[3];
            if (!run_one(self, args, r)) {
                std::printf("  %-6d   (failed: %s)\n", v, args.c_str());
                continue;
            }
            // Pixels grow as the square of the map width.
            xs.push_back(std::string(ax.name) == "map" ? double(v) * v : double(v));
            wall.push_back(r[0]);
            cpu.push_back(r[1]);
            rss.push_back(r[2]);
            std::printf("  %-6d %9.3f %9.3f %9.1f\n", v, r[0], r[1], r[2]);
        }
        if (xs.size() >= 2)
            std::printf("  exponent against %s: wall %.2f, cpu %.2f, RSS %.2f\n",
                std::string(ax.name) == "map" ? "pixels" : ax.name, fitted_exponent(xs, wall),
                fitted_exponent(xs, cpu), fitted_exponent(xs, rss));
    }
    std::printf("\n");
}

} // namespace

int main(int argc, char** argv)
{
    bool quick = false, levels = true, naive = true, scaling = false, one = false, stages = true;
    std::string probe_spec = "builtin:sky:width=1024", which = "synth", single;
    int count = 100, map_width = 128, reps = 3, threads = 0, worst = 0, only_level = -1;
    for (int a = 1; a < argc; ++a) {
        std::string s = argv[a];
        auto next = [&]() -> std::string {
            if (a + 1 >= argc)
                fail(s, "missing value");
            return argv[++a];
        };
        if (s == "--quick")
            quick = true;
        else if (s == "--probe")
            probe_spec = next();
        else if (s == "--count")
            count = std::stoi(next());
        else if (s == "--map")
            map_width = std::stoi(next());
        else if (s == "--reps")
            reps = std::stoi(next());
        else if (s == "--threads")
            threads = std::stoi(next());
        else if (s == "--no-levels")
            levels = false;
        else if (s == "--level")
            only_level = std::stoi(next());
        else if (s == "--worst")
            worst = std::stoi(next());
        else if (s == "--no-naive")
            naive = false;
        else if (s == "--basis")
            which = next();
        else if (s == "--no-stages")
            stages = false;
        else if (s == "--scaling")
            scaling = true;
        else if (s == "--one")
            one = true;
        else if (s == "--single") { // that material's single render alone
            single = next();
            stages = levels = naive = false;
        }
        else {
            std::printf("usage: bench_transport [--quick] [--probe P] [--count N] [--map W] "
                        "[--basis synth|files|SPEC] [--reps R] [--threads T] [--no-levels] "
                        "[--no-naive] [--scaling] [--single MATERIAL]\n");
            return s == "--help" ? 0 : 1;
        }
    }
    if (quick) {
        count = std::min(count, 20);
        map_width = std::min(map_width, 64);
        reps = 1;
        if (probe_spec == "builtin:sky:width=1024")
            probe_spec = "builtin:sky:width=512";
    }

    std::string err;
    ColorContext colors;
    Probe probe;
    Error perr;
    if (!load_probe(probe_spec, {}, colors, probe, perr))
        fail("probe", perr.message);
    OIIO::Timer t_open;
    auto basis = open_bench_basis(which, count, err);
    if (!basis)
        fail("basis", err);
    double open_s = t_open();
    ReflectanceMap map = sphere_geometry(map_width);
    const int nthreads = threads > 0 ? threads : int(std::thread::hardware_concurrency());
    if (one) {
        // One render for the scaling table: wall, CPU, peak RSS.
        RenderOptions opt;
        opt.nthreads = threads;
        BasisImages images;
        double c0 = cpu_seconds();
        OIIO::Timer t;
        if (!render_basis_images(*basis, probe, map, opt, images, err))
            fail("render_basis_images", err);
        std::printf("ONE %.4f %.4f %.1f\n", t(), cpu_seconds() - c0, peak_rss_mb());
        return 0;
    }
    std::printf("merlfit transport benchmark\n");
    std::printf("  basis %s (%zu BRDFs), probe %s %dx%d, map %dx%d (%zu pixels), %d threads\n",
        basis->source().c_str(), basis->brdfs(), probe.name.c_str(), probe.width, probe.height,
        map_width, map_width, map.size(),
        threads > 0 ? threads : int(std::thread::hardware_concurrency()));
    std::printf("  basis open: %.3f s\n\n", open_s);

    // Floor: the touched bins of the default quality, read once per material.
    double floor_s = 0, floor_cpu = 0;
    if (stages) {
        detail::PairSet pairs;
        RenderOptions o;
        o.nthreads = threads;
        if (!detail::build_pairs(probe, map, o, pairs, err))
            fail("pairs", err);
        // Files: the faster of a mapped and a pread read (which one wins
        // depends on the machine's cost of page faults and system calls).
        const bool files = !basis_files(*basis).empty();
        double sum = 0;
        floor_seconds(*basis, pairs.bins, threads, false, sum); // warms the page cache
        for (int way = 0; way < (files ? 2 : 1); ++way) {
            const bool mapped = way == 1;
            std::vector<double> f, fc;
            for (int r = 0; r < std::max(3, reps); ++r) {
                double c0 = cpu_seconds();
                f.push_back(floor_seconds(*basis, pairs.bins, threads, mapped, sum));
                fc.push_back(cpu_seconds() - c0);
            }
            std::printf("floor%s: streaming read of %zu touched bins × 3 channels × %zu materials "
                        "(%.0f MB): %.3f s wall, %.3f s CPU (checksum %.3g)\n",
                files ? (mapped ? " (mapped files)" : " (pread, 256 KiB windows)") : "",
                pairs.bins.size(), basis->materials(),
                pairs.bins.size() * 3.0 * basis->materials() * (files ? 8 : 4) / 1e6, median(f),
                median(fc), sum);
            if (floor_s == 0 || median(f) < floor_s) {
                floor_s = median(f);
                floor_cpu = median(fc);
            }
        }
        std::printf("\n");
    }

    // Stage timings at the default quality.
    RenderOptions opt;
    opt.nthreads = threads;
    std::vector<double> tp, tg, tx, tt, tc;
    RenderStats st;
    BasisImages images;
    for (int r = 0; r < (stages ? reps : 0); ++r) {
        double c0 = cpu_seconds();
        OIIO::Timer t;
        if (!render_basis_images(*basis, probe, map, opt, images, err, &st))
            fail("render_basis_images", err);
        tt.push_back(t());
        tc.push_back(cpu_seconds() - c0);
        tp.push_back(st.seconds_pairs);
        tg.push_back(st.seconds_gather);
        tx.push_back(st.seconds_product);
    }
    auto ratio = [&](double v) { return floor_s > 0 ? v / floor_s : 0.0; };
    if (stages) {
        std::printf(
            "default quality %d (median of %d; wall, ratio to the floor):\n", opt.quality, reps);
        std::printf(
            "  pairs/bins      %8.3f s %6.1f×  %zu pairs (%.0f per pixel), %zu bins, env %d "
            "wide\n",
            median(tp), ratio(median(tp)), st.pairs, double(st.pairs) / st.pixels, st.bins,
            st.env_width);
        std::printf("  basis gather    %8.3f s %6.1f×  %zu materials × %zu bins\n", median(tg),
            ratio(median(tg)), basis->materials(), st.bins);
        std::printf("  basis product   %8.3f s %6.1f×  %zu images\n", median(tx), ratio(median(tx)),
            3 * basis->brdfs());
        std::printf(
            "  total           %8.3f s %6.1f×  (without gather %.3f s; CPU %.3f s, floor CPU "
            "%.3f s)\n",
            median(tt), ratio(median(tt)), median(tt) - median(tg), median(tc), floor_cpu);

        // Cache: write, then hit.
        auto cache_dir = std::filesystem::temp_directory_path()
            / ("merlfit_bench_cache_" + std::to_string(::getpid()));
        {
            RenderOptions c = opt;
            c.cache_dir = cache_dir.string();
            BasisImages tmp;
            OIIO::Timer t;
            if (!render_basis_images(*basis, probe, map, c, tmp, err, &st))
                fail("cache write", err);
            double write = st.seconds_cache;
            OIIO::Timer t2;
            if (!render_basis_images(*basis, probe, map, c, tmp, err, &st))
                fail("cache hit", err);
            std::printf("  cache           %8.3f s key+write, %.3f s hit (%s), entry %.1f MB\n",
                write, t2(), st.cache_hit ? "hit" : "MISS",
                tmp.values.size() * 4.0 / (1024 * 1024));
            std::filesystem::remove_all(cache_dir);
        }
    }
    if (stages || !single.empty()) {
        // One material through render_mixture, as --render and --relight do.
        RenderOptions o;
        o.nthreads = threads;
        std::size_t m = 0;
        if (!single.empty()) {
            const auto& names = basis->names();
            m = std::size_t(std::find(names.begin(), names.end(), single) - names.begin());
            if (m == names.size())
                fail("--single", "no material \"" + single + "\" in " + basis->source());
        }
        const MixtureWeights w = material_weights(*basis, m);
        std::vector<double> sp, sg, sx, stt;
        RenderStats s;
        std::vector<float> rgb;
        for (int r = 0; r < std::max(3, reps); ++r) {
            OIIO::Timer t;
            if (!render_mixture(*basis, w, probe, map, o, rgb, err, &s))
                fail("render_mixture", err);
            stt.push_back(t());
            sp.push_back(s.seconds_pairs);
            sg.push_back(s.seconds_gather);
            sx.push_back(s.seconds_product);
        }
        // The environment hierarchy alone (part of the pairs stage).
        std::vector<double> se;
        for (int r = 0; r < std::max(3, reps); ++r) {
            detail::PixelLights lights;
            OIIO::Timer t;
            if (!lights.init(probe, o, err))
                fail("environment", err);
            se.push_back(t());
        }
        std::printf("single render of %s (render_mixture, median of %d): %.3f s = pairs %.3f "
                    "(environment %.3f) + gather %.3f + product %.3f; %zu leaves (%.0f per "
                    "pixel), %zu bins\n",
            basis->names()[m].c_str(), int(stt.size()), median(stt), median(sp), median(se),
            median(sg), median(sx), s.pairs, double(s.pairs) / std::max<std::size_t>(1, s.pixels),
            s.bins);
        // The first call pays what a one-shot --render pays: pages of fresh buffers, thread start.
        std::printf("  first call %.3f s = pairs %.3f + gather %.3f + product %.3f\n", stt[0], sp[0],
            sg[0], sx[0]);
    }
    std::printf("  peak RSS        %8.1f MB\n\n", peak_rss_mb());
    if (scaling)
        scaling_table(argv[0], which, count, map_width, nthreads, quick);

    // Error of every quality level against the converged reference.
    const std::size_t step = std::max<std::size_t>(1, map.size() / (quick ? 150 : 400));
    ReflectanceMap sub = subset(map, step);
    if (levels) {
        RenderOptions ref_opt;
        ref_opt.nthreads = threads;
        ref_opt.env_width = probe.layout == ProbeLayout::LatLong ? probe.width : 0;
        if (ref_opt.env_width == 0)
            ref_opt.quality = kMaxQuality;
        // MERLFIT_BENCH_REF_CACHE keeps the converged reference between runs.
        if (const char* dir = std::getenv("MERLFIT_BENCH_REF_CACHE"))
            ref_opt.cache_dir = dir;
        BasisImages ref;
        OIIO::Timer t;
        if (!render_basis_images(*basis, probe, sub, ref_opt, ref, err, &st))
            fail("reference", err);
        std::printf("quality levels vs the converged reference (env %d wide, every texel; "
                    "%zu of the pixels, %.1f s):\n",
            st.env_width, sub.size(), t());
        std::printf("  level  time(s)  pairs/px  bins      err median  err p95   err max\n");
        for (int q = 0; q <= kMaxQuality; ++q) {
            if (only_level >= 0 && q != only_level)
                continue;
            RenderOptions o;
            o.nthreads = threads;
            o.quality = q;
            BasisImages full, part;
            RenderStats s;
            OIIO::Timer tq;
            if (!render_basis_images(*basis, probe, map, o, full, err, &s))
                fail("quality", err);
            double secs = tq();
            if (!render_basis_images(*basis, probe, sub, o, part, err))
                fail("quality subset", err);
            auto e = image_errors(part, ref);
            if (worst > 0) {
                std::vector<std::pair<double, std::size_t>> ranked;
                for (std::size_t k = 0; k < e.size(); ++k)
                    ranked.push_back({e[k], k});
                std::sort(ranked.rbegin(), ranked.rend());
                for (int r = 0; r < worst && r < int(ranked.size()); ++r) {
                    std::size_t k = ranked[r].second % part.brdfs;
                    std::printf("      %.4f%%  light %c  %s.%c\n", 100 * ranked[r].first,
                        "RGB"[ranked[r].second / part.brdfs], basis -> names()[k / 3].c_str(),
                        "RGB"[k % 3]);
                }
            }
            std::printf("  %d%s    %7.3f  %8.0f  %8zu  %9.4f%%  %8.4f%%  %8.4f%%\n", q,
                q == kDefaultQuality ? "*" : " ", secs, double(s.pairs) / s.pixels, s.bins,
                100 * median(e), 100 * percentile(e, 0.95), 100 * percentile(e, 1.0));
        }
        std::printf("  (* default; time = pairs + gather + product of the full map)\n");
        // Single renders (render_mixture: leaves per mixture) of every material
        // at the default quality against the reference's diagonal images.
        std::vector<double> se;
        std::size_t leaves = 0;
        for (std::size_t m = 0; m < basis->materials(); ++m) {
            RenderOptions o;
            o.nthreads = threads;
            std::vector<float> rgb;
            RenderStats s;
            if (!render_mixture(*basis, material_weights(*basis, m), probe, sub, o, rgb, err, &s))
                fail("single render", err);
            leaves += s.pairs;
            double num = 0, den = 0;
            for (int c = 0; c < 3; ++c) {
                const float* y = ref.column(c, 3 * m + c);
                for (std::size_t p = 0; p < sub.size(); ++p) {
                    const double d = double(rgb[3 * p + c]) - y[p];
                    num += d * d;
                    den += double(y[p]) * y[p];
                }
            }
            if (den > 0)
                se.push_back(std::sqrt(num / den));
        }
        std::printf("  single renders of the %zu materials at quality %d: %.0f leaves/px, err "
                    "median %.4f%%, p95 %.4f%%, max %.4f%%\n\n",
            basis->materials(), kDefaultQuality,
            double(leaves) / (basis->materials() * sub.size()), 100 * median(se),
            100 * percentile(se, 0.95), 100 * percentile(se, 1.0));
    }

    // Naive renderer: per material, per pixel, per texel, bin lookup in a
    // full table, as MERL's reference reader does. Timed on a subset.
    if (naive) {
        std::vector<uint32_t> all(kMerlBins);
        for (uint32_t b = 0; b < kMerlBins; ++b)
            all[b] = b;
        std::vector<float> vals(3 * kMerlBins);
        if (!basis->gather(0, all.data(), kMerlBins, vals.data(), err))
            fail("naive table", err);
        MerlTable table;
        table.name = basis->names()[0];
        table.rgb.assign(vals.begin(), vals.end());
        std::vector<float>().swap(vals);
        const std::size_t npx = quick ? 8 : 24;
        ReflectanceMap few = subset(map, std::max<std::size_t>(1, map.size() / npx));
        OIIO::Timer t;
        double sink = 0;
        std::size_t evals = 0;
        for (std::size_t p = 0; p < few.size(); ++p) {
            const merlfit_test::ShadingFrame fr = merlfit_test::shading_frame(few.normals[p]);
            evals += merlfit_test::for_each_texel(
                probe, fr, [&](const Vec3& wi, const float* L, double w) {
                    uint32_t bin = merl_bin(wi, fr.wo);
                    for (int ch = 0; ch < 3; ++ch) {
                        double rho = table.value(ch, bin);
                        for (int lc = 0; lc < 3; ++lc)
                            sink += L[lc] * rho * w;
                    }
                });
        }
        double secs = t();
        double per = secs / evals; // one material, one pixel, one texel (single thread)
        double full
            = per * double(basis->materials()) * map.size() * probe.width * probe.height / nthreads;
        double ours = median(tt) - median(tg);
        std::printf("naive renderer (per material, pixel, texel; reference lookup in a full "
                    "table):\n");
        std::printf("  measured %zu pixels × %d×%d texels × 1 material in %.3f s: %.1f ns per "
                    "(material, pixel, texel) (checksum %.3g)\n",
            few.size(), probe.width, probe.height, secs, per * 1e9, sink);
        std::printf("  extrapolated to %zu materials × %zu pixels on %d threads: %.0f s\n",
            basis->materials(), map.size(), nthreads, full);
        std::printf(
            "  speed-up of the default quality (without gather): %.0f×; with gather: %.0f×\n",
            full / ours, full / median(tt));
    }
    std::printf("\npeak RSS %.1f MB\n", peak_rss_mb());
    return 0;
}
