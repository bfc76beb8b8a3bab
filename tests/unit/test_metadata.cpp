// Estimate metadata (SPEC §5): every key through an actual OpenEXR file and
// back, the types OpenEXR keeps, and the rejections of the reader.

#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <tuple>
#include <unistd.h>

namespace {

using merlfit::EstimateRecord;

EstimateRecord sample_record()
{
    EstimateRecord r;
    r.basis_names = {"synth-a", "synth-b", "synth-gold-rough", "synth-white-plastic"};
    const std::size_t n = 3 * r.basis_names.size();
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < n; ++k)
            // Values that need the full float mantissa, signs and zeros.
            r.weights[c].push_back(k % 5 == 0
                    ? 0.0f
                    : float(std::pow(-1.0, double(k)) * (c + 1) * 0.1234567 * double(k) / 7.0));
    r.basis_digest = "0123456789abcdef0123456789abcdef";
    r.class_name = "glossy-metal";
    r.class_index = 2;
    r.method = "classes";
    r.lambda = 0.03125f;
    r.rmse = 0.0123f;
    r.candidate_errors = {1.5f, 0.25f, 0.125f, 3.0e6f};
    r.probe = "builtin:sky:rotate=90";
    r.probe_rotate = 90.0f;
    r.working_space = "Linear Rec.709 (sRGB)";
    r.version = "9.8.7";
    return r;
}

std::string temp_path(const char* name)
{
    return (std::filesystem::temp_directory_path()
        / (std::string("merlfit_test_metadata_") + std::to_string(getpid()) + "_" + name))
        .string();
}

// Writes a small RGBA EXR carrying `spec`'s attributes and reads the spec back.
OIIO::ImageSpec through_exr(const OIIO::ImageSpec& attrs, const char* name)
{
    OIIO::ImageSpec spec(4, 4, 4, OIIO::TypeFloat);
    spec.extra_attribs = attrs.extra_attribs;
    OIIO::ImageBuf buf(spec);
    float one[4] = {0.5f, 0.25f, 0.125f, 1.0f};
    OIIO::ImageBufAlgo::fill(buf, one);
    std::string path = temp_path(name);
    EXPECT_TRUE(buf.write(path)) << buf.geterror();
    auto in = OIIO::ImageInput::open(path);
    EXPECT_TRUE(in) << OIIO::geterror();
    OIIO::ImageSpec out = in ? in->spec() : OIIO::ImageSpec();
    if (in)
        in->close();
    std::remove(path.c_str());
    return out;
}

TEST(Metadata, RoundTripThroughExr)
{
    EstimateRecord r = sample_record();
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    OIIO::ImageSpec back = through_exr(spec, "roundtrip.exr");
    ASSERT_TRUE(merlfit::has_estimate_metadata(back));

    EstimateRecord q;
    std::string error;
    ASSERT_TRUE(merlfit::read_estimate_metadata(back, q, error)) << error;
    EXPECT_TRUE(q.valid());
    for (int c = 0; c < 3; ++c) {
        ASSERT_EQ(q.weights[c].size(), r.weights[c].size());
        for (std::size_t k = 0; k < r.weights[c].size(); ++k)
            EXPECT_EQ(q.weights[c][k], r.weights[c][k]) << "channel " << c << " k " << k;
    }
    auto fields = [](const EstimateRecord& e) {
        return std::tie(e.basis_names, e.basis_digest, e.class_name, e.class_index, e.method,
            e.lambda, e.rmse, e.candidate_errors, e.probe, e.probe_rotate, e.working_space,
            e.version);
    };
    EXPECT_EQ(fields(q), fields(r));
}

TEST(Metadata, KeysAndTypesOfSpec)
{
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, sample_record());
    OIIO::ImageSpec back = through_exr(spec, "types.exr");
    // Float arrays survive OpenEXR; the int scalar and strings too.
    for (const char* key : {"merlfit:weights:R", "merlfit:weights:G", "merlfit:weights:B"}) {
        const OIIO::ParamValue* p = back.find_attribute(key);
        ASSERT_TRUE(p) << key;
        EXPECT_EQ(p->type().basetype, OIIO::TypeDesc::FLOAT) << key;
        EXPECT_EQ(p->type().numelements() * p->nvalues(), 12) << key;
    }
    const OIIO::ParamValue* ce = back.find_attribute("merlfit:candidate_errors");
    ASSERT_TRUE(ce);
    EXPECT_EQ(ce->type().basetype, OIIO::TypeDesc::FLOAT);
    ASSERT_TRUE(back.find_attribute("merlfit:class_index", OIIO::TypeInt));
    EXPECT_EQ(back.get_int_attribute("merlfit:class_index"), 2);
    EXPECT_EQ(back.get_string_attribute("merlfit:basis"),
        "synth-a,synth-b,synth-gold-rough,synth-white-plastic");
    for (const char* key : {"merlfit:basis_digest", "merlfit:class", "merlfit:probe",
             "merlfit:working_space", "merlfit:version"})
        EXPECT_TRUE(back.find_attribute(key, OIIO::TypeString)) << key;
    for (const char* key : {"merlfit:lambda", "merlfit:rmse", "merlfit:probe_rotate"})
        EXPECT_TRUE(back.find_attribute(key, OIIO::TypeFloat)) << key;
}

TEST(Metadata, BaselineHasNoCandidates)
{
    EstimateRecord r = sample_record();
    r.candidate_errors.clear();
    r.class_index = -1;
    r.class_name.clear();
    r.method = "nnls";
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    EXPECT_FALSE(spec.find_attribute("merlfit:candidate_errors"));
    EXPECT_EQ(spec.get_string_attribute("merlfit:class"), "none");
    EstimateRecord q;
    std::string error;
    ASSERT_TRUE(merlfit::read_estimate_metadata(through_exr(spec, "baseline.exr"), q, error))
        << error;
    EXPECT_TRUE(q.candidate_errors.empty());
    EXPECT_EQ(q.class_index, -1);
    EXPECT_EQ(q.method, "nnls");
}

