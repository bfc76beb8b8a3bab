// libFuzzer target: cache entries. The input is the file of an entry (its
// 32-byte header and checksum included) read by cache_read and
// cache_read_floats, and also, as a payload whose checksum is right by
// construction, the class-model, basis-image, Gram, lattice and mixture-table
// readers with their content checks: whatever the bytes, a reader either
// refuses the entry or returns one whose indices and sizes are safe to use.

#include <merlfit/merlfit.h>

#include "../../lib/src/cache.h"

#include "../../lib/src/blob.h"
#include "../../lib/src/gram_cache.h"
#include "scratch.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    using namespace merlfit;
    // Input: 3 bytes of shape (dims, brdfs, pixels), then the bytes.
    if (size < 3)
        return 0;
    const int dims = 1 + data[0] % 8;
    const std::size_t brdfs = 1 + data[1];
    const std::size_t pixels = data[2];
    data += 3;
    size -= 3;
    const std::vector<char> bytes(data, data + size);

    // As an entry file.
    const std::string path = fuzz_scratch_dir() + "/classes-fuzz.bin";
    if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
        std::fwrite(data, 1, size, f);
        std::fclose(f);
    }
    std::vector<char> blob;
    (void)cache_read(fuzz_scratch_dir(), "classes", "fuzz", blob);
    // And as an entry ending in an array of `pixels` floats after one field
    // (its fields are checked before the checksum, from the first bytes).
    std::vector<float> floats;
    if (cache_read_floats(fuzz_scratch_dir(), "classes", "fuzz", "merlfit-fuzz", 1,
            [&](BlobReader& r) { return r.i64() == dims ? int64_t(pixels) : int64_t(-1); },
            floats)
        && floats.size() != pixels)
        __builtin_trap();

    // As payloads of that shape.
    ClassModel model;
    if (detail::class_model_from_blob(bytes, dims, brdfs, model)) {
        // What estimate.cpp relies on.
        for (const MaterialClass& c : model.classes) {
            for (int k : c.members)
                if (k < 0 || std::size_t(k) >= brdfs)
                    __builtin_trap();
            if (c.mean.size() != std::size_t(dims) || c.cov.size() != std::size_t(dims * dims))
                __builtin_trap();
        }
        for (int a : model.assignment)
            if (a < 0 || std::size_t(a) >= model.classes.size())
                __builtin_trap();
    }
    BasisImages images;
    if (detail::basis_images_from_blob(bytes, pixels, brdfs, images)) {
        if (images.values.size() != 3 * pixels * brdfs)
            __builtin_trap();
        for (float v : images.values)
            if (!(std::isfinite(v) && v >= 0))
                __builtin_trap();
    }
    std::vector<float> lattice;
    if (detail::lattice_from_blob(bytes, brdfs, pixels, lattice)) {
        if (lattice.size() != brdfs * pixels)
            __builtin_trap();
        for (float v : lattice)
            if (!std::isfinite(v))
                __builtin_trap();
    }
    std::vector<float> mixture;
    if (detail::mixture_table_from_blob(bytes, mixture)) {
        if (mixture.size() != 3 * std::size_t(kMerlBins))
            __builtin_trap();
        for (float v : mixture)
            if (!std::isfinite(v))
                __builtin_trap();
    }
    detail::GramSet gram;
    gram.pixels = pixels;
    gram.brdfs = brdfs;
    if (detail::gram_set_from_blob(bytes, gram)) {
        // What the solvers rely on: k×k, finite, symmetric.
        for (const std::vector<double>& g : gram.gram) {
            if (g.size() != brdfs * brdfs)
                __builtin_trap();
            for (std::size_t i = 0; i < brdfs; ++i)
                for (std::size_t j = 0; j < brdfs; ++j)
                    if (!std::isfinite(g[i * brdfs + j]) || g[i * brdfs + j] != g[j * brdfs + i])
                        __builtin_trap();
        }
    }
    return 0;
}
