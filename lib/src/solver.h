#pragma once
/// \file solver.h
/// Private: regularised least squares on the normal equations of precomputed
/// Gram matrices (built by gram.h). Eigen stays inside the .cpp files that
/// need it; this header is plain C++ so the unit tests need no Eigen include
/// path.
///
/// Every problem is  min_w ||Y w − y||² + (w − μ)ᵀ D (w − μ)  given only
/// G = YᵀY (k×k), b = Yᵀy and yy = yᵀy, a prior mean μ and a diagonal D ≥ 0.

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace merlfit {
namespace solver {

/// Normal equations of a least-squares problem over k unknowns.
struct NormalSystem {
    int k = 0;
    std::vector<double> gram; ///< k×k, symmetric, row-major: G = YᵀY
    std::vector<double> rhs; ///< k: b = Yᵀy
    double yy = 0; ///< yᵀy
};

/// (w − μ)ᵀ D (w − μ); empty vectors mean μ = 0, D = 0.
struct Regulariser {
    std::vector<double> mean; ///< μ, k entries or empty
    std::vector<double> diag; ///< D ≥ 0, k entries or empty
};

/// How a solve went.
struct SolveReport {
    std::string path; ///< "cholesky", "svd" (its fallback), "nnls", "nnls+svd", "cod", "qp", "none"
    double condition = 1; ///< condition estimate of the equilibrated solved matrix
    int rank = 0; ///< numerical rank used (k minus excluded/truncated)
    int excluded = 0; ///< unknowns without data nor prior (fixed at 0)
    int iterations = 0; ///< NNLS outer iterations
    bool fell_back = false; ///< Cholesky failed or was too ill-conditioned
};

/// Condition estimate above which the Cholesky result is not trusted.
constexpr double kMaxCondition = 1e12;

/// Restriction of a system to the unknowns `index` (others fixed at 0).
NormalSystem restrict_system(const NormalSystem& sys, const std::vector<int>& index);

/// ||Y w − y||² from the Gram form, clamped at 0.
double residual(const NormalSystem& sys, const std::vector<double>& w);
/// Full objective ||Y w − y||² + (w − μ)ᵀ D (w − μ).
double objective(const NormalSystem& sys, const Regulariser& reg, const std::vector<double>& w);

/// Regularised solve: equilibrate A = G + D by 1/sqrt(A_ii), Cholesky with a
/// condition estimate; when the factorisation fails or the estimate exceeds
/// kMaxCondition, a truncated eigen-decomposition (the SVD of the symmetric
/// matrix, eigenvalues below its largest / kMaxCondition dropped). Unknowns with A_ii = 0 (zero
/// column, no prior) are excluded and set to 0. False (with a message) only on
/// non-finite input or output.
bool solve_regularised(const NormalSystem& sys, const Regulariser& reg, std::vector<double>& w,
    SolveReport& report, std::string& error);

/// Same objective subject to w ≥ 0: Lawson–Hanson active set on the Gram form
/// (equilibrated), each passive-set solve by Cholesky with the same SVD fallback.
/// `path`, when given, receives the feasible iterate after every outer
/// iteration (one variable entered, w ≥ 0, original units): a nested sequence
/// of supports from the empty one to the optimum, for early stopping.
/// `start`, when given (sys.k values), is a warm start: its positive entries
/// are the first passive set, solved on before any variable enters (the path
/// then begins there). solve_constrained starts each round's dual from the
/// round before's multipliers.
bool solve_nonnegative(const NormalSystem& sys, const Regulariser& reg, std::vector<double>& w,
    SolveReport& report, std::string& error, std::vector<std::vector<double>>* path = nullptr,
    const std::vector<double>* start = nullptr);

/// Effective number of parameters of the regularised solve: tr((G + D)⁻¹G),
/// in [0, k] (k when G + D is singular).
double ridge_dof(const NormalSystem& sys, const Regulariser& reg);

/// Linear inequalities A w ≥ 0 on the unknowns: `rows` rows of k values,
/// row-major (row b at values + b·k). Float, as the lattice of basis BRDF
/// values they come from: half the bytes to scan, with nothing rounded.
struct Inequalities {
    int rows = 0;
    std::vector<float> values;
    /// Optional (bound_blocks): for each block of kBoundRows rows (the last
    /// rows % kBoundRows rows have none), each column's smallest and largest
    /// value (−∞ and +∞ where the block holds a non-finite value), block b's
    /// at b·k. A scan of A w skips a block whose rows all provably hold with
    /// a margin; nothing else changes. Made again whenever `values` change.
    std::vector<float> block_lo, block_hi;
    float abs_max = 0; ///< with the bounds: the largest |value| (+∞ if one is not finite)
};

/// Rows per block of Inequalities::block_lo / block_hi.
constexpr int kBoundRows = 8;

/// Fills ineq.block_lo and block_hi from its values (k = values / rows).
void bound_blocks(Inequalities& ineq);

/// Same objective subject to A w ≥ 0 (signed weights; e.g. the mixture BRDF
/// non-negative at lattice bins). A strictly convex problem by constraint
/// generation: the QP over a working set of rows is solved through its dual
/// (λ ≥ 0 on the Gram of the rows in the metric of (G + D)⁻¹, by
/// solve_nonnegative), then the most violated rows join the set, until none is
/// violated (by 1e-9 of the norm of the iterate, or of 1e-6 of the free
/// optimum's where the iterate is smaller: a cone that holds only w = 0 ends
/// instead of chasing round-off): that optimum is the full problem's. G + D must be
/// positive definite after equilibration; a singular one gets a ridge of 1e-10
/// of its equilibrated diagonal (fell_back). `iterations` counts the rounds,
/// `rank` the rows with a positive multiplier. False, with the counts, when
/// n + 16 rounds (n unknowns; each round adds up to 8 rows) leave
/// rows violated: a degenerate set of rows, not a real fit's lattice.
bool solve_constrained(const NormalSystem& sys, const Regulariser& reg, const Inequalities& ineq,
    std::vector<double>& w, SolveReport& report, std::string& error);

/// G + D of one system's Gram and one ridge, equilibrated and Cholesky-factored
/// once for the two questions a signed class solve asks of it: its ridge_dof
/// (dof(), the bits of ridge_dof, which factors the same matrix on its own),
/// then its solve_constrained (the free function is one of these). It keeps
/// what it needs of G and D and depends on nothing else: every map fitted
/// against one set of basis images (each its own b, yᵀy and prior mean μ)
/// can share one. Safe to use from several threads at once.
class RidgeFactor {
public:
    RidgeFactor(const NormalSystem& sys, const Regulariser& reg);
    ~RidgeFactor();
    RidgeFactor(const RidgeFactor&) = delete;
    RidgeFactor& operator=(const RidgeFactor&) = delete;

    /// ridge_dof(sys, reg) of the system and regulariser it was made from.
    double dof() const;
    /// solve_constrained(sys, reg, ineq, w, report, error), where sys.gram and
    /// reg.diag must be those it was made from (a different k or D is an error).
    bool solve_constrained(const NormalSystem& sys, const Regulariser& reg,
        const Inequalities& ineq, std::vector<double>& w, SolveReport& report,
        std::string& error) const;

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

/// Minimum-norm least squares (no regulariser): the pseudo-inverse solution of
/// G w = b by complete orthogonal decomposition of G (relative threshold
/// 1e-13 on G, i.e. ~3e-7 on the singular values of Y).
bool solve_min_norm(
    const NormalSystem& sys, std::vector<double>& w, SolveReport& report, std::string& error);

/// Symmetric eigen-decomposition of a k×k Gram (for GCV): values ascending,
/// vectors column-major (eigenvector i at vectors[i·k ...]).
struct Spectrum {
    int k = 0;
    std::vector<double> values;
    std::vector<double> vectors;
};
bool spectrum(const std::vector<double>& gram, int k, Spectrum& out, std::string& error);

/// Generalised cross-validation for the ridge ||Y w − y||² + t ||w − μ||² with
/// m data points: GCV(t) = m·RSS(t) / (m − tr H(t))², evaluated exactly in the
/// eigenbasis of G. `g` = b − Gμ, `r0` = ||y − Yμ||². Searches `steps`
/// log-spaced t in [t_lo, t_hi] and refines around the best; returns t.
double gcv_ridge(const Spectrum& spec, const std::vector<double>& g, double r0, double m,
    double t_lo, double t_hi, int steps = 49, double* best_score = nullptr);

/// Independent high-precision reference: long double Jacobi SVD of the stacked
/// matrix [Y; D^½] against [y; D^½ μ] (minimum norm if rank deficient, relative
/// singular value threshold `rcond`). Y is m×k, column-major, in double.
bool solve_reference(const std::vector<double>& Y, int m, int k, const std::vector<double>& y,
    const Regulariser& reg, std::vector<double>& w, double rcond = 1e-18);

} // namespace solver
} // namespace merlfit
