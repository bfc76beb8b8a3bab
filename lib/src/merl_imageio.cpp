/// \file merl_imageio.cpp
/// OIIO ImageInput / ImageOutput for MERL .binary files (see imageio.h).
/// Pixel (x, y) is bin y·180 + x, so the image is the table in bin order.

#include <merlfit/merl.h>

#include "file_util.h"
#include "merl_file.h"

#include <OpenImageIO/filesystem.h>

#include <cstdio>
#include <cstring>
#include <mutex>
#include <sys/stat.h>

#ifndef MERLFIT_VERSION
#define MERLFIT_VERSION "0"
#endif

namespace merlfit {

static_assert(std::size_t(kMerlImageWidth) * kMerlImageHeight == kMerlBins,
    "the MERL image holds every bin once");

const char* merl_file_extensions[] = {"binary", nullptr};

const char* merl_imageio_library_version_string() { return "merlfit " MERLFIT_VERSION; }

namespace {

class MerlInput final : public OIIO::ImageInput {
public:
    const char* format_name() const override { return "merl"; }
    int supports(OIIO::string_view feature) const override { return 0; }

    bool valid_file(const std::string& filename) const override
    {
        // Regular files only, opened without blocking: OIIO probes any path
        // with every plugin, FIFOs included.
        struct stat st;
        std::string err;
        int fd = open_regular_file(filename, "merl", st, err);
        if (fd < 0)
            return false;
        FdCloser closer(fd);
        int32_t dims[3];
        return pread_exact(fd, dims, sizeof dims, 0, filename, "merl", err)
            && merl_check_header(filename, "merl", dims, uint64_t(st.st_size), err);
    }

    bool open(const std::string& name, OIIO::ImageSpec& newspec) override
    {
        close();
        std::string err;
        if (!read_merl(name, m_table, err)) {
            errorfmt("{}", err);
            return false;
        }
        m_spec = OIIO::ImageSpec(kMerlImageWidth, kMerlImageHeight, 4, OIIO::TypeDesc::FLOAT);
        m_spec.channelnames = {"R", "G", "B", "A"};
        m_spec.alpha_channel = 3;
        m_spec.attribute("oiio:ColorSpace", "Linear Rec.709 (sRGB)");
        m_spec.attribute("ImageDescription",
            "MERL BRDF " + m_table.name
                + ": x = phi_d index, y = theta_h index * 90 + theta_d index, "
                  "RGB in 1/sr, A = 1 measured, 0 missing");
        m_spec.attribute("merl:material", m_table.name);
        m_spec.attribute("merl:missing", int(std::min<std::size_t>(m_table.missing, 0x7fffffff)));
        m_spec.attribute("merl:dims", "90 90 180");
        newspec = m_spec;
        return true;
    }

    bool close() override
    {
        m_table = MerlTable();
        return true;
    }

    bool read_native_scanline(int subimage, int miplevel, int y, int z, void* data) override
    {
        if (subimage != 0 || miplevel != 0 || z != 0 || y < 0 || y >= kMerlImageHeight
            || m_table.rgb.size() != 3 * kMerlBins) {
            errorfmt("merl: no scanline {} (subimage {}, miplevel {})", y, subimage, miplevel);
            return false;
        }
        float* out = static_cast<float*>(data);
        const std::size_t row = std::size_t(y) * kMerlImageWidth;
        for (int x = 0; x < kMerlImageWidth; ++x) {
            std::size_t bin = row + std::size_t(x);
            bool measured = true;
            for (int c = 0; c < 3; ++c)
                measured = measured && m_table.rgb[std::size_t(c) * kMerlBins + bin] >= 0;
            for (int c = 0; c < 3; ++c) {
                double v = m_table.rgb[std::size_t(c) * kMerlBins + bin];
                out[4 * x + c] = measured ? float(v) : 0.0f;
            }
            out[4 * x + 3] = measured ? 1.0f : 0.0f;
        }
        return true;
    }

private:
    MerlTable m_table;
};

class MerlOutput final : public OIIO::ImageOutput {
public:
    ~MerlOutput() override { close(); }

