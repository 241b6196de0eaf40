// `decant scale` (issue 8): its contract on the smallest study it accepts (one particle
// count, one thread count, 2 steps: ~1 s): exit 0, a CSV row per point with the figures,
// both plots, and a JSON summary; a bad range is a usage error.
#include <gtest/gtest.h>
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "run_decant.h"
#include "tests/temp_dir.h"

using decant::test::DecantRun;
using decant::test::run_decant;

namespace {

// This process's CPU affinity mask (the CPUs `scale --per-core` pins its runs to); an empty
// mask when it cannot be read, which the tests' CPU_COUNT > 0 check turns into a failure.
cpu_set_t allowed_mask() {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) CPU_ZERO(&allowed);
  return allowed;
}

}  // namespace

TEST(ScaleCli, SmallestStudyWritesCsvPlotsAndSummary) {
  const decant::test::TempDir tmp("scale");
  const auto dir = tmp / "out";  // written by the command
  const DecantRun r = run_decant("--quiet scale --min-particles 1e4 --max-particles 1e4 --points 1 --steps 2 --repeats 1 "
                           "--threads-list 1 --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"points\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"tolerance\""), std::string::npos) << r.out;
  std::ifstream csv(dir / "scale.csv");
  std::string header, row, extra;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find("us_per_particle_step"), std::string::npos) << header;
  EXPECT_NE(header.find("parallel_efficiency"), std::string::npos) << header;
  ASSERT_TRUE(std::getline(csv, row));
  EXPECT_FALSE(std::getline(csv, extra) && !extra.empty()) << "one point, one row";
  EXPECT_GT(std::filesystem::file_size(dir / "scale_time.png"), 1000u);
  EXPECT_GT(std::filesystem::file_size(dir / "scale_memory.png"), 1000u);
}

// The efficiency check covers the point that asked for 10^5 particles although the dam
// break seeds 99,817 there (it once filtered on the seeded count and left that point out,
// reporting "met" from the larger points only). 1e5 particles, 1 and 2 threads, 2 steps:
// ~3 s. Exact equality: the summary copies the point's own figure.
TEST(ScaleCli, EfficiencyCheckIncludesThePointAskedForAtTenToTheFive) {
  const decant::test::TempDir tmp("scale_1e5");
  const auto dir = tmp / "out";  // written by the command
  const DecantRun r = run_decant("--quiet scale --min-particles 1e5 --max-particles 1e5 --points 1 --steps 2 "
                                 "--repeats 1 --threads-list 1 2 --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto brace = r.out.find('{');
  ASSERT_NE(brace, std::string::npos) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out.substr(brace));
  double two = -1, seeded = 0;
  for (const auto& p : j.at("points"))
    if (p.at("threads").get<int>() == 2) {
      two = p.at("parallel_efficiency").get<double>();
      seeded = p.at("particles").get<double>();
    }
  // The seeded count (99,817 today) may differ from 10^5 either way; the check must not care.
  EXPECT_GT(seeded, 0.9e5);
  ASSERT_GT(two, 0) << r.out;
  ASSERT_TRUE(j.contains("efficiency_2_threads_min_at_1e5_up")) << r.out;
  EXPECT_EQ(j.at("efficiency_2_threads_min_at_1e5_up").get<double>(), two);
  EXPECT_EQ(j.at("efficiency_target_met").get<bool>(), two >= 0.85);
}

