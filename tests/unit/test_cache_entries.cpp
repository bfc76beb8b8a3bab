// Cache entries with a valid checksum but forged content are misses: the
// entry is rebuilt, replaced, and the result is the one of a cold run. A
// good Gram entry serves the next process, a good mixture table the next
// relight.

#include "cache.h"
#include "estimation_util.h"
#include <merlfit/merlfit.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

using namespace merlfit;
namespace fs = std::filesystem;

namespace {

std::string scratch(const char* name)
{
    const char* base = std::getenv("MERLFIT_CACHE");
    fs::path p = fs::path(base ? base : "/tmp") / name;
    fs::remove_all(p);
    return p.string();
}

// The key of the one entry of `kind` in `dir`.
std::string only_key(const std::string& dir, const std::string& kind)
{
    std::string key;
    for (const auto& e : fs::directory_iterator(dir)) {
        std::string n = e.path().filename().string();
        if (n.rfind(kind + "-", 0) == 0 && n.size() > kind.size() + 5
            && n.compare(n.size() - 4, 4, ".bin") == 0) { // not the build locks
            EXPECT_TRUE(key.empty()) << "two " << kind << " entries";
            key = n.substr(kind.size() + 1, n.size() - kind.size() - 5);
        }
    }
    return key;
}

int64_t i64_at(const std::vector<char>& b, std::size_t off)
{
    int64_t v;
    std::memcpy(&v, b.data() + off, 8);
    return v;
}

// Offset of field `skip` past the tag string and the version of a payload.
std::size_t after_tag(const std::vector<char>& b) { return 8 + std::size_t(i64_at(b, 0)) + 8; }

ClassModel build(const Basis& basis, const std::string& dir)
{
    ClassModelOptions o;
    o.cache_dir = dir;
    ClassModel m;
    std::string err;
    EXPECT_TRUE(build_class_model(basis, o, m, err)) << err;
    return m;
}

} // namespace

TEST(CacheEntries, ForgedClassMembersAreRebuilt)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=12", {}, err);
    ASSERT_TRUE(basis) << err;
    const std::string dir = scratch("test_cache_entries_classes");
    ClassModel cold = build(*basis, dir);
    const std::string key = only_key(dir, "classes");
    ASSERT_FALSE(key.empty());
    std::vector<char> good;
    ASSERT_TRUE(cache_read(dir, "classes", key, good));

    // Payload: tag, version, dims, digest, class count, then class 0: name,
    // member count, members (int32).
    std::size_t off = after_tag(good) + 8;
    off += 8 + std::size_t(i64_at(good, off)) + 8;
    off += 8 + std::size_t(i64_at(good, off));
    ASSERT_GT(i64_at(good, off), 0);
    const std::size_t member0 = off + 8;
    for (int32_t bad : {int32_t(0x7fffffff), int32_t(-5)}) {
        std::vector<char> forged = good;
        std::memcpy(forged.data() + member0, &bad, 4);
        ASSERT_TRUE(cache_write(dir, "classes", key, forged, err)) << err;
        ClassModel warm = build(*basis, dir);
        EXPECT_EQ(warm.assignment, cold.assignment);
        ASSERT_EQ(warm.classes.size(), cold.classes.size());
        for (std::size_t j = 0; j < cold.classes.size(); ++j)
            EXPECT_EQ(warm.classes[j].members, cold.classes[j].members);
        std::vector<char> now;
        ASSERT_TRUE(cache_read(dir, "classes", key, now));
        EXPECT_EQ(now, good) << "the forged entry was not replaced";
    }
    fs::remove_all(dir);
}

