// Joint fit (joint.h): several (map, probe) views stacked into one system,
// each weighted by its own noise level, then the single-map estimator.

#include <merlfit/cache.h>
#include <merlfit/joint.h>

#include <cmath>

namespace merlfit {

bool stack_views(const std::vector<JointView>& views, JointStack& stack, std::string& error)
{
    stack = JointStack();
    if (views.empty()) {
        error = "stack_views: no map to fit";
        return false;
    }
    const std::size_t k3 = views[0].images ? views[0].images->brdfs : 0;
    std::vector<double> ms(views.size());
    double yy_all = 0, n_all = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        const JointView& jv = views[v];
        const std::string who = "map " + std::to_string(v + 1) + " \"" + jv.name + "\"";
        if (!jv.images || !jv.map) {
            error = "stack_views: " + who + " has no basis images or values";
            return false;
        }
        const std::size_t P = jv.images->pixels;
        if (jv.images->brdfs != k3 || jv.map->rgb.size() != 3 * P
            || jv.images->values.size() != 3 * k3 * P || P == 0) {
            error = "stack_views: " + who + ": " + std::to_string(jv.map->rgb.size() / 3)
                + " used pixels, basis images of " + std::to_string(P) + " pixels × "
                + std::to_string(jv.images->brdfs) + " BRDFs (map 1 has " + std::to_string(k3)
                + ")";
            return false;
        }
        double yy = 0;
        for (float x : jv.map->rgb)
            yy += double(x) * x;
        if (!std::isfinite(yy)) {
            error = "stack_views: " + who + " has non-finite values";
            return false;
        }
        if (!(yy > 0)) {
            error = "stack_views: no signal: " + who + " is black at all " + std::to_string(P)
                + " used pixels";
            return false;
        }
        ms[v] = yy / (3.0 * double(P));
        yy_all += yy;
        n_all += 3.0 * double(P);
    }
    const double pooled = yy_all / n_all;
    std::size_t total = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        stack.offsets.push_back(total);
        total += views[v].images->pixels;
        // One view: exactly 1, so the stack is the single fit bit for bit.
        stack.weights.push_back(views.size() == 1 ? 1.0 : pooled / ms[v]);
    }
    stack.offsets.push_back(total);
    if (views.size() == 1) {
        stack.images = *views[0].images;
        stack.map = *views[0].map;
        return true;
    }
    BasisImages& img = stack.images;
    img.pixels = total;
    img.brdfs = k3;
    img.values.resize(3 * k3 * total);
    ReflectanceMap& map = stack.map;
    map.rgb.resize(3 * total);
    map.pixels.resize(total);
    bool digests = true;
    Digest d;
    d.update(std::string("merlfit-joint-stack-v1"));
    for (std::size_t v = 0; v < views.size(); ++v) {
        const BasisImages& src = *views[v].images;
        const std::size_t P = src.pixels, o = stack.offsets[v];
        const float s = float(std::sqrt(stack.weights[v]));
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < k3; ++k) {
                const float* from = src.column(c, k);
                float* to = img.column(c, k) + o;
                for (std::size_t p = 0; p < P; ++p)
                    to[p] = s * from[p];
            }
        for (std::size_t i = 0; i < 3 * P; ++i)
            map.rgb[3 * o + i] = s * views[v].map->rgb[i];
        for (std::size_t p = 0; p < P; ++p)
            map.pixels[o + p] = uint32_t(o + p);
        digests = digests && !src.digest.empty();
        d.update(src.digest);
        d.update(&s, sizeof s);
    }
    // Repeated joint fits of the same views reuse the Gram of the stack.
    if (digests)
        img.digest = "joint-" + d.hex();
    return true;
}

std::vector<double> view_rmse(const std::vector<JointView>& views, const MixtureWeights& weights)
{
    std::vector<double> out;
    for (const JointView& v : views) {
        std::vector<float> re = rerender(*v.images, weights);
        double num = 0, den = 0;
        for (std::size_t i = 0; i < re.size() && i < v.map->rgb.size(); ++i) {
            double d = double(re[i]) - v.map->rgb[i];
            num += d * d;
            den += double(v.map->rgb[i]) * v.map->rgb[i];
        }
        out.push_back(den > 0 ? std::sqrt(num / den) : 0.0);
    }
    return out;
}

bool estimate_brdf_joint(const std::vector<JointView>& views, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, std::string& error, JointStack* stack)
{
    JointStack local;
    JointStack& st = stack ? *stack : local;
    if (!stack_views(views, st, error))
        return false;
    if (!estimate_brdf(st.images, st.map, model, options, estimate, error)) {
        error = "estimate_brdf_joint (" + std::to_string(views.size()) + " maps): " + error;
        return false;
    }
    return true;
}

} // namespace merlfit
