// Code paths of the renderer that must agree: the fast basis images against
// a naive per-(material, pixel, texel) loop, mixtures against basis images,
// the directional light against a one-texel probe, the cache against a fresh
// rendering; and the renderer's rejections.

#include "test_render_util.h"

#include <merlfit/render.h>

#include "reference_render.h"
#include "render_pairs.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <random>

using namespace merlfit;
using namespace merlfit_test;

namespace {

std::vector<MerlTable> two_tables()
{
    std::vector<MerlTable> t;
    t.push_back(lambert_table(0.7, 0.4, 0.2, "lambert"));
    t.push_back(ggx_table(0.15, 0.7, "ggx"));
    // Colour the GGX per channel so channels are told apart.
    for (std::size_t k = 0; k < kMerlBins; ++k)
        if (t[1].rgb[kMerlBins + k] > 0)
            t[1].rgb[kMerlBins + k] *= 0.5;
    return t;
}

/// The two tables, a sphere map `width` pixels wide and a probe.
struct TwoTableScene {
    std::shared_ptr<Basis> basis;
    ReflectanceMap map;
    Probe probe;
};

TwoTableScene two_table_scene(int width, Probe probe)
{
    return {Basis::from_tables(two_tables()), sphere_geometry(width), std::move(probe)};
}

std::string scratch_dir(const std::string& name)
{
    auto dir = std::filesystem::temp_directory_path()
        / ("merlfit_test_render_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    return dir.string();
}

// A basis that records how many bins of each material were gathered.
class CountingBasis final : public Basis {
public:
    explicit CountingBasis(std::shared_ptr<Basis> inner)
        : m_inner(std::move(inner))
        , m_bins(m_inner->materials())
    {
        m_names = m_inner->names();
        m_digest = m_inner->digest();
        m_source = m_inner->source();
    }
    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (m < m_bins.size())
            m_bins[m] += nbins;
        return m_inner->gather(m, bins, nbins, out, error);
    }
    uint32_t bins_per_read(std::size_t m) const override { return m_inner->bins_per_read(m); }
    std::size_t gathered(std::size_t m) const { return m_bins[m].load(); }

private:
    std::shared_ptr<Basis> m_inner;
    mutable std::vector<std::atomic<std::size_t>> m_bins;
};

// A basis holding each material of another twice: material m and m + n
// are the same (a mixture of both at half weight has the same table, to
// the bit, as either alone).
class DoubledBasis final : public Basis {
public:
    explicit DoubledBasis(std::shared_ptr<Basis> inner)
        : m_inner(std::move(inner))
    {
        m_names = m_inner->names();
        for (const std::string& name : m_inner->names())
            m_names.push_back(name + "-again");
        m_digest = m_inner->digest() + "-doubled";
        m_source = m_inner->source();
    }
    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        return m_inner->gather(m % m_inner->materials(), bins, nbins, out, error);
    }

private:
    std::shared_ptr<Basis> m_inner;
};

} // namespace

// The renderer's bin computation (edges as comparisons) against merl_bin on
// random upper-hemisphere pairs and on the edge cases.
TEST(RenderPaths, FastBinMatchesReference)
{
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0, 1);
    auto dir = [&]() {
        double z = u(rng), phi = 2 * kPi * u(rng), r = std::sqrt(std::max(0.0, 1 - z * z));
        return Vec3{r * std::cos(phi), r * std::sin(phi), z};
    };
    int mismatches = 0;
    const int n = 400000;
    for (int k = 0; k < n; ++k) {
        Vec3 wi = dir(), wo = dir();
        mismatches += detail::fast_bin(wi, wo) != merl_bin(wi, wo);
    }
    EXPECT_LE(mismatches, 2) << "of " << n; // only rounding exactly at an edge may differ
    const Vec3 z = {0, 0, 1}, g = normalize(Vec3{1, 0, 1e-9});
    EXPECT_EQ(detail::fast_bin(z, z), merl_bin(z, z));
    EXPECT_EQ(detail::fast_bin(g, z), merl_bin(g, z));
    EXPECT_EQ(detail::fast_bin(g, g), merl_bin(g, g));
    Vec3 a = normalize(Vec3{0.3, -0.2, 0.9}), b = normalize(Vec3{-0.5, 0.1, 0.4});
    EXPECT_EQ(detail::fast_bin(a, b), detail::fast_bin(b, a)); // reciprocity
}

