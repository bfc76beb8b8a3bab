// Reflectance maps: the sphere geometry, the mask (disk ∩ alpha), the
// rejections of SPEC §6, colour conversion on reading, and the RGBA output.

#include <merlfit/scene.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

using namespace merlfit;

namespace {

OIIO::ImageBuf make_map(int w, int h, int nc, float value)
{
    OIIO::ImageBuf img(OIIO::ImageSpec(w, h, nc, OIIO::TypeDesc::FLOAT));
    std::vector<float> px(std::size_t(w) * h * nc, value);
    if (nc == 4)
        for (std::size_t k = 3; k < px.size(); k += 4)
            px[k] = 1.0f;
    img.set_pixels(OIIO::ROI(0, w, 0, h, 0, 1, 0, nc), OIIO::TypeDesc::FLOAT, px.data());
    return img;
}

void set(OIIO::ImageBuf& img, int i, int j, int c, float v)
{
    std::vector<float> px(img.nchannels());
    img.getpixel(i, j, px.data());
    px[c] = v;
    img.setpixel(i, j, px.data());
}

} // namespace

TEST(Map, SphereGeometry)
{
    for (int w : {8, 64, 101}) {
        ReflectanceMap m = sphere_geometry(w);
        EXPECT_EQ(m.width, w);
        EXPECT_NEAR(double(m.size()), kPi * w * w / 4, 2.0 * w); // disk area
        EXPECT_TRUE(std::is_sorted(m.pixels.begin(), m.pixels.end()));
        for (std::size_t p = 0; p < m.size(); ++p) {
            ASSERT_NEAR(length(m.normals[p]), 1.0, 1e-12);
            ASSERT_GT(m.normals[p].z, 0.0);
        }
        EXPECT_TRUE(m.rgb.empty());
    }
    // SPEC §2: pixel (i, j) → x = 2(i+0.5)/W − 1, y = 1 − 2(j+0.5)/W; top row is +y.
    ReflectanceMap m = sphere_geometry(64);
    EXPECT_GT(m.normals.front().y, 0.9);
    EXPECT_LT(m.normals.back().y, -0.9);
    const Vec3& n
        = m.normals[std::find(m.pixels.begin(), m.pixels.end(), 10u * 64 + 50u) - m.pixels.begin()];
    EXPECT_NEAR(n.x, 2 * 50.5 / 64 - 1, 1e-12);
    EXPECT_NEAR(n.y, 1 - 2 * 10.5 / 64, 1e-12);
}

TEST(Map, MaskAndValues)
{
    OIIO::ImageBuf img = make_map(32, 32, 4, 0.5f);
    // Mask out the left half with alpha.
    for (int j = 0; j < 32; ++j)
        for (int i = 0; i < 16; ++i)
            set(img, i, j, 3, 0.2f);
    set(img, 20, 16, 0, 0.9f);
    ReflectanceMap m;
    Error err;
    ASSERT_TRUE(map_from_image(img, "half", m, err)) << err;
    ReflectanceMap disk = sphere_geometry(32);
    EXPECT_EQ(m.size(), disk.size() / 2);
    for (std::size_t p = 0; p < m.size(); ++p) {
        ASSERT_GE(m.pixels[p] % 32, 16u);
        ASSERT_GT(m.normals[p].x, 0.0);
    }
    ASSERT_EQ(m.rgb.size(), 3 * m.size());
    auto it = std::find(m.pixels.begin(), m.pixels.end(), 16u * 32 + 20);
    ASSERT_NE(it, m.pixels.end());
    EXPECT_FLOAT_EQ(m.rgb[3 * (it - m.pixels.begin())], 0.9f);

    // Without alpha the whole disk is used; a grey image is replicated.
    OIIO::ImageBuf grey = make_map(16, 16, 1, 0.25f);
    ASSERT_TRUE(map_from_image(grey, "grey", m, err)) << err;
    EXPECT_EQ(m.size(), sphere_geometry(16).size());
    EXPECT_FLOAT_EQ(m.rgb[2], 0.25f);

    // map_to_image puts the values back, alpha 1 on used pixels only.
    ASSERT_TRUE(map_from_image(img, "half", m, err)) << err;
    OIIO::ImageBuf out = map_to_image(m, m.rgb);
    EXPECT_EQ(out.spec().nchannels, 4);
    float px[4];
    out.getpixel(20, 16, px);
    EXPECT_FLOAT_EQ(px[0], 0.9f);
    EXPECT_FLOAT_EQ(px[3], 1.0f);
    out.getpixel(5, 16, px); // masked
    EXPECT_EQ(px[0], 0.0f);
    EXPECT_EQ(px[3], 0.0f);
    out.getpixel(0, 0, px); // off the disk
    EXPECT_EQ(px[3], 0.0f);
}

