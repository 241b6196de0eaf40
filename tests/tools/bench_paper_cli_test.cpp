// `decant bench paper` (issue 8): its contract on the small test pour (at spacing x 2:
// about 90 particles, 121 rows, one refinement iteration: seconds): exit 0, the Table 2 figures in the JSON,
// the CSV and JSON files and the child's plan record; --spacing-scale coarsens the liquid
// as it says; a bad option is a usage error (2), an unknown benchmark a failure (1) that
// names it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "run_decant.h"
#include "tests/temp_dir.h"

namespace {
using decant::test::run_decant;
using decant::test::StderrTo;
const std::string kScene = std::string(DECANT_TEST_DATA_DIR) + "/scenes/small_pour.json";
}  // namespace

TEST(BenchPaperCliScene, SmallPourWritesTable2AsJsonAndCsv) {
  const decant::test::TempDir tmp("bench_paper");
  const auto dir = tmp / "out";  // written by the command
  const auto r = run_decant("--quiet --threads 2 bench paper --scene " + kScene +
                                  " --spacing-scale 2 --max-iterations 1 --json --out " + dir.string(),
                              StderrTo::discard);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.at("benchmarks").size(), 1u);
  const nlohmann::json& b = j["benchmarks"][0];
  for (const char* k : {"step_ms", "pass_seconds", "q_c1_seconds", "q_c2_seconds", "q_ck_seconds_median",
                        "q_ck_seconds_max", "iterations", "converged", "q_c2_outcome", "final_outcome", "busy_cores",
                        "peak_rss_bytes", "particles", "particle_spacing_m", "load_average", "pass_cpu_seconds",
                        "refinements", "accepted_refinements", "accept_tolerance", "trust_weight", "step_cpu_ms"})
    EXPECT_TRUE(b.contains(k)) << k << " missing in " << b.dump();
  // The whole run's time, which issue 8 bounds (all four in <= 20 min), wall and CPU.
  for (const char* k : {"total_seconds", "total_cpu_seconds", "plans_seconds"}) {
    ASSERT_TRUE(j.contains(k)) << k;
    EXPECT_GT(j[k].get<double>(), 0.0) << k;
  }
  EXPECT_GE(j["total_seconds"].get<double>(), j["plans_seconds"].get<double>());
  // The refinement's record carries the acceptance rule's decision.
  const nlohmann::json& k3 = b["per_iteration"][2];
  EXPECT_EQ(k3["k"].get<int>(), 3);
  EXPECT_EQ(k3["start_k"].get<int>(), 2);
  EXPECT_TRUE(k3.contains("accepted") && k3.contains("accept_bar")) << k3.dump();
  // small_pour: spacing 5 mm; x 2 = 10 mm (the voxel is twice that).
  EXPECT_NEAR(b["particle_spacing_m"].get<double>(), 0.010, 1e-9);
  EXPECT_NEAR(b["voxel_m"].get<double>(), 0.020, 1e-9);
  // Q_C1, Q_C2 and one refinement: three iterations, two simulated passes.
  EXPECT_EQ(b["iterations"].get<int>(), 3);
  EXPECT_EQ(b["passes"].get<int>(), 2);
  EXPECT_GT(b["step_ms"].get<double>(), 0.0);
  EXPECT_GT(b["q_c1_seconds"].get<double>(), 0.0);
  EXPECT_GT(b["peak_rss_bytes"].get<double>(), 1e6);
  const auto& f = b["final_outcome"];
  EXPECT_NEAR(f["target"].get<double>() + f["source"].get<double>() + f["spilled"].get<double>(), 1.0, 1e-6);
  std::ifstream csv(dir / "paper_table.csv");
  std::string header, row, extra;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find("q_c2_seconds"), std::string::npos) << header;
  EXPECT_NE(header.find("final_spilled"), std::string::npos) << header;
  ASSERT_TRUE(std::getline(csv, row));
  EXPECT_EQ(row.rfind("small_pour,", 0), 0u) << row;
  EXPECT_FALSE(std::getline(csv, extra) && !extra.empty()) << "one benchmark, one row";
  EXPECT_TRUE(std::filesystem::exists(dir / "paper_table.json"));
  EXPECT_TRUE(std::filesystem::exists(dir / "small_pour" / "plan.json"));
}

TEST(BenchPaperCli, BadOptionsAreUsageErrors) {
  EXPECT_EQ(run_decant("bench paper --spacing-scale 0 --out /tmp/decant_bench_paper_bad").code, 2);
  EXPECT_EQ(run_decant("bench paper --max-iterations x --out /tmp/decant_bench_paper_bad").code, 2);
  EXPECT_EQ(run_decant("bench paper --no-such-option").code, 2);
}

TEST(BenchPaperCli, UnknownBenchmarkFailsNamingIt) {
  const auto r = run_decant("--quiet bench paper --scene no_such_pour --out /tmp/decant_bench_paper_bad");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no_such_pour"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("paper_bottle_mu0.01"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists("/tmp/decant_bench_paper_bad/paper_table.csv"));
}

TEST(BenchPaperCli, BundledScenesResolveToTheirFiles) {
  // The four bundled benchmarks exist and parse (decant scene), with Table 1's values.
  for (const char* name : {"paper_bottle_mu0.01", "paper_bottle_mu0.5", "paper_cup_mu0.01", "paper_cup_mu0.5"}) {
    const std::string file = std::string(DECANT_SOURCE_DIR) + "/bench/scenes/" + name + ".json";
    std::ifstream in(file);
    ASSERT_TRUE(in) << file;
    const nlohmann::json s = nlohmann::json::parse(in);
    EXPECT_EQ(s["liquid"]["particle_count"].get<int>(), std::string(name).find("bottle") != std::string::npos ? 60000 : 56000);
    EXPECT_DOUBLE_EQ(s["liquid"]["viscosity"].get<double>(), std::string(name).find("0.5") != std::string::npos ? 0.5 : 0.01);
    EXPECT_DOUBLE_EQ(s["time"]["dt"].get<double>(), 0.01);
    EXPECT_DOUBLE_EQ(s["time"]["duration"].get<double>(), 15.0);
    EXPECT_DOUBLE_EQ(s["time"]["phase1"].get<double>(), 6.0);
  }
}
