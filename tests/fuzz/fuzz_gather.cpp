// libFuzzer target: a MERL file basis's gather (the runs of bins one read
// covers, the read windows, the conversion four bins at a time, the sort of
// bins given out of order) against the values the file stores.
//
// One whole MERL file of distinct values, a tenth of them missing, is written
// once per process; each input is a list of bins to gather from it. Input
// form: byte 0 chooses the shape, the rest are its bins:
//   bit 0 clear: ascending from the 24-bit start in bytes 1–3, then one step
//     per byte: 0–199 steps 0–7 bins (dense runs, repeats), 200–249 steps
//     500–549 (either side of the 512-bin gap that ends a run), 250–255
//     steps of 8192–49152 (past the 32768-bin window);
//   bit 0 set: any order, three bytes per bin;
//   bit 1 set: bins past the table are kept (the gather must fail), else wrapped.
// A gather succeeds exactly when every bin is in the table, and then gives
// each bin's physical value as float (-1 where missing).

#include <merlfit/merlfit.h>

#include "scratch.h"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace {

constexpr std::size_t kMaxBins = std::size_t(1) << 16;

double stored_value(std::size_t i) { return i % 10 == 3 ? -1.0 : double(i) * 0.37 + 0.5; }

float expected(int c, uint32_t bin)
{
    const double v = stored_value(std::size_t(c) * merlfit::kMerlBins + bin);
    return v < 0 ? -1.0f : float(v * merlfit::kMerlScale[c]);
}

std::shared_ptr<merlfit::Basis> basis;

} // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***)
{
    using namespace merlfit;
    const std::string path = fuzz_scratch_dir() + "/gather.binary";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f)
        __builtin_trap();
    const int32_t dims[3] = {kMerlThetaH, kMerlThetaD, kMerlPhiD};
    std::fwrite(dims, sizeof dims, 1, f);
    std::vector<double> plane(kMerlBins);
    for (int c = 0; c < 3; ++c) {
        for (std::size_t b = 0; b < kMerlBins; ++b)
            plane[b] = stored_value(std::size_t(c) * kMerlBins + b);
        std::fwrite(plane.data(), sizeof(double), plane.size(), f);
    }
    if (std::fclose(f) != 0)
        __builtin_trap();
    std::string error;
    basis = Basis::open(path, {}, error);
    const uint32_t first = 0;
    float values[3];
    if (!basis || !basis->gather(0, &first, 1, values, error)) {
        std::fprintf(stderr, "fuzz_gather: %s\n", error.c_str());
        __builtin_trap();
    }
    // The basis keeps the file open from its first gather on: the 35 MB
    // need not stay behind in the scratch directory.
    std::remove(path.c_str());
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    using namespace merlfit;
    if (size < 1)
        return 0;
    const uint8_t shape = data[0];
    const bool any_order = shape & 1, keep_outside = shape & 2;
    auto in_table = [&](uint64_t b) { return uint32_t(keep_outside ? b : b % kMerlBins); };
    std::vector<uint32_t> bins;
    if (any_order) {
        for (std::size_t i = 1; i + 3 <= size && bins.size() < kMaxBins; i += 3)
            bins.push_back(
                in_table(data[i] | uint32_t(data[i + 1]) << 8 | uint32_t(data[i + 2]) << 16));
    } else if (size >= 4) {
        uint64_t b = (data[1] | uint32_t(data[2]) << 8 | uint32_t(data[3]) << 16) % kMerlBins;
        bins.push_back(uint32_t(b));
        for (std::size_t i = 4; i < size && bins.size() < kMaxBins; ++i) {
            const uint8_t d = data[i];
            b += d < 200 ? d % 8 : d < 250 ? 500u + (d - 200u) : 8192u * (d - 249u);
            if (b >= kMerlBins && !keep_outside)
                break;
            bins.push_back(uint32_t(b));
        }
    }

    bool outside = false;
    for (uint32_t b : bins)
        outside = outside || b >= kMerlBins;
    std::vector<float> out(3 * bins.size(), 12345.0f);
    std::string error;
    const bool ok = basis->gather(0, bins.data(), bins.size(), out.data(), error);
    if (ok == outside || ok != error.empty())
        __builtin_trap(); // fails exactly for a bin past the table, with a message
    if (!ok)
        return 0;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < bins.size(); ++k) {
            const float want = expected(c, bins[k]), got = out[std::size_t(c) * bins.size() + k];
            if (std::memcmp(&want, &got, sizeof want) != 0) {
                std::fprintf(stderr,
                    "fuzz_gather: channel %d bin %u (entry %zu of %zu): %.9g, "
                    "stored %.9g\n",
                    c, bins[k], k, bins.size(), double(got), double(want));
                __builtin_trap();
            }
        }
    return 0;
}