// --per-core: one pinned 1-thread point per CPU this process may use (JSON "cpu"), and
// the 2-thread point's capacity efficiency, t_cap / t2 with t_cap = 1 / sum over the two
// fastest cores of 1 / t1_core, recomputed here from the points' own medians; the paired
// efficiency is the median over the repeats of t1[r] / (2 t2[r]) from "runs_ms_per_step"
// (2 repeats: the mean of the two ratios). 1e4 particles, 2 steps, 2 repeats: ~4 s. The
// tolerance 1e-12 (relative) is the order of the double sums.
TEST(ScaleCli, PerCorePinsOnePointPerCoreAndReportsTheCapacityEfficiency) {
  const cpu_set_t allowed = allowed_mask();
  const int ncores = CPU_COUNT(&allowed);
  ASSERT_GT(ncores, 0) << "could not read the CPU affinity";
  const decant::test::TempDir tmp("scale_core");
  const auto dir = tmp / "out";  // written by the command
  const DecantRun r = run_decant("--quiet scale --min-particles 1e4 --max-particles 1e4 --points 1 --steps 2 "
                                 "--repeats 2 --threads-list 1,2 --per-core --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  const auto& pts = j.at("points");
  ASSERT_EQ(pts.size(), static_cast<std::size_t>(2 + ncores)) << r.out;
  std::vector<double> core_ms;
  std::vector<int> cpus;
  const nlohmann::json* one = nullptr;
  const nlohmann::json* two = nullptr;
  for (const auto& p : pts) {
    ASSERT_EQ(p.at("runs_ms_per_step").size(), 2u);
    if (!p.at("cpu").is_null()) {
      EXPECT_EQ(p.at("threads").get<int>(), 1);
      const int c = p.at("cpu").get<int>();
      EXPECT_TRUE(CPU_ISSET(c, &allowed)) << c;
      cpus.push_back(c);
      core_ms.push_back(p.at("ms_per_step").get<double>());
    } else if (p.at("threads").get<int>() == 1) {
      one = &p;
    } else {
      two = &p;
    }
  }
  ASSERT_TRUE(one && two);
  std::sort(cpus.begin(), cpus.end());
  EXPECT_EQ(std::unique(cpus.begin(), cpus.end()), cpus.end()) << "one point per core";
  std::sort(core_ms.begin(), core_ms.end());
  double rate = 0;
  for (std::size_t c = 0; c < core_ms.size() && c < 2; ++c) rate += 1 / core_ms[c];
  const double t2 = two->at("ms_per_step").get<double>();
  EXPECT_NEAR(two->at("capacity_efficiency").get<double>(), 1 / rate / t2, 1e-12 / rate / t2);
  const auto& r1 = one->at("runs_ms_per_step");
  const auto& r2 = two->at("runs_ms_per_step");
  const double paired = 0.5 * (r1[0].get<double>() / (2 * r2[0].get<double>()) +
                               r1[1].get<double>() / (2 * r2[1].get<double>()));
  EXPECT_NEAR(two->at("parallel_efficiency_paired").get<double>(), paired, 1e-12 * paired);
  std::ifstream csv(dir / "scale.csv");
  std::string header;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find(",cpu,parallel_efficiency_paired,capacity_efficiency"), std::string::npos) << header;
}

// --concurrent: besides the per-core points, one pinned 1-thread point per core run all at
// once (JSON "concurrent": true), and for T = the core count the efficiency against that
// group, t_conc / tT with t_conc = 1 / sum(1 / t_core, together), and the machine's
// ceiling on the classical figure, t1 / (T t_conc); both recomputed here from the points'
// own medians (tolerance 1e-12 relative: the order of the double sums). 1e4 particles,
// 2 steps, 1 repeat: ~3 s.
TEST(ScaleCli, ConcurrentRunsEveryCoreAtOnceAndReportsTheMachineCeiling) {
  const cpu_set_t allowed = allowed_mask();
  const int ncores = CPU_COUNT(&allowed);
  ASSERT_GT(ncores, 0) << "could not read the CPU affinity";
  const decant::test::TempDir tmp("scale_concurrent");
  const auto dir = tmp / "out";  // written by the command
  const std::string list = ncores > 1 ? "1," + std::to_string(ncores) : "1";
  const DecantRun r = run_decant("--quiet scale --min-particles 1e4 --max-particles 1e4 --points 1 --steps 2 "
                                 "--repeats 1 --threads-list " + list + " --concurrent --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  const auto& pts = j.at("points");
  const std::size_t nthreads = ncores > 1 ? 2 : 1;
  ASSERT_EQ(pts.size(), nthreads + 2 * static_cast<std::size_t>(ncores)) << r.out;
  std::vector<int> together;
  double rate = 0, t1 = 0, tn = 0;
  const nlohmann::json* all = nullptr;
  for (const auto& p : pts) {
    if (p.at("concurrent").get<bool>()) {
      EXPECT_EQ(p.at("threads").get<int>(), 1);
      ASSERT_FALSE(p.at("cpu").is_null());
      const int c = p.at("cpu").get<int>();
      EXPECT_TRUE(CPU_ISSET(c, &allowed)) << c;
      together.push_back(c);
      rate += 1 / p.at("ms_per_step").get<double>();
    } else if (p.at("cpu").is_null()) {
      if (p.at("threads").get<int>() == 1) t1 = p.at("ms_per_step").get<double>();
      if (p.at("threads").get<int>() == ncores) {
        tn = p.at("ms_per_step").get<double>();
        all = &p;
      }
    }
  }
  std::sort(together.begin(), together.end());
  EXPECT_EQ(together.size(), static_cast<std::size_t>(ncores));
  EXPECT_EQ(std::unique(together.begin(), together.end()), together.end()) << "one run per core";
  ASSERT_TRUE(all != nullptr && t1 > 0 && tn > 0) << r.out;
  const double conc = 1 / rate / tn, ceiling = t1 * rate / ncores;
  EXPECT_NEAR(all->at("concurrent_capacity_efficiency").get<double>(), conc, 1e-12 * conc);
  EXPECT_NEAR(all->at("machine_ceiling_efficiency").get<double>(), ceiling, 1e-12 * ceiling);
  // The summary's minima cover 10^5 particles and up only (the target).
  EXPECT_FALSE(j.contains("concurrent_capacity_efficiency_2_threads_min_at_1e5_up")) << r.out;
  std::ifstream csv(dir / "scale.csv");
  std::string header;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find(",concurrent,concurrent_capacity_efficiency,machine_ceiling_efficiency"), std::string::npos)
      << header;
}