    const char* format_name() const override { return "merl"; }
    int supports(OIIO::string_view feature) const override { return feature == "alpha"; }

    bool open(const std::string& name, const OIIO::ImageSpec& spec, OpenMode mode) override
    {
        close();
        if (mode != Create) {
            errorfmt("merl \"{}\": a MERL file holds one image (no subimages or MIP levels)", name);
            return false;
        }
        if (spec.width != kMerlImageWidth || spec.height != kMerlImageHeight || spec.depth > 1
            || spec.nchannels < 3) {
            errorfmt("merl \"{}\": image is {}x{} with {} channels, a MERL file needs {}x{} with "
                     "RGB or RGBA",
                name, spec.width, spec.height, spec.nchannels, kMerlImageWidth, kMerlImageHeight);
            return false;
        }
        if (spec.x != 0 || spec.y != 0 || spec.z != 0) {
            errorfmt("merl \"{}\": data window origin {},{} must be 0,0", name, spec.x, spec.y);
            return false;
        }
        m_spec = spec;
        m_spec.set_format(OIIO::TypeDesc::FLOAT);
        m_spec.tile_width = m_spec.tile_height = m_spec.tile_depth = 0;
        m_alpha = spec.alpha_channel;
        if (m_alpha < 0 && spec.nchannels >= 4)
            m_alpha = 3;
        m_filename = name;
        m_table = MerlTable();
        m_table.rgb.assign(3 * kMerlBins, -1.0);
        m_written.assign(kMerlImageHeight, 0);
        m_rows = 0;
        m_open = true;
        return true;
    }

    bool write_scanline(
        int y, int z, OIIO::TypeDesc format, const void* data, OIIO::stride_t xstride) override
    {
        if (!m_open || y < 0 || y >= kMerlImageHeight || z != 0) {
            errorfmt("merl \"{}\": scanline {} out of range", m_filename, y);
            return false;
        }
        const float* px
            = static_cast<const float*>(to_native_scanline(format, data, xstride, m_scratch));
        const int nc = m_spec.nchannels;
        const std::size_t row = std::size_t(y) * kMerlImageWidth;
        for (int x = 0; x < kMerlImageWidth; ++x) {
            const float* p = px + std::size_t(x) * nc;
            bool measured = m_alpha < 0 || p[m_alpha] >= 0.5f;
            for (int c = 0; c < 3; ++c) {
                double v = p[c];
                if (!std::isfinite(v)) {
                    errorfmt(
                        "merl \"{}\": pixel ({}, {}) channel {} is NaN/Inf", m_filename, x, y, c);
                    return false;
                }
                m_table.rgb[std::size_t(c) * kMerlBins + row + x] = measured && v >= 0 ? v : -1.0;
            }
        }
        if (!m_written[std::size_t(y)]) {
            m_written[std::size_t(y)] = 1;
            ++m_rows;
        }
        return true;
    }

    bool close() override
    {
        if (!m_open)
            return true;
        m_open = false;
        bool ok = true;
        if (m_rows != kMerlImageHeight) {
            errorfmt("merl \"{}\": only {} of {} scanlines were written; file not written",
                m_filename, m_rows, kMerlImageHeight);
            ok = false;
        } else {
            std::string err;
            if (!write_merl(m_filename, m_table, err)) {
                errorfmt("{}", err);
                ok = false;
            }
        }
        m_table = MerlTable();
        m_written.clear();
        return ok;
    }

private:
    std::string m_filename;
    MerlTable m_table;
    std::vector<char> m_written;
    std::vector<unsigned char> m_scratch;
    int m_rows = 0;
    int m_alpha = -1;
    bool m_open = false;
};

} // namespace

OIIO::ImageInput* create_merl_input() { return new MerlInput; }
OIIO::ImageOutput* create_merl_output() { return new MerlOutput; }

void register_merl_imageio()
{
    static std::once_flag once;
    std::call_once(once, [] {
        OIIO::declare_imageio_format("merl", &create_merl_input, merl_file_extensions,
            &create_merl_output, merl_file_extensions, merl_imageio_library_version_string());
    });
}

} // namespace merlfit