namespace {

// A direction uniform over the unit sphere.
Vec3 uniform_direction(std::mt19937_64& rng)
{
    std::uniform_real_distribution<double> u(0, 1);
    double z = 2 * u(rng) - 1, phi = 2 * kPi * u(rng), r = std::sqrt(std::max(0.0, 1 - z * z));
    return Vec3{r * std::cos(phi), r * std::sin(phi), z};
}

} // namespace

// The per-light bin (half vector and θd of the light, three dot products per
// normal) against merl_bin of the local directions: random pairs, and pairs
// close to the mirror direction, where θh bins are smallest.
TEST(RenderPaths, LightBinMatchesReference)
{
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(0, 1);
    auto sphere = [&]() { return uniform_direction(rng); };
    int mismatches = 0, tried = 0;
    const int n = 300000;
    for (int k = 0; k < n; ++k) {
        Vec3 nrm = sphere();
        if (nrm.z < 0.01)
            nrm.z = -nrm.z + 0.01;
        nrm = normalize(nrm);
        Vec3 d = sphere();
        if (k % 3 == 0) {
            // Near the mirror direction: θh from 1e-5 to 0.1 rad.
            Vec3 r = (2 * nrm.z) * nrm - kViewDirection;
            double eps = std::pow(10.0, -5 + 4 * u(rng));
            d = normalize(r + eps * sphere());
        }
        detail::CellLight li;
        detail::make_light(d, li);
        // The light holds a float direction: the reference sees the same one
        // (within 1e-3 rad of the mirror, φd changes with its rounding).
        d = {li.d[0], li.d[1], li.d[2]};
        if (!(dot(nrm, d) > 0))
            continue;
        Vec3 t, b;
        detail::local_frame(nrm, t, b);
        Vec3 wo = {dot(kViewDirection, t), dot(kViewDirection, b), dot(kViewDirection, nrm)};
        Vec3 wi = {dot(d, t), dot(d, b), dot(d, nrm)};
        ++tried;
        mismatches += detail::light_bin(li, nrm, t, b, wo) != merl_bin(wi, wo);
    }
    EXPECT_GT(tried, n / 2);
    // Float half vectors shift only pairs within rounding of an edge.
    EXPECT_LE(mismatches, tried / 20000) << "of " << tried;
    std::printf("light_bin: %d of %d pairs in another bin than merl_bin\n", mismatches, tried);
}

// The batch of one pixel's lights (four at a time where the CPU has AVX2)
// against light_bin one by one and against merl_bin: groups of 1–7 lights
// (a last group of 1–3 is padded), a third near the mirror direction, some
// within 1e-3 rad of it (those take fast_bin).
TEST(RenderPaths, LightBinsMatchOneByOne)
{
    std::mt19937_64 rng(12);
    std::uniform_real_distribution<double> u(0, 1);
    auto sphere = [&]() { return uniform_direction(rng); };
    int tried = 0, vs_one = 0, vs_reference = 0;
    for (int k = 0; k < 40000; ++k) {
        Vec3 nrm = sphere();
        nrm.z = std::abs(nrm.z) + 0.01;
        nrm = normalize(nrm);
        Vec3 t, b;
        detail::local_frame(nrm, t, b);
        const Vec3 wo = {dot(kViewDirection, t), dot(kViewDirection, b), dot(kViewDirection, nrm)};
        const Vec3 r = (2 * nrm.z) * nrm - kViewDirection;
        std::vector<detail::CellLight> lights(1 + k % 7);
        std::vector<std::pair<uint32_t, const detail::CellLight*>> pending;
        for (auto& li : lights) {
            Vec3 d = sphere();
            if (u(rng) < 0.33)
                d = normalize(r + std::pow(10.0, -5 + 4 * u(rng)) * sphere());
            detail::make_light(d, li);
            if (dot(nrm, Vec3{li.d[0], li.d[1], li.d[2]}) > 0)
                pending.emplace_back(uint32_t(pending.size()), &li);
        }
        std::vector<detail::Leaf> out(pending.size());
        detail::light_bins(pending, nrm, t, b, wo, out.data());
        for (const auto& [at, li] : pending) {
            const Vec3 d = {li->d[0], li->d[1], li->d[2]};
            const Vec3 wi = {dot(d, t), dot(d, b), dot(d, nrm)};
            ++tried;
            vs_one += out[at].bin != detail::light_bin(*li, nrm, t, b, wo);
            vs_reference += out[at].bin != merl_bin(wi, wo);
        }
    }
    EXPECT_GT(tried, 60000);
    EXPECT_LE(vs_one, tried / 20000) << "of " << tried;
    // Float half vectors shift pairs within rounding of an edge (more of
    // them near the mirror direction, a third of these lights).
    EXPECT_LE(vs_reference, tried / 5000) << "of " << tried;
    std::printf("light_bins: %d of %d lights in another bin than light_bin, %d than merl_bin\n",
        vs_one, tried, vs_reference);
}