TEST(CacheEntries, NonFiniteBasisImagesAreRebuilt)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=3", {}, err);
    ASSERT_TRUE(basis) << err;
    ColorContext colors("");
    ASSERT_TRUE(colors.ok()) << colors.error();
    Probe probe;
    Error perr;
    ASSERT_TRUE(load_probe("builtin:sky", ProbeOptions(), colors, probe, perr)) << perr;
    ReflectanceMap geometry = sphere_geometry(16);
    RenderOptions options;
    options.quality = 0;
    options.cache_dir = scratch("test_cache_entries_images");

    BasisImages cold, warm;
    RenderStats stats;
    ASSERT_TRUE(render_basis_images(*basis, probe, geometry, options, cold, err, &stats)) << err;
    EXPECT_FALSE(stats.cache_hit);
    const std::string key = only_key(options.cache_dir, "basis-images");
    ASSERT_FALSE(key.empty());
    std::vector<char> good;
    ASSERT_TRUE(cache_read(options.cache_dir, "basis-images", key, good));

    // Payload: tag, version, pixels, brdfs, value count, floats.
    const std::size_t first = after_tag(good) + 24;
    for (float bad : {std::nanf(""), float(HUGE_VAL), -1.0f}) {
        std::vector<char> forged = good;
        std::memcpy(forged.data() + first + 4 * 7, &bad, 4);
        ASSERT_TRUE(cache_write(options.cache_dir, "basis-images", key, forged, err)) << err;
        ASSERT_TRUE(render_basis_images(*basis, probe, geometry, options, warm, err, &stats))
            << err;
        EXPECT_FALSE(stats.cache_hit) << "a forged entry was trusted";
        EXPECT_EQ(warm.values, cold.values);
        std::vector<char> now;
        ASSERT_TRUE(cache_read(options.cache_dir, "basis-images", key, now));
        EXPECT_EQ(now, good) << "the forged entry was not replaced";
    }
    // The good entry is a hit.
    ASSERT_TRUE(render_basis_images(*basis, probe, geometry, options, warm, err, &stats)) << err;
    EXPECT_TRUE(stats.cache_hit);
    EXPECT_EQ(warm.values, cold.values);
    fs::remove_all(options.cache_dir);
}

// A fit with a cache directory leaves its Gram matrices there, and a fit in
// a new process (a GramCache of its own) reads them instead of building
// them; forged entries are rebuilt and replaced.
TEST(CacheEntries, GramEntryServesTheNextProcessAndForgedOnesAreRebuilt)
{
    auto basis = merlfit_test::synth(4);
    const ClassModel model = merlfit_test::model_of(*basis);
    const ReflectanceMap geo = sphere_geometry(16);
    const BasisImages img = merlfit_test::images_of(*basis, merlfit_test::builtin("sky", 64), geo, 0);
    const ReflectanceMap map = merlfit_test::map_of(*basis, img, geo, 2);
    EstimateOptions o;
    o.cache_dir = scratch("test_cache_entries_gram");
    auto fit = [&]() { // as a new process: nothing in memory
        GramCache fresh;
        o.gram_cache = &fresh;
        Estimate e;
        Error err;
        EXPECT_TRUE(estimate_brdf(img, map, model, o, e, err)) << err;
        return e;
    };
    const Estimate cold = fit();
    const std::string key = only_key(o.cache_dir, "gram");
    ASSERT_FALSE(key.empty()) << "the fit left no Gram entry";
    std::vector<char> good;
    ASSERT_TRUE(cache_read(o.cache_dir, "gram", key, good));
    // Payload: tag, version, pixels, brdfs, then per channel a count and k² doubles.
    const std::size_t k = img.brdfs, first = after_tag(good) + 24;
    ASSERT_EQ(i64_at(good, first - 8), int64_t(k * k));
    // Entry (i, j) of channel c (the payload's doubles are not 8-byte aligned).
    auto offset = [&](int c, std::size_t i, std::size_t j) {
        return first + std::size_t(c) * (8 + 8 * k * k) + 8 * (i * k + j);
    };
    auto get = [&](const std::vector<char>& b, int c, std::size_t i, std::size_t j) {
        double v;
        std::memcpy(&v, b.data() + offset(c, i, j), 8);
        return v;
    };
    auto set = [&](std::vector<char>& b, int c, std::size_t i, std::size_t j, double v) {
        std::memcpy(b.data() + offset(c, i, j), &v, 8);
    };
    auto write = [&](const std::vector<char>& b) {
        std::string err;
        ASSERT_TRUE(cache_write(o.cache_dir, "gram", key, b, err)) << err;
    };

    // Read, not rebuilt: an entry scaled by 4 (still a Gram matrix) changes the fit.
    std::vector<char> scaled = good;
    for (int c = 0; c < 3; ++c)
        for (std::size_t i = 0; i < k; ++i)
            for (std::size_t j = 0; j < k; ++j)
                set(scaled, c, i, j, 4 * get(good, c, i, j));
    write(scaled);
    const Estimate read = fit();
    EXPECT_NE(read.weights[0], cold.weights[0]) << "the next process did not read the entry";

    // Forged: not finite, not symmetric, beyond Cauchy-Schwarz.
    const double g00 = get(good, 0, 0, 0), g11 = get(good, 0, 1, 1), g01 = get(good, 0, 0, 1);
    ASSERT_GT(g00 * g11, 0);
    ASSERT_NE(g01, 0.0);
    for (int forgery = 0; forgery < 3; ++forgery) {
        std::vector<char> forged = good;
        if (forgery == 0) {
            set(forged, 0, 0, 1, std::nan(""));
        } else if (forgery == 1) {
            set(forged, 0, 0, 1, 0.5 * g01);
        } else {
            set(forged, 0, 0, 1, 2 * std::sqrt(g00 * g11));
            set(forged, 0, 1, 0, 2 * std::sqrt(g00 * g11));
        }
        write(forged);
        const Estimate again = fit();
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(again.weights[c], cold.weights[c]) << "forgery " << forgery << " was trusted";
        std::vector<char> now;
        ASSERT_TRUE(cache_read(o.cache_dir, "gram", key, now));
        EXPECT_EQ(now, good) << "forgery " << forgery << " was not replaced";
    }
    fs::remove_all(o.cache_dir);
}

