# merl.imageio.so: the OIIO format plugin, found through OIIO_LIBRARY_PATH.
# The reader/writer classes live in the library (lib/src/merl_imageio.cpp) so
# that merltool registers the same format in-process; this module only exports
# the extern "C" entry points OIIO looks for.
add_library(merl.imageio MODULE merlimageio.cpp)
set_target_properties(merl.imageio PROPERTIES PREFIX "" OUTPUT_NAME "merl.imageio")
target_link_libraries(merl.imageio PRIVATE merlfit::merlfit)
merlfit_install_rpath(merl.imageio ${MERLFIT_INSTALL_PLUGINDIR})
install(TARGETS merl.imageio LIBRARY DESTINATION ${MERLFIT_INSTALL_PLUGINDIR})