// At the converged setting (no adaptivity, the probe's own grid) the fast
// renderer is the SPEC sum: only float storage and summation order differ.
TEST(RenderPaths, FastMatchesNaive)
{
    auto tables = two_tables();
    auto basis = Basis::from_tables(tables);
    ReflectanceMap map = sphere_geometry(12);
    Probe probe = builtin_spec("indoor:width=64");
    std::string err;
    probe.rotate_deg = 30;
    RenderOptions opt;
    opt.env_width = 64;
    BasisImages images;
    RenderStats stats;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, images, err, &stats)) << err;
    ASSERT_EQ(images.brdfs, 6u);
    ASSERT_EQ(images.pixels, map.size());
    auto ref = reference_basis_images(tables, probe, map);
    double num = 0, den = 0, worst = 0;
    for (std::size_t k = 0; k < ref.size(); ++k) {
        double d = images.values[k] - ref[k];
        num += d * d;
        den += ref[k] * ref[k];
        worst = std::max(worst, std::abs(d) / (std::abs(ref[k]) + 1e-3));
    }
    EXPECT_LT(std::sqrt(num / den), 1e-5);
    EXPECT_LT(worst, 1e-4);
    EXPECT_EQ(stats.env_width, 64);
    EXPECT_GT(stats.pairs, 0u);
    EXPECT_LE(stats.pairs, map.size() * 64 * 32);
}

// render_mixture of material m is the m-th diagonal of the basis images, and
// a mixture is the weighted sum of basis images (linearity), without basis
// images: exactly on a forced grid (the same lights for both), within the
// default quality's error where a mixture's lights follow its own lobe.
TEST(RenderPaths, MixtureMatchesBasisImages)
{
    for (int env_width : {64, 0}) {
        SCOPED_TRACE("env_width " + std::to_string(env_width));
        const double tol = env_width > 0 ? 1e-5 : 5e-3;
        auto [basis, map, probe] = two_table_scene(20, builtin_spec("sky:width=256"));
        std::string err;
        RenderOptions opt;
        opt.env_width = env_width;
        BasisImages images;
        ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, images, err)) << err;
        MixtureWeights w;
        const float coef[3][6] = {{0.3f, 0.1f, 0, 0.5f, 0, 0.2f}, {0, 0.6f, 0.1f, 0, 0.4f, 0},
            {0.2f, 0, 0.7f, 0.1f, 0, 0.3f}};
        for (int c = 0; c < 3; ++c)
            w[c].assign(coef[c], coef[c] + 6);
        std::vector<float> rgb;
        ASSERT_TRUE(render_mixture(*basis, w, probe, map, opt, rgb, err)) << err;
        std::vector<float> expect(rgb.size());
        for (std::size_t p = 0; p < map.size(); ++p)
            for (int c = 0; c < 3; ++c) {
                double s = 0;
                for (std::size_t k = 0; k < 6; ++k)
                    s += double(w[c][k]) * images.column(c, k)[p];
                expect[p * 3 + c] = float(s);
            }
        EXPECT_LT(rel_rms(rgb, expect), tol);
        std::vector<float> m1;
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, 1), probe, map, opt, m1, err));
        for (std::size_t p = 0; p < map.size(); ++p)
            for (int c = 0; c < 3; ++c)
                expect[p * 3 + c] = images.column(c, 3 + c)[p];
        EXPECT_LT(rel_rms(m1, expect), tol);
    }
}

