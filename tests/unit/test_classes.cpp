// Class model: determinism, complete assignment, sensible grouping of the
// synthetic families, the mixture density, the cache and --exclude.

#include <merlfit/estimate.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <string>

using namespace merlfit;

namespace {

std::shared_ptr<Basis> synth(int count, const std::vector<std::string>& exclude = {})
{
    std::string err;
    auto b = Basis::open("builtin:synth:count=" + std::to_string(count), exclude, err);
    EXPECT_TRUE(b) << err;
    return b;
}

ClassModel build(const Basis& basis, const std::string& cache = "")
{
    ClassModelOptions o;
    o.cache_dir = cache;
    ClassModel m;
    std::string err;
    EXPECT_TRUE(build_class_model(basis, o, m, err)) << err;
    return m;
}

int material_index(const Basis& b, const std::string& name)
{
    for (std::size_t i = 0; i < b.names().size(); ++i)
        if (b.names()[i] == name)
            return int(i);
    return -1;
}

bool same(const ClassModel& a, const ClassModel& b)
{
    if (a.assignment != b.assignment || a.classes.size() != b.classes.size()
        || a.projection != b.projection || a.dims != b.dims || a.basis_digest != b.basis_digest)
        return false;
    for (std::size_t j = 0; j < a.classes.size(); ++j)
        if (a.classes[j].name != b.classes[j].name || a.classes[j].members != b.classes[j].members
            || a.classes[j].mean != b.classes[j].mean || a.classes[j].cov != b.classes[j].cov
            || a.classes[j].prior != b.classes[j].prior)
            return false;
    return true;
}

std::string scratch(const char* name)
{
    const char* base = std::getenv("MERLFIT_CACHE");
    std::filesystem::path p = std::filesystem::path(base ? base : "/tmp") / name;
    std::filesystem::remove_all(p);
    return p.string();
}

} // namespace

TEST(Classes, DeterministicAndComplete)
{
    auto basis = synth(20);
    ClassModel a = build(*basis), b = build(*basis);
    EXPECT_TRUE(same(a, b));
    ASSERT_EQ(a.assignment.size(), basis->brdfs());
    EXPECT_EQ(a.dims, 4);
    EXPECT_LE(a.classes.size(), 4u);
    EXPECT_GE(a.classes.size(), 2u);
    std::set<int> seen;
    double prior = 0;
    std::set<std::string> names;
    for (std::size_t j = 0; j < a.classes.size(); ++j) {
        const MaterialClass& c = a.classes[j];
        EXPECT_FALSE(c.members.empty()) << c.name;
        EXPECT_FALSE(c.name.empty());
        EXPECT_TRUE(names.insert(c.name).second) << "duplicate name " << c.name;
        prior += c.prior;
        for (int k : c.members) {
            EXPECT_EQ(a.assignment[k], int(j));
            EXPECT_TRUE(seen.insert(k).second) << "BRDF " << k << " in two classes";
        }
    }
    EXPECT_EQ(seen.size(), basis->brdfs());
    EXPECT_NEAR(prior, 1.0, 1e-12);
    EXPECT_EQ(a.basis_digest, basis->digest());
}

TEST(Classes, SyntheticFamiliesLandSensibly)
{
    auto basis = synth(20);
    ClassModel m = build(*basis);
    auto cls = [&](const std::string& name, int c) {
        int i = material_index(*basis, name);
        EXPECT_GE(i, 0) << name;
        return i < 0 ? -1 : m.assignment[3 * i + c];
    };
    // Lambertian materials are "diffuse"; a mirror metal is in a class with a
    // highlight, all three of its channels together, apart from the diffuse
    // ones (among 20 materials it shares its class with the sharp paints,
    // whose name the majority gives: NamesDescribeTheSyntheticMembers).
    int diffuse = cls("synth-diffuse-white", 0);
    EXPECT_EQ(m.classes[diffuse].name, "diffuse");
    EXPECT_EQ(cls("synth-diffuse-red", 1), diffuse);
    int mirror = cls("synth-copper-mirror", 0);
    EXPECT_NE(m.classes[mirror].name, "diffuse");
    EXPECT_EQ(cls("synth-copper-mirror", 1), mirror);
    EXPECT_EQ(cls("synth-copper-mirror", 2), mirror);
    EXPECT_NE(mirror, diffuse);
    for (const std::string& n : basis->names())
        if (n.find("-mirror") != std::string::npos || n.find("-polished") != std::string::npos)
            if (n.find("plastic") == std::string::npos)
                EXPECT_NE(cls(n, 0), diffuse) << n;
}