namespace {

void remove_entries(const std::string& dir, const std::string& kind)
{
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().filename().string().rfind(kind + "-", 0) == 0)
            fs::remove(e.path());
}

} // namespace

// The first exclusion of a basis with a cache directory leaves the whole
// basis's lattice values there, and later exclusions take their materials'
// values from it: the same class model as from the basis itself. Forged
// entries are rebuilt; a material left out that cannot be read is not read.
TEST(CacheEntries, ExclusionsShareTheWholeBasisLattice)
{
    std::string err;
    const std::string spec = "builtin:synth:count=12";
    auto whole = Basis::open(spec, {}, err);
    ASSERT_TRUE(whole) << err;
    auto ex1 = Basis::open(spec, {whole->names()[2]}, err);
    auto ex2 = Basis::open(spec, {whole->names()[5]}, err);
    ASSERT_TRUE(ex1 && ex2) << err;
    const ClassModel cold1 = build(*ex1, ""), cold2 = build(*ex2, "");
    const std::string dir = scratch("test_cache_entries_lattice");
    const ClassModel warm1 = build(*ex1, dir);
    EXPECT_EQ(warm1.projection, cold1.projection);
    EXPECT_EQ(warm1.assignment, cold1.assignment);
    const std::string key = only_key(dir, "lattice");
    ASSERT_FALSE(key.empty()) << "the exclusion left no lattice entry";
    std::vector<char> good;
    ASSERT_TRUE(cache_read(dir, "lattice", key, good));
    const ClassModel warm2 = build(*ex2, dir);
    EXPECT_EQ(warm2.projection, cold2.projection);
    EXPECT_EQ(warm2.assignment, cold2.assignment);

    // Read, not gathered again: values scaled by 2 (still values) change the model.
    const std::size_t first = after_tag(good) + 24; // brdfs, bins, value count
    const std::size_t count = std::size_t(i64_at(good, first - 8));
    ASSERT_EQ(count, whole->brdfs() * ((good.size() - first) / 4 / whole->brdfs()));
    std::vector<char> scaled = good;
    for (std::size_t i = 0; i < count; ++i) {
        float v;
        std::memcpy(&v, scaled.data() + first + 4 * i, 4);
        v *= 2;
        std::memcpy(scaled.data() + first + 4 * i, &v, 4);
    }
    ASSERT_TRUE(cache_write(dir, "lattice", key, scaled, err)) << err;
    remove_entries(dir, "classes");
    EXPECT_NE(build(*ex2, dir).projection, cold2.projection) << "the lattice entry was not read";

    // A non-finite value: rebuilt from the basis and replaced.
    std::vector<char> forged = good;
    const float nan = std::nanf("");
    std::memcpy(forged.data() + first + 4 * 7, &nan, 4);
    ASSERT_TRUE(cache_write(dir, "lattice", key, forged, err)) << err;
    remove_entries(dir, "classes");
    EXPECT_EQ(build(*ex2, dir).projection, cold2.projection) << "a forged entry was trusted";
    std::vector<char> now;
    ASSERT_TRUE(cache_read(dir, "lattice", key, now));
    EXPECT_EQ(now, good) << "the forged entry was not replaced";
    fs::remove_all(dir);

    // MERL files, one of them with bad values and left out: its exclusion
    // builds (the whole basis cannot be gathered, so neither is it cached).
    const std::string files = scratch("test_cache_entries_lattice_files");
    ASSERT_TRUE(write_synth_basis(files, 6, err)) << err;
    auto all = Basis::open(files, {}, err);
    ASSERT_TRUE(all) << err;
    const std::string bad = all->names()[3];
    {
        std::FILE* f = std::fopen((files + "/" + bad + ".binary").c_str(), "r+b");
        ASSERT_TRUE(f);
        const double nan = std::nan("");
        std::fseek(f, 12, SEEK_SET);
        for (int i = 0; i < 200000; ++i)
            std::fwrite(&nan, sizeof nan, 1, f);
        std::fclose(f);
    }
    ClassModel broken;
    ClassModelOptions bo;
    EXPECT_FALSE(build_class_model(*all, bo, broken, err)) << "the bad values were read";
    auto rest = Basis::open(files, {bad}, err);
    ASSERT_TRUE(rest) << err;
    const std::string cache = scratch("test_cache_entries_lattice_cache");
    EXPECT_EQ(build(*rest, cache).projection, build(*rest, "").projection);
    fs::remove_all(files);
    fs::remove_all(cache);
}