// The flat distance of a mixture: unbounded for a Lambertian table (no finer
// cells toward the mirror than anywhere else), shrinking with the lobe.
TEST(RenderPaths, FlatDistanceFollowsTheLobe)
{
    auto basis = Basis::from_tables(
        {lambert_table(0.7, 0.4, 0.2), ggx_table(0.3, 0.7, "wide"), ggx_table(0.05, 0.7, "sharp")});
    std::string err;
    std::vector<float> scratch, flat;
    // The smallest distance over θd (that of the lobe's sharpest side).
    auto distance = [&](const MixtureWeights& w) {
        EXPECT_TRUE(detail::flat_distances(*basis, w, 0, scratch, flat, err)) << err;
        EXPECT_EQ(flat.size(), std::size_t(kMerlThetaD));
        return double(*std::min_element(flat.begin(), flat.end()));
    };
    double d[3];
    for (std::size_t m = 0; m < 3; ++m)
        d[m] = distance(material_weights(*basis, m));
    EXPECT_FLOAT_EQ(d[0], float(kPi));
    EXPECT_LT(d[1], kPi);
    EXPECT_GT(d[1], 2 * d[2]);
    EXPECT_GT(d[2], 0);
    // Half the wide lobe and half the Lambertian: the lobe bounds it.
    MixtureWeights half = material_weights(*basis, 0);
    for (int c = 0; c < 3; ++c) {
        half[c][c] = 0.5f;
        half[c][3 + c] = 0.5f;
    }
    double dh = distance(half);
    EXPECT_GE(dh, d[1]);
    EXPECT_LT(dh, kPi);
    // A Lambertian render needs fewer lights than the basis images' pairs.
    ReflectanceMap map = sphere_geometry(24);
    Probe probe = builtin_spec("sky:width=256");
    std::vector<float> rgb;
    RenderStats st, bs;
    ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, 0), probe, map, {}, rgb, err, &st));
    BasisImages images;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, {}, images, err, &bs));
    EXPECT_LT(st.pairs, bs.pairs / 2);
    // A basis whose bins below the horizon are missing (the synthetic one):
    // the end of a profile is no variation, so a diffuse material is flat.
    auto synth = Basis::open("builtin:synth:count=20", {}, err);
    ASSERT_TRUE(synth) << err;
    const auto& names = synth->names();
    const std::size_t diffuse
        = std::find(names.begin(), names.end(), "synth-diffuse-blue") - names.begin();
    ASSERT_LT(diffuse, names.size());
    ASSERT_TRUE(
        detail::flat_distances(*synth, material_weights(*synth, diffuse), 0, scratch, flat, err))
        << err;
    for (float f : flat)
        EXPECT_FLOAT_EQ(f, float(kPi));
}

// A single render reads only its material, each bin once (its whole table:
// cheaper than collecting the bins each chunk reaches), and agrees with the
// basis images.
TEST(RenderPaths, MixtureReadsOnlyItsMaterial)
{
    std::string err;
    auto synth = Basis::open("builtin:synth:count=6", {}, err);
    ASSERT_TRUE(synth) << err;
    CountingBasis basis(synth);
    ReflectanceMap map = sphere_geometry(48); // > 1024 pixels: several chunks
    Probe probe = builtin_spec("sky:width=256");
    RenderOptions opt;
    std::vector<float> rgb;
    RenderStats st;
    ASSERT_TRUE(render_mixture(basis, material_weights(basis, 4), probe, map, opt, rgb, err, &st))
        << err;
    EXPECT_EQ(st.bins, std::size_t(kMerlBins));
    for (std::size_t m = 0; m < basis.materials(); ++m)
        EXPECT_EQ(basis.gathered(m), m == 4 ? st.bins : 0u) << "material " << m;
    BasisImages images;
    ASSERT_TRUE(render_basis_images(*synth, probe, map, opt, images, err)) << err;
    std::vector<float> expect(rgb.size());
    for (std::size_t p = 0; p < map.size(); ++p)
        for (int c = 0; c < 3; ++c)
            expect[p * 3 + c] = images.column(c, 12 + c)[p];
    EXPECT_LT(rel_rms(rgb, expect), 5e-3);
}

