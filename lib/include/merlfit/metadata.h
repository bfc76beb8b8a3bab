#pragma once
/// \file metadata.h
/// The estimate carried by an image (SPEC §5): an EstimateRecord written into
/// and read back from an OIIO::ImageSpec, so that a stored estimate can be
/// relit later without solving again. Arrays are float (OpenEXR drops int and
/// double arrays).

#include <merlfit/basis.h>
#include <merlfit/render.h>

#include <OpenImageIO/imageio.h>

#include <string>
#include <vector>

namespace merlfit {

/// Version of the library ("0.1.0"), written as merlfit:version.
const char* version();

/// Everything SPEC §5 stores about an estimate.
struct EstimateRecord {
    MixtureWeights weights; ///< merlfit:weights:R/G/B, 3n each, basis order
    std::vector<std::string> basis_names; ///< merlfit:basis, material names in basis order
    std::string basis_digest; ///< merlfit:basis_digest
    std::string class_name; ///< merlfit:class ("none" for baselines)
    int class_index = -1; ///< merlfit:class_index (-1 for baselines)
    std::string method; ///< merlfit:method ("classes", "lsq", …)
    float lambda = 0; ///< merlfit:lambda (relative, as EstimateOptions)
    float rmse = 0; ///< merlfit:rmse, relative RMSE of the re-rendering
    std::vector<float> candidate_errors; ///< merlfit:candidate_errors, one per class candidate
    std::string probe; ///< merlfit:probe, the probe of the fit
    float probe_rotate = 0; ///< merlfit:probe_rotate, degrees about +Y
    std::string working_space; ///< merlfit:working_space, OCIO space of the solve
    std::string version; ///< merlfit:version of the writer

    /// True when the record holds weights (3n per channel, n = basis_names.size()).
    bool valid() const
    {
        return !basis_names.empty() && weights[0].size() == 3 * basis_names.size()
            && weights[1].size() == weights[0].size() && weights[2].size() == weights[0].size();
    }
};

/// Writes every key of SPEC §5 (and merlfit:method) into `spec`; an empty
/// candidate list (baseline methods) writes no merlfit:candidate_errors.
void write_estimate_metadata(OIIO::ImageSpec& spec, const EstimateRecord& record);

/// True when `spec` carries merlfit:weights:R (an image written with an estimate).
bool has_estimate_metadata(const OIIO::ImageSpec& spec);

/// Reads the record back. Fails, naming the key and the values, when a key is
/// missing or has the wrong type, or when the weight counts do not match 3n
/// for the n names of merlfit:basis, or a weight is not finite.
bool read_estimate_metadata(
    const OIIO::ImageSpec& spec, EstimateRecord& record, std::string& error);

/// Checks that `basis` is the basis the record was fitted with (same names in
/// the same order, same digest); `error` says what differs.
bool check_record_basis(const EstimateRecord& record, const Basis& basis, std::string& error);

/// Splits "a,b,c" at commas (empty fields dropped).
std::vector<std::string> split_names(const std::string& list);
/// Joins names with commas.
std::string join_names(const std::vector<std::string>& names);

} // namespace merlfit
