#pragma once
/// \file reflectance_map.h
/// Reflectance maps (SPEC §2): square orthographic images of a unit sphere.
/// Only used pixels (disk ∩ alpha > 0.5) are kept, in row-major order.

#include <merlfit/color.h>
#include <merlfit/geometry.h>

#include <OpenImageIO/imagebuf.h>

#include <cstdint>
#include <string>
#include <vector>

namespace merlfit {

/// Errors of map_from_image for an all-black map or an empty mask start with
/// this text ("no signal: ...").
constexpr const char* kNoSignalPrefix = "no signal:";

/// Geometry (and optionally values) of the used pixels of a W×W map.
struct ReflectanceMap {
    int width = 0;
    std::vector<uint32_t> pixels;  ///< used pixel indices j·W + i, ascending
    std::vector<Vec3> normals;     ///< unit normal of each used pixel
    std::vector<float> rgb;        ///< 3 per used pixel (working space), may be empty

    std::size_t size() const { return pixels.size(); }
};

/// The full disk of a W×W map, no values.
ReflectanceMap sphere_geometry(int width);

/// Used pixels and values of an image already in the working space. Rejects
/// non-square images, NaN/Inf (count and first position), an all-black map,
/// an empty mask. `name` is used in messages. The errors of an all-black map
/// and of an empty mask (nothing to estimate from) start with kNoSignalPrefix.
bool map_from_image(const OIIO::ImageBuf& img, const std::string& name, ReflectanceMap& map,
                    std::string& error);

/// Reads a map with OIIO and converts `colorspace` (empty: file metadata, else
/// scene_linear) to the working space, then map_from_image.
bool read_reflectance_map(const std::string& path, const std::string& colorspace,
                          const ColorContext& colors, ReflectanceMap& map, std::string& error);

/// RGBA float image of the map's geometry: `rgb` (3 per used pixel) on used
/// pixels with alpha 1, zero elsewhere.
OIIO::ImageBuf map_to_image(const ReflectanceMap& geometry, const std::vector<float>& rgb);

}  // namespace merlfit