// The two ways of making a mixture's table agree bit for bit: a material
// alone, whose whole table is made first, and the same material as two
// materials at half weight, whose bins are gathered as the chunks reach
// them (fewer than all of them).
TEST(RenderPaths, WholeTableMatchesTheChunksBins)
{
    std::string err;
    auto synth = Basis::open("builtin:synth:count=6", {}, err);
    ASSERT_TRUE(synth) << err;
    const auto doubled = std::make_shared<DoubledBasis>(synth);
    const ReflectanceMap map = sphere_geometry(48); // several chunks
    const Probe probe = builtin_spec("sky:width=256");
    for (std::size_t m = 0; m < synth->materials(); ++m) {
        const MixtureWeights one = material_weights(*doubled, m);
        MixtureWeights halves = one;
        for (int c = 0; c < 3; ++c)
            for (int ch = 0; ch < 3; ++ch) {
                const std::size_t a = 3 * m + std::size_t(ch), b = a + 3 * synth->materials();
                halves[c][a] = halves[c][b] = 0.5f * one[c][a];
            }
        std::vector<float> alone, split;
        RenderStats sa, ss;
        ASSERT_TRUE(render_mixture(*doubled, one, probe, map, {}, alone, err, &sa)) << err;
        ASSERT_TRUE(render_mixture(*doubled, halves, probe, map, {}, split, err, &ss)) << err;
        EXPECT_EQ(alone, split) << synth->names()[m];
        EXPECT_EQ(sa.bins, std::size_t(kMerlBins));
        EXPECT_LT(ss.bins, sa.bins) << synth->names()[m];
    }
}

namespace {

// `tables` written as MERL files into the new directory `dir`, opened as a
// basis (null, with a test failure, when that fails).
std::shared_ptr<Basis> open_as_files(
    const std::vector<MerlTable>& tables, const std::string& dir)
{
    std::filesystem::create_directories(dir);
    std::string err;
    for (const MerlTable& t : tables)
        if (!write_merl(dir + "/" + t.name + ".binary", t, err)) {
            ADD_FAILURE() << err;
            return nullptr;
        }
    auto files = Basis::open(dir, {}, err);
    if (!files)
        ADD_FAILURE() << err;
    return files;
}

} // namespace

// MERL files are read by the page: a mixture over files reads each of its
// tables whole, once (more bins than its pixels reach, in a few large reads),
// and renders the same image, bit for bit, as over the same tables in memory,
// whose bins are gathered as the pixels reach them.
TEST(RenderPaths, MixtureOfFilesReadsTheWholeTables)
{
    const std::string dir = scratch_dir("runs");
    const std::vector<MerlTable> tables = two_tables();
    std::string err;
    auto files = open_as_files(tables, dir);
    ASSERT_TRUE(files);
    ASSERT_EQ(files->names(), (std::vector<std::string>{"ggx", "lambert"}));
    EXPECT_EQ(files->bins_per_read(0), 256u);
    auto memory = Basis::from_tables({tables[1], tables[0]}); // the files' order
    EXPECT_EQ(memory->bins_per_read(0), 1u);
    ReflectanceMap map = sphere_geometry(48); // several chunks
    Probe probe = builtin_spec("sky:width=256");
    MixtureWeights w;
    for (int c = 0; c < 3; ++c)
        w[c] = {0.3f, 0.2f, 0.1f, 0.5f, 0.6f, 0.7f};
    CountingBasis counted_files(files), counted_memory(memory);
    std::vector<float> from_files, from_memory;
    RenderStats sf, sm;
    RenderOptions opt;
    ASSERT_TRUE(render_mixture(counted_files, w, probe, map, opt, from_files, err, &sf)) << err;
    ASSERT_TRUE(render_mixture(counted_memory, w, probe, map, opt, from_memory, err, &sm)) << err;
    EXPECT_EQ(from_files, from_memory);
    for (std::size_t m = 0; m < 2; ++m) {
        EXPECT_EQ(counted_files.gathered(m), std::size_t(kMerlBins)) << "material " << m;
        EXPECT_LT(counted_memory.gathered(m), std::size_t(kMerlBins)) << "material " << m;
    }
    EXPECT_EQ(sf.bins, std::size_t(kMerlBins));
    EXPECT_LT(sm.bins, sf.bins);
    std::filesystem::remove_all(dir);
}