TEST(CacheEntries, MixtureTableServesTheNextRelightAndForgedOnesAreRebuilt)
{
    // A mixture of MERL files is read whole before its walk; with a cache
    // directory the table is kept, and a relight of the same weights reads
    // it instead of the files: the image is the same bit for bit.
    std::string err;
    const std::string files = scratch("test_cache_entries_mixture_files");
    ASSERT_TRUE(write_synth_basis(files, 4, err)) << err;
    auto basis = Basis::open(files, {}, err);
    ASSERT_TRUE(basis) << err;
    MixtureWeights weights;
    for (int c = 0; c < 3; ++c) {
        weights[std::size_t(c)].assign(basis->brdfs(), 0.0f);
        weights[std::size_t(c)][std::size_t(c)] = 0.7f; // material 0
        weights[std::size_t(c)][std::size_t(6 + c)] = 0.25f; // material 2
    }
    ColorContext colors("");
    ASSERT_TRUE(colors.ok()) << colors.error();
    Probe probe;
    Error perr;
    ASSERT_TRUE(load_probe("builtin:sky", ProbeOptions(), colors, probe, perr)) << perr;
    const ReflectanceMap geometry = sphere_geometry(16);
    RenderOptions options;
    options.quality = 0;
    std::vector<float> cold, warm;
    RenderStats stats;
    ASSERT_TRUE(render_mixture(*basis, weights, probe, geometry, options, cold, err)) << err;
    options.cache_dir = scratch("test_cache_entries_mixture");
    ASSERT_TRUE(render_mixture(*basis, weights, probe, geometry, options, warm, err, &stats))
        << err;
    EXPECT_FALSE(stats.cache_hit);
    EXPECT_EQ(warm, cold);
    const std::string key = only_key(options.cache_dir, "mixture-table");
    ASSERT_FALSE(key.empty()) << "the relight left no mixture-table entry";
    std::vector<char> good;
    ASSERT_TRUE(cache_read(options.cache_dir, "mixture-table", key, good));
    ASSERT_TRUE(render_mixture(*basis, weights, probe, geometry, options, warm, err, &stats))
        << err;
    EXPECT_TRUE(stats.cache_hit);
    EXPECT_EQ(warm, cold);

    // Other weights are another entry.
    MixtureWeights other = weights;
    other[1][6 + 1] = 0.5f;
    ASSERT_TRUE(render_mixture(*basis, other, probe, geometry, options, warm, err, &stats)) << err;
    EXPECT_FALSE(stats.cache_hit) << "another mixture took this one's table";
    EXPECT_NE(warm, cold);
    // Without storing, a new mixture leaves no entry; a stored one is still read.
    RenderOptions no_store = options;
    no_store.store_mixture_table = false;
    MixtureWeights third = weights;
    third[2][2] = 0.4f;
    ASSERT_TRUE(render_mixture(*basis, third, probe, geometry, no_store, warm, err)) << err;
    ASSERT_TRUE(render_mixture(*basis, third, probe, geometry, no_store, warm, err, &stats))
        << err;
    EXPECT_FALSE(stats.cache_hit) << "a table was stored against store_mixture_table";
    ASSERT_TRUE(render_mixture(*basis, weights, probe, geometry, no_store, warm, err, &stats))
        << err;
    EXPECT_TRUE(stats.cache_hit);
    EXPECT_EQ(warm, cold);
    // One material is read from its file (as fast as from an entry): no entry.
    const MixtureWeights one = material_weights(*basis, 1);
    ASSERT_TRUE(render_mixture(*basis, one, probe, geometry, options, warm, err, &stats)) << err;
    ASSERT_TRUE(render_mixture(*basis, one, probe, geometry, options, warm, err, &stats)) << err;
    EXPECT_FALSE(stats.cache_hit);
    std::size_t entries = 0;
    for (const auto& e : fs::directory_iterator(options.cache_dir))
        entries += e.path().filename().string().rfind("mixture-table-", 0) == 0;
    EXPECT_EQ(entries, 2u) << "a single material's table was stored";

    // A non-finite value or a wrong count: rebuilt from the files and replaced.
    const std::size_t count_at = after_tag(good), first = count_at + 8;
    ASSERT_EQ(std::size_t(i64_at(good, count_at)), 3 * std::size_t(kMerlBins));
    for (int forge = 0; forge < 2; ++forge) {
        std::vector<char> forged = good;
        if (forge == 0) {
            const float inf = float(HUGE_VAL);
            std::memcpy(forged.data() + first + 4 * 12345, &inf, 4);
        } else {
            forged.resize(forged.size() - 4);
        }
        ASSERT_TRUE(cache_write(options.cache_dir, "mixture-table", key, forged, err)) << err;
        ASSERT_TRUE(render_mixture(*basis, weights, probe, geometry, options, warm, err, &stats))
            << err;
        EXPECT_FALSE(stats.cache_hit) << "a forged entry was trusted";
        EXPECT_EQ(warm, cold);
        std::vector<char> now;
        ASSERT_TRUE(cache_read(options.cache_dir, "mixture-table", key, now));
        EXPECT_EQ(now, good) << "the forged entry was not replaced";
    }

    // Read, not gathered: a basis opened before one of the mixture's files
    // is truncated still relights from the cache, and fails without it.
    auto later = Basis::open(files, {}, err);
    ASSERT_TRUE(later) << err;
    fs::resize_file(files + "/" + later->names()[2] + ".binary", 4096);
    ASSERT_TRUE(render_mixture(*later, weights, probe, geometry, options, warm, err, &stats))
        << err;
    EXPECT_TRUE(stats.cache_hit);
    EXPECT_EQ(warm, cold);
    RenderOptions uncached = options;
    uncached.cache_dir.clear();
    EXPECT_FALSE(render_mixture(*later, weights, probe, geometry, uncached, warm, err));
    EXPECT_NE(err.find(later->names()[2]), std::string::npos) << err;
    fs::remove_all(files);
    fs::remove_all(options.cache_dir);
}
