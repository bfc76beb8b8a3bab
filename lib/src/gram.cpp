// Normal equations of float columns (gram.h).

#include "gram.h"

#include "parallel.h"
#include "simd4.h"

#include <Eigen/Core>

#include <algorithm>
#include <cstdlib>
#include <cstring>

namespace merlfit {
namespace solver {

namespace {

// Rows of one panel: its double copy (kPanel × k) stays in the L2/L3 cache
// for k up to a few hundred, and the per-panel sum into G (k² adds) is small
// beside the panel's k²·kPanel/2 products.
constexpr std::size_t kPanel = 2048;

// Independent partial sums of a dot product: enough to hide the latency of
// the vector FMAs they compile to, so that the loop runs at memory speed.
constexpr std::size_t kLanes = 16;

// Eigen's rank update allocates its packing workspace (about 0.8 MB for 300
// columns) at every call and frees it after. glibc maps each block above its
// mmap threshold afresh, so each such workspace was faulted in again page by
// page (a first fit: 55 of them, 11k page faults, once the library's large
// arrays no longer went through malloc); once a mapped block is freed, glibc
// raises the threshold to its size (mallopt(3)). Freeing one block of 2 MB
// once makes the workspaces come from the heap and be reused.
void keep_workspaces_in_heap()
{
    static const bool done = [] {
        void* volatile block = std::malloc(std::size_t(2) << 20); // volatile: kept as written
        std::free(block);
        return true;
    }();
    (void)done;
}

} // namespace

double dot(const float* a, const double* b, std::size_t m)
{
    double s[kLanes] = {};
    std::size_t i = 0;
    for (; i + kLanes <= m; i += kLanes)
        for (std::size_t l = 0; l < kLanes; ++l)
            s[l] += double(a[i + l]) * b[i + l];
    for (std::size_t l = 0; i < m; ++i, ++l)
        s[l] += double(a[i]) * b[i];
    for (std::size_t w = kLanes / 2; w > 0; w /= 2) // pairwise
        for (std::size_t l = 0; l < w; ++l)
            s[l] += s[l + w];
    return s[0];
}

namespace {

using detail::Double4;
using detail::load4;

/// dot() of `C` columns at once: each load of b serves C columns (b is
/// larger than the L1 cache, so reading it again per column was the cost),
/// with every column summed in dot()'s lanes and order, so the bits are dot()'s.
template <int C> void dots(const float* const* a, const double* b, std::size_t m, double* out)
{
    static_assert(kLanes == 16, "four registers of four lanes per column");
    Double4 s[C][4] = {};
    std::size_t i = 0;
    for (; i + kLanes <= m; i += kLanes)
        for (int q = 0; q < 4; ++q) {
            Double4 bq;
            std::memcpy(&bq, b + i + 4 * q, sizeof bq);
            for (int c = 0; c < C; ++c)
                s[c][q] += load4(a[c] + i + 4 * q) * bq;
        }
    for (int c = 0; c < C; ++c) {
        double lane[kLanes];
        std::memcpy(lane, s[c], sizeof lane);
        for (std::size_t j = i, l = 0; j < m; ++j, ++l)
            lane[l] += double(a[c][j]) * b[j];
        for (std::size_t w = kLanes / 2; w > 0; w /= 2) // pairwise
            for (std::size_t l = 0; l < w; ++l)
                lane[l] += lane[l + w];
        out[c] = lane[0];
    }
}

} // namespace

void rhs_range(
    const float* Y, std::size_t m, std::size_t j0, std::size_t j1, const double* y, double* b)
{
    constexpr int kColumns = 3; // 12 accumulators, one register of b and one of Y
    std::size_t j = j0;
    for (; j + kColumns <= j1; j += kColumns) {
        const float* a[kColumns];
        for (int c = 0; c < kColumns; ++c)
            a[c] = Y + (j + std::size_t(c)) * m;
        dots<kColumns>(a, y, m, b + j);
    }
    for (; j < j1; ++j)
        b[j] = dot(Y + j * m, y, m);
}

void gram_from_rows(std::size_t m, int k, const ColumnRows& column_rows, std::vector<double>& gram,
    int nthreads, GramScratch* scratch)
{
    gram.assign(std::size_t(k) * k, 0.0);
    if (k == 0 || m == 0)
        return;
    using Eigen::MatrixXd;
    keep_workspaces_in_heap();
    const std::size_t panels = (m + kPanel - 1) / kPanel;
    const int workers = detail::worker_count(panels, nthreads);
    // Groups of `workers` panels run at once, each into its own partial;
    // the partials are then added in panel order, so the sums (and so the
    // bits of G) are those of one thread.
    std::vector<MatrixXd> partial(std::size_t(workers), MatrixXd(k, k));
    GramScratch local;
    std::vector<std::vector<double>>& rows = (scratch ? *scratch : local).panels;
    if (rows.size() < std::size_t(workers))
        rows.resize(std::size_t(workers));
    MatrixXd total = MatrixXd::Zero(k, k);
    for (std::size_t first = 0; first < panels; first += std::size_t(workers)) {
        const std::size_t group = std::min(panels - first, std::size_t(workers));
        detail::parallel_for_each(group, nthreads, [&](std::size_t i, int) {
            const std::size_t r0 = (first + i) * kPanel, n = std::min(kPanel, m - r0);
            if (rows[i].size() < n * std::size_t(k))
                rows[i].resize(kPanel * std::size_t(k));
            Eigen::Map<MatrixXd> Yd(rows[i].data(), Eigen::Index(n), k);
            for (int j = 0; j < k; ++j)
                column_rows(j, r0, n, Yd.col(j).data());
            partial[i].setZero();
            partial[i].selfadjointView<Eigen::Lower>().rankUpdate(Yd.transpose());
        });
        for (std::size_t i = 0; i < group; ++i)
            total.triangularView<Eigen::Lower>() += partial[i];
    }
    for (int i = 0; i < k; ++i)
        for (int j = 0; j <= i; ++j) {
            double v = total(i, j);
            gram[std::size_t(i) * k + j] = v;
            gram[std::size_t(j) * k + i] = v;
        }
}

void gram_from_columns(const float* Y, std::size_t m, int k, std::vector<double>& gram,
    int nthreads, GramScratch* scratch)
{
    gram_from_rows(
        m, k,
        [&](int j, std::size_t r0, std::size_t n, double* out) {
            const float* col = Y + std::size_t(j) * m + r0;
            for (std::size_t r = 0; r < n; ++r)
                out[r] = double(col[r]);
        },
        gram, nthreads, scratch);
}

void rhs_from_columns(
    const float* Y, std::size_t m, int k, const double* y, std::vector<double>& b, int nthreads)
{
    b.assign(std::size_t(k), 0.0);
    // Reading Y (m·k floats, far larger than the caches) is the cost: the
    // columns are split over the workers so both cores stream.
    detail::parallel_for_chunks(std::size_t(k), 8, nthreads,
        [&](std::size_t j0, std::size_t j1) { rhs_range(Y, m, j0, j1, y, b.data()); });
}

} // namespace solver
} // namespace merlfit
