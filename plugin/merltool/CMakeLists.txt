file(GLOB MERLTOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# The sanitizers bring their own operator new (and would report its blocks
# freed by their operator delete as mismatched).
if(MERLFIT_SANITIZE OR MERLFIT_FUZZ)
  list(REMOVE_ITEM MERLTOOL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/large_allocations.cpp)
endif()
add_executable(merltool ${MERLTOOL_SOURCES})
target_link_libraries(merltool PRIVATE merlfit::merlfit nlohmann_json::nlohmann_json Threads::Threads)
# large_allocations.cpp advises its blocks as the library does (lib/src/huge_pages.h).
target_include_directories(merltool PRIVATE ${PROJECT_SOURCE_DIR}/lib/src)
target_compile_definitions(merltool PRIVATE MERLFIT_VERSION="${PROJECT_VERSION}")
merlfit_install_rpath(merltool ${CMAKE_INSTALL_BINDIR})
install(TARGETS merltool RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
