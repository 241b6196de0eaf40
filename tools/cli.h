// @file cli.h
// @brief How `decant` subcommands plug into the command line.
//
// Each subcommand lives in its own tools/cmd_<name>.cpp and exposes one function
// `void add_<name>_command(Cli&)`, listed once in tools/commands.cpp. It declares its
// options on a CLI11 subcommand and registers the function that runs it. Parsing happens
// before anything runs, so a bad option never leaves half-done work.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace decant::cli {

// Global options, parsed before any subcommand runs.
struct Globals {
  int threads = 0;                 // 0: all cores (oneTBB's default)
  std::string log_level = "info";  // trace, debug, info, warn, error
  bool quiet = false;              // errors only; no progress display
  std::vector<int> cpus;           // --cpus: run on these logical CPUs only (empty: as started)
};

struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;        // returns the process exit code
};

class Cli {
 public:
  explicit Cli(CLI::App& root) : root_(root) {}
  CLI::App& root() { return root_; }
  const Globals& globals() const { return globals_; }
  Globals& mutable_globals() { return globals_; }

  // Adds subcommand `name`; `run` is called only if it was chosen and parsing succeeded.
  CLI::App* add(const std::string& name, const std::string& description,
                std::function<int()> run) {
    CLI::App* sub = root_.add_subcommand(name, description);
    commands_.push_back({sub, std::move(run)});
    return sub;
  }
  const std::vector<Command>& commands() const { return commands_; }

 private:
  CLI::App& root_;
  Globals globals_;
  std::vector<Command> commands_;
};

// Registers every subcommand (tools/commands.cpp).
void add_all_commands(Cli& cli);

// `decant bench paper` (tools/cmd_bench_paper.cpp): declares its options on `app` (a
// subcommand of `bench`), returns what runs it.
std::function<int()> configure_bench_paper(CLI::App& app, const Globals& globals);

// Exit codes shared by all subcommands.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;   // the run failed (bad input file, solver failure…)
inline constexpr int kExitUsage = 2;     // bad command line

}  // namespace decant::cli