// The basis images of MERL files are those of the same tables in memory, bit
// for bit, on any number of workers: each range of bins is gathered in
// parts, a multiple of the worker count (some of them empty when a range has
// fewer bins than workers), and every part must land in its rows. Across
// worker counts the pairs are tiled differently, so the images agree to
// round-off only.
TEST(RenderPaths, BasisImagesOfFilesMatchTablesOnAnyWorkers)
{
    const std::string dir = scratch_dir("parts");
    const std::vector<MerlTable> tables = two_tables();
    std::string err;
    auto files = open_as_files(tables, dir);
    ASSERT_TRUE(files);
    auto memory = Basis::from_tables({tables[1], tables[0]}); // the files' order
    const ReflectanceMap map = sphere_geometry(32);
    const Probe probe = builtin_spec("sky:width=256");
    BasisImages first;
    for (int workers : {1, 2, 3, 7}) {
        RenderOptions opt;
        opt.nthreads = workers;
        BasisImages from_files, from_memory;
        ASSERT_TRUE(render_basis_images(*files, probe, map, opt, from_files, err)) << err;
        ASSERT_TRUE(render_basis_images(*memory, probe, map, opt, from_memory, err)) << err;
        EXPECT_EQ(from_files.values, from_memory.values) << workers << " workers";
        if (first.values.empty()) {
            first = from_files;
            continue;
        }
        float peak = 0;
        for (float v : first.values)
            peak = std::max(peak, v);
        ASSERT_GT(peak, 0.0f);
        ASSERT_EQ(from_files.values.size(), first.values.size());
        for (std::size_t k = 0; k < first.values.size(); ++k)
            ASSERT_NEAR(from_files.values[k], first.values[k], 1e-5 * peak)
                << k << ", " << workers << " workers";
    }
    std::filesystem::remove_all(dir);
}

// One lit texel of radiance L and solid angle Δω is a directional light of
// intensity L·Δω toward its centre.
TEST(RenderPaths, DirectionalMatchesOneTexelProbe)
{
    auto basis = Basis::from_tables(two_tables());
    ReflectanceMap map = sphere_geometry(20);
    Probe probe = constant_probe(64, ProbeLayout::LatLong, 0.0f);
    const int ti = 40, tj = 10;
    for (int c = 0; c < 3; ++c)
        probe.rgb[(std::size_t(tj) * 64 + ti) * 3 + c] = 5.0f;
    Vec3 d;
    probe.direction(ti, tj, d);
    RenderOptions opt;
    opt.env_width = 64;
    std::string err;
    for (std::size_t m = 0; m < 2; ++m) {
        std::vector<float> a, b;
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, m), probe, map, opt, a, err));
        ASSERT_TRUE(render_mixture_directional(
            *basis, material_weights(*basis, m), d, 5.0 * probe.solid_angle(ti, tj), map, b, err));
        EXPECT_LT(rel_rms(a, b), 1e-5) << "material " << m;
    }
}

// Quality levels converge toward the full-resolution sum on the synthetic
// basis under the stiff sky; the default is within 1% relative RMS.
TEST(RenderPaths, QualityLevelsConverge)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=12", {}, err);
    ASSERT_TRUE(basis) << err;
    ReflectanceMap map = sphere_geometry(12);
    Probe probe = builtin_spec("sky:width=512");
    RenderOptions ref_opt;
    ref_opt.env_width = 512;
    BasisImages ref;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, ref_opt, ref, err)) << err;
    std::vector<double> errors;
    for (int q = 0; q <= kMaxQuality; ++q) {
        RenderOptions opt;
        opt.quality = q;
        BasisImages img;
        ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, img, err)) << err;
        // Worst basis image of the 3 × 36.
        double worst = 0;
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < img.brdfs; ++k) {
                std::vector<float> a(img.column(c, k), img.column(c, k) + img.pixels);
                std::vector<float> b(ref.column(c, k), ref.column(c, k) + ref.pixels);
                worst = std::max(worst, rel_rms(a, b));
            }
        errors.push_back(worst);
    }
    EXPECT_LT(errors[kDefaultQuality], 0.01);
    EXPECT_LT(errors[kMaxQuality], errors[0]);
    for (int q = 1; q <= kMaxQuality; ++q)
        EXPECT_LE(errors[q], errors[q - 1] * 1.2 + 1e-4) << "quality " << q;
}

