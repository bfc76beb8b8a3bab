// A weighted mixture of basis materials as a whole MERL table (what
// --write-merl stores): every bin gathered, materials of zero weight skipped.

#include "parallel.h"

#include <merlfit/render.h>

#include <OpenImageIO/strutil.h>

#include <cmath>

namespace merlfit {

bool mixture_merl_table(const Basis& basis, const MixtureWeights& weights, int nthreads,
    MerlTable& table, std::size_t& clamped, std::string& error)
{
    using OIIO::Strutil::fmt::format;
    const std::size_t nb = kMerlBins;
    for (int c = 0; c < 3; ++c)
        if (weights[c].size() != basis.brdfs()) {
            error = format("mixture_merl_table: {} weights for channel {}, the basis has {} BRDFs",
                weights[c].size(), "RGB"[c], basis.brdfs());
            return false;
        }
    table.rgb.assign(3 * nb, 0.0);
    std::vector<uint8_t> missing(3 * nb, 0);
    std::vector<uint32_t> bins(nb);
    for (std::size_t b = 0; b < nb; ++b)
        bins[b] = uint32_t(b);
    const std::size_t chunk = 65536;
    const int workers = detail::worker_count((nb + chunk - 1) / chunk, nthreads);
    std::vector<std::vector<float>> scratch(workers, std::vector<float>(3 * chunk));
    std::vector<std::string> errors(workers);
    for (std::size_t m = 0; m < basis.materials(); ++m) {
        double wm[3][3];
        bool any = false;
        for (int c = 0; c < 3; ++c)
            for (int cc = 0; cc < 3; ++cc) {
                wm[c][cc] = weights[c][3 * m + cc];
                if (!std::isfinite(wm[c][cc])) {
                    error = format("mixture_merl_table: weight {} of channel {} is not finite",
                        3 * m + cc, "RGB"[c]);
                    return false;
                }
                any = any || wm[c][cc] != 0.0;
            }
        if (!any)
            continue; // class solves leave non-members at zero
        // Chunks are disjoint bin ranges, so workers never write the same entry.
        detail::parallel_for_each((nb + chunk - 1) / chunk, nthreads, [&](std::size_t k, int w) {
            const std::size_t b0 = k * chunk, n = std::min(chunk, nb - b0);
            float* vals = scratch[w].data();
            if (!errors[w].empty() || !basis.gather(m, bins.data() + b0, n, vals, errors[w]))
                return;
            for (int cc = 0; cc < 3; ++cc)
                for (int c = 0; c < 3; ++c) {
                    const double wc = wm[c][cc];
                    if (wc == 0.0)
                        continue;
                    const float* v = vals + cc * n;
                    double* acc = table.rgb.data() + c * nb + b0;
                    uint8_t* miss = missing.data() + c * nb + b0;
                    for (std::size_t i = 0; i < n; ++i) {
                        if (v[i] < 0)
                            miss[i] = 1;
                        else
                            acc[i] += wc * v[i];
                    }
                }
        });
        for (const auto& e : errors)
            if (!e.empty()) {
                error = format("basis material \"{}\": {}", basis.names()[m], e);
                return false;
            }
    }
    clamped = 0;
    table.missing = 0;
    for (std::size_t i = 0; i < 3 * nb; ++i) {
        if (missing[i]) {
            table.rgb[i] = -1.0;
            table.missing++;
        } else if (table.rgb[i] < 0) {
            // A negative mixture value would read as "missing": store no light.
            table.rgb[i] = 0.0;
            clamped++;
        }
    }
    return true;
}

} // namespace merlfit
