// The `decant` command line: global options, then one subcommand (tools/cli.h).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>

#include <sched.h>

#include <algorithm>
#include <exception>
#include <iostream>
#include <memory>
#include <string>

#include "engine/version.h"
#include "kernels/error.h"
#include "tools/cli.h"
#include "tools/measure.h"

namespace {

// --cpus: pins the process to the given logical CPUs before oneTBB starts (its default
// thread count follows the affinity mask, so --cpus 1 alone means one thread). For
// benchmarks: a 1-thread run pinned to each core in turn shows whether the cores are
// equally fast (on this project's VM they were not: the dam break at 10^5 particles ran
// 48-54 ms per step on CPU 0 and 37 ms on CPU 1 in the same minutes), which a parallel
// efficiency measured against an unpinned 1-thread run cannot tell apart from poor scaling.
// Returns an error message, or "" on success.
std::string pin_to_cpus(const std::vector<int>& cpus) {
  const std::vector<int> allowed = decant::cli::allowed_cpus();
  if (allowed.empty()) return "--cpus: could not read this process's CPU affinity";
  std::string list;
  for (int c : allowed) {
    if (!list.empty()) list += ',';
    list += std::to_string(c);
  }
  cpu_set_t want;
  CPU_ZERO(&want);
  for (int c : cpus) {
    if (!std::binary_search(allowed.begin(), allowed.end(), c))
      return "--cpus: CPU " + std::to_string(c) + " is not available to this process; expected some of " + list;
    CPU_SET(c, &want);
  }
  if (sched_setaffinity(0, sizeof(want), &want) != 0) return "--cpus: sched_setaffinity failed";
  return "";
}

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
  app.add_option("--cpus", g.cpus, "Run on these logical CPUs only, e.g. 0 or 0,1 (benchmarks: per-core speed)")
      ->delimiter(',')
      ->check(CLI::Range(0, 1 << 20));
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

  if (!g.cpus.empty()) {
    const std::string err = pin_to_cpus(g.cpus);
    if (!err.empty()) {
      std::cerr << "decant: " << err << std::endl;
      return kExitUsage;
    }
  }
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
