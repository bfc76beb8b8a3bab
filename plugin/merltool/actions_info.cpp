// merltool commands that describe the setting instead of making images:
// --colorconfiginfo (the active OCIO config) and --basisinfo (the basis
// materials and their classes). They print on stdout where they stand.

#include "commands.h"

#include <OpenImageIO/strutil.h>

#include <cstdio>

namespace merltool {

void cmd_colorconfiginfo(State& st, const Invocation&)
{
    const merlfit::ColorContext& colors = st.shared->colors();
    const merlfit::ColorContext::Info info = colors.info();
    std::printf("OCIO config: %s\n", info.path.c_str());
    if (!info.description.empty())
        std::printf("  description: %s\n", OIIO::Strutil::strip(info.description).c_str());
    std::printf("  working space (role scene_linear): %s\n", info.working_space.c_str());
    std::printf("Colour spaces (%zu):\n", info.spaces.size());
    for (const auto& s : info.spaces) {
        float xy[8];
        bool known = colors.chromaticities(s, xy);
        std::printf("  %s%s\n", s.c_str(),
            known ? OIIO::Strutil::fmt::format("  (primaries R {},{} G {},{} B {},{} W {},{})",
                xy[0], xy[1], xy[2], xy[3], xy[4], xy[5], xy[6], xy[7])
                        .c_str()
                  : "");
    }
    std::printf("Roles (%zu):\n", info.roles.size());
    for (const auto& r : info.roles)
        std::printf("  %-26s %s\n", r.first.c_str(), r.second.c_str());
    std::printf("Displays (default first; views, default first):\n");
    for (const auto& d : info.displays)
        std::printf("  %s: %s\n", d.first.c_str(), OIIO::Strutil::join(d.second, ", ").c_str());
    if (!info.looks.empty())
        std::printf("Looks: %s\n", OIIO::Strutil::join(info.looks, ", ").c_str());
}

void cmd_basisinfo(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    auto basis = st.shared->basis(cmd, st.settings.basis_spec, st.settings.exclude, st.settings);
    const auto& names = basis->names();
    std::printf("Basis %s: %zu materials, %zu basis BRDFs, digest %s\n", basis->source().c_str(),
        names.size(), basis->brdfs(), basis->digest().c_str());
    if (!st.settings.exclude.empty())
        std::printf("  excluded: %s\n", merlfit::join_names(st.settings.exclude).c_str());
    auto model = st.shared->class_model(cmd, *basis, st.settings);
    std::printf("Classes (%zu, of the class method):\n", model->classes.size());
    for (std::size_t j = 0; j < model->classes.size(); ++j) {
        const merlfit::MaterialClass& c = model->classes[j];
        std::printf("  %zu %-22s prior %.3f, %zu basis BRDFs\n", j, c.name.c_str(), c.prior,
            c.members.size());
    }
    std::printf("Materials (index, name, class of the R, G, B channels):\n");
    for (std::size_t m = 0; m < names.size(); ++m) {
        std::string cls[3];
        for (int c = 0; c < 3; ++c) {
            std::size_t k = 3 * m + c;
            int j = k < model->assignment.size() ? model->assignment[k] : -1;
            cls[c] = j >= 0 && std::size_t(j) < model->classes.size() ? model->classes[j].name
                                                                      : std::string("-");
        }
        std::printf("  %3zu %-36s %s\n", m, names[m].c_str(),
            cls[0] == cls[1] && cls[1] == cls[2]
                ? cls[0].c_str()
                : (cls[0] + ", " + cls[1] + ", " + cls[2]).c_str());
    }
}

} // namespace merltool