TEST(Classes, MixtureDensity)
{
    // Two hand-made components against the closed form.
    ClassModel m;
    m.dims = 2;
    MaterialClass a, b;
    a.prior = 0.3;
    a.mean = {0, 0};
    a.cov = {1, 0, 0, 4};
    b.prior = 0.7;
    b.mean = {3, -1};
    b.cov = {0.5, 0.1, 0.1, 0.5};
    m.classes = {a, b};
    auto gauss = [](const MaterialClass& c, double x, double y) {
        double det = c.cov[0] * c.cov[3] - c.cov[1] * c.cov[2];
        double dx = x - c.mean[0], dy = y - c.mean[1];
        double q = (c.cov[3] * dx * dx - 2 * c.cov[1] * dx * dy + c.cov[0] * dy * dy) / det;
        return std::exp(-0.5 * q) / (2 * M_PI * std::sqrt(det));
    };
    for (auto z : {std::vector<double>{0, 0}, {3, -1}, {1.5, 2}, {-2, 0.3}}) {
        double p = a.prior * gauss(a, z[0], z[1]) + b.prior * gauss(b, z[0], z[1]);
        EXPECT_NEAR(m.neg_log_prior(z), -std::log(p), 1e-10);
    }
    // Far away: finite (log-sum-exp), and growing.
    double far = m.neg_log_prior({1e4, 1e4}), farther = m.neg_log_prior({1e5, 1e5});
    EXPECT_TRUE(std::isfinite(far));
    EXPECT_TRUE(std::isfinite(farther));
    EXPECT_GT(farther, far);
}

TEST(Classes, MembersAreProbableUnderTheirModel)
{
    auto basis = synth(16);
    ClassModel m = build(*basis);
    const std::size_t n3 = basis->brdfs();
    // Reduced coordinates of a single basis BRDF are its projection column;
    // its own class mean is more probable than a point 100× farther out.
    for (const MaterialClass& c : m.classes) {
        std::vector<double> z(m.dims), zfar(m.dims);
        for (int i = 0; i < m.dims; ++i) {
            z[i] = c.mean[i];
            zfar[i] = 100 * c.mean[i] + 1;
        }
        EXPECT_LT(m.neg_log_prior(z), m.neg_log_prior(zfar)) << c.name;
    }
    for (std::size_t k = 0; k < n3; ++k) {
        std::vector<double> z(m.dims);
        for (int i = 0; i < m.dims; ++i)
            z[i] = m.projection[i * n3 + k] + m.offset[i];
        EXPECT_TRUE(std::isfinite(m.neg_log_prior(z))) << k;
    }
}

TEST(Classes, CacheRoundTripAndExclude)
{
    auto basis = synth(16);
    std::string dir = scratch("test_classes_cache");
    ClassModel cold = build(*basis, dir);
    ASSERT_TRUE(std::filesystem::exists(dir));
    EXPECT_FALSE(std::filesystem::is_empty(dir));
    ClassModel warm = build(*basis, dir);
    EXPECT_TRUE(same(cold, warm));
    EXPECT_TRUE(same(cold, build(*basis)));

    // Leave-one-out: a different basis, digest and model.
    auto held = synth(16, {"synth-gold-glossy"});
    ASSERT_TRUE(held);
    EXPECT_NE(held->digest(), basis->digest());
    ClassModel loo = build(*held, dir);
    EXPECT_EQ(loo.assignment.size(), held->brdfs());
    EXPECT_EQ(loo.basis_digest, held->digest());
    EXPECT_NE(loo.basis_digest, cold.basis_digest);
    std::filesystem::remove_all(dir);
}

TEST(Classes, OptionsAndErrors)
{
    auto basis = synth(12);
    ClassModelOptions o;
    ClassModel m;
    std::string err;
    o.dims = 0;
    EXPECT_FALSE(build_class_model(*basis, o, m, err));
    EXPECT_NE(err.find("dims 0"), std::string::npos) << err;
    o.dims = 3;
    o.components = 6;
    ASSERT_TRUE(build_class_model(*basis, o, m, err)) << err;
    EXPECT_EQ(m.dims, 3);
    EXPECT_LE(m.classes.size(), 6u);
    EXPECT_EQ(m.projection.size(), 3 * basis->brdfs());
}

