#pragma once
/// \file gram.h
/// Private: the normal equations of float columns, G = YᵀY and b = Yᵀy in
/// double (a product of two floats is exact in double, so only the sums
/// round). Y is given as k columns of m floats, column j at Y + j·m.
///
/// Both run on thread_count(nthreads) workers through parallel.h, and their
/// results do not depend on that count: G is summed panel by panel in row
/// order, b column by column.

#include <cstddef>
#include <functional>
#include <vector>

namespace merlfit {
namespace solver {

/// The panels of rows in double of gram_from_columns, kept for the next call:
/// the three channels' Grams of one set of basis images share them (fresh
/// panels for each cost a one-shot merltool estimate about 7 ms on a
/// virtual machine).
struct GramScratch {
    std::vector<std::vector<double>> panels;
};

/// G = YᵀY (k×k, symmetric, row-major): Eigen's symmetric rank update
/// (a blocked GEMM) of each panel of rows converted to double; `scratch`
/// (optional) holds the panels from call to call.
void gram_from_columns(const float* Y, std::size_t m, int k, std::vector<double>& gram,
    int nthreads = 0, GramScratch* scratch = nullptr);

/// Writes rows [r0, r0 + n) of column j of Y, in double, to out[0, n).
using ColumnRows = std::function<void(int j, std::size_t r0, std::size_t n, double* out)>;

/// gram_from_columns of a Y (m rows, k columns) that is never stored whole:
/// each panel's columns come from `column_rows` (a scaled selection of
/// another array's entries, say), called concurrently for different panels.
void gram_from_rows(std::size_t m, int k, const ColumnRows& column_rows, std::vector<double>& gram,
    int nthreads = 0, GramScratch* scratch = nullptr);

/// aᵀb of m floats and m doubles (in lanes of partial sums, at memory speed).
double dot(const float* a, const double* b, std::size_t m);

/// b[j] = Y_jᵀy for the columns j in [j0, j1), on the calling thread, each
/// the bits of dot(); several columns share each read of y.
void rhs_range(
    const float* Y, std::size_t m, std::size_t j0, std::size_t j1, const double* y, double* b);

/// b = Yᵀy (k entries).
void rhs_from_columns(const float* Y, std::size_t m, int k, const double* y, std::vector<double>& b,
    int nthreads = 0);

} // namespace solver
} // namespace merlfit
