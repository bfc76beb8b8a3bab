#pragma once
/// \file memory.h (private)
/// Memory a run may use, checked before large buffers are allocated, so that
/// an input too large for the machine is refused with the figures instead of
/// ending the process.

#include <cstddef>
#include <cstdint>
#include <string>

namespace merlfit {

/// Bytes this process may still allocate: the smaller of the address-space
/// limit (RLIMIT_AS, `ulimit -v`) minus what is mapped now, the data limit
/// (RLIMIT_DATA) and the machine's physical memory. Never 0.
uint64_t memory_available_bytes();

/// False, with `error` "<what> needs about X GiB, more than the Y GiB this
/// process may use", when `bytes` exceeds memory_available_bytes().
bool check_memory(uint64_t bytes, const std::string& what, std::string& error);

/// Peak bytes a render of `pixels` used map pixels at `quality` (0..4) with
/// `brdfs` basis BRDFs is expected to need: per used pixel about 4.5, 7.5, 13,
/// 28 and 62 KB for quality 0..4 (peak RSS of 128- to 512-pixel renders, which
/// grows linearly with the pixels), plus 12 bytes per pixel and BRDF of basis
/// images.
uint64_t render_memory_bytes(std::size_t pixels, int quality, std::size_t brdfs);

} // namespace merlfit
