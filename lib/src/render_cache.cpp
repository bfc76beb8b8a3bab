// On-disk cache of basis images, keyed by a digest of everything they depend
// on: the probe's pixels and options, the map's geometry and mask, the basis
// digest, the quality settings and a format version.

#include "cache.h"
#include "render_pairs.h"

#include <cstring>

namespace merlfit {

namespace {
constexpr const char* kKind = "basis-images";
// Bump when the rendering changes its results for the same inputs.
constexpr int64_t kFormatVersion = 1;
constexpr char kMagic[8] = {'M', 'F', 'B', 'I', 'M', 'G', '0', '1'};
} // namespace

std::string basis_images_key(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options)
{
    Digest d;
    d.update(std::string(kKind));
    d.update_int(kFormatVersion);
    // Probe: pixels (after colour conversion and exposure) and options.
    d.update_int(int64_t(probe.layout));
    d.update_int(probe.width);
    d.update_int(probe.height);
    d.update_double(probe.rotate_deg);
    d.update_double(probe.exposure_ev);
    d.update_int(int64_t(probe.rgb.size()));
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
        d.update_int(q.finest_width);
        d.update_int(q.base_width);
        d.update_double(q.kappa);
        d.update_double(q.energy_eps);
        d.update_double(q.horizon_deg);
        d.update_double(q.dim_radiance);
        d.update_double(q.dim_kappa);
    }
    return d.hex();
}

bool basis_images_read(const std::string& dir, const std::string& key, std::size_t pixels,
    std::size_t brdfs, BasisImages& images)
{
    std::vector<char> blob;
    if (!cache_read(dir, kKind, key, blob))
        return false;
    const std::size_t header = sizeof kMagic + 2 * sizeof(uint64_t);
    const std::size_t count = 3 * brdfs * pixels;
    if (blob.size() != header + count * sizeof(float) || std::memcmp(blob.data(), kMagic, 8) != 0)
        return false;
    uint64_t p = 0, k = 0;
    std::memcpy(&p, blob.data() + 8, 8);
    std::memcpy(&k, blob.data() + 16, 8);
    if (p != pixels || k != brdfs)
        return false;
    images = BasisImages();
    images.pixels = pixels;
    images.brdfs = brdfs;
    images.digest = key;
    images.values.resize(count);
    std::memcpy(images.values.data(), blob.data() + header, count * sizeof(float));
    return true;
}

bool basis_images_write(const std::string& dir, const BasisImages& images, std::string& error)
{
    const std::size_t header = sizeof kMagic + 2 * sizeof(uint64_t);
    std::vector<char> blob(header + images.values.size() * sizeof(float));
    uint64_t p = images.pixels, k = images.brdfs;
    std::memcpy(blob.data(), kMagic, 8);
    std::memcpy(blob.data() + 8, &p, 8);
    std::memcpy(blob.data() + 16, &k, 8);
    std::memcpy(blob.data() + header, images.values.data(), images.values.size() * sizeof(float));
    return cache_write(dir, kKind, images.digest, blob, error);
}

} // namespace merlfit
