/// \file image_file.cpp
/// Opening and reading whole image files (files.h): probes, maps, merltool's -i
/// and the estimates Python reads.

#include "file_util.h"
#include "memory.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

namespace merlfit {

using OIIO::Strutil::fmt::format;

std::unique_ptr<OIIO::ImageInput> open_image_file(
    const std::string& path, const std::string& func, std::string& error)
{
    // Checked before OIIO opens it: a FIFO would block the read.
    if (!check_input_file(path, func, error))
        return nullptr;
    const std::string where = format("{} \"{}\": ", func, path);
    // The reader its extension names, alone (files.h).
    const std::string ext
        = OIIO::Strutil::lower(OIIO::Filesystem::extension(path, /*include_dot=*/false));
    std::unique_ptr<OIIO::ImageInput> in;
    if (!ext.empty())
        in = OIIO::ImageInput::create(ext);
    if (!in) {
        OIIO::geterror(); // clears OIIO's message: ours names the extension
        error = where
            + (ext.empty() ? std::string("the name has no extension to choose an image format by")
                           : format("no image format reads the extension \".{}\"", ext));
        return nullptr;
    }
    OIIO::ImageSpec opened;
    if (!in->open(path, opened)) {
        const std::string msg = in->geterror();
        error = where + (msg.empty() ? "cannot read it" : msg);
        return nullptr;
    }
    return in;
}

bool read_image_file(
    const std::string& path, const std::string& func, OIIO::ImageBuf& image, std::string& error)
{
    auto in = open_image_file(path, func, error);
    if (!in)
        return false;
    const std::string where = format("{} \"{}\": ", func, path);
    OIIO::ImageSpec spec = in->spec();
    if (spec.deep || spec.depth > 1) {
        error = where
            + format("a {} image; give a flat 2-D image", spec.deep ? "deep" : "3-D (volume)");
        return false;
    }
    const uint64_t bytes
        = uint64_t(spec.width) * uint64_t(spec.height) * uint64_t(spec.nchannels) * sizeof(float);
    std::string why;
    const std::string what = format("{}x{}x{} image", spec.width, spec.height, spec.nchannels);
    if (!check_memory(bytes, what, why)) {
        error = where + "the " + why;
        return false;
    }
    spec.set_format(OIIO::TypeDesc::FLOAT);
    spec.tile_width = spec.tile_height = spec.tile_depth = 0;
    OIIO::ImageBuf buf(spec);
    if (!buf.localpixels()) {
        error = where + format("cannot allocate {} bytes for its pixels", bytes);
        return false;
    }
    // A float file is read as it is: asking for a conversion makes OIIO 2.4
    // stage every read through a 64 MB buffer, however small the image.
    const OIIO::ImageSpec& file = in->spec();
    const bool is_float = file.channelformats.empty() && file.format == OIIO::TypeDesc::FLOAT;
    const OIIO::TypeDesc as = is_float ? OIIO::TypeDesc::UNKNOWN : OIIO::TypeDesc::FLOAT;
    if (!in->read_image(0, 0, 0, spec.nchannels, as, buf.localpixels())) {
        const std::string msg = in->geterror();
        error = where + (msg.empty() ? "cannot read it" : msg);
        return false;
    }
    image = std::move(buf);
    return true;
}

} // namespace merlfit
