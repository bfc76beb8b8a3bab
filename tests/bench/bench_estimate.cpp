// Estimation benchmark: the fit of a batch of maps against one set of basis
// images (issue 13: the first map builds the Gram matrices, every further map
// of the batch reuses them).
//
//   bench_estimate [--count N] [--map W] [--maps M] [--reps R] [--threads T]
//                  [--noise L] [--weights FILE]
//
// Renders the basis images of builtin:synth:count=N (3N columns, default
// 100) under builtin:indoor at a W² sphere map (default 128) once, builds the
// class model, and makes M maps (default 8): material i's own re-rendering
// with Gaussian noise of relative level L (default 0.01). Then R times
// (default 5): a fresh Gram cache, map 0 (Gram built), maps 1..M−1 (Gram
// reused). Prints the medians of the wall time of estimate_brdf for the first
// map and its Gram part, and of each further map. --weights writes every
// map's weights (%.17g, one line per map and channel) to compare two builds.

#include <merlfit/basis.h>
#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include "stats.h"

#include <OpenImageIO/timer.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

using namespace merlfit;
using merlfit_test::median;

namespace {

[[noreturn]] void fail(const std::string& what, const std::string& err)
{
    std::fprintf(stderr, "bench_estimate: %s: %s\n", what.c_str(), err.c_str());
    std::exit(1);
}

} // namespace

int main(int argc, char** argv)
{
    int count = 100, width = 128, maps = 8, reps = 5, nthreads = 0;
    double noise = 0.01;
    std::string weights_file;
    const std::pair<const char*, int*> ints[] = {{"--count", &count}, {"--map", &width},
        {"--maps", &maps}, {"--reps", &reps}, {"--threads", &nthreads}};
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (i + 1 >= argc)
            fail(a, "unknown option or no value");
        const char* v = argv[++i];
        bool known = true;
        if (a == "--noise")
            noise = std::atof(v);
        else if (a == "--weights")
            weights_file = v;
        else
            known = false;
        for (const auto& o : ints)
            if (a == o.first) {
                *o.second = std::atoi(v);
                known = true;
            }
        if (!known)
            fail(a, "unknown option");
    }
    if (count < 2 || width < 8 || maps < 2 || reps < 1)
        fail("options", "need --count >= 2, --map >= 8, --maps >= 2, --reps >= 1");

    std::string err;
    auto basis = Basis::open("builtin:synth:count=" + std::to_string(count), {}, err);
    if (!basis)
        fail("basis", err);
    Probe probe;
    Error perr;
    if (!builtin_probe("indoor", ProbeOptions(), probe, perr))
        fail("probe", perr.message);
    const ReflectanceMap geo = sphere_geometry(width);
    RenderOptions ro;
    ro.nthreads = nthreads;
    BasisImages images;
    OIIO::Timer t_render;
    if (!render_basis_images(*basis, probe, geo, ro, images, err))
        fail("basis images", err);
    const double render_s = t_render();
    ClassModelOptions co;
    co.nthreads = nthreads;
    ClassModel model;
    if (!build_class_model(*basis, co, model, err))
        fail("class model", err);

    std::vector<ReflectanceMap> batch(std::size_t(maps), geo);
    for (int m = 0; m < maps; ++m) {
        batch[m].rgb
            = rerender(images, material_weights(*basis, std::size_t(m) % basis->materials()));
        merlfit_test::add_noise(batch[m].rgb, noise, 1000 + uint64_t(m));
    }

    std::printf("estimate of %d maps: %zu basis BRDFs (builtin:synth:count=%d), %d² map (%zu used "
                "pixels), noise %.3g, %d threads\n",
        maps, images.brdfs, count, width, images.pixels, noise, thread_count(nthreads));
    std::printf("  (basis images rendered once in %.2f s)\n", render_s);

    std::vector<double> first, first_gram, further;
    std::vector<Estimate> last(static_cast<std::size_t>(maps));
    for (int r = 0; r < reps; ++r) {
        GramCache cache; // fresh: map 0 builds the Gram matrices
        EstimateOptions o;
        o.nthreads = nthreads;
        o.gram_cache = &cache;
        for (int m = 0; m < maps; ++m) {
            Error e;
            OIIO::Timer t;
            if (!estimate_brdf(images, batch[m], model, o, last[m], e))
                fail("estimate of map " + std::to_string(m), e.message);
            const double s = t();
            if (m == 0) {
                first.push_back(s);
                first_gram.push_back(last[m].seconds_gram);
            } else {
                further.push_back(s);
            }
        }
    }
    auto lowest
        = [](const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); };
    std::printf("                      median ms   min ms\n");
    std::printf("  first map            %8.2f  %8.2f   (Gram built)\n", 1e3 * median(first),
        1e3 * lowest(first));
    std::printf("    its Gram part      %8.2f  %8.2f\n", 1e3 * median(first_gram),
        1e3 * lowest(first_gram));
    std::printf("  each further map     %8.2f  %8.2f   (%zu fits)\n", 1e3 * median(further),
        1e3 * lowest(further), further.size());
    std::printf("  issue 13 targets: <= 20 ms and <= 5 ms\n");

    if (!weights_file.empty()) {
        FILE* f = std::fopen(weights_file.c_str(), "w");
        if (!f)
            fail(weights_file, std::strerror(errno));
        for (int m = 0; m < maps; ++m)
            for (int c = 0; c < 3; ++c) {
                for (float w : last[m].weights[c])
                    std::fprintf(f, "%.17g ", double(w));
                std::fprintf(f, "\n");
            }
        std::fclose(f);
    }
    return 0;
}