// A cache hit returns the same images; a changed probe, map or quality misses.
TEST(RenderPaths, CacheHitsAndMisses)
{
    auto basis = Basis::from_tables(two_tables());
    ReflectanceMap map = sphere_geometry(16);
    Probe probe = builtin_spec("indoor:width=128");
    std::string err;
    RenderOptions opt;
    opt.cache_dir = scratch_dir("cache");
    BasisImages first, second;
    RenderStats st;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, first, err, &st)) << err;
    EXPECT_FALSE(st.cache_hit);
    EXPECT_EQ(first.digest.size(), 32u);
    ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, second, err, &st)) << err;
    EXPECT_TRUE(st.cache_hit);
    EXPECT_EQ(first.values, second.values);
    EXPECT_EQ(first.digest, second.digest);

    auto expect_miss
        = [&](const Probe& p, const ReflectanceMap& g, const RenderOptions& o, const char* what) {
              BasisImages img;
              RenderStats s;
              ASSERT_TRUE(render_basis_images(*basis, p, g, o, img, err, &s)) << err;
              EXPECT_FALSE(s.cache_hit) << what;
              EXPECT_NE(img.digest, first.digest) << what;
          };
    Probe brighter = probe;
    brighter.rgb[1000] += 0.25f;
    expect_miss(brighter, map, opt, "one probe value");
    Probe rotated = probe;
    rotated.rotate_deg = 10;
    expect_miss(rotated, map, opt, "rotation");
    ReflectanceMap masked = map;
    masked.pixels.pop_back();
    masked.normals.pop_back();
    expect_miss(probe, masked, opt, "mask");
    RenderOptions q = opt;
    q.quality = kDefaultQuality + 1;
    expect_miss(probe, map, q, "quality");
    std::vector<MerlTable> other = two_tables();
    other[0].rgb[5] *= 1.01;
    auto basis2 = Basis::from_tables(other);
    BasisImages img;
    RenderStats s;
    ASSERT_TRUE(render_basis_images(*basis2, probe, map, opt, img, err, &s)) << err;
    EXPECT_FALSE(s.cache_hit) << "basis";
    std::filesystem::remove_all(opt.cache_dir);
}

// A basis opened with `exclude` takes its images from the whole basis's
// cached ones (a leave-one-out fit after a fit of the whole basis renders
// nothing), bit for bit what rendering the exclusion gives.
TEST(RenderPaths, ExclusionTakesTheWholeBasisCachedColumns)
{
    std::string err;
    auto whole = Basis::open("builtin:synth:count=8", {}, err);
    ASSERT_TRUE(whole) << err;
    const std::vector<std::string> out = {whole->names()[1], whole->names()[6]};
    auto part = Basis::open("builtin:synth:count=8", out, err);
    ASSERT_TRUE(part) << err;
    ReflectanceMap map = sphere_geometry(24);
    Probe probe = builtin_spec("indoor:width=128");
    RenderOptions opt;
    BasisImages direct, from_whole, all;
    ASSERT_TRUE(render_basis_images(*part, probe, map, opt, direct, err)) << err;

    opt.cache_dir = scratch_dir("exclusion");
    RenderStats st;
    ASSERT_TRUE(render_basis_images(*part, probe, map, opt, from_whole, err, &st)) << err;
    EXPECT_FALSE(st.cache_hit) << "nothing cached yet: rendered";
    std::filesystem::remove_all(opt.cache_dir);
    ASSERT_TRUE(render_basis_images(*whole, probe, map, opt, all, err, &st)) << err;
    EXPECT_FALSE(st.cache_hit);
    from_whole = BasisImages();
    ASSERT_TRUE(render_basis_images(*part, probe, map, opt, from_whole, err, &st)) << err;
    EXPECT_TRUE(st.cache_hit) << "the whole basis's images were not used";
    EXPECT_EQ(st.pairs, 0u) << "rendered again";
    EXPECT_EQ(from_whole.brdfs, part->brdfs());
    EXPECT_EQ(from_whole.values, direct.values);
    EXPECT_EQ(from_whole.digest, direct.digest) << "keyed as the exclusion";
    std::filesystem::remove_all(opt.cache_dir);
}

