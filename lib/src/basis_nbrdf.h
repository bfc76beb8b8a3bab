#pragma once
/// \file basis_nbrdf.h
/// Private: the neural-BRDF basis behind "nbrdf:DIR" (SPEC §7): every
/// <name>.f32 of DIR is a 6-21-21-3 perceptron (675 little-endian float32:
/// W1 6×21, b1, W2 21×21, b2, W3 21×3, b3, row-major, input index slowest)
/// giving ρ(h, d) = max(exp(o) − 1, 0) in 1/sr, evaluated at MERL bin centres.

#include <merlfit/basis.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace merlfit {

/// Float count of one weight file.
constexpr std::size_t kNbrdfFloats = 675;

/// One material's perceptron, in the file's order and layout.
struct NbrdfWeights {
    std::string name;
    std::array<float, kNbrdfFloats> w{};
};

/// Reads one weight file: exactly 2700 bytes of finite float32.
bool read_nbrdf(const std::string& path, NbrdfWeights& out, std::string& error);

/// RGB (1/sr) of the perceptron at half vector h and difference vector d
/// (both in the README's frames); double accumulation.
void eval_nbrdf(const NbrdfWeights& m, const double h[3], const double d[3], double rgb[3]);

/// Opens "nbrdf:DIR" (every *.f32 of DIR, sorted by name); nullptr and `error`
/// for a missing, unreadable or empty directory or a bad file.
std::shared_ptr<Basis> open_nbrdf_basis(const std::string& spec, std::string& error);

/// A basis over weight files already read (e.g. from a list file).
std::shared_ptr<Basis> nbrdf_basis(std::vector<NbrdfWeights> materials, const std::string& source);

} // namespace merlfit
