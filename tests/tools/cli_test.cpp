// The `decant` executable's contract: --help, --version, and usage errors exit 2.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

#include "engine/version.h"

namespace {
struct Run {
  int code;
  std::string out;  // stdout and stderr together
};
Run run_decant(const std::string& args) {
  std::string cmd = std::string(DECANT_EXE) + " " + args + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf{};
  while (std::size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}
}  // namespace

TEST(Cli, VersionPrintsVersion) {
  auto r = run_decant("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find(decant::version_string()), std::string::npos) << r.out;
}

TEST(Cli, HelpListsGlobalOptions) {
  auto r = run_decant("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* opt : {"--threads", "--log-level", "--quiet", "--version"})
    EXPECT_NE(r.out.find(opt), std::string::npos) << opt << " missing from:\n" << r.out;
}

TEST(Cli, UnknownSubcommandIsUsageError) {
  auto r = run_decant("frobnicate");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("Usage"), std::string::npos) << r.out;
}

TEST(Cli, BadOptionIsUsageError) {
  EXPECT_EQ(run_decant("--no-such-option").code, 2);
  EXPECT_EQ(run_decant("--threads 0 info").code, 2);
  EXPECT_EQ(run_decant("--log-level loud info").code, 2);
}

TEST(Cli, InfoHonoursThreads) {
  auto r = run_decant("--threads 1 --quiet info");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"requested\": 1"), std::string::npos) << r.out;
}
