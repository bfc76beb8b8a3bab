// Probes: reading and layout detection, validation messages, exposure,
// colour conversion, rotation, solid angles, exact box downsampling and the
// built-in probes.

#include <merlfit/scene.h>

#include <OpenImageIO/imagebuf.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

using namespace merlfit;

namespace {

std::string temp_path(const std::string& name)
{
    auto dir = std::filesystem::temp_directory_path()
        / ("merlfit_test_probe_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    return (dir / name).string();
}

// Writes a w×h RGB float EXR filled by f(i, j, c).
template <class F> std::string write_exr(const std::string& name, int w, int h, F f)
{
    OIIO::ImageBuf img(OIIO::ImageSpec(w, h, 3, OIIO::TypeDesc::FLOAT));
    std::vector<float> px(std::size_t(w) * h * 3);
    for (int j = 0; j < h; ++j)
        for (int i = 0; i < w; ++i)
            for (int c = 0; c < 3; ++c)
                px[(std::size_t(j) * w + i) * 3 + c] = f(i, j, c);
    img.set_pixels(OIIO::ROI(0, w, 0, h, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, px.data());
    std::string path = temp_path(name);
    EXPECT_TRUE(img.write(path)) << img.geterror();
    return path;
}

double total_power(const Probe& p, int c)
{
    double s = 0;
    for (int j = 0; j < p.height; ++j)
        for (int i = 0; i < p.width; ++i)
            s += p.rgb[(std::size_t(j) * p.width + i) * 3 + c] * p.solid_angle(i, j);
    return s;
}

class ProbeTest : public ::testing::Test {
protected:
    ColorContext colors;
    Probe probe;
    Error err;
};

} // namespace

TEST_F(ProbeTest, DetectsLayouts)
{
    ASSERT_TRUE(colors.ok()) << colors.error();
    auto ll = write_exr(
        "ll.exr", 64, 32, [](int i, int j, int c) { return 0.1f * (c + 1) + i * 1e-3f; });
    ASSERT_TRUE(read_probe(ll, {}, colors, probe, err)) << err;
    EXPECT_EQ(probe.layout, ProbeLayout::LatLong);
    EXPECT_EQ(probe.width, 64);
    EXPECT_EQ(probe.height, 32);
    EXPECT_NEAR(probe.rgb[(5 * 64 + 7) * 3 + 2], 0.3f + 7e-3f, 1e-6f);

    auto ang = write_exr("ang.exr", 32, 32, [](int, int, int) { return 1.0f; });
    ASSERT_TRUE(read_probe(ang, {}, colors, probe, err)) << err;
    EXPECT_EQ(probe.layout, ProbeLayout::Angular);
    EXPECT_EQ(probe.rgb[0], 0.0f); // corner: outside the disk, no light

    auto odd = write_exr("odd.exr", 64, 48, [](int, int, int) { return 1.0f; });
    EXPECT_FALSE(read_probe(odd, {}, colors, probe, err));
    EXPECT_NE(err.message.find("64x48"), std::string::npos) << err;
    ProbeOptions forced;
    forced.layout = ProbeLayout::LatLong;
    EXPECT_TRUE(read_probe(odd, forced, colors, probe, err)) << err;
    forced.layout = ProbeLayout::Angular;
    EXPECT_FALSE(read_probe(odd, forced, colors, probe, err));
    EXPECT_NE(err.message.find("square"), std::string::npos) << err;
}

TEST_F(ProbeTest, RejectsBadValues)
{
    auto nan = write_exr("nan.exr", 32, 16, [](int i, int j, int c) {
        if ((i == 5 && j == 3 && c == 1) || (i == 7 && j == 9))
            return std::nanf("");
        return 1.0f;
    });
    EXPECT_FALSE(read_probe(nan, {}, colors, probe, err));
    EXPECT_NE(err.message.find("4 NaN/Inf"), std::string::npos) << err; // 1 + 3 channels
    EXPECT_NE(err.message.find("(5, 3)"), std::string::npos) << err;
    EXPECT_NE(err.message.find(nan), std::string::npos) << err;

    auto neg = write_exr(
        "neg.exr", 32, 16, [](int i, int j, int) { return i == 2 && j == 4 ? -0.5f : 1.0f; });
    EXPECT_FALSE(read_probe(neg, {}, colors, probe, err));
    EXPECT_NE(err.message.find("-0.5"), std::string::npos) << err;
    EXPECT_NE(err.message.find("(2, 4)"), std::string::npos) << err;

    auto tiny = write_exr(
        "tiny.exr", 32, 16, [](int i, int j, int) { return i == 2 && j == 4 ? -1e-9f : 1.0f; });
    ASSERT_TRUE(read_probe(tiny, {}, colors, probe, err)) << err;
    EXPECT_EQ(probe.clamped, 3u);
    EXPECT_EQ(probe.rgb[(4 * 32 + 2) * 3], 0.0f);

    auto black = write_exr("black.exr", 32, 16, [](int, int, int) { return 0.0f; });
    EXPECT_FALSE(read_probe(black, {}, colors, probe, err));
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err;

    EXPECT_FALSE(read_probe(temp_path("missing.exr"), {}, colors, probe, err));
    EXPECT_NE(err.message.find("missing.exr"), std::string::npos) << err;
}

TEST_F(ProbeTest, ExposureAndColourSpace)
{
    auto path = write_exr("c.exr", 32, 16, [](int, int, int c) { return c == 0 ? 1.0f : 0.0f; });
    ProbeOptions o;
    o.exposure_ev = 1.5;
    ASSERT_TRUE(read_probe(path, o, colors, probe, err)) << err;
    EXPECT_NEAR(probe.rgb[0], std::exp2(1.5), 1e-5);
    EXPECT_EQ(probe.exposure_ev, 1.5);
    o = ProbeOptions();
    o.colorspace = "ACEScg";
    ASSERT_TRUE(read_probe(path, o, colors, probe, err)) << err;
    // ACEScg red is outside Rec.709: R > 1 and G, B negative → clamped.
    EXPECT_GT(probe.rgb[0], 1.2f);
    EXPECT_GT(probe.clamped, 0u);
    o.colorspace = "Technicolor 3-strip";
    EXPECT_FALSE(read_probe(path, o, colors, probe, err));
    EXPECT_NE(err.message.find("\"Technicolor 3-strip\""), std::string::npos) << err;
}

TEST_F(ProbeTest, RotationAndSolidAngles)
{
    Probe p;
    p.width = 256;
    p.height = 128;
    p.rgb.assign(256 * 128 * 3, 1.0f);
    // u = 0.75 is +X; +90° turns +X toward -Z.
    Vec3 d;
    ASSERT_TRUE(p.direction(192, 64, d));
    EXPECT_NEAR(d.x, 1.0, 1e-3);
    p.rotate_deg = 90;
    ASSERT_TRUE(p.direction(192, 64, d));
    EXPECT_NEAR(d.z, -1.0, 1e-3);
    EXPECT_NEAR(total_power(p, 0), 4 * kPi, 1e-3);

    Probe a;
    a.layout = ProbeLayout::Angular;
    a.width = a.height = 256;
    a.rgb.assign(256 * 256 * 3, 1.0f);
    EXPECT_NEAR(total_power(a, 0), 4 * kPi, 0.02 * 4 * kPi);
    EXPECT_EQ(a.solid_angle(0, 0), 0.0);
    ASSERT_TRUE(a.direction(128, 128, d)); // centre looks toward -Z
    EXPECT_LT(d.z, -0.99);
}

TEST_F(ProbeTest, DownsamplingKeepsPower)
{
    ProbeOptions o;
    ASSERT_TRUE(builtin_probe("sky:width=512", o, probe, err)) << err;
    for (int w : {128, 96, 250}) { // dividing and fractional footprints
        Probe small = downsample_probe(probe, w);
        EXPECT_EQ(small.width, w);
        EXPECT_EQ(small.height, w / 2);
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(total_power(small, c), total_power(probe, c), 2e-3 * total_power(probe, c))
                << "width " << w;
    }
    Probe flat;
    flat.width = 64;
    flat.height = 32;
    flat.rgb.assign(64 * 32 * 3, 0.5f);
    Probe f = downsample_probe(flat, 20);
    for (float v : f.rgb)
        ASSERT_NEAR(v, 0.5f, 1e-6f);

    o.layout = ProbeLayout::Angular;
    Probe ang;
    ASSERT_TRUE(builtin_probe("indoor:width=256", o, ang, err)) << err;
    Probe ll = downsample_probe(ang, 128);
    EXPECT_EQ(ll.layout, ProbeLayout::LatLong);
    EXPECT_NEAR(total_power(ll, 1), total_power(ang, 1), 0.02 * total_power(ang, 1));
}

TEST_F(ProbeTest, Builtins)
{
    auto names = builtin_probe_names();
    ASSERT_GE(names.size(), 2u);
    EXPECT_NE(std::find(names.begin(), names.end(), "sky"), names.end());
    EXPECT_NE(std::find(names.begin(), names.end(), "indoor"), names.end());
    ProbeOptions o;
    for (const auto& n : names) {
        ASSERT_TRUE(load_probe("builtin:" + n, o, colors, probe, err)) << err;
        EXPECT_EQ(probe.width, 512);
        EXPECT_EQ(probe.height, 256);
        EXPECT_EQ(probe.name, "builtin:" + n);
        Probe again;
        ASSERT_TRUE(builtin_probe(n, o, again, err));
        EXPECT_EQ(probe.rgb, again.rgb) << n; // deterministic
    }
    // The sky is stiff: a sun of a few texels far brighter than the sky.
    ASSERT_TRUE(builtin_probe("sky", o, probe, err)) << err;
    std::vector<float> g;
    for (std::size_t k = 1; k < probe.rgb.size(); k += 3)
        g.push_back(probe.rgb[k]);
    std::sort(g.begin(), g.end());
    float sky = g[g.size() * 3 / 4], sun = g.back();
    EXPECT_GT(sun / sky, 1e4f);
    std::size_t bright
        = std::count_if(g.begin(), g.end(), [sky](float v) { return v > 100 * sky; });
    EXPECT_GE(bright, 2u);
    EXPECT_LE(bright, 40u);
    // The sun's power does not depend on the width.
    Probe wide;
    ASSERT_TRUE(builtin_probe("sky:width=1024", o, wide, err)) << err;
    EXPECT_EQ(wide.width, 1024);
    EXPECT_NEAR(total_power(wide, 1), total_power(probe, 1), 0.01 * total_power(probe, 1));
    // Options.
    o.rotate_deg = 45;
    o.exposure_ev = -1;
    ASSERT_TRUE(builtin_probe("indoor:width=64", o, probe, err)) << err;
    EXPECT_EQ(probe.rotate_deg, 45);
    EXPECT_FALSE(builtin_probe("moon", o, probe, err));
    EXPECT_NE(err.message.find("moon"), std::string::npos) << err;
    EXPECT_NE(err.message.find("sky"), std::string::npos) << err; // lists the known ones
    EXPECT_FALSE(builtin_probe("sky:width=7", o, probe, err));
    EXPECT_FALSE(builtin_probe("sky:height=8", o, probe, err));
}
