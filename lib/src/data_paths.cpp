// Where the library finds the files it ships with (the bundled OCIO config):
// relative to the library's own file, so the build tree, an installed prefix
// and a prefix moved elsewhere all work without a path compiled in.

#include <merlfit/color.h>

#include <dlfcn.h>

#include <filesystem>

#ifndef MERLFIT_DATA_FROM_LIB
#define MERLFIT_DATA_FROM_LIB "../share/merlfit"
#endif

namespace merlfit {

namespace {

// Folder of the loaded libmerlfit (dladdr of one of its own functions).
std::filesystem::path library_folder()
{
    Dl_info info{};
    if (!dladdr(reinterpret_cast<void*>(&library_folder), &info) || !info.dli_fname)
        return {};
    return std::filesystem::path(info.dli_fname).parent_path();
}

} // namespace

std::string bundled_ocio_config()
{
    std::filesystem::path data = library_folder() / MERLFIT_DATA_FROM_LIB;
    return (data / "ocio_configs" / "merlfit.ocio").lexically_normal().string();
}

} // namespace merlfit
