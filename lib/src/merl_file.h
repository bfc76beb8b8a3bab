#pragma once
/// \file merl_file.h
/// Private helpers shared by merl.cpp, basis.cpp, synth.cpp and merl_imageio.cpp:
/// the on-disk representation and validation of MERL values.

#include <merlfit/merl.h>

#include <cstdint>
#include <cstdio>
#include <string>

namespace merlfit {

/// Size in bytes of a MERL file: 12-byte header, then 3 × kMerlBins doubles.
constexpr std::size_t kMerlFileBytes = 12 + 3 * kMerlBins * sizeof(double);

/// Physical value of a stored value of channel c; negative (missing) gives -1.
double merl_stored_to_physical(int c, double stored);

/// Stored value for a physical value of channel c; negative or NaN gives -1.
/// Picks, when one exists, a stored value that reads back as exactly
/// `physical`, so a file written here is a fixed point of read then write.
double merl_physical_to_stored(int c, double physical);

/// Checks header dims against (90, 90, 180) and the file size; on failure sets
/// `error` "<func> "<path>": ..." with the dims, bins and byte sizes.
bool merl_check_header(const std::string& path, const char* func, const int32_t dims[3],
    uint64_t file_bytes, std::string& error);

/// "" when a stored value of channel c is valid (finite and, unless negative
/// = missing, within float range once scaled); else a message naming the
/// value, the channel and the bin.
std::string merl_check_value(int c, std::size_t bin, double stored);

} // namespace merlfit
