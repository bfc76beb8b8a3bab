add_subdirectory(merl.imageio)
add_subdirectory(merltool)
add_subdirectory(python)
