// A study split over machines: shards K/N run disjoint subsets; their run files gathered in
// one work directory and --resume assemble the same study file as one uninterrupted run.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "wiresim/batch.hpp"
#include "wiresim/study.hpp"

namespace fs = std::filesystem;

namespace wiresim {
namespace {

TEST(Shards, GatheredShardsAssembleTheSameRunsAsOneMachine) {
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("wiresim_shards_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "a");
  fs::create_directories(dir / "b");
  fs::create_directories(dir / "whole");
  // the distributed-execution tests' one study (also scripts/slurm/test_local_slurm.sh's)
  const Study study = load_study(WIRESIM_SOURCE_DIR "/tests/data/six_runs.toml");
  ASSERT_EQ(study.runs.size(), 6u);

  BatchOptions whole;
  whole.output = (dir / "whole" / "out.h5").string();
  whole.threads = 1;
  const BatchReport ref = run_study(study, whole);
  ASSERT_EQ(ref.completed, 6);

  BatchOptions a = whole, b = whole;
  a.output = (dir / "a" / "out.h5").string();
  a.shard_index = 0;
  a.shard_count = 2;
  b.output = (dir / "b" / "out.h5").string();
  b.shard_index = 1;
  b.shard_count = 2;
  const BatchReport ra = run_study(study, a), rb = run_study(study, b);
  EXPECT_TRUE(ra.sharded);
  EXPECT_FALSE(ra.interrupted);
  EXPECT_EQ(ra.completed, 3);  // runs 0, 2, 4
  EXPECT_EQ(rb.completed, 3);  // runs 1, 3, 5
  EXPECT_FALSE(fs::exists(a.output)) << "a shard assembles nothing";
  for (const auto& s : ra.summaries) EXPECT_EQ((s.id.back() - '0') % 2, 0) << s.id;

  // Gather shard b's run files into a's work directory, then resume there.
  for (const auto& e : fs::directory_iterator(rb.work_dir))
    if (e.path().extension() == ".h5")
      fs::copy_file(e.path(), fs::path(ra.work_dir) / e.path().filename());
  BatchOptions gather = a;
  gather.shard_count = 1;
  gather.shard_index = 0;
  gather.resume = true;
  const BatchReport rg = run_study(study, gather);
  EXPECT_EQ(rg.reused, 6);
  ASSERT_EQ(rg.completed, 6);
  EXPECT_TRUE(fs::exists(gather.output));
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(rg.summaries[i].id, ref.summaries[i].id);
    EXPECT_EQ(rg.summaries[i].metrics.rms_position, ref.summaries[i].metrics.rms_position);
    EXPECT_EQ(rg.summaries[i].metrics.max_attitude, ref.summaries[i].metrics.max_attitude);
    EXPECT_EQ(rg.summaries[i].stats.steps, ref.summaries[i].stats.steps);
  }
  BatchOptions bad = whole;
  bad.output = (dir / "bad.h5").string();
  bad.shard_index = 2;
  bad.shard_count = 2;
  EXPECT_THROW(run_study(study, bad), std::runtime_error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace wiresim
