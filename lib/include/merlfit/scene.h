#pragma once
/// \file scene.h
/// What a fit sees: the HDR light probe (lat-long or angular map, in the
/// working space, with rotation and exposure applied, exact box-filtered
/// downsampling) and the reflectance map (a square orthographic image of a unit
/// sphere whose used pixels are disk ∩ alpha > 0.5, kept in row-major order),
/// both in the frame of geometry.h (SPEC §2).

#include <merlfit/color.h>
#include <merlfit/error.h>
#include <merlfit/geometry.h>

#include <OpenImageIO/imagebuf.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace merlfit {

// ---- Light probes -------------------------------------------------------------

enum class ProbeLayout { Auto, LatLong, Angular };

/// Options of --probe / --relight.
struct ProbeOptions {
    ProbeLayout layout = ProbeLayout::Auto; ///< Auto: 2:1 lat-long, 1:1 angular
    std::string colorspace; ///< empty: file metadata, else scene_linear
    double rotate_deg = 0.0; ///< about +Y, CCW from above
    double exposure_ev = 0.0; ///< radiance × 2^EV
};

/// Radiance samples of a probe in the working space.
struct Probe {
    std::string name; ///< file path or builtin:NAME
    ProbeLayout layout = ProbeLayout::LatLong;
    int width = 0, height = 0;
    std::vector<float> rgb; ///< width·height·3, row-major, radiance (W/sr/m² units of the file)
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
/// An all-black probe (nothing to estimate from) is ErrorKind::NoSignal,
/// every other failure InvalidInput.
bool read_probe(const std::string& path, const ProbeOptions& options, const ColorContext& colors,
    Probe& probe, Error& error);

/// Built-in probes, no file: "sky" (sky with a sun, stiff), "indoor" (area lights), …
bool builtin_probe(
    const std::string& name, const ProbeOptions& options, Probe& probe, Error& error);
std::vector<std::string> builtin_probe_names();

/// Loads "builtin:NAME" or a file (errors as read_probe).
bool load_probe(const std::string& spec, const ProbeOptions& options, const ColorContext& colors,
    Probe& probe, Error& error);

/// A stable description of a probe and its options, as merlfit:probe records
/// it: "builtin:NAME" or the file's absolute path, then the options that
/// differ from the defaults ("/hdr/a.exr:layout=angular:rotate=90").
std::string probe_key(const std::string& spec, const ProbeOptions& options);

/// The probe as an RGB float image in the working space, exposure applied and,
/// for a lat-long probe, rotation baked in (columns resampled with linear
/// interpolation, exact when rotate_deg is a multiple of 360/width), so reading
/// the image back without options gives the same light. An angular map with a
/// rotation is refused (error set, false returned).
bool probe_to_image(const Probe& probe, OIIO::ImageBuf& image, std::string& error);

/// Digest (32 hex digits) of a probe's pixels, size, layout, rotation and
/// exposure: what a fit under it depends on.
std::string probe_digest(const Probe& probe);

/// Exact box-filtered lat-long copy at `width`×`width/2` (solid-angle weighted
/// average radiance); angular maps are resampled to lat-long first.
Probe downsample_probe(const Probe& probe, int width);

// ---- Reflectance maps ---------------------------------------------------------

/// Geometry (and optionally values) of the used pixels of a W×W map.
struct ReflectanceMap {
    int width = 0;
    std::vector<uint32_t> pixels; ///< used pixel indices j·W + i, ascending
    std::vector<Vec3> normals; ///< unit normal of each used pixel
    std::vector<float> rgb; ///< 3 per used pixel (working space), may be empty

    std::size_t size() const { return pixels.size(); }
};

/// The full disk of a W×W map, no values.
ReflectanceMap sphere_geometry(int width);

/// Used pixels and values of an image already in the working space. Rejects
/// non-square images, NaN/Inf (count and first position), an all-black map,
/// an empty mask. `name` is used in messages. An all-black map and an empty
/// mask (nothing to estimate from) are ErrorKind::NoSignal, the rest InvalidInput.
bool map_from_image(
    const OIIO::ImageBuf& img, const std::string& name, ReflectanceMap& map, Error& error);

/// Reads a map with OIIO and converts `colorspace` (empty: file metadata, else
/// scene_linear) to the working space, then map_from_image.
bool read_reflectance_map(const std::string& path, const std::string& colorspace,
    const ColorContext& colors, ReflectanceMap& map, Error& error);

/// RGBA float image of the map's geometry: `rgb` (3 per used pixel) on used
/// pixels with alpha 1, zero elsewhere.
OIIO::ImageBuf map_to_image(const ReflectanceMap& geometry, const std::vector<float>& rgb);

} // namespace merlfit