// The digest keys the estimator's caches: set with or without a cache
// directory, equal to the cached rendering's, different for another probe.
// Bands of pixels (each with its own pairs and table) give the images of one
// band: the same lights per pixel, summed in another order at most.
TEST(RenderPaths, PixelBandsMatchOneBand)
{
    auto [basis, map, probe] = two_table_scene(40, builtin_spec("sky:width=256"));
    std::string err;
    RenderOptions opt;
    BasisImages one, bands;
    RenderStats st_one, st_bands;
    one.pixels = bands.pixels = map.size();
    one.brdfs = bands.brdfs = basis->brdfs();
    ASSERT_TRUE(detail::render_basis_groups(*basis, probe, map, opt, map.size(), one, st_one, err))
        << err;
    ASSERT_TRUE(detail::render_basis_groups(*basis, probe, map, opt, 97, bands, st_bands, err))
        << err;
    EXPECT_GT(st_bands.bins, st_one.bins); // each band gathers its own bins
    double peak = 0;
    for (float v : one.values)
        peak = std::max(peak, double(v));
    ASSERT_GT(peak, 0.0);
    for (std::size_t k = 0; k < one.values.size(); ++k)
        ASSERT_NEAR(bands.values[k], one.values[k], 1e-5 * peak) << k;
}

TEST(RenderPaths, DigestWithoutCache)
{
    auto [basis, map, probe] = two_table_scene(12, constant_probe(32, ProbeLayout::LatLong));
    std::string err;
    RenderOptions opt;
    BasisImages a, b, c;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, a, err)) << err;
    EXPECT_EQ(a.digest.size(), 32u);
    RenderOptions cached = opt;
    cached.cache_dir = scratch_dir("digest");
    ASSERT_TRUE(render_basis_images(*basis, probe, map, cached, b, err)) << err;
    EXPECT_EQ(a.digest, b.digest);
    probe.rgb[7] *= 2;
    ASSERT_TRUE(render_basis_images(*basis, probe, map, opt, c, err)) << err;
    EXPECT_NE(a.digest, c.digest);
    std::filesystem::remove_all(cached.cache_dir);
}

TEST(RenderPaths, Rejections)
{
    auto [basis, map, probe] = two_table_scene(8, constant_probe(32, ProbeLayout::LatLong));
    std::string err;
    MixtureWeights w = material_weights(*basis, 0);
    w[1].pop_back();
    std::vector<float> rgb;
    EXPECT_FALSE(render_mixture(*basis, w, probe, map, {}, rgb, err));
    EXPECT_NE(err.find("5 weights"), std::string::npos) << err;
    w = material_weights(*basis, 0);
    w[2][1] = std::nanf("");
    EXPECT_FALSE(render_mixture(*basis, w, probe, map, {}, rgb, err));
    EXPECT_NE(err.find("not finite"), std::string::npos) << err;
    EXPECT_FALSE(render_mixture_directional(
        *basis, material_weights(*basis, 0), {0, 0, 0}, 1.0, map, rgb, err));
    EXPECT_NE(err.find("(0, 0, 0)"), std::string::npos) << err;
    Probe broken = probe;
    broken.rgb.resize(10);
    BasisImages images;
    EXPECT_FALSE(render_basis_images(*basis, broken, map, {}, images, err));
    EXPECT_NE(err.find("10 values"), std::string::npos) << err;
    ReflectanceMap empty;
    empty.width = 8;
    EXPECT_FALSE(render_basis_images(*basis, probe, empty, {}, images, err));
    EXPECT_NE(err.find("no used pixel"), std::string::npos) << err;
}
