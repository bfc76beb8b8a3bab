#pragma once
/// \file merl.h
/// MERL BRDF tables (SPEC §3): the exact file layout, the reference lookup and
/// bin-level access. Values are in physical units (stored × kMerlScale).
/// Also the MERL file as an OIIO image format (the plugin merl.imageio).

#include <merlfit/geometry.h>

#include <OpenImageIO/imageio.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace merlfit {

constexpr int kMerlThetaH = 90; ///< θh resolution (square-root spaced)
constexpr int kMerlThetaD = 90; ///< θd resolution
constexpr int kMerlPhiD = 180; ///< φd resolution over [0, π)
constexpr std::size_t kMerlBins = std::size_t(kMerlThetaH) * kMerlThetaD * kMerlPhiD; // 1458000
/// Stored value × scale = physical value, for R, G, B.
constexpr double kMerlScale[3] = {1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0};

/// Flat bin index (θh·90 + θd)·180 + φd.
constexpr uint32_t merl_bin_index(int theta_h, int theta_d, int phi_d)
{
    return uint32_t((theta_h * kMerlThetaD + theta_d) * kMerlPhiD + phi_d);
}

/// Bin of the direction pair as MERL's reference reader computes it:
/// Rusinkiewicz half/difference angles in the local frame whose z axis is the
/// normal, φd folded into [0, π), indices clamped. wi and wo need not be unit.
/// Exactly reciprocal: the angles are computed symmetrically in (wi, wo).
uint32_t merl_bin(const Vec3& wi, const Vec3& wo);

/// Rusinkiewicz angles (radians) of a direction pair in the local frame:
/// θh ∈ [0, π/2], θd ∈ [0, π/2] for upper-hemisphere pairs, φd ∈ (-π, π].
void half_diff_angles(
    const Vec3& wi, const Vec3& wo, double& theta_h, double& theta_d, double& phi_d);

/// Reference index formulas of SPEC §3 (clamped to the table).
int merl_theta_h_index(double theta_h);
int merl_theta_d_index(double theta_d);
/// φd index: folds φd < 0 by +π first, and φd = π (in the plane of incidence)
/// to 0, its reciprocal twin, so that merl_bin(wi, wo) == merl_bin(wo, wi)
/// exactly; the reference reader clamps π to index 179 instead.
int merl_phi_d_index(double phi_d);

/// Representative angles of a bin (the centre of its cell in index space),
/// where the synthetic database evaluates its analytic materials.
void merl_bin_center(uint32_t bin, double& theta_h, double& theta_d, double& phi_d);

/// A whole MERL table in double precision (35 MB). Prefer Basis::gather to
/// touch only the bins a scene needs.
struct MerlTable {
    std::string name; ///< material name (file stem)
    std::vector<double> rgb; ///< 3·kMerlBins physical values, channel-planar; < 0 = missing
    std::size_t missing = 0; ///< number of (channel, bin) entries marked missing

    /// Physical value of channel c (0..2) at a bin; missing bins give 0.
    double value(int c, uint32_t bin) const
    {
        double v = rgb[std::size_t(c) * kMerlBins + bin];
        return v < 0 ? 0.0 : v;
    }
    bool is_missing(int c, uint32_t bin) const { return rgb[std::size_t(c) * kMerlBins + bin] < 0; }
};

/// Reads a MERL .binary file. Rejects unreadable paths, truncated files,
/// header/size mismatch and NaN/Inf with a message naming the file and numbers.
bool read_merl(const std::string& path, MerlTable& table, std::string& error);

/// Writes a MERL .binary file (missing bins as -1), whole or not at all.
bool write_merl(const std::string& path, const MerlTable& table, std::string& error);

/// BRDF value (1/sr) of channel c for the pair (wi, wo) in the local frame
/// (z = normal) with the reference lookup; 0 below the horizon or missing.
double eval_merl(const MerlTable& table, int c, const Vec3& wi, const Vec3& wo);

// ---- The MERL file as an OIIO image ----------------------------------------

/// The MERL .binary file as an OIIO image (SPEC §3): 180 wide (φd index),
/// 8100 high (row = θh index · 90 + θd index), channels R, G, B, A in float;
/// RGB in physical units (1/sr), A = 1 for measured bins and 0 for missing
/// ones, whose RGB read as 0. Writing such an image as .binary gives back the
/// MERL file (pixels with A < 0.5 become missing bins, stored as -1).
///
/// Metadata: "merl:material" (file stem), "merl:missing" (number of missing
/// (channel, bin) entries, as MerlTable::missing), "merl:dims",
/// "oiio:ColorSpace" = "Linear Rec.709 (sRGB)".
///
/// The same reader and writer are exported by the plugin merl.imageio.so (found
/// through OIIO_LIBRARY_PATH) and registered in-process by register_merl_imageio().

constexpr int kMerlImageWidth = 180; ///< φd index
constexpr int kMerlImageHeight = 8100; ///< θh index · 90 + θd index

/// Declares the "merl" format (extension "binary") to OIIO in this process, so
/// ImageInput::open and ImageBuf read MERL files without OIIO_LIBRARY_PATH.
/// Safe to call any number of times from any thread.
void register_merl_imageio();

/// A new MERL reader or writer (caller owns it); what the plugin exports.
OIIO::ImageInput* create_merl_input();
OIIO::ImageOutput* create_merl_output();

/// {"binary", nullptr}: the file extensions of the format.
extern const char* merl_file_extensions[];

/// Version string of the library providing the format ("merlfit X.Y.Z").
const char* merl_imageio_library_version_string();

} // namespace merlfit
