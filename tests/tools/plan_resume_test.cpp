// Kill and resume (issue 10): `decant plan` on the small test scene is stopped after its
// first completed iterations — by SIGINT (a clean stop, exit 130) and by SIGKILL (no chance
// to clean up) — then continued with `decant plan --resume DIR`. The final trajectory must
// equal an uninterrupted run's byte for byte: the simulation and the optimizer are
// deterministic for a given thread count (README, "Determinism"), the trajectories are
// written with 17 significant digits (exact for doubles) and --resume takes the
// interrupted run's --max-iterations from its plan.json.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace fs = std::filesystem;

namespace {

const std::string kScene = std::string(DECANT_TEST_DATA_DIR) + "/scenes/small_pour.json";

pid_t spawn(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  std::string exe = DECANT_EXE;
  argv.push_back(exe.data());
  std::vector<std::string> a = args;
  for (auto& s : a) argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

int wait_status(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return status;
}

int run(const std::vector<std::string>& args) {
  const int status = wait_status(spawn(args));
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Completed iterations recorded in DIR/plan.json (0 while it does not exist yet).
std::size_t completed(const fs::path& dir) {
  std::ifstream in(dir / "plan.json");
  if (!in) return 0;
  try {
    return nlohmann::json::parse(in).at("iterations").size();
  } catch (...) {
    return 0;  // being renamed into place: never partial, but may vanish between calls
  }
}

std::vector<std::string> plan_args(const fs::path& out) {
  // Two threads: the thread count is part of what makes a run reproducible (README).
  return {"--threads", "2", "--quiet", "plan", kScene, "--out", out.string(), "--max-iterations", "2", "--no-frames"};
}

class PlanResumeSlow : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("decant_resume_" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    reference_code_ = run(plan_args(root_ / "reference"));
    reference_ = read(root_ / "reference" / "trajectory.csv");
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  // Starts a run, sends `sig` once plan.json records two iterations (the initialization's
  // Q_C1 and Q_C2 with its simulation: the least --resume continues from), resumes it and
  // returns the final trajectory.
  static std::string interrupt_and_resume(const std::string& name, int sig, int* interrupted_status,
                                          std::size_t after = 2) {
    const fs::path out = root_ / name;
    const pid_t pid = spawn(plan_args(out));
    EXPECT_GT(pid, 0);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
    while (completed(out) < after && std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {  // ended before it could be interrupted
        *interrupted_status = status;
        ADD_FAILURE() << name << ": the run ended before the signal (status " << status << ")";
        return read(out / "trajectory.csv");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    kill(pid, sig);
    *interrupted_status = wait_status(pid);
    EXPECT_GE(completed(out), after) << "the record of the completed iterations must survive the " << name;
    EXPECT_FALSE(fs::exists(out / "trajectory.csv")) << "no final trajectory from an interrupted run";
    const int code = run({"--threads", "2", "--quiet", "plan", "--resume", out.string()});
    EXPECT_EQ(code, reference_code_) << name << ": resume exit code";
    for (const auto& e : fs::recursive_directory_iterator(out))
      EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << "left behind: " << e.path();
    return read(out / "trajectory.csv");
  }

  static fs::path root_;
  static int reference_code_;
  static std::string reference_;
};
fs::path PlanResumeSlow::root_;
int PlanResumeSlow::reference_code_ = -1;
std::string PlanResumeSlow::reference_;

TEST_F(PlanResumeSlow, SigintThenResumeGivesTheUninterruptedTrajectory) {
  ASSERT_EQ(reference_code_, 0) << "the uninterrupted run failed";
  ASSERT_FALSE(reference_.empty());
  int status = 0;
  const std::string resumed = interrupt_and_resume("sigint", SIGINT, &status);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 130) << "status " << status;
  EXPECT_TRUE(resumed == reference_) << "the resumed trajectory differs from the uninterrupted one";
}

TEST_F(PlanResumeSlow, SigkillThenResumeGivesTheUninterruptedTrajectory) {
  ASSERT_EQ(reference_code_, 0) << "the uninterrupted run failed";
  int status = 0;
  const std::string resumed = interrupt_and_resume("sigkill", SIGKILL, &status);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;
  EXPECT_TRUE(resumed == reference_) << "the resumed trajectory differs from the uninterrupted one";
}

// Stopped after the first refinement (iteration 3), so --resume must replay an acceptance
// decision (planner/acceptance.h) from the recorded outcome, with the recorded tolerance:
// the same final trajectory, and every refinement's start, trust weight, bar and decision
// as the uninterrupted run recorded them.
TEST_F(PlanResumeSlow, ResumeAfterARefinementReplaysTheAcceptanceDecisions) {
  ASSERT_EQ(reference_code_, 0) << "the uninterrupted run failed";
  int status = 0;
  const std::string resumed = interrupt_and_resume("after_k3", SIGINT, &status, 3);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 130) << "status " << status;
  EXPECT_TRUE(resumed == reference_) << "the resumed trajectory differs from the uninterrupted one";
  const auto record = [](const fs::path& dir) {
    std::ifstream in(dir / "plan.json");
    return nlohmann::json::parse(in);
  };
  const nlohmann::json a = record(root_ / "reference"), b = record(root_ / "after_k3");
  EXPECT_EQ(a["options"]["accept_tolerance"], b["options"]["accept_tolerance"]);
  ASSERT_EQ(a["iterations"].size(), b["iterations"].size());
  for (std::size_t i = 0; i < a["iterations"].size(); ++i) {
    if (a["iterations"][i]["k"].get<int>() < 3) continue;
    for (const char* f : {"start_k", "trust_weight", "accept_bar", "accepted", "outcome_change"}) {
      EXPECT_EQ(a["iterations"][i][f], b["iterations"][i][f]) << "iteration " << i + 1 << " " << f;
    }
  }
  EXPECT_EQ(a["final"], b["final"]);
  // The stopping tests replay too: the resumed run stops where, and why, the other did.
  EXPECT_EQ(a["converged"], b["converged"]);
  EXPECT_EQ(a["stop_reason"], b["stop_reason"]);
  EXPECT_NE(b["stop_reason"], "");
  EXPECT_EQ(a["options"]["stop_outcome"], b["options"]["stop_outcome"]);
}

// The same scene, seed and thread count: the same bytes (determinism, issue 10).
TEST_F(PlanResumeSlow, SameThreadCountGivesIdenticalTrajectory) {
  ASSERT_EQ(reference_code_, 0);
  EXPECT_EQ(run(plan_args(root_ / "again")), 0);
  EXPECT_TRUE(read(root_ / "again" / "trajectory.csv") == reference_);
}

}  // namespace
