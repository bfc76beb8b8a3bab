// On-disk cache of basis images, keyed by a digest of everything they depend
// on: the probe's pixels and options, the map's geometry and mask, the basis
// digest, the quality settings and a format version.

#include "blob.h"
#include "cache.h"
#include "render_pairs.h"

#include <cstring>

namespace merlfit {

namespace {
constexpr const char* kKind = "basis-images";
// Bump when the rendering changes its results for the same inputs.
constexpr int64_t kFormatVersion = 2; // 2: blob.h fields
} // namespace

std::string basis_images_key(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options)
{
    Digest d;
    d.update(std::string(kKind));
    d.update_int(kFormatVersion);
    // Probe: pixels (after colour conversion and exposure) and options.
    d.update_values(probe.layout, probe.width, probe.height, probe.rotate_deg, probe.exposure_ev,
        probe.rgb.size());
    d.update(probe.rgb.data(), probe.rgb.size() * sizeof(float));
    // Map: width and used pixels (normals follow from them).
    d.update_int(geometry.width);
    d.update_int(int64_t(geometry.pixels.size()));
    d.update(geometry.pixels.data(), geometry.pixels.size() * sizeof(uint32_t));
    // Basis and quality (the resolved settings, so retuning a level misses).
    d.update(basis.digest());
    d.update_int(int64_t(basis.brdfs()));
    // A forced grid refines every cell: the quality settings change nothing.
    d.update_int(options.env_width);
    if (options.env_width == 0) {
        detail::QualityParams q = detail::quality_params(options.quality);
        d.update_values(q.finest_width, q.base_width, q.kappa, q.energy_eps, q.horizon_deg,
            q.dim_radiance, q.dim_kappa);
    }
    return d.hex();
}

namespace {

// The fields before the values: the count they call for, or -1.
int64_t images_head(BlobReader& r, std::size_t pixels, std::size_t brdfs)
{
    if (uint64_t(r.i64()) != pixels || uint64_t(r.i64()) != brdfs)
        return -1;
    return int64_t(3 * brdfs * pixels);
}

// Rendered light is finite and non-negative: anything else is not an entry
// of ours (a NaN would fail every later solve).
bool valid_values(const std::vector<float>& values)
{
    return all_finite(values.data(), values.size(), 0.0);
}

BasisImages images_of(std::size_t pixels, std::size_t brdfs, std::vector<float> values)
{
    BasisImages images;
    images.pixels = pixels;
    images.brdfs = brdfs;
    images.values = std::move(values);
    return images;
}

} // namespace

bool detail::basis_images_from_blob(
    const std::vector<char>& blob, std::size_t pixels, std::size_t brdfs, BasisImages& images)
{
    std::vector<float> values;
    if (!floats_from_blob(blob, kKind, kFormatVersion,
            [&](BlobReader& r) { return images_head(r, pixels, brdfs); }, values)
        || !valid_values(values))
        return false;
    images = images_of(pixels, brdfs, std::move(values));
    return true;
}

bool basis_images_read(const std::string& dir, const std::string& key, std::size_t pixels,
    std::size_t brdfs, BasisImages& images)
{
    std::vector<float> values;
    if (!cache_read_floats(dir, kKind, key, kKind, kFormatVersion,
            [&](BlobReader& r) { return images_head(r, pixels, brdfs); }, values)
        || !valid_values(values))
        return false;
    images = images_of(pixels, brdfs, std::move(values));
    images.digest = key;
    return true;
}

bool basis_images_write(const std::string& dir, const BasisImages& images, std::string& error)
{
    BlobWriter w(kKind, kFormatVersion);
    w.i64(int64_t(images.pixels));
    w.i64(int64_t(images.brdfs));
    w.array(images.values.data(), images.values.size());
    return cache_write(dir, kKind, images.digest, w.bytes(), error);
}

} // namespace merlfit
