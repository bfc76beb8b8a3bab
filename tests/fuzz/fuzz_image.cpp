// libFuzzer target: the probe and reflectance-map readers on small images.
// Input: a kind byte (probe or map, layout), width and height (1..32), then
// float pixel values (any bits: NaN, Inf, negative, huge) written as a PFM
// file (grey or RGB). The readers must accept it or refuse it with a message,
// never crash, and never hand back a non-finite value.

#include <merlfit/merlfit.h>

#include "scratch.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

const merlfit::ColorContext& colors()
{
    static merlfit::ColorContext c("");
    return c;
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    using namespace merlfit;
    if (size < 3 || !colors().ok())
        return 0;
    const int kind = data[0] % 4;
    const bool grey = data[0] & 4;
    const int w = 1 + data[1] % 32, h = 1 + data[2] % 32;
    const int nc = grey ? 1 : 3;
    std::vector<float> px(std::size_t(w) * h * nc, 0.0f);
    std::memcpy(px.data(), data + 3, std::min(size - 3, px.size() * sizeof(float)));

    const std::string path = fuzz_scratch_dir() + "/fuzz.pfm";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f)
        return 0;
    std::fprintf(f, "%s\n%d %d\n-1.0\n", grey ? "Pf" : "PF", w, h);
    std::fwrite(px.data(), sizeof(float), px.size(), f);
    std::fclose(f);

    Error error;
    if (kind < 3) {
        ProbeOptions options;
        options.layout = kind == 0 ? ProbeLayout::Auto
            : kind == 1            ? ProbeLayout::LatLong
                                   : ProbeLayout::Angular;
        Probe probe;
        if (read_probe(path, options, colors(), probe, error)) {
            for (float v : probe.rgb)
                if (!(std::isfinite(v) && v >= 0))
                    __builtin_trap();
        } else if (error.message.empty()) {
            __builtin_trap();
        }
    } else {
        ReflectanceMap map;
        if (read_reflectance_map(path, "", colors(), map, error)) {
            for (float v : map.rgb)
                if (!std::isfinite(v))
                    __builtin_trap();
        } else if (error.message.empty()) {
            __builtin_trap();
        }
    }
    return 0;
}
