#pragma once
/// \file imageio.h
/// The MERL .binary file as an OIIO image (SPEC §3): 180 wide (φd index),
/// 8100 high (row = θh index · 90 + θd index), channels R, G, B, A in float;
/// RGB in physical units (1/sr), A = 1 for measured bins and 0 for missing
/// ones, whose RGB read as 0. Writing such an image as .binary gives back the
/// MERL file (pixels with A < 0.5 become missing bins, stored as -1).
///
/// Metadata: "merl:material" (file stem), "merl:missing" (number of missing
/// (channel, bin) entries, as MerlTable::missing), "merl:dims",
/// "oiio:ColorSpace" = "Linear Rec.709 (sRGB)".
///
/// The same reader and writer are exported by the plugin merl.imageio.so (found
/// through OIIO_LIBRARY_PATH) and registered in-process by register_merl_imageio().

#include <OpenImageIO/imageio.h>

namespace merlfit {

constexpr int kMerlImageWidth = 180; ///< φd index
constexpr int kMerlImageHeight = 8100; ///< θh index · 90 + θd index

/// Declares the "merl" format (extension "binary") to OIIO in this process, so
/// ImageInput::open and ImageBuf read MERL files without OIIO_LIBRARY_PATH.
/// Safe to call any number of times from any thread.
void register_merl_imageio();

/// A new MERL reader or writer (caller owns it); what the plugin exports.
OIIO::ImageInput* create_merl_input();
OIIO::ImageOutput* create_merl_output();

/// {"binary", nullptr}: the file extensions of the format.
extern const char* merl_file_extensions[];

/// Version string of the library providing the format ("merlfit X.Y.Z").
const char* merl_imageio_library_version_string();

} // namespace merlfit
