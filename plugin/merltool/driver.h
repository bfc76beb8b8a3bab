#pragma once
// The driver of merltool: parsing the command line into invocations, a static
// check of the command order, running them left to right (and --batch), and
// the end-of-run reports (--runstats, --json).

#include "commands.h"

#include <string>
#include <vector>

namespace merltool {

/// Looks a command up by name or alias; null when unknown.
const CommandDef* find_command(const std::string& name);

/// Parses argv into invocations; throws ToolError(Usage) for unknown commands,
/// missing arguments and unknown modifiers. A bare argument means "-i ARG".
std::vector<Invocation> parse_command_line(int argc, char** argv);

/// Runs a parsed program; returns the exit code.
int run_program(const std::vector<Invocation>& program, const std::string& command_line);

/// Runs the commands after program[batch] once per map of its list (batch.cpp).
ExitCode run_batch(State& base, const std::vector<Invocation>& program, std::size_t batch);

/// Writes `doc` to `path` atomically; false with `error` naming the file.
bool write_json(const std::string& path, const nlohmann::json& doc, std::string& error);

/// Prints "merltool ERROR: <command> : <message>".
void print_error(const ToolError& e);

} // namespace merltool
