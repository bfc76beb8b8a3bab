// A short tour of the merlfit library API: open the built-in synthetic basis,
// take a built-in probe, render one material into a small reflectance map,
// estimate it from the other materials, and print the chosen class and the
// error. ctest runs it (12 materials, a 32x32 map: well under a second of work).

#include <merlfit/merlfit.h>

#include <cmath>
#include <cstdio>
#include <string>

int main()
{
    using namespace merlfit;
    std::string error;
    const std::string held_out = "synth-plastic-red-rough";

    // The full basis (to render the truth) and the basis without it (to fit).
    auto full = Basis::open("builtin:synth:count=12", {}, error);
    auto basis = full ? Basis::open("builtin:synth:count=12", {held_out}, error) : nullptr;
    if (!basis) {
        std::fprintf(stderr, "api_example: %s\n", error.c_str());
        return 1;
    }
    std::size_t m = 0;
    while (m < full->materials() && full->names()[m] != held_out)
        ++m;

    Probe sky;
    Error failure; // calls whose failures differ in kind (no light, no signal) report an Error
    if (!builtin_probe("sky", ProbeOptions(), sky, failure)) {
        std::fprintf(stderr, "api_example: %s\n", failure.message.c_str());
        return 1;
    }

    // The "photograph": the held-out material on a 32x32 sphere under the sky.
    ReflectanceMap map = sphere_geometry(32);
    RenderOptions render;
    render.quality = 1;
    if (!render_mixture(*full, material_weights(*full, m), sky, map, render, map.rgb, error)) {
        std::fprintf(stderr, "api_example: %s\n", error.c_str());
        return 1;
    }

    // Lighting-independent classes, the basis images under the sky, the fit.
    ClassModel model;
    BasisImages images;
    Estimate estimate;
    if (!build_class_model(*basis, ClassModelOptions(), model, error)
        || !render_basis_images(*basis, sky, map, render, images, error)) {
        std::fprintf(stderr, "api_example: %s\n", error.c_str());
        return 1;
    }
    if (!estimate_brdf(images, map, model, EstimateOptions(), estimate, failure)) {
        std::fprintf(stderr, "api_example: %s\n", failure.message.c_str());
        return 1;
    }

    std::printf("held-out %s, fitted from %zu materials\n", held_out.c_str(), basis->materials());
    std::printf("class %s (%d of %zu), lambda %g, relative RMSE %.3f%%\n",
        estimate.class_name.c_str(), estimate.class_index, model.classes.size(), estimate.lambda,
        100.0 * estimate.rmse);
    for (const auto& c : estimate.candidates)
        std::printf("  candidate %-14s error %.4g\n", c.class_name.c_str(), c.error);
    // A sample that cannot fail is no sample: a bad fit of an easy case is an error.
    return std::isfinite(estimate.rmse) && estimate.rmse < 0.25 ? 0 : 1;
}
