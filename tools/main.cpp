// The `decant` command line: global options, then one subcommand (tools/cli.h).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>

#include <exception>
#include <iostream>
#include <memory>

#include "engine/version.h"
#include "kernels/error.h"
#include "tools/cli.h"

namespace {

int run(int argc, char** argv) {
  using namespace decant::cli;
  CLI::App app{"decant: plan how a robot arm pours liquid, with a FLIP simulation in the loop",
               "decant"};
  app.set_version_flag("--version", std::string("decant ") + decant::version_string());
  app.require_subcommand(0, 1);
  Cli cli(app);
  Globals& g = cli.mutable_globals();
  app.add_option("--threads", g.threads, "Worker threads (default: all cores)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--log-level", g.log_level, "Log level on stderr")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  app.add_flag("--quiet,-q", g.quiet, "Log errors only; no progress display");
  add_all_commands(cli);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::cerr << "decant: " << e.what() << "\n\n" << app.help();
    return kExitUsage;
  }

  auto logger = spdlog::stderr_color_mt("decant");
  spdlog::set_default_logger(logger);
  spdlog::set_level(g.quiet ? spdlog::level::err : spdlog::level::from_str(g.log_level));
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");

  std::unique_ptr<tbb::global_control> threads;
  if (g.threads > 0)
    threads = std::make_unique<tbb::global_control>(
        tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(g.threads));

  for (const Command& c : cli.commands())
    if (c.app->parsed()) return c.run();
  std::cout << app.help();  // no subcommand: show what there is
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const decant::Error& e) {
    std::cerr << "decant: error: " << e.what() << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "decant: internal error: " << e.what() << std::endl;
  }
  return decant::cli::kExitFailure;
}
