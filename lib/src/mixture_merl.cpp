// A mixture of basis BRDFs as one whole MERL table (what merltool's
// --write-merl writes): the weighted sum per channel at every bin.

#include <merlfit/render.h>

#include "parallel.h"

#include <OpenImageIO/strutil.h>

#include <mutex>

namespace merlfit {

bool mixture_merl_table(const Basis& basis, const MixtureWeights& weights, MerlTable& table,
    std::size_t& clamped, std::string& error, int nthreads)
{
    const std::size_t nb = kMerlBins;
    for (int c = 0; c < 3; ++c)
        if (weights[c].size() != basis.brdfs()) {
            error = OIIO::Strutil::fmt::format("mixture_merl_table: {} weights in channel {}, "
                                               "the basis has {} BRDFs",
                weights[c].size(), c, basis.brdfs());
            return false;
        }
    table.rgb.assign(3 * nb, 0.0);
    std::vector<uint8_t> missing(3 * nb, 0);
    std::vector<uint32_t> bins(nb);
    for (std::size_t b = 0; b < nb; ++b)
        bins[b] = uint32_t(b);
    constexpr std::size_t kChunk = 65536;
    std::mutex failure_mutex;
    std::string failure;
    for (std::size_t m = 0; m < basis.materials(); ++m) {
        double wm[3][3];
        bool any = false;
        for (int c = 0; c < 3; ++c)
            for (int cc = 0; cc < 3; ++cc) {
                wm[c][cc] = weights[c][3 * m + cc];
                any = any || wm[c][cc] != 0.0;
            }
        if (!any)
            continue; // class solves leave non-members at zero: skip them
        // Chunks own disjoint bins, so the sums need no lock.
        detail::parallel_for_chunks(nb, kChunk, nthreads, [&](std::size_t b0, std::size_t b1) {
            const std::size_t n = b1 - b0;
            std::vector<float> vals(3 * n);
            std::string e;
            if (!basis.gather(m, bins.data() + b0, n, vals.data(), e)) {
                std::lock_guard<std::mutex> lock(failure_mutex);
                failure = e;
                return;
            }
            for (int cc = 0; cc < 3; ++cc) {
                const float* v = vals.data() + cc * n;
                for (int c = 0; c < 3; ++c) {
                    const double wc = wm[c][cc];
                    if (wc == 0.0)
                        continue;
                    double* acc = table.rgb.data() + c * nb + b0;
                    uint8_t* miss = missing.data() + c * nb + b0;
                    for (std::size_t i = 0; i < n; ++i) {
                        if (v[i] < 0)
                            miss[i] = 1; // missing in a member with weight: missing
                        else
                            acc[i] += wc * v[i];
                    }
                }
            }
        });
        if (!failure.empty()) {
            error = "basis material \"" + basis.names()[m] + "\": " + failure;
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