namespace {

bool is_conductor(const std::string& n)
{
    for (const char* p :
        {"synth-gold-", "synth-silver-", "synth-copper-", "synth-aluminium-", "synth-chrome-"})
        if (n.rfind(p, 0) == 0)
            return true;
    return false;
}

/// Share of the members of class j whose material satisfies `pred`.
template <class Pred> double share(const Basis& basis, const MaterialClass& c, Pred pred)
{
    int yes = 0;
    for (int k : c.members)
        yes += pred(basis.names()[std::size_t(k / 3)]) ? 1 : 0;
    return c.members.empty() ? 0.0 : double(yes) / double(c.members.size());
}

} // namespace

TEST(Classes, NamesDescribeTheSyntheticMembers)
{
    // The full synthetic database: every "metal" class is mostly conductors,
    // every conductor mirror and polished finish is in a "metal" class, the
    // "diffuse" class is mostly materials without a highlight, and no
    // dielectric-named class is mostly conductors.
    auto basis = synth(100);
    ClassModel m = build(*basis);
    auto no_highlight = [](const std::string& n) {
        for (const char* p :
            {"synth-diffuse-", "synth-rough-diffuse-", "synth-velvet-", "synth-cloth-"})
            if (n.rfind(p, 0) == 0)
                return true;
        return n.find("-rough") != std::string::npos && !is_conductor(n);
    };
    bool any_metal = false;
    for (const MaterialClass& c : m.classes) {
        if (c.name.rfind("metal", 0) == 0) {
            any_metal = true;
            EXPECT_GT(share(*basis, c, is_conductor), 0.5) << c.name;
        } else {
            EXPECT_LT(share(*basis, c, is_conductor), 0.5) << c.name;
        }
        if (c.name == "diffuse") {
            EXPECT_GT(share(*basis, c, no_highlight), 0.5) << c.name;
        }
    }
    EXPECT_TRUE(any_metal);
    for (std::size_t i = 0; i < basis->materials(); ++i) {
        const std::string& n = basis->names()[i];
        if (is_conductor(n)
            && (n.find("-mirror") != std::string::npos
                || n.find("-polished") != std::string::npos)) {
            for (int c = 0; c < 3; ++c) {
                EXPECT_EQ(
                    m.classes[std::size_t(m.assignment[3 * i + c])].name.rfind("metal", 0), 0u)
                    << n;
            }
        }
    }
}

TEST(Classes, NamesDescribeTheMeasuredMembers)
{
    // The 51 measured materials (neural-BRDF fits): felts, papers, matte
    // paints and spectralon land in a "diffuse" class, and no class named
    // for a highlight is mostly made of them.
    const char* env = std::getenv("MERLFIT_DATA");
    std::filesystem::path data = env
        ? std::filesystem::path(env)
        : std::filesystem::path(MERLFIT_SOURCE_DIR) / ".." / "shared" / "data";
    if (!std::filesystem::exists(data / "nbrdf-rgl51"))
        GTEST_SKIP() << "no measured data at " << data << " (set MERLFIT_DATA)";
    std::string err;
    auto basis = Basis::open("nbrdf:" + (data / "nbrdf-rgl51").string(), {}, err);
    ASSERT_TRUE(basis) << err;
    ClassModel m = build(*basis);
    auto matte = [](const std::string& n) {
        for (const char* p :
            {"acrylic_felt_", "paper_", "spectralon", "colodur_", "cardboard", "laika_"})
            if (n.rfind(p, 0) == 0)
                return true;
        return false;
    };
    for (std::size_t i = 0; i < basis->materials(); ++i) {
        if (!matte(basis->names()[i]))
            continue;
        for (int c = 0; c < 3; ++c) {
            EXPECT_EQ(m.classes[std::size_t(m.assignment[3 * i + c])].name, "diffuse")
                << basis->names()[i] << " channel " << c;
        }
    }
    for (const MaterialClass& c : m.classes) {
        if (c.name != "diffuse") {
            EXPECT_LT(share(*basis, c, matte), 0.5) << c.name;
        }
    }
}
