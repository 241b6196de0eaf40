// `decant info`: what this build is and what it runs on, as JSON on stdout.
#include <openvdb/version.h>
#include <spdlog/version.h>
#include <tbb/info.h>
#include <tbb/version.h>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <iostream>
#include <thread>

#include "engine/version.h"
#include "tools/cli.h"

namespace decant::cli {

void add_info_command(Cli& cli) {
  cli.add("info", "Print the build, its libraries and the machine as JSON", [&cli] {
    nlohmann::json j;
    j["decant"] = version_string();
    j["threads"] = {{"requested", cli.globals().threads},
                    {"hardware", std::thread::hardware_concurrency()},
                    {"tbb_default", tbb::info::default_concurrency()}};
    j["libraries"] = {
        {"openvdb", OPENVDB_LIBRARY_VERSION_STRING},
        {"onetbb", TBB_VERSION_STRING},
        {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                      "." + std::to_string(EIGEN_MINOR_VERSION)},
        {"spdlog", std::to_string(SPDLOG_VER_MAJOR) + "." + std::to_string(SPDLOG_VER_MINOR) + "." +
                       std::to_string(SPDLOG_VER_PATCH)}};
#ifdef NDEBUG
    j["build"] = "Release";
#else
    j["build"] = "Debug";
#endif
    std::cout << j.dump(2) << std::endl;
    return kExitOk;
  });
}

}  // namespace decant::cli
