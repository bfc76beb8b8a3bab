// Transport benchmark: basis images of the synthetic basis under a probe.
//
//   bench_transport [--quick] [--probe FILE|builtin:NAME[:width=W]] [--count N]
//                   [--map W] [--reps R] [--threads T] [--levels] [--no-naive]
//
// Prints wall time per stage at the default quality (median of R runs), the
// cache write and hit, peak RSS, the error of every quality level against the
// converged reference (the probe's own grid, no adaptivity, on a subset of
// pixels), and the speed ratio against a naive renderer (per material, per
// pixel, per texel: the reference bin lookup of a full table), measured on a
// subset and extrapolated.

#include <merlfit/basis.h>
#include <merlfit/color.h>
#include <merlfit/merl.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include <OpenImageIO/timer.h>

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

namespace {

double peak_rss_mb()
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_maxrss / 1024.0;
}

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

double percentile(std::vector<double> v, double q)
{
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[std::min(v.size() - 1, std::size_t(q * (v.size() - 1) + 0.5))];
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

} // namespace

int main(int argc, char** argv)
{
    bool quick = false, levels = true, naive = true;
    std::string probe_spec = "builtin:sky:width=1024";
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
        else {
            std::printf("usage: bench_transport [--quick] [--probe P] [--count N] [--map W] "
                        "[--reps R] [--threads T] [--no-levels] [--no-naive]\n");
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
    auto basis = Basis::open("builtin:synth:count=" + std::to_string(count), {}, err);
    if (!basis)
        fail("basis", err);
    double open_s = t_open();
    ReflectanceMap map = sphere_geometry(map_width);
    std::printf("merlfit transport benchmark\n");
    std::printf("  basis %s (%zu BRDFs), probe %s %dx%d, map %dx%d (%zu pixels), %d threads\n",
        basis->source().c_str(), basis->brdfs(), probe.name.c_str(), probe.width, probe.height,
        map_width, map_width, map.size(),
        threads > 0 ? threads : int(std::thread::hardware_concurrency()));
    std::printf("  basis open: %.3f s\n\n", open_s);

    // Stage timings at the default quality.
    RenderOptions opt;
    opt.nthreads = threads;
    std::vector<double> tp, tg, tx, tt;
    RenderStats st;
    BasisImages images;
    for (int r = 0; r < reps; ++r) {
        OIIO::Timer t;
        if (!render_basis_images(*basis, probe, map, opt, images, err, &st))
            fail("render_basis_images", err);
        tt.push_back(t());
        tp.push_back(st.seconds_pairs);
        tg.push_back(st.seconds_gather);
        tx.push_back(st.seconds_product);
    }
    std::printf("default quality %d (median of %d):\n", opt.quality, reps);
    std::printf("  pairs/bins      %8.3f s   %zu pairs (%.0f per pixel), %zu bins, env %d wide\n",
        median(tp), st.pairs, double(st.pairs) / st.pixels, st.bins, st.env_width);
    std::printf("  basis gather    %8.3f s   %zu materials × %zu bins\n", median(tg),
        basis->materials(), st.bins);
    std::printf("  basis product   %8.3f s   %zu images\n", median(tx), 3 * basis->brdfs());
    std::printf("  total           %8.3f s   (without gather %.3f s)\n", median(tt),
        median(tt) - median(tg));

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
        std::printf("  cache           %8.3f s key+write, %.3f s hit (%s), entry %.1f MB\n", write,
            t2(), st.cache_hit ? "hit" : "MISS", tmp.values.size() * 4.0 / (1024 * 1024));
        std::filesystem::remove_all(cache_dir);
    }
    std::printf("  peak RSS        %8.1f MB\n\n", peak_rss_mb());

    // Error of every quality level against the converged reference.
    const std::size_t step = std::max<std::size_t>(1, map.size() / (quick ? 150 : 400));
    ReflectanceMap sub = subset(map, step);
    if (levels) {
        RenderOptions ref_opt;
        ref_opt.nthreads = threads;
        ref_opt.env_width = probe.layout == ProbeLayout::LatLong ? probe.width : 0;
        if (ref_opt.env_width == 0)
            ref_opt.quality = kMaxQuality;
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
        std::printf("  (* default; time = pairs + gather + product of the full map)\n\n");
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
            const Vec3& n = few.normals[p];
            Vec3 tt = normalize(cross(std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0}, n));
            Vec3 bb = cross(n, tt);
            Vec3 wo = {dot(kViewDirection, tt), dot(kViewDirection, bb), n.z};
            for (int j = 0; j < probe.height; ++j)
                for (int i = 0; i < probe.width; ++i) {
                    Vec3 d;
                    if (!probe.direction(i, j, d))
                        continue;
                    double c = dot(n, d);
                    ++evals;
                    if (c <= 0)
                        continue;
                    Vec3 wi = {dot(d, tt), dot(d, bb), c};
                    uint32_t bin = merl_bin(wi, wo);
                    const float* L = &probe.rgb[(std::size_t(j) * probe.width + i) * 3];
                    double w = c * probe.solid_angle(i, j);
                    for (int ch = 0; ch < 3; ++ch) {
                        double rho = table.value(ch, bin);
                        for (int lc = 0; lc < 3; ++lc)
                            sink += L[lc] * rho * w;
                    }
                }
        }
        double secs = t();
        double per = secs / evals; // one material, one pixel, one texel (single thread)
        int nthreads = threads > 0 ? threads : int(std::thread::hardware_concurrency());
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