TEST(Map, Rejections)
{
    ReflectanceMap m;
    Error err;
    EXPECT_FALSE(map_from_image(make_map(32, 24, 3, 1.0f), "wide.exr", m, err));
    EXPECT_NE(err.message.find("32x24"), std::string::npos) << err;
    EXPECT_NE(err.message.find("wide.exr"), std::string::npos) << err;

    OIIO::ImageBuf nan = make_map(32, 32, 3, 1.0f);
    set(nan, 10, 8, 1, std::nanf(""));
    set(nan, 12, 20, 0, INFINITY);
    set(nan, 0, 0, 0, std::nanf("")); // off the disk: not a used pixel
    EXPECT_FALSE(map_from_image(nan, "nan.exr", m, err));
    EXPECT_NE(err.message.find("2 used pixels"), std::string::npos) << err;
    EXPECT_NE(err.message.find("(10, 8)"), std::string::npos) << err;

    EXPECT_FALSE(map_from_image(make_map(16, 16, 3, 0.0f), "black.exr", m, err));
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err;
    EXPECT_NE(err.message.find("black"), std::string::npos) << err;

    OIIO::ImageBuf masked = make_map(16, 16, 4, 1.0f);
    for (int j = 0; j < 16; ++j)
        for (int i = 0; i < 16; ++i)
            set(masked, i, j, 3, 0.0f);
    EXPECT_FALSE(map_from_image(masked, "masked.exr", m, err));
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err;
    EXPECT_NE(err.message.find("mask"), std::string::npos) << err;

    EXPECT_FALSE(map_from_image(make_map(16, 16, 2, 1.0f), "two.exr", m, err));
    EXPECT_NE(err.message.find("2 channels"), std::string::npos) << err;
}

TEST(Map, ReadWithColourSpace)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    auto dir = std::filesystem::temp_directory_path()
        / ("merlfit_test_map_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    std::string path = (dir / "map.exr").string();
    ASSERT_TRUE(make_map(16, 16, 4, 0.5f).write(path));
    ReflectanceMap lin, aces;
    Error err;
    ASSERT_TRUE(read_reflectance_map(path, "", colors, lin, err)) << err;
    EXPECT_FLOAT_EQ(lin.rgb[0], 0.5f); // EXR is linear: unchanged
    ASSERT_TRUE(read_reflectance_map(path, "ACEScg", colors, aces, err)) << err;
    EXPECT_EQ(aces.size(), lin.size());
    EXPECT_NEAR(aces.rgb[0], 0.5f, 1e-3f); // grey stays grey (same white point)
    EXPECT_FALSE(read_reflectance_map(path, "Velvia", colors, aces, err));
    EXPECT_NE(err.message.find("\"Velvia\""), std::string::npos) << err;
    std::string png = (dir / "map.png").string();
    ASSERT_TRUE(make_map(24, 24, 3, 0.5f).write(png, OIIO::TypeDesc::UINT8));
    ReflectanceMap srgb;
    ASSERT_TRUE(read_reflectance_map(png, "", colors, srgb, err)) << err;
    EXPECT_NEAR(srgb.rgb[0], 0.214f, 5e-3f); // decoded from the PNG's sRGB
    EXPECT_FALSE(read_reflectance_map((dir / "none.exr").string(), "", colors, srgb, err));
    EXPECT_NE(err.message.find("none.exr"), std::string::npos) << err;
    ASSERT_TRUE(make_map(24, 20, 3, 0.5f).write((dir / "rect.exr").string()));
    EXPECT_FALSE(read_reflectance_map((dir / "rect.exr").string(), "", colors, srgb, err));
    EXPECT_NE(err.message.find("24x20"), std::string::npos) << err;
    std::filesystem::remove_all(dir);
}
