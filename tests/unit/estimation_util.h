#pragma once
// Shared scenes for the estimation tests: a small synthetic basis, its class
// model, a built-in probe at low resolution and the basis images of a small map
// (the figures and the noise come from tests/support).

#include <merlfit/estimate.h>
#include <merlfit/render.h>

#include "stats.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace merlfit_test {

using namespace merlfit;

/// Standard normal numbers of a seed: Rng::normal() as next().
struct Gauss : Rng {
    using Rng::Rng;
    double next() { return normal(); }
};

inline Probe builtin(const std::string& name, int width = 128)
{
    Probe p;
    Error err;
    EXPECT_TRUE(builtin_probe(name, ProbeOptions(), p, err)) << err;
    return width > 0 && width < p.width ? downsample_probe(p, width) : p;
}

inline std::shared_ptr<Basis> synth(int count, const std::vector<std::string>& exclude = {})
{
    std::string err;
    auto b = Basis::open("builtin:synth:count=" + std::to_string(count), exclude, err);
    EXPECT_TRUE(b) << err;
    return b;
}

inline BasisImages images_of(
    const Basis& basis, const Probe& probe, const ReflectanceMap& geo, int quality = 2)
{
    RenderOptions ro;
    ro.quality = quality;
    BasisImages img;
    std::string err;
    EXPECT_TRUE(render_basis_images(basis, probe, geo, ro, img, err)) << err;
    return img;
}

inline ClassModel model_of(const Basis& basis)
{
    ClassModelOptions o;
    ClassModel m;
    std::string err;
    EXPECT_TRUE(build_class_model(basis, o, m, err)) << err;
    return m;
}

inline int material_index(const Basis& b, const std::string& name)
{
    for (std::size_t i = 0; i < b.names().size(); ++i)
        if (b.names()[i] == name)
            return int(i);
    ADD_FAILURE() << "no material " << name;
    return 0;
}

inline bool all_finite(const MixtureWeights& w)
{
    for (const auto& c : w)
        for (float v : c)
            if (!std::isfinite(v))
                return false;
    return true;
}

/// A map with the values of material `m` rendered through the basis images.
inline ReflectanceMap map_of(
    const Basis& basis, const BasisImages& img, const ReflectanceMap& geo, std::size_t m)
{
    ReflectanceMap map = geo;
    map.rgb = rerender(img, material_weights(basis, m));
    return map;
}

} // namespace merlfit_test
