/// \file merlimageio.cpp
/// merl.imageio.so: the entry points OIIO's plugin loader looks up by name
/// (<format>_imageio_version, _input_imageio_create, _input_extensions, and the
/// output pair). The reader and writer live in libmerlfit (merl_imageio.cpp).

#include <merlfit/merl.h>

#include <OpenImageIO/oiioversion.h>

OIIO_PLUGIN_EXPORTS_BEGIN

OIIO_EXPORT int merl_imageio_version = OIIO_PLUGIN_VERSION;

OIIO_EXPORT const char* merl_imageio_library_version()
{
    return merlfit::merl_imageio_library_version_string();
}

OIIO_EXPORT OIIO::ImageInput* merl_input_imageio_create() { return merlfit::create_merl_input(); }

OIIO_EXPORT const char* merl_input_extensions[] = {"binary", nullptr};

OIIO_EXPORT OIIO::ImageOutput* merl_output_imageio_create()
{
    return merlfit::create_merl_output();
}

OIIO_EXPORT const char* merl_output_extensions[] = {"binary", nullptr};

OIIO_PLUGIN_EXPORTS_END
