#include "reference_render.h"

namespace merlfit_test {

using namespace merlfit;

ShadingFrame shading_frame(const Vec3& n)
{
    ShadingFrame fr;
    fr.n = n;
    fr.t = normalize(cross(std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0}, n));
    fr.b = cross(n, fr.t);
    fr.wo = fr.local(kViewDirection);
    return fr;
}

std::vector<double> reference_basis_images(
    const std::vector<MerlTable>& tables, const Probe& probe, const ReflectanceMap& map)
{
    const std::size_t brdfs = 3 * tables.size(), n = map.size();
    std::vector<double> out(3 * brdfs * n, 0.0);
    for (std::size_t m = 0; m < tables.size(); ++m)
        for (std::size_t p = 0; p < n; ++p) {
            const ShadingFrame fr = shading_frame(map.normals[p]);
            for_each_texel(probe, fr, [&](const Vec3& wi, const float* L, double w) {
                for (int ch = 0; ch < 3; ++ch) {
                    double rho = eval_merl(tables[m], ch, wi, fr.wo);
                    for (int c = 0; c < 3; ++c)
                        out[(c * brdfs + 3 * m + ch) * n + p] += L[c] * rho * w;
                }
            });
        }
    return out;
}

} // namespace merlfit_test
