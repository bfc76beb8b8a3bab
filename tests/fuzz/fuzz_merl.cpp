// libFuzzer target: the MERL header check, value validation and the file
// reader (the library's, and the OIIO plugin's open and read).
//
// Small input form, so that thousands of inputs run per second: the first 12
// bytes are the header dims, the next 8 a claimed file size, the rest stored
// values. The header and values go through merl_check_header and
// merl_check_value as they are; the input is also read as a whole file by
// read_merl and the plugin (short files exercise every size and header path).

#include <merlfit/merlfit.h>

#include "../../lib/src/merl_file.h"
#include "scratch.h"

#include <OpenImageIO/imageio.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerInitialize(int*, char***)
{
    merlfit::register_merl_imageio();
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    using namespace merlfit;
    std::string error;
    if (size >= 20) {
        int32_t dims[3];
        uint64_t bytes;
        std::memcpy(dims, data, 12);
        std::memcpy(&bytes, data + 12, 8);
        if (merl_check_header("fuzz", "fuzz", dims, bytes, error) != error.empty())
            __builtin_trap(); // an error message exactly when the check fails
        for (std::size_t off = 20, i = 0; off + 8 <= size; off += 8, ++i) {
            double v;
            std::memcpy(&v, data + off, 8);
            const int c = int(i % 3);
            std::string bad = merl_check_value(c, (i * 7919) % kMerlBins, v);
            if (bad.empty()) {
                double p = merl_stored_to_physical(c, v);
                if (!(p == -1.0 || (p >= 0 && p <= 3.5e38)))
                    __builtin_trap(); // a valid value is missing or a finite float
            }
        }
    }

    const std::string path = fuzz_scratch_dir() + "/fuzz.binary";
    if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
        std::fwrite(data, 1, size, f);
        std::fclose(f);
    }
    MerlTable table;
    std::string read_error;
    if (!read_merl(path, table, read_error) && read_error.empty())
        __builtin_trap(); // a refusal always says why
    // The plugin by its format name: ImageInput::open would go on to try every
    // other format OIIO has on a refused file (their code, and slow).
    auto in = OIIO::ImageInput::create("merl");
    if (!in)
        __builtin_trap();
    OIIO::ImageSpec spec;
    const bool valid = in->valid_file(path);
    if (in->open(path, spec)) {
        if (!valid)
            __builtin_trap(); // what opens, OIIO's probe accepts
        std::vector<float> row(4 * kMerlImageWidth);
        for (int y = 0; y < 4; ++y)
            in->read_scanline(y, 0, OIIO::TypeFloat, row.data());
        in->close();
    } else if (in->geterror().empty()) {
        __builtin_trap(); // a refusal always says why
    }
    return 0;
}
