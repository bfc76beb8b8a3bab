#pragma once
/// \file reference_render.h
/// The SPEC §2 sum written the obvious way, as the independent reference the
/// renderer is tested and benchmarked against: every pixel, every probe
/// texel, a local frame per normal.

#include <merlfit/geometry.h>
#include <merlfit/merl.h>
#include <merlfit/scene.h>

#include <cmath>
#include <cstddef>
#include <vector>

namespace merlfit_test {

/// A pixel's local shading frame: tangent t, bitangent b, normal n, and the
/// view direction in it.
struct ShadingFrame {
    merlfit::Vec3 t, b, n, wo;
    /// Direction d (world) in the frame.
    merlfit::Vec3 local(const merlfit::Vec3& d) const { return {dot(d, t), dot(d, b), dot(d, n)}; }
};

ShadingFrame shading_frame(const merlfit::Vec3& n);

/// Calls f(wi, L, w) for every texel of `probe` above the horizon of the
/// frame: wi the light direction in the frame, L its 3 radiance values, w =
/// cos θi × the texel's solid angle. Returns the texels with a direction
/// (those below the horizon included), the count a naive renderer visits.
template <class F>
std::size_t for_each_texel(const merlfit::Probe& probe, const ShadingFrame& fr, F&& f)
{
    std::size_t visited = 0;
    for (int j = 0; j < probe.height; ++j)
        for (int i = 0; i < probe.width; ++i) {
            merlfit::Vec3 d;
            if (!probe.direction(i, j, d))
                continue;
            ++visited;
            double c = dot(fr.n, d);
            if (c <= 0)
                continue;
            f(merlfit::Vec3{dot(d, fr.t), dot(d, fr.b), c},
                &probe.rgb[(std::size_t(j) * probe.width + i) * 3], c * probe.solid_angle(i, j));
        }
    return visited;
}

/// Basis images of `tables` by the naive sum with eval_merl, in the layout
/// of BasisImages::values (light channel c, basis BRDF 3m + ch, pixel p at
/// (c·3n + 3m + ch)·pixels + p), in double.
std::vector<double> reference_basis_images(const std::vector<merlfit::MerlTable>& tables,
    const merlfit::Probe& probe, const merlfit::ReflectanceMap& map);

} // namespace merlfit_test
