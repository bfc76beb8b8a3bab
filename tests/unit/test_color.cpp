// Colour management: the bundled config, the working space, conversions of
// RGB with alpha untouched, OIIO's generic file tags, and rejections.

#include <merlfit/color.h>

#include <OpenImageIO/imagebufalgo.h>
#include <gtest/gtest.h>

#include <cmath>

using namespace merlfit;

namespace {

OIIO::ImageBuf rgba(float r, float g, float b, float a)
{
    OIIO::ImageBuf img(OIIO::ImageSpec(2, 1, 4, OIIO::TypeDesc::FLOAT));
    const float px[8] = {r, g, b, a, 0.5f * r, 0.5f * g, 0.5f * b, 0.0f};
    img.set_pixels(OIIO::ROI(0, 2, 0, 1, 0, 1, 0, 4), OIIO::TypeDesc::FLOAT, px);
    return img;
}

void pixel(const OIIO::ImageBuf& img, int i, float* out)
{
    img.get_pixels(OIIO::ROI(i, i + 1, 0, 1, 0, 1, 0, 4), OIIO::TypeDesc::FLOAT, out);
}

} // namespace

TEST(Color, BundledConfigAndWorkingSpace)
{
    ColorContext colors(bundled_ocio_config());
    ASSERT_TRUE(colors.ok()) << colors.error();
    EXPECT_EQ(colors.config_path(), bundled_ocio_config());
    EXPECT_FALSE(colors.working_space().empty());
    EXPECT_TRUE(colors.has_space(colors.working_space()));
    EXPECT_TRUE(colors.has_space("scene_linear")); // a role
    EXPECT_TRUE(colors.has_space("ACEScg"));
    EXPECT_TRUE(colors.has_space("sRGB - Texture"));
    EXPECT_TRUE(colors.has_space("linear")); // OIIO's tag for linear files
    EXPECT_FALSE(colors.has_space("no such space"));
}

TEST(Color, EnvironmentConfigIsUsedWhenNoPath)
{
    // ctest sets $OCIO to the bundled config.
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    EXPECT_FALSE(colors.config_path().empty());
}

TEST(Color, RoundTripKeepsAlpha)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    OIIO::ImageBuf img = rgba(0.8f, 0.3f, 0.1f, 0.25f);
    std::string err;
    ASSERT_TRUE(colors.to_working(img, "ACEScg", err)) << err;
    float px[4];
    pixel(img, 0, px);
    EXPECT_FLOAT_EQ(px[3], 0.25f); // alpha is a mask, untouched
    EXPECT_GT(std::abs(px[0] - 0.8f), 0.01f); // ACEScg → Rec.709 changes RGB
    // Linear: the half-as-bright pixel stays half as bright (no unpremultiply by 0 alpha).
    float half[4];
    pixel(img, 1, half);
    for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(half[c], 0.5f * px[c], 1e-6f);
    EXPECT_EQ(half[3], 0.0f);
    ASSERT_TRUE(colors.from_working(img, "ACEScg", err)) << err;
    pixel(img, 0, px);
    EXPECT_NEAR(px[0], 0.8f, 1e-4f);
    EXPECT_NEAR(px[1], 0.3f, 1e-4f);
    EXPECT_NEAR(px[2], 0.1f, 1e-4f);
    EXPECT_FLOAT_EQ(px[3], 0.25f);
}

TEST(Color, FileTagsAndDefaults)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    std::string err;
    // No argument and no metadata: scene_linear, i.e. unchanged.
    OIIO::ImageBuf img = rgba(0.4f, 0.5f, 0.6f, 1.0f);
    ASSERT_TRUE(colors.to_working(img, "", err)) << err;
    float px[4];
    pixel(img, 0, px);
    EXPECT_FLOAT_EQ(px[0], 0.4f);
    // The file's oiio:ColorSpace is used when no space is given.
    OIIO::ImageBuf tagged = rgba(0.5f, 0.5f, 0.5f, 1.0f);
    tagged.specmod().attribute("oiio:ColorSpace", "sRGB");
    ASSERT_TRUE(colors.to_working(tagged, "", err)) << err;
    pixel(tagged, 0, px);
    EXPECT_NEAR(px[0], 0.2140f, 2e-3f); // sRGB decoding of 0.5
}

TEST(Color, DisplayTransform)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    OIIO::ImageBuf img = rgba(0.2140f, 0.0f, 1.0f, 1.0f);
    std::string err;
    ASSERT_TRUE(colors.to_display(img, err)) << err;
    float px[4];
    pixel(img, 0, px);
    EXPECT_NEAR(px[0], 0.5f, 2e-3f);
    EXPECT_NEAR(px[1], 0.0f, 1e-4f);
    EXPECT_NEAR(px[2], 1.0f, 1e-3f);
}

TEST(Color, Rejections)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    OIIO::ImageBuf img = rgba(0.4f, 0.5f, 0.6f, 1.0f);
    std::string err;
    EXPECT_FALSE(colors.to_working(img, "Kodachrome 64", err));
    EXPECT_NE(err.find("\"Kodachrome 64\""), std::string::npos) << err;
    EXPECT_NE(err.find(colors.config_path()), std::string::npos) << err;
    EXPECT_FALSE(colors.from_working(img, "Kodachrome 64", err));
    EXPECT_NE(err.find("from_working"), std::string::npos) << err;

    ColorContext missing("/nonexistent/config.ocio");
    EXPECT_FALSE(missing.ok());
    EXPECT_NE(missing.error().find("/nonexistent/config.ocio"), std::string::npos)
        << missing.error();
    EXPECT_FALSE(missing.to_working(img, "", err));
}