TEST(ScaleCli, InvertedRangeFails) {
  const DecantRun r = run_decant("--quiet scale --min-particles 1e5 --max-particles 1e4 --out /tmp/decant_scale_bad");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("--min-particles"), std::string::npos) << r.out;
}

// --scene: the same study on a pour (small_pour at 1000 particles, 3 steps of a trajectory
// written here: q_1 with joint 7 turning; no initialization run): the CSV row has the
// pour's particle count and voxel, the engine-state column is empty (not visible through
// the pass), the summary names the scene.
TEST(ScaleCliScene, PourStudyWritesCsvPlotsAndSummary) {
  const decant::test::TempDir tmp("scale_pour");
  const auto dir = tmp / "out";  // written by the command
  std::filesystem::create_directories(dir);
  {
    const double q1[7] = {-0.073107, 1.254208, 0.498040, -0.921704, 0.780916, 1.994395, 1.020278};
    std::ofstream f(dir / "tip.csv");
    f << "time,iiwa_joint_1,iiwa_joint_2,iiwa_joint_3,iiwa_joint_4,iiwa_joint_5,iiwa_joint_6,iiwa_joint_7\n";
    for (int i = 0; i <= 120; ++i) {
      f << 0.01 * i;
      for (int j = 0; j < 7; ++j) f << ',' << q1[j] + (j == 6 ? 0.01 * i : 0.0);
      f << '\n';
    }
  }
  const std::string scene = std::string(DECANT_TEST_DATA_DIR) + "/scenes/small_pour.json";
  const auto r = run_decant("--quiet scale --scene " + scene + " --trajectory " + (dir / "tip.csv").string() +
                              " --min-particles 1000 --max-particles 1000 --points 1 --steps 3 --repeats 1 "
                              "--threads-list 1 --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("small_pour.json"), std::string::npos) << r.out;
  std::ifstream csv(dir / "scale.csv");
  std::string header, row;
  ASSERT_TRUE(std::getline(csv, header));
  ASSERT_TRUE(std::getline(csv, row));
  // particles within the fill's discretization of 1000; the voxel is the pour's (cm scale)
  const long particles = std::stol(row.substr(0, row.find(',')));
  EXPECT_GT(particles, 700);
  EXPECT_LT(particles, 1300);
  const double voxel = std::stod(row.substr(row.find(',') + 1));
  EXPECT_GT(voxel, 0.005);
  EXPECT_LT(voxel, 0.02);
  EXPECT_GT(std::filesystem::file_size(dir / "scale_time.png"), 1000u);
}
