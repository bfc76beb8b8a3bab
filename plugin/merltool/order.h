#pragma once
// The static check of a merltool command line, before any work: each row of
// the command table says what it needs, provides and uses (commands.h), so one
// walk over the program finds commands in an impossible order, settings that
// no later command uses (SPEC §7), and, through each row's Check, malformed
// arguments, unknown colour spaces and outputs that cannot be written.

#include "commands.h"

#include <string>
#include <vector>

namespace merltool {

class OrderCheck {
public:
    /// `colors`: the active config (null when it did not load: names are then
    /// not checked, the run reports the config).
    explicit OrderCheck(const merlfit::ColorContext* colors);

    /// Checks a whole program; throws ToolError on the first problem.
    void run(const std::vector<Invocation>& program);

    /// For the rows' Check functions.
    bool in_batch() const { return m_batch != nullptr; }
    /// Throws ToolError(Input) when the config has no colour space `cs`.
    void check_space(const Invocation& inv, const std::string& cs) const;
    /// Throws ToolError(Usage) for a display or view the config does not have.
    void check_display(
        const Invocation& inv, const std::string& display, const std::string& view) const;
    /// Batch tokens of the argument are known ({stem}, {name}, {dir}, {index})
    /// and follow a --batch; an output without tokens can be written (its
    /// directory exists or can be made, it is not a directory or FIFO).
    void check_path(const Invocation& inv) const;

private:
    struct Setter {
        const Invocation* inv = nullptr;
        bool used = false;
    };
    void set(const Invocation& inv);
    void use(const Invocation& inv);
    void need(const Invocation& inv);
    void realize_render();
    void provide(const Invocation& inv);
    void finish();

    const merlfit::ColorContext* m_colors;
    unsigned m_have = 0; ///< Resource bits current
    const Invocation* m_batch = nullptr;
    const Invocation* m_render = nullptr; ///< pending --render
    Setter m_resolution, m_quality, m_basis;
    std::vector<Setter> m_exclude;
};

} // namespace merltool
