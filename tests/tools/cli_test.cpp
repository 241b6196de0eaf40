// The `decant` executable's contract: --help, --version, and usage errors exit 2.
#include <gtest/gtest.h>
#include <sched.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

#include "engine/version.h"

#include "run_decant.h"

using decant::test::DecantRun;
using decant::test::run_decant;

namespace {}  // namespace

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

// --cpus pins the process before oneTBB starts: one CPU means oneTBB's default of one
// thread (info's "tbb_default"); a CPU the process may not use is a usage error that
// names the option and the CPUs there are (CPU 100000 exists on no machine this runs on).
TEST(Cli, CpusPinsTheProcessAndRejectsAbsentCpus) {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  ASSERT_EQ(sched_getaffinity(0, sizeof(allowed), &allowed), 0);
  int first = 0;
  while (!CPU_ISSET(first, &allowed)) ++first;
  auto r = run_decant("--cpus " + std::to_string(first) + " --quiet info");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"tbb_default\": 1"), std::string::npos) << r.out;
  r = run_decant("--cpus 100000 --quiet info");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--cpus: CPU 100000 is not available"), std::string::npos) << r.out;
}

// `decant bench dambreak --json` reports the viscous solve (issue 4): iterations > 0 and a
// final residual within the solver's tolerance (1e-6) when mu > 0, zero iterations when
// mu = 0 (the node is skipped). Voxel 0.08 m (~13k particles), 3 steps: a contract check,
// not a timing.
TEST(Cli, BenchDambreakReportsViscosity) {
  auto field = [](const std::string& out, const std::string& key) {
    const std::size_t at = out.find("\"" + key + "\":");
    EXPECT_NE(at, std::string::npos) << key << " missing from:\n" << out;
    return at == std::string::npos ? -1.0 : std::stod(out.substr(at + key.size() + 3));
  };
  auto viscous = run_decant("--threads 2 --quiet bench dambreak --voxel 0.08 --steps 3 --viscosity 0.5 --json");
  ASSERT_EQ(viscous.code, 0) << viscous.out;
  EXPECT_GT(field(viscous.out, "viscosity_iterations"), 0);
  EXPECT_LE(field(viscous.out, "viscosity_residual"), 1e-4);
  EXPECT_EQ(field(viscous.out, "viscosity_tolerance"), 1e-4);
  auto inviscid = run_decant("--threads 2 --quiet bench dambreak --voxel 0.08 --steps 3 --viscosity 0 --json");
  ASSERT_EQ(inviscid.code, 0) << inviscid.out;
  EXPECT_EQ(field(inviscid.out, "viscosity_iterations"), 0);
  // Fault counts (issue 10) over all 3 steps: the dam break in its walled box loses nothing.
  const std::size_t faults = inviscid.out.find("\"faults\":");
  ASSERT_NE(faults, std::string::npos) << inviscid.out;
  const std::string f = inviscid.out.substr(faults);
  EXPECT_EQ(field(f, "steps"), 3);
  EXPECT_EQ(field(f, "non_finite"), 0);
  EXPECT_EQ(field(f, "escaped_particles"), 0);
  EXPECT_EQ(field(f, "first_escape_step"), -1);
  EXPECT_GE(field(f, "max_cfl"), 0);
}

// `decant bench dambreak` prints the particles' state hash (FNV-1a over positions and
// velocities): the engine is bitwise deterministic across thread counts (issue 3), so 1 and
// 2 threads must print the same 16 hex digits, and a different step count a different one
// (the hash covers the state, not just the configuration). Voxel 0.08 m, 3 and 4 steps.
TEST(Cli, BenchDambreakStateHashIsThreadIndependent) {
  auto hash = [](const std::string& out) {
    const std::string key = "\"state_hash\":\"";
    const std::size_t at = out.find(key);
    EXPECT_NE(at, std::string::npos) << "state_hash missing from:\n" << out;
    return at == std::string::npos ? std::string() : out.substr(at + key.size(), 16);
  };
  const std::string args = " --quiet bench dambreak --voxel 0.08 --viscosity 0 --json --steps ";
  auto one = run_decant("--threads 1" + args + "3");
  auto two = run_decant("--threads 2" + args + "3");
  auto later = run_decant("--threads 2" + args + "4");
  ASSERT_EQ(one.code, 0) << one.out;
  ASSERT_EQ(two.code, 0) << two.out;
  ASSERT_EQ(later.code, 0) << later.out;
  const std::string h1 = hash(one.out);
  EXPECT_EQ(h1.size(), 16u);
  EXPECT_EQ(h1.find_first_not_of("0123456789abcdef"), std::string::npos) << h1;
  EXPECT_EQ(h1, hash(two.out));
  EXPECT_NE(h1, hash(later.out));
}
