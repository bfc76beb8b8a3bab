#pragma once
/// \file files.h
/// Safe file access shared by the library and its front ends: inputs must be
/// regular files (a FIFO, device or directory is named, never opened and
/// waited on), small text files are read with a size bound, and outputs are
/// written whole or not at all.

#include <OpenImageIO/oiioversion.h>

#include <cstddef>
#include <functional>
#include <memory>
#include <string>

OIIO_NAMESPACE_BEGIN
class ImageBuf;
class ImageInput;
OIIO_NAMESPACE_END

namespace merlfit {

/// True when `path` names a regular file (after following symbolic links).
/// Otherwise false and `error` = `<func> "<path>": <what it is>`: no such file,
/// a directory, a FIFO, a device, a socket, a symbolic link loop, a name too
/// long. Never opens the file and never throws.
bool check_input_file(const std::string& path, const std::string& func, std::string& error);

/// Reads a whole regular file of at most `max_bytes` bytes (list files,
/// configs) without blocking on special files.
bool read_text_file(const std::string& path, const std::string& func, std::size_t max_bytes,
    std::string& content, std::string& error);

/// Opens the image file `path` (a regular file, checked first) with the one
/// reader its extension names, in any case. Never OIIO's search of every
/// reader: some read a whole file looking for a header (a sparse terabyte
/// named .exr kept the DICOM reader busy for minutes). A misnamed image, a
/// name without an extension or with one no reader takes is an error.
/// Null on failure, with `error` = `<func> "<path>": <reason>`.
std::unique_ptr<OIIO::ImageInput> open_image_file(
    const std::string& path, const std::string& func, std::string& error);

/// Reads subimage 0 of the image file `path` whole, as float, into `image`
/// (its spec and metadata kept), opened by open_image_file. Checks first
/// that its pixels fit in memory. Reads through ImageInput, not OIIO's
/// shared ImageCache: the cache would give the old size of a file rewritten
/// since this process last read it, and the read would overflow the pixels.
/// On failure `error` is `<func> "<path>": <reason>`.
bool read_image_file(
    const std::string& path, const std::string& func, OIIO::ImageBuf& image, std::string& error);

/// Writes `path` whole or not at all: `write` fills the temporary file whose
/// path it is given (in the target's directory, a short name, so that any
/// legal target name works) and returns false with a reason on failure. The
/// temporary is then synced and renamed over the target. An existing target
/// keeps its file mode, and a symbolic link keeps pointing where it did (its
/// target is replaced). Temporaries left by killed runs in that directory are
/// removed (at the process's first write into it, then at most once a
/// minute). On failure the target is untouched and `error` is
/// `<func> "<path>": <reason>`.
bool write_file_atomic(const std::string& path, const std::string& func,
    const std::function<bool(const std::string& tmp_path, std::string& why)>& write,
    std::string& error);

/// True when write_file_atomic(path, …) can create or replace `path` as far as
/// can be told before writing: it is not a directory, FIFO, device or link
/// loop, and its directory exists and is writable or can be created (the
/// nearest existing ancestor is a writable directory). Otherwise false and
/// `error` = `<func> "<path>": <reason>`. Creates and opens nothing.
bool check_output_file(const std::string& path, const std::string& func, std::string& error);

} // namespace merlfit