TEST(Metadata, RejectsMismatchedCounts)
{
    EstimateRecord r = sample_record();
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    // One material fewer in merlfit:basis than the weights cover.
    spec.attribute("merlfit:basis", "synth-a,synth-b,synth-gold-rough");
    EstimateRecord q;
    std::string error;
    EXPECT_FALSE(merlfit::read_estimate_metadata(spec, q, error));
    EXPECT_NE(error.find("merlfit:weights:R holds 12 weights"), std::string::npos) << error;
    EXPECT_NE(error.find("3 materials (9 basis BRDFs)"), std::string::npos) << error;
}

TEST(Metadata, RejectsMissingKeyAndNonFinite)
{
    EstimateRecord r = sample_record();
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    spec.erase_attribute("merlfit:basis_digest");
    EstimateRecord q;
    std::string error;
    EXPECT_FALSE(merlfit::read_estimate_metadata(spec, q, error));
    EXPECT_NE(error.find("merlfit:basis_digest"), std::string::npos) << error;

    r.weights[1][3] = std::numeric_limits<float>::quiet_NaN();
    OIIO::ImageSpec nan_spec;
    merlfit::write_estimate_metadata(nan_spec, r);
    EXPECT_FALSE(merlfit::read_estimate_metadata(nan_spec, q, error));
    EXPECT_NE(error.find("merlfit:weights:G[3]"), std::string::npos) << error;

    OIIO::ImageSpec empty;
    EXPECT_FALSE(merlfit::has_estimate_metadata(empty));
    EXPECT_FALSE(merlfit::read_estimate_metadata(empty, q, error));
}

TEST(Metadata, WrongTypeIsRejected)
{
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, sample_record());
    spec.attribute("merlfit:weights:B", "not numbers");
    EstimateRecord q;
    std::string error;
    EXPECT_FALSE(merlfit::read_estimate_metadata(spec, q, error));
    EXPECT_NE(error.find("merlfit:weights:B has type string"), std::string::npos) << error;
}

TEST(Metadata, NameLists)
{
    EXPECT_EQ(merlfit::split_names("a, b,,c "), (std::vector<std::string>{"a", "b", "c"}));
    EXPECT_TRUE(merlfit::split_names("").empty());
    EXPECT_EQ(merlfit::join_names({"x", "y"}), "x,y");
    EXPECT_STRNE(merlfit::version(), "");
}

} // namespace

namespace {

TEST(Metadata, RecordBasisCheck)
{
    std::string error;
    auto basis = merlfit::Basis::open("builtin:synth:count=12", {}, error);
    ASSERT_TRUE(basis) << error;
    EstimateRecord r;
    r.basis_names = basis->names();
    r.basis_digest = basis->digest();
    for (int c = 0; c < 3; ++c)
        r.weights[c].assign(basis->brdfs(), 0.0f);
    EXPECT_TRUE(merlfit::check_record_basis(r, *basis, error)) << error;

    EstimateRecord other = r;
    other.basis_digest = "ffffffffffffffffffffffffffffffff";
    EXPECT_FALSE(merlfit::check_record_basis(other, *basis, error));
    EXPECT_NE(error.find("digest"), std::string::npos) << error;

    // Leave-one-out basis: one name fewer, the first difference is reported.
    auto loo = merlfit::Basis::open("builtin:synth:count=12", {basis->names()[3]}, error);
    ASSERT_TRUE(loo) << error;
    EXPECT_FALSE(merlfit::check_record_basis(r, *loo, error));
    EXPECT_NE(error.find("12 materials"), std::string::npos) << error;
    EXPECT_NE(error.find("position 3"), std::string::npos) << error;
}

} // namespace

TEST(Metadata, JointAndUncertaintyKeysRoundTrip)
{
    EstimateRecord r = sample_record();
    r.class_probabilities = {0.125f, 0.5f, 0.375f, 0.0f};
    r.maps = 2;
    r.probes = {"builtin:sky", "probes/court.exr"};
    r.map_names = {"a.exr", "b.exr"};
    r.map_weights = {0.5f, 8.0f};
    r.map_rmse = {0.01f, 0.02f};
    r.uncertainty = 0.0042f;
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    OIIO::ImageSpec back = through_exr(spec, "joint.exr");
    const OIIO::ParamValue* maps = back.find_attribute("merlfit:maps");
    ASSERT_TRUE(maps);
    EXPECT_EQ(maps->type(), OIIO::TypeInt);
    EXPECT_EQ(back.get_string_attribute("merlfit:probes"), "builtin:sky,probes/court.exr");
    EstimateRecord q;
    std::string error;
    ASSERT_TRUE(merlfit::read_estimate_metadata(back, q, error)) << error;
    EXPECT_EQ(q.class_probabilities, r.class_probabilities);
    EXPECT_EQ(q.maps, 2);
    EXPECT_EQ(q.probes, r.probes);
    EXPECT_EQ(q.map_names, r.map_names);
    EXPECT_EQ(q.map_weights, r.map_weights);
    EXPECT_EQ(q.map_rmse, r.map_rmse);
    EXPECT_EQ(q.uncertainty, r.uncertainty);
    // Not computed: no key; a single map without maps set writes no joint keys.
    EstimateRecord plain = sample_record();
    OIIO::ImageSpec s2;
    merlfit::write_estimate_metadata(s2, plain);
    EXPECT_FALSE(s2.find_attribute("merlfit:uncertainty"));
    EXPECT_FALSE(s2.find_attribute("merlfit:maps"));
}
