// The options of an estimate from the front ends' text: what merltool's
// --estimate modifiers and the Python module's arguments both go through.

#include <merlfit/estimate.h>

#include <gtest/gtest.h>

#include <cmath>

using namespace merlfit;

namespace {

bool parse(const std::string& method, const std::string& lambda, double noise, EstimateOptions& o,
    std::string& error)
{
    o = EstimateOptions();
    error.clear();
    return estimate_options_from(method, lambda, noise, o, error);
}

} // namespace

TEST(EstimateOptions, DefaultsLeaveLambdaAndNoiseToTheFit)
{
    EstimateOptions o;
    std::string error;
    ASSERT_TRUE(parse("classes", "", std::nan(""), o, error)) << error;
    EXPECT_EQ(o.method, EstimateMethod::Classes);
    EXPECT_TRUE(std::isnan(o.lambda));
    EXPECT_FALSE(o.lambda_auto);
    EXPECT_TRUE(std::isnan(o.noise_sigma)); // estimated from the map
}

TEST(EstimateOptions, ValuesAreTakenWhole)
{
    EstimateOptions o;
    std::string error;
    ASSERT_TRUE(parse("tikhonov", "1e-4", 0.02, o, error)) << error;
    EXPECT_EQ(o.method, EstimateMethod::Tikhonov);
    EXPECT_DOUBLE_EQ(o.lambda, 1e-4);
    EXPECT_DOUBLE_EQ(o.noise_sigma, 0.02);
    ASSERT_TRUE(parse("classes", "auto", std::nan(""), o, error)) << error;
    EXPECT_TRUE(o.lambda_auto);
    ASSERT_TRUE(parse("classes", "0", std::nan(""), o, error)) << error;
    EXPECT_EQ(o.lambda, 0.0);
}

TEST(EstimateOptions, BadValuesNameThemselves)
{
    EstimateOptions o;
    std::string error;
    EXPECT_FALSE(parse("best", "", std::nan(""), o, error));
    EXPECT_EQ(error, "method=best is not one of classes, lsq, tikhonov, nnls");
    for (const char* bad : {"-1", "1e300", "1e400", "0.1x", "nan", "inf", "x"}) {
        EXPECT_FALSE(parse("classes", bad, std::nan(""), o, error)) << bad;
        EXPECT_EQ(
            error, std::string("lambda=") + bad + " must be >= 0 and at most 3.4e38, or auto");
    }
    for (double bad : {0.0, -0.01, double(INFINITY), 1e300}) {
        EXPECT_FALSE(parse("classes", "", bad, o, error)) << bad;
        EXPECT_NE(error.find("must be > 0 (relative noise of the map)"), std::string::npos);
    }
}

TEST(EstimateOptions, LambdaWithoutRegularisationIsAUsageError)
{
    EstimateOptions o;
    std::string error;
    for (const char* m : {"lsq", "nnls"}) {
        EXPECT_FALSE(parse(m, "0.1", std::nan(""), o, error)) << m;
        EXPECT_EQ(error,
            std::string("lambda=0.1 can affect nothing: method=") + m + " has no regularisation");
        EXPECT_FALSE(parse(m, "auto", std::nan(""), o, error)) << m;
        EXPECT_TRUE(parse(m, "", std::nan(""), o, error)) << error;
    }
    EXPECT_TRUE(parse("tikhonov", "auto", std::nan(""), o, error)) << error;
}
