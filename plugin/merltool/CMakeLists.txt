file(GLOB MERLTOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(merltool ${MERLTOOL_SOURCES})
target_link_libraries(merltool PRIVATE merlfit::merlfit nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(merltool PRIVATE MERLFIT_VERSION="${PROJECT_VERSION}")
