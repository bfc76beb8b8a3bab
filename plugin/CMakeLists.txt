add_subdirectory(merl.imageio)
add_subdirectory(merltool)
