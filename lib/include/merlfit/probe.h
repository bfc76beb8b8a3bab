#pragma once
/// \file probe.h
/// HDR light probes (SPEC §2): lat-long or angular map, in the working space,
/// with rotation and exposure applied, and exact box-filtered downsampling.

#include <merlfit/color.h>
#include <merlfit/geometry.h>

#include <cstddef>
#include <string>
#include <vector>

namespace merlfit {

enum class ProbeLayout { Auto, LatLong, Angular };

/// Errors of read_probe / builtin_probe / load_probe for an all-black probe
/// start with this text ("no light: ...").
constexpr const char* kNoLightPrefix = "no light:";

/// Options of --probe / --relight.
struct ProbeOptions {
    ProbeLayout layout = ProbeLayout::Auto;  ///< Auto: 2:1 lat-long, 1:1 angular
    std::string colorspace;                  ///< empty: file metadata, else scene_linear
    double rotate_deg = 0.0;                 ///< about +Y, CCW from above
    double exposure_ev = 0.0;                ///< radiance × 2^EV
};

/// Radiance samples of a probe in the working space.
struct Probe {
    std::string name;            ///< file path or builtin:NAME
    ProbeLayout layout = ProbeLayout::LatLong;
    int width = 0, height = 0;
    std::vector<float> rgb;      ///< width·height·3, row-major, radiance (W/sr/m² units of the file)
    double rotate_deg = 0.0;
    double exposure_ev = 0.0;
    /// Texel channels clamped to 0 after colour conversion (out-of-gamut
    /// colours of a wide-gamut file); file values that are negative beyond
    /// -1e-6 × max are rejected instead.
    std::size_t clamped = 0;

    /// World direction of texel (i, j) with rotation applied; false if the
    /// texel is outside an angular map's disk.
    bool direction(int i, int j, Vec3& d) const;
    /// Solid angle (sr) of texel (i, j); 0 outside an angular map's disk.
    double solid_angle(int i, int j) const;
};

/// Reads a probe with OIIO, converts to the working space with `colors`,
/// applies rotation/exposure. Rejects bad aspect ratio (unless forced),
/// NaN/Inf (count, first position), negative or all-black radiance.
/// An all-black probe (nothing to estimate from) gives an error that starts
/// with kNoLightPrefix, so a caller can tell it from an unreadable file.
bool read_probe(const std::string& path, const ProbeOptions& options, const ColorContext& colors,
                Probe& probe, std::string& error);

/// Built-in probes, no file: "sky" (sky with a sun, stiff), "indoor" (area lights), …
bool builtin_probe(const std::string& name, const ProbeOptions& options, Probe& probe,
                   std::string& error);
std::vector<std::string> builtin_probe_names();

/// Loads "builtin:NAME" or a file.
bool load_probe(const std::string& spec, const ProbeOptions& options, const ColorContext& colors,
                Probe& probe, std::string& error);

/// Exact box-filtered lat-long copy at `width`×`width/2` (solid-angle weighted
/// average radiance); angular maps are resampled to lat-long first.
Probe downsample_probe(const Probe& probe, int width);

}  // namespace merlfit
