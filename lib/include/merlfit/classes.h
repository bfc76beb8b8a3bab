#pragma once
/// \file classes.h
/// Material classes (lighting-independent, once per basis): SVD of the 3n basis
/// BRDFs, N kept dimensions, a K-component Gaussian mixture fitted by EM, each
/// basis BRDF assigned to its most likely component.

#include <merlfit/basis.h>

#include <string>
#include <vector>

namespace merlfit {

struct ClassModelOptions {
    int dims = 4; ///< N, kept SVD dimensions
    int components = 4; ///< K, Gaussian mixture components = classes
    std::string cache_dir; ///< empty = no cache
    int nthreads = 0;
};

struct MaterialClass {
    std::string name; ///< readable name from the documented rule
    std::vector<int> members; ///< basis BRDF indices (0..3n-1)
    double prior = 0; ///< mixture weight
    std::vector<double> mean; ///< N, component mean in the reduced space
    std::vector<double> cov; ///< N×N row-major, component covariance
};

struct ClassModel {
    int dims = 0;
    std::string basis_digest;
    std::vector<MaterialClass> classes; ///< K entries (possibly fewer if empty ones are dropped)
    std::vector<int> assignment; ///< class of each basis BRDF (3n)
    /// Reduced coordinates of a mixture BRDF Σ w_k ρ_k: z = projection · w + offset,
    /// projection N×3n row-major, offset N. Used for the prior of a candidate.
    std::vector<double> projection;
    std::vector<double> offset;

    /// Negative log density of reduced coordinates z (N) under the mixture.
    double neg_log_prior(const std::vector<double>& z) const;
    /// −log(π_j N(z; mean_j, cov_j)) of class j alone; +∞ for a degenerate class.
    double neg_log_component(std::size_t j, const std::vector<double>& z) const;
};

/// Builds (or loads from options.cache_dir, keyed by the basis digest, N, K) the class model.
bool build_class_model(
    const Basis& basis, const ClassModelOptions& options, ClassModel& model, std::string& error);

} // namespace merlfit
