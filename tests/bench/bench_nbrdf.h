#pragma once
// A measured-like file basis for the benchmarks: the neural-BRDF fits of
// ../shared/data/nbrdf-rgl51 (format in its README) evaluated at MERL's bin
// centres and written as MERL files, padded with synthetic materials to the
// requested count. Built once into a directory and reused while its files
// are complete.

#include <merlfit/basis.h>
#include <merlfit/merl.h>
#include "synth.h" // private unit: names of the synthetic materials

#include "../../lib/src/synth.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace bench {

/// The 6-21-21-3 perceptron of one <name>.f32 file.
struct Nbrdf {
    float w1[6][21], b1[21], w2[21][21], b2[21], w3[21][3], b3[3];

    bool read(const std::string& path)
    {
        std::ifstream in(path, std::ios::binary);
        float* parts[] = {&w1[0][0], b1, &w2[0][0], b2, &w3[0][0], b3};
        const std::size_t counts[] = {126, 21, 441, 21, 63, 3};
        for (int k = 0; k < 6; ++k)
            in.read(reinterpret_cast<char*>(parts[k]), std::streamsize(counts[k] * sizeof(float)));
        return bool(in) && in.peek() == std::char_traits<char>::eof();
    }

    /// RGB (1/sr) at Rusinkiewicz angles.
    void eval(double th, double td, double pd, double rgb[3]) const
    {
        const double x[6] = {std::sin(th), 0.0, std::cos(th), std::sin(td) * std::cos(pd),
            std::sin(td) * std::sin(pd), std::cos(td)};
        double a1[21], a2[21];
        for (int j = 0; j < 21; ++j) {
            double s = b1[j];
            for (int i = 0; i < 6; ++i)
                s += x[i] * w1[i][j];
            a1[j] = std::max(0.0, s);
        }
        for (int j = 0; j < 21; ++j) {
            double s = b2[j];
            for (int i = 0; i < 21; ++i)
                s += a1[i] * w2[i][j];
            a2[j] = std::max(0.0, s);
        }
        for (int c = 0; c < 3; ++c) {
            double s = b3[c];
            for (int i = 0; i < 21; ++i)
                s += a2[i] * w3[i][c];
            rgb[c] = std::max(std::exp(s) - 1.0, 0.0);
        }
    }
};

/// MERL table of a neural BRDF at the bin centres; bins whose incoming or
/// outgoing direction lies below the horizon are missing.
inline void nbrdf_table(const Nbrdf& net, merlfit::MerlTable& table)
{
    using namespace merlfit;
    table.rgb.assign(3 * kMerlBins, 0.0);
    table.missing = 0;
    for (uint32_t b = 0; b < kMerlBins; ++b) {
        double th, td, pd;
        merl_bin_center(b, th, td, pd);
        // wi = Ry(θh) d, wo = Ry(θh) d' with d' the mirror of d about z.
        double dx = std::sin(td) * std::cos(pd), dz = std::cos(td);
        double wiz = -std::sin(th) * dx + std::cos(th) * dz;
        double woz = std::sin(th) * dx + std::cos(th) * dz;
        double rgb[3] = {-1, -1, -1};
        if (wiz > 0 && woz > 0)
            net.eval(th, td, pd, rgb);
        else
            table.missing += 3;
        for (int c = 0; c < 3; ++c)
            table.rgb[c * kMerlBins + b] = rgb[c];
    }
}

/// Fills `dir` with `count` MERL files: the neural BRDFs of `nbrdf_dir` (as
/// many as fit), then synthetic materials. Returns the number of measured-like
/// materials, or -1 with `error` set.
inline int measured_like_dir(
    const std::string& nbrdf_dir, const std::string& dir, int count, std::string& error)
{
    namespace fs = std::filesystem;
    std::vector<fs::path> nets;
    if (fs::is_directory(nbrdf_dir))
        for (const auto& e : fs::directory_iterator(nbrdf_dir))
            if (e.path().extension() == ".f32")
                nets.push_back(e.path());
    std::sort(nets.begin(), nets.end());
    if (nets.empty()) {
        error = "no *.f32 in \"" + nbrdf_dir + "\"";
        return -1;
    }
    nets.resize(std::min<std::size_t>(nets.size(), std::size_t(count)));
    fs::create_directories(dir);
    // Measured-like files first ("m_" sorts before "s_": basis order).
    std::vector<std::pair<fs::path, fs::path>> todo;
    for (const auto& p : nets) {
        fs::path out = fs::path(dir) / ("m_" + p.stem().string() + ".binary");
        if (!fs::exists(out) || fs::file_size(out) != 12 + 3 * merlfit::kMerlBins * 8)
            todo.push_back({p, out});
    }
    std::vector<std::string> errors(todo.size());
    std::vector<std::thread> pool;
    const unsigned nt = std::max(1u, std::thread::hardware_concurrency());
    for (unsigned t = 0; t < nt; ++t)
        pool.emplace_back([&, t] {
            merlfit::MerlTable table;
            for (std::size_t k = t; k < todo.size(); k += nt) {
                Nbrdf net;
                if (!net.read(todo[k].first.string())) {
                    errors[k] = "cannot read " + todo[k].first.string();
                    continue;
                }
                nbrdf_table(net, table);
                table.name = todo[k].second.stem().string();
                merlfit::write_merl(todo[k].second.string(), table, errors[k]);
            }
        });
    for (auto& th : pool)
        th.join();
    for (const auto& e : errors)
        if (!e.empty()) {
            error = e;
            return -1;
        }
    // Padding: synthetic files, repeated under new names beyond the 100 of
    // the synthetic database (copies cost the same to render).
    const int pad = count - int(nets.size());
    if (pad > 0) {
        const int nsynth = std::min(pad, 100);
        fs::path synth = fs::path(dir) / ("synth" + std::to_string(nsynth));
        if (!fs::exists(synth / "done")) {
            if (!merlfit::write_synth_basis(synth.string(), nsynth, error))
                return -1;
            std::ofstream(synth / "done") << nsynth << "\n";
        }
        std::vector<std::string> names = merlfit::synth_material_names(nsynth);
        for (int k = 0; k < pad; ++k) {
            const std::string& n = names[std::size_t(k % nsynth)];
            std::string copy = k < nsynth ? "" : "_" + std::to_string(k / nsynth);
            fs::path link = fs::path(dir) / ("s_" + n + copy + ".binary");
            if (!fs::exists(link))
                fs::create_symlink(synth.filename() / (n + ".binary"), link);
        }
    }
    return int(nets.size());
}

} // namespace bench
