#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "common/durable_file.h"
#include "gtest/gtest.h"
#include "replay/checkpoint.h"
#include "replay/rate_limiter.h"
#include "replay/replay_buffer.h"
#include "replay/snapshot_format.h"
#include "tests/support/read_file.h"

namespace desac::replay {
namespace {

// The radar's sizes; one test uses others.
const EnvSpec kSpec{"radar", 5, 1};
constexpr int kObs = 5;

// A transition whose every field encodes `id`, so a sampled row can be traced back.
void AppendNumbered(Transitions* t, int id) {
  std::vector<float> obs(t->observation_size, static_cast<float>(id));
  std::vector<float> next(t->observation_size, static_cast<float>(id) + 0.5f);
  std::vector<float> action(t->action_size, 0.0f);
  for (int k = 0; k < t->action_size; ++k) action[k] = (k % 2 == 0 ? 0.25f : -0.25f) * (id % 4);
  t->Append(obs.data(), action.data(), static_cast<float>(id), next.data(), id % 2 == 0, id);
}

Transitions Numbered(int first, int n, const EnvSpec& spec = kSpec) {
  Transitions t(spec);
  for (int i = 0; i < n; ++i) AppendNumbered(&t, first + i);
  return t;
}

Clock::time_point Soon() { return Clock::now() + std::chrono::seconds(5); }

std::unique_ptr<ReplayBuffer> Make(int64_t capacity, double spi, int64_t min_size, double error_buffer) {
  ReplayBufferOptions o;
  o.spec = kSpec;
  o.capacity = capacity;
  o.limiter.samples_per_insert = spi;
  o.limiter.min_size_to_sample = min_size;
  o.limiter.error_buffer = error_buffer;
  absl::StatusOr<std::unique_ptr<ReplayBuffer>> b = ReplayBuffer::Create(o);
  EXPECT_TRUE(b.ok()) << b.status();
  return std::move(*b);
}

TEST(RateLimiter, HandComputedBand) {
  // spi 2, min size 3, error buffer 4: diff = 2 * inserted - sampled must stay
  // in [2*3 - 4, 2*3 + 4] = [2, 10] once 3 items are in.
  RateLimiter r({2.0, 3, 4.0});
  EXPECT_FALSE(r.CanSample(1));  // below the minimum size
  EXPECT_TRUE(r.CanInsert(3));   // filling up to the minimum is always allowed
  r.Inserted(3);                 // diff 6
  EXPECT_TRUE(r.CanInsert(2));   // diff would be 10
  EXPECT_FALSE(r.CanInsert(3));  // 12 > 10
  EXPECT_TRUE(r.CanSample(4));   // diff would be 2
  EXPECT_FALSE(r.CanSample(5));  // 1 < 2
  r.Sampled(4);                  // diff 2
  EXPECT_EQ(r.diff(), 2.0);
  EXPECT_FALSE(r.CanSample(1));
  EXPECT_TRUE(r.CanInsert(4));  // 10
}

// Samples a stream could not deliver go back: the band of the hand-computed
// case above opens again for them, and `sampled` counts only delivered ones.
TEST(ReplayBuffer, ReturnedSamplesAreNotCountedAndMayBeSampledAgain) {
  std::unique_ptr<ReplayBuffer> b = Make(100, 2.0, 3, 4.0);
  int64_t done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(0, 3), &done).ok());  // diff 6
  Transitions batch;
  ASSERT_TRUE(b->TrySample(4, &batch).ok());                  // diff 2
  EXPECT_TRUE(absl::IsUnavailable(b->TrySample(1, &batch)));  // 1 < 2
  b->ReturnSamples(4);                                        // the stream's write failed: diff 6
  EXPECT_EQ(b->Info().sampled, 0);
  EXPECT_TRUE(b->TrySample(4, &batch).ok());
  EXPECT_EQ(b->Info().sampled, 4);
}

TEST(RateLimiter, ValidateRefusesABandTooNarrowToProgress) {
  EXPECT_FALSE((RateLimiterOptions{8.0, 10, 4.0}).Validate().ok());
  EXPECT_FALSE((RateLimiterOptions{-1.0, 10, 4.0}).Validate().ok());
  EXPECT_FALSE((RateLimiterOptions{1.0, 0, 4.0}).Validate().ok());
  EXPECT_TRUE((RateLimiterOptions{0.0, 10, 0.0}).Validate().ok());  // ratio off
}

TEST(ReplayBuffer, RingKeepsTheNewestCapacityItems) {
  auto b = Make(4, 0.0, 1, 0.0);
  ASSERT_TRUE(b->Insert(Numbered(0, 6), Soon()).ok());
  EXPECT_EQ(b->Info().size, 4);
  EXPECT_EQ(b->Info().inserted, 6);
  Transitions out;
  ASSERT_TRUE(b->Sample(2000, &out, Soon()).ok());
  int seen[6] = {};
  for (int64_t i = 0; i < out.size(); ++i) {
    const int id = static_cast<int>(out.rewards[i]);
    ASSERT_GE(id, 2);  // 0 and 1 were overwritten
    ++seen[id];
    EXPECT_EQ(out.observations[i * kObs + 4], static_cast<float>(id));
    EXPECT_EQ(out.next_observations[i * kObs], id + 0.5f);
    EXPECT_EQ(out.terminated[i], id % 2 == 0);
    EXPECT_EQ(out.versions[i], id);
  }
  // Uniform over 4 rows: each count is Binomial(2000, 1/4); 4 sigma.
  for (int id = 2; id < 6; ++id) EXPECT_NEAR(seen[id], 500, 4 * std::sqrt(2000 * 0.25 * 0.75));
}

TEST(ReplayBuffer, RefusesABadChunkWholeAndKeepsEarlierOnes) {
  auto b = Make(100, 0.0, 1, 0.0);
  ASSERT_TRUE(b->Insert(Numbered(0, 3), Soon()).ok());
  Transitions bad = Numbered(10, 3);
  bad.actions[1] = 3.0f;
  absl::Status s = b->Insert(bad, Soon());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("transition 1"), std::string::npos) << s;
  EXPECT_NE(s.message().find("outside [-1, 1]"), std::string::npos) << s;
  bad = Numbered(10, 3);
  bad.next_observations[2 * kObs + 1] = NAN;
  s = b->Insert(bad, Soon());
  EXPECT_NE(s.message().find("transition 2: next observation is not finite"), std::string::npos) << s;
  bad = Numbered(10, 3);
  bad.observations.pop_back();
  EXPECT_NE(b->Insert(bad, Soon()).message().find("sizes disagree"), std::string::npos);
  EXPECT_EQ(b->Info().size, 3);
  EXPECT_EQ(b->Info().rejected_chunks, 3);
}

// Sizes come from the spec at run time: another environment's rows are stored
// and sampled whole, and a chunk of other sizes is refused.
TEST(ReplayBuffer, StoresTheSpecsSizesAndRefusesOthers) {
  const EnvSpec wide{"wide", 3, 2};
  ReplayBufferOptions o;
  o.spec = wide;
  o.capacity = 10;
  o.limiter.samples_per_insert = 0;
  o.limiter.min_size_to_sample = 1;
  std::unique_ptr<ReplayBuffer> b = *ReplayBuffer::Create(o);
  ASSERT_TRUE(b->Insert(Numbered(7, 1, wide), Soon()).ok());
  Transitions out;
  ASSERT_TRUE(b->Sample(3, &out, Soon()).ok());
  EXPECT_EQ(out.observation_size, 3);
  EXPECT_EQ(out.action_size, 2);
  EXPECT_EQ(out.observations, std::vector<float>(9, 7.0f));
  EXPECT_EQ(out.next_observations, std::vector<float>(9, 7.5f));
  EXPECT_EQ(out.actions, (std::vector<float>{0.75f, -0.75f, 0.75f, -0.75f, 0.75f, -0.75f}));
  const absl::Status s = b->Insert(Numbered(0, 2), Soon());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("observations of 5 and actions of 1 values; this replay stores 'wide' (3 and 2)"),
            std::string::npos)
      << s;
  EXPECT_EQ(b->Info().size, 1);
  EXPECT_EQ(b->Info().rejected_chunks, 1);
  o.spec = {"none", 0, 1};
  EXPECT_EQ(ReplayBuffer::Create(o).status().code(), absl::StatusCode::kInvalidArgument);
}

// Values no environment step can produce are refused like malformed ones.
TEST(ReplayBuffer, RefusesRewardsAndObservationsOutsideTheBounds) {
  ReplayBufferOptions o;
  o.spec = kSpec;
  o.capacity = 100;
  o.limiter.samples_per_insert = 0;
  o.limiter.min_size_to_sample = 1;
  o.bounds = {0.0f, 100.1f, 5.2f};  // ENV.md's, roughly: TransitionBoundsFor gives the exact ones
  std::unique_ptr<ReplayBuffer> b = *ReplayBuffer::Create(o);
  ASSERT_TRUE(b->Insert(Numbered(0, 3), Soon()).ok());
  struct Case {
    const char* what;
    std::function<void(Transitions&)> spoil;
  } cases[] = {
      {"transition 1: reward 3e+38 is outside what the environment can give, [0, 100.1] (min_reward, max_reward)",
       [](Transitions& t) { t.rewards[1] = 3e38f; }},
      {"transition 0: reward -1 is outside what the environment can give, [0, 100.1]",
       [](Transitions& t) { t.rewards[0] = -1.0f; }},
      {"transition 2: observation value 1e+30 at index 0 is beyond what the environment can give, 5.2 "
       "(max_abs_observation)",
       [](Transitions& t) { t.observations[2 * kObs] = 1e30f; }},
      {"transition 0: next observation value -6 at index 4 is beyond",
       [](Transitions& t) { t.next_observations[4] = -6.0f; }},
      {"transition 1: weights version 9007199254740993 is above 2^53",
       [](Transitions& t) { t.versions[1] = (int64_t{1} << 53) + 1; }},
  };
  for (const Case& c : cases) {
    Transitions bad = Numbered(0, 3);
    c.spoil(bad);
    const absl::Status s = b->Insert(bad, Soon());
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.what;
    EXPECT_NE(s.message().find(c.what), std::string::npos) << s;
  }
  EXPECT_EQ(b->Info().size, 3);
  // The margin for rounding: 0.1% and 1e-6 beyond the bounds, -1e-6 and 100.200101.
  Transitions edge = Numbered(0, 2);
  edge.rewards = {100.2f, -0.9e-6f};
  EXPECT_TRUE(b->Insert(edge, Soon()).ok());
  edge.rewards = {100.2002f, 0.0f};
  EXPECT_EQ(b->Insert(edge, Soon()).code(), absl::StatusCode::kInvalidArgument);
  edge.rewards = {0.0f, -1.1e-6f};
  EXPECT_EQ(b->Insert(edge, Soon()).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(b->Info().size, 5);
}

TEST(ReplayBuffer, SamplingWaitsForTheMinimumSizeUntilItsDeadline) {
  auto b = Make(100, 0.0, 10, 0.0);
  ASSERT_TRUE(b->Insert(Numbered(0, 9), Soon()).ok());
  Transitions out;
  EXPECT_EQ(b->Sample(1, &out, Clock::now() + std::chrono::milliseconds(20)).code(),
            absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(out.size(), 0);
  ASSERT_TRUE(b->Insert(Numbered(9, 1), Soon()).ok());
  EXPECT_TRUE(b->Sample(1, &out, Soon()).ok());
}

TEST(ReplayBuffer, InsertBlocksUntilSamplingMakesRoomAndNeverDrops) {
  // spi 1, min size 2, buffer 2: at most 4 inserted before anything is sampled.
  auto b = Make(100, 1.0, 2, 2.0);
  InsertProgress progress;
  const absl::Status s = b->Insert(Numbered(0, 6), Clock::now() + std::chrono::milliseconds(20), &progress);
  EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(progress.rows, 4);
  EXPECT_EQ(b->Info().size, 4);
  std::thread sampler([&] {
    Transitions out;
    EXPECT_TRUE(b->Sample(2, &out, Soon()).ok());
  });
  EXPECT_TRUE(b->Insert(Numbered(4, 2), Soon()).ok());  // waits for the sampler
  sampler.join();
  EXPECT_EQ(b->Info().inserted, 6);
}

// The same band as above, without blocking: what goes in now goes in, the
// rest waits for a sample, and a sample waits for the minimum size.
TEST(ReplayBuffer, TryInsertAndTrySampleDoWhatTheLimiterAllowsNow) {
  auto b = Make(100, 1.0, 2, 2.0);
  Transitions out;
  EXPECT_EQ(b->TrySample(1, &out).code(), absl::StatusCode::kUnavailable);  // below the minimum size
  const Transitions chunk = Numbered(0, 6);
  int64_t done = 0;
  EXPECT_EQ(b->TryInsert(chunk, &done).code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(done, 4);
  EXPECT_EQ(b->TryInsert(chunk, &done).code(), absl::StatusCode::kUnavailable);  // no sample yet: no room
  EXPECT_EQ(done, 4);
  ASSERT_TRUE(b->TrySample(2, &out).ok());
  EXPECT_EQ(out.size(), 2);
  EXPECT_TRUE(b->TryInsert(chunk, &done).ok());
  EXPECT_EQ(done, 6);
  EXPECT_EQ(b->Info().size, 6);
  EXPECT_EQ(b->Info().sampled, 2);
  Transitions bad = Numbered(10, 2);
  bad.rewards[1] = NAN;
  done = 0;
  EXPECT_EQ(b->TryInsert(bad, &done).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(done, 0);
  EXPECT_EQ(b->Info().rejected_chunks, 1);
  b->Close();
  EXPECT_EQ(b->TrySample(1, &out).code(), absl::StatusCode::kCancelled);
  done = 0;
  EXPECT_EQ(b->TryInsert(Numbered(20, 1), &done).code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(b->Info().size, 6);
}

TEST(ReplayBuffer, BlockedInsertersTakeTurnsFirstComeFirstServed) {
  auto b = Make(100, 1.0, 2, 2.0);  // as above: 4 go in before a sample
  ASSERT_TRUE(b->Insert(Numbered(0, 4), Soon()).ok());
  const auto wait_blocked = [&](int64_t n) {
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (b->Info().blocked_inserts < n && Clock::now() < deadline) std::this_thread::yield();
    ASSERT_EQ(b->Info().blocked_inserts, n);
  };
  std::atomic<bool> first_done{false}, second_done{false};
  std::thread first([&] {
    EXPECT_TRUE(b->Insert(Numbered(100, 2), Soon()).ok());
    first_done = true;
  });
  wait_blocked(1);
  std::thread second([&] {
    EXPECT_TRUE(b->Insert(Numbered(200, 2), Soon()).ok());
    second_done = true;
  });
  wait_blocked(2);
  Transitions out;
  ASSERT_TRUE(b->Sample(2, &out, Soon()).ok());  // room for exactly 2: all of the first chunk
  first.join();
  EXPECT_TRUE(first_done);
  EXPECT_FALSE(second_done);
  EXPECT_EQ(b->Info().size, 6);
  ASSERT_TRUE(b->Sample(2, &out, Soon()).ok());
  second.join();
  EXPECT_EQ(b->Info().size, 8);
}

// The one queue: requests the limiter holds back go on in arrival order as
// samples make room, each on_done once and outside the lock (it reads Info,
// which takes the lock); a withdrawn request never completes.
TEST(ReplayBuffer, QueuedRequestsGoOnInArrivalOrderAndCallBackOutsideTheLock) {
  auto b = Make(100, 1.0, 2, 2.0);  // band [0, 4]: 4 go in before a sample
  std::vector<std::string> order;
  std::vector<int64_t> inserted_then;
  const Transitions six = Numbered(0, 6), two = Numbered(10, 2), one = Numbered(20, 1);
  const auto insert = [&](const char* name, const Transitions* chunk) {
    return InsertRequest{chunk,
                         {},
                         [&, name](const absl::Status& s, const InsertProgress& p) {
                           EXPECT_TRUE(s.ok()) << name << ": " << s;
                           EXPECT_EQ(p.inserted, b->Info().inserted) << name;
                           order.push_back(name);
                           inserted_then.push_back(p.rows);
                         },
                         {}};
  };
  InsertRequest a = insert("a", &six), c = insert("c", &two), d = insert("d", &one);
  Transitions batch;
  SampleRequest s{2, &batch, [&](const absl::Status& st) {
                    EXPECT_TRUE(st.ok()) << st;
                    order.push_back("s");
                  }};
  b->Enqueue(&a);  // 4 of 6 in, then held
  EXPECT_TRUE(order.empty());
  b->Enqueue(&c);
  b->Enqueue(&d);
  EXPECT_EQ(b->Info().blocked_inserts, 3);
  b->Enqueue(&s);  // goes at once (diff 4 -> 2), and a's last 2 rows go in behind it
  EXPECT_EQ(order, (std::vector<std::string>{"s", "a"}));
  EXPECT_EQ(inserted_then, (std::vector<int64_t>{6}));
  EXPECT_EQ(batch.size(), 2);
  EXPECT_EQ(b->Info().blocked_inserts, 2);
  EXPECT_TRUE(b->Withdraw(&c));  // its client went away: it never completes
  EXPECT_FALSE(b->Withdraw(&a));
  EXPECT_EQ(b->Info().blocked_inserts, 1);
  ASSERT_TRUE(b->TrySample(1, &batch).ok());  // room for d, the next in line
  EXPECT_EQ(order, (std::vector<std::string>{"s", "a", "d"}));
  EXPECT_EQ(b->Info().inserted, 7);
  EXPECT_EQ(b->Info().blocked_inserts, 0);
}

// Resends are de-duplicated on the blocking path too (the embedded job's),
// and a closed buffer ends a waiting insert saying how much of it went in.
TEST(ReplayBuffer, BlockingInsertsOfAResentChunkInsertItOnceAndCloseSaysWhatWentIn) {
  auto b = Make(100, 1.0, 2, 2.0);
  InsertProgress p;
  ASSERT_TRUE(b->Insert(Numbered(0, 3), Soon(), &p, ChunkId{5, 1}).ok());
  EXPECT_EQ(p.rows, 3);
  ASSERT_TRUE(b->Insert(Numbered(0, 3), Soon(), &p, ChunkId{5, 1}).ok());  // resent
  EXPECT_EQ(p.rows, 3);
  EXPECT_EQ(b->Info().inserted, 3);
  EXPECT_EQ(b->Insert(Numbered(0, 3), Soon(), &p, ChunkId{5, 0}).code(), absl::StatusCode::kInvalidArgument);
  std::thread closer([&] {
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (b->Info().blocked_inserts == 0 && Clock::now() < deadline) std::this_thread::yield();
    b->Close();
  });
  const absl::Status s = b->Insert(Numbered(3, 4), Clock::now() + std::chrono::seconds(30), &p, ChunkId{5, 2});
  closer.join();
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled);
  EXPECT_NE(s.message().find("1 of 4 inserted"), std::string::npos) << s;
  EXPECT_EQ(p.rows, 1);
}

TEST(ReplayBuffer, CloseWakesBlockedCallersWithCancelled) {
  auto b = Make(100, 0.0, 50, 0.0);
  std::atomic<int> cancelled{0};
  std::thread waiter([&] {
    Transitions out;
    if (absl::IsCancelled(b->Sample(1, &out, Clock::now() + std::chrono::seconds(60)))) ++cancelled;
  });
  while (b->Info().blocked_samples == 0) std::this_thread::yield();
  b->Close();
  b->Close();  // idempotent
  waiter.join();
  EXPECT_EQ(cancelled.load(), 1);
  EXPECT_TRUE(absl::IsCancelled(b->Insert(Numbered(0, 1), Soon())));
}

TEST(ReplayBuffer, ConcurrentInsertersAndSamplersKeepTheRatio) {
  // 4 inserters x 500 items, spi 2: exactly 2000 * 2 = 4000 items can be sampled.
  auto b = Make(10'000, 2.0, 100, 64.0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int c = 0; c < 50; ++c) ASSERT_TRUE(b->Insert(Numbered(t * 1000 + c * 10, 10), Soon()).ok());
    });
  }
  std::atomic<int64_t> sampled{0};
  std::atomic<bool> inserts_done{false};
  std::vector<std::thread> samplers;
  for (int t = 0; t < 2; ++t) {
    samplers.emplace_back([&] {
      Transitions out;
      // Until the inserters are done and no batch is left to take.
      while (true) {
        if (b->Sample(8, &out, Clock::now() + std::chrono::milliseconds(100)).ok()) {
          sampled += 8;
        } else if (inserts_done.load()) {
          break;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  inserts_done.store(true);
  for (std::thread& t : samplers) t.join();
  const ReplayInfo info = b->Info();
  EXPECT_EQ(info.inserted, 2000);
  EXPECT_EQ(info.sampled, sampled.load());
  // diff = 2 * 2000 - sampled ends inside the band [200 - 64, 200 + 64] and
  // below min_diff + 8 (else another sample would have been allowed).
  EXPECT_GE(info.limiter_diff, info.limiter_min_diff);
  EXPECT_LT(info.limiter_diff, info.limiter_min_diff + 8);
}

// Rows of `t` as the ids AppendNumbered wrote.
std::vector<int> Ids(const Transitions& t) { return std::vector<int>(t.rewards.begin(), t.rewards.end()); }

// A restored buffer is the saved one: same counters, same rows, and its
// sampling stream goes on where the saved one stopped.
TEST(ReplayBuffer, ASnapshotRestoresContentsCountersAndTheSamplingStream) {
  auto a = Make(256, 0.0, 10, 0.0);
  int64_t done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(0, 300), &done).ok());  // wraps: rows 44..299 stay
  Transitions out;
  ASSERT_TRUE(a->TrySample(40, &out).ok());
  Transitions bad = Numbered(0, 1);
  bad.rewards[0] = NAN;
  done = 0;
  ASSERT_FALSE(a->TryInsert(bad, &done).ok());

  auto b = Make(256, 0.0, 10, 0.0);
  const std::string snapshot = a->Snapshot();
  ASSERT_TRUE(b->Restore(snapshot).ok());
  EXPECT_EQ(b->Snapshot(), snapshot);
  const ReplayInfo ia = a->Info(), ib = b->Info();
  EXPECT_EQ(ib.size, 256);
  EXPECT_EQ(ib.inserted, 300);
  EXPECT_EQ(ib.sampled, 40);
  EXPECT_EQ(ib.rejected_chunks, 1);
  EXPECT_EQ(ib.limiter_diff, ia.limiter_diff);

  Transitions from_a, from_b;
  ASSERT_TRUE(a->TrySample(64, &from_a).ok());
  ASSERT_TRUE(b->TrySample(64, &from_b).ok());
  EXPECT_EQ(Ids(from_a), Ids(from_b));
  for (int id : Ids(from_b)) {
    EXPECT_GE(id, 44);
    EXPECT_LT(id, 300);
  }
  // Both go on alike: the next insert overwrites the same (oldest) row.
  done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(1000, 1), &done).ok());
  done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(1000, 1), &done).ok());
  EXPECT_EQ(a->Snapshot(), b->Snapshot());
}

TEST(ReplayBuffer, RestoreRefusesOtherBuffersAndDamagedBytesAndKeepsItsState) {
  auto a = Make(64, 0.0, 1, 0.0);
  int64_t done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(0, 20), &done).ok());
  const std::string snapshot = a->Snapshot();

  auto b = Make(64, 0.0, 1, 0.0);
  done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(500, 3), &done).ok());
  const std::string before = b->Snapshot();
  const auto refused = [&](std::string_view bytes, const std::string& says) {
    const absl::Status s = b->Restore(bytes);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << says;
    EXPECT_NE(s.message().find(says), std::string::npos) << s.message();
    EXPECT_EQ(b->Snapshot(), before) << says;
  };
  std::string flipped = snapshot;
  flipped[flipped.size() / 2] ^= 0x10;
  refused(flipped, "checksum mismatch");
  refused(std::string_view(snapshot).substr(0, snapshot.size() - 7), "cut short?");
  refused("not a snapshot at all, but long enough", "no snapshot header");
  refused("", "no snapshot header");

  auto larger = Make(128, 0.0, 1, 0.0);
  const absl::Status s = larger->Restore(snapshot);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("capacity of 64, this replay 128"), std::string::npos) << s.message();

  ReplayBufferOptions wide;
  wide.spec = EnvSpec{"wide", 3, 2};
  wide.capacity = 64;
  wide.limiter.samples_per_insert = 0;
  wide.limiter.min_size_to_sample = 1;
  auto other = *ReplayBuffer::Create(wide);
  const absl::Status t = other->Restore(snapshot);
  EXPECT_NE(t.message().find("holds 'radar' (5 and 1 values), this replay stores 'wide' (3 and 2)"), std::string::npos)
      << t.message();
  EXPECT_EQ(other->Info().size, 0);
}

// The format alone: a header and two rows round-trip field by field; counts
// that contradict each other, and a size the payload cannot hold (however
// large, nothing is allocated for it), are refused even under a valid checksum.
TEST(SnapshotFormat, RoundTripsAndRefusesContradictionsUnderAValidChecksum) {
  SnapshotHeader h;
  h.env_name = "radar";
  h.observation_size = 5;
  h.action_size = 1;
  h.capacity = 8;
  h.size = 2;
  h.next = 2;
  h.inserted = 2;
  h.sampled = 7;
  h.rejected_chunks = 3;
  h.random = {1, 2, 3, 4};
  h.writers = {{11, 4, 64, 2}, {12, 1, 3, 1}};
  const Transitions rows = Numbered(40, 2);
  std::string bytes = EncodeSnapshot(h, rows);
  SealSnapshot(&bytes);
  absl::StatusOr<DecodedSnapshot> d = DecodeSnapshot(bytes);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->header.env_name, "radar");
  EXPECT_EQ(d->header.capacity, 8);
  EXPECT_EQ(d->header.sampled, 7);
  EXPECT_EQ(d->header.rejected_chunks, 3);
  EXPECT_EQ(d->header.random.s3, 4u);
  ASSERT_EQ(d->header.writers.size(), 2u);
  EXPECT_EQ(d->header.writers[1].writer, 12u);
  EXPECT_EQ(d->header.writers[0].rows, 64);
  EXPECT_EQ(d->rows.observations, rows.observations);
  EXPECT_EQ(d->rows.versions, rows.versions);

  // The size field follows the header (24 bytes), the name (4 + 5), the two sizes (8) and the capacity (8).
  const size_t capacity_at = 24 + 4 + 5 + 8, size_at = capacity_at + 8, next_at = size_at + 8;
  const auto with = [&](size_t at, int64_t value) {
    std::string changed = bytes;
    std::memcpy(changed.data() + at, &value, sizeof value);
    SealSnapshot(&changed);
    const absl::StatusOr<DecodedSnapshot> r = DecodeSnapshot(changed);
    return r.ok() ? std::string("decoded") : std::string(r.status().message());
  };
  EXPECT_NE(with(next_at, 8).find("inconsistent counts"), std::string::npos);  // next beyond the capacity
  EXPECT_NE(with(size_at, 9).find("inconsistent counts"), std::string::npos);  // more rows than capacity
  std::string huge = bytes;
  const int64_t big = int64_t{1} << 50;
  std::memcpy(huge.data() + capacity_at, &big, sizeof big);
  std::memcpy(huge.data() + size_at, &big, sizeof big);
  std::memcpy(huge.data() + size_at + 16, &big, sizeof big);  // inserted >= size
  SealSnapshot(&huge);
  const absl::StatusOr<DecodedSnapshot> r = DecodeSnapshot(huge);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("cut short"), std::string::npos) << r.status();
}

// An actor resends what was not acknowledged; whatever of it the buffer holds
// (all of an older chunk, the inserted rows of the newest) is not inserted twice,
// also after a restore.
TEST(ReplayBuffer, ResentChunksAreNotInsertedTwice) {
  auto b = Make(100, 1.0, 2, 2.0);  // 4 go in before a sample
  const ChunkId first{7, 1}, second{7, 2};
  int64_t done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(0, 3), &done, first).ok());
  EXPECT_EQ(done, 3);
  done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(0, 3), &done, first).ok());  // resent whole
  EXPECT_EQ(done, 3);
  EXPECT_EQ(b->Info().inserted, 3);

  done = 0;
  EXPECT_EQ(b->TryInsert(Numbered(3, 4), &done, second).code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(done, 1);  // the limiter let one row in
  // The connection drops; the buffer is saved and restored; the actor resends both.
  auto restored = Make(100, 1.0, 2, 2.0);
  ASSERT_TRUE(restored->Restore(b->Snapshot()).ok());
  done = 0;
  ASSERT_TRUE(restored->TryInsert(Numbered(0, 3), &done, first).ok());
  EXPECT_EQ(done, 3);
  Transitions out;
  ASSERT_TRUE(restored->TrySample(3, &out).ok());  // room for three more
  done = 0;
  ASSERT_TRUE(restored->TryInsert(Numbered(3, 4), &done, second).ok());
  EXPECT_EQ(done, 4);
  EXPECT_EQ(restored->Info().inserted, 7);
  EXPECT_EQ(restored->Info().size, 7);

  // Another writer's chunk 1 is its own (nothing of it held); sequence 0 is refused.
  done = 0;
  EXPECT_EQ(restored->TryInsert(Numbered(10, 1), &done, ChunkId{8, 1}).code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(done, 0);
  EXPECT_EQ(restored->TryInsert(Numbered(10, 1), &done, ChunkId{8, 0}).code(), absl::StatusCode::kInvalidArgument);
}

class ReplayCheckpointerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        (std::filesystem::path(::testing::TempDir()) / ::testing::UnitTest::GetInstance()->current_test_info()->name())
            .string();
    std::filesystem::remove_all(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string dir_;
};

TEST_F(ReplayCheckpointerTest, RestoresAtStartWritesPeriodicallyAndAtStop) {
  auto a = Make(64, 0.0, 1, 0.0);
  ReplayCheckpointOptions o{dir_, 0.02};
  auto c = *ReplayCheckpointer::Start(a.get(), o);
  EXPECT_EQ(c->state().age_seconds, -1);  // nothing to restore
  int64_t done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(0, 10), &done).ok());
  const auto deadline = Clock::now() + std::chrono::seconds(20);
  while (c->state().size != 10 && Clock::now() < deadline) std::this_thread::yield();
  EXPECT_EQ(c->state().size, 10);  // a periodic write saw the rows
  EXPECT_GE(c->state().written, 1);
  done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(10, 5), &done).ok());
  c->Stop();
  EXPECT_EQ(c->state().size, 15);  // the final write
  EXPECT_EQ(testing::ReadFile(ReplayCheckpointPath(dir_)), a->Snapshot());

  // A crash's half-written temporary goes; the checkpoint comes back.
  ASSERT_TRUE(common::WriteFileAtomically(common::TemporaryOf(ReplayCheckpointPath(dir_)) + "-x", "partial").ok());
  std::ofstream(common::TemporaryOf(ReplayCheckpointPath(dir_))) << "half";
  auto b = Make(64, 0.0, 1, 0.0);
  auto restored = *ReplayCheckpointer::Start(b.get(), o);
  EXPECT_EQ(restored->state().size, 15);
  EXPECT_EQ(restored->state().inserted, 15);
  EXPECT_EQ(b->Snapshot(), a->Snapshot());
  EXPECT_FALSE(std::filesystem::exists(common::TemporaryOf(ReplayCheckpointPath(dir_))));
}

// A write that fails (here a directory where its temporary goes; a full disk
// alike) says what it needed and what waits for it; once the obstacle is
// gone the next write succeeds.
TEST_F(ReplayCheckpointerTest, AFailedWriteSaysTheRoomItNeededAndWhatWaitsAndTheNextOneSucceeds) {
  auto a = Make(64, 0.0, 1, 0.0);
  auto c = *ReplayCheckpointer::Start(a.get(), ReplayCheckpointOptions{dir_, 3600.0});
  int64_t done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(0, 10), &done).ok());
  ASSERT_TRUE(c->WriteNow().ok());
  const double previous_kb = static_cast<double>(std::filesystem::file_size(ReplayCheckpointPath(dir_))) / 1e3;
  done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(10, 6), &done).ok());
  const double snapshot_kb = static_cast<double>(a->Snapshot().size()) / 1e3;
  const std::string blocker = common::TemporaryOf(ReplayCheckpointPath(dir_));
  std::filesystem::create_directories(blocker + "/x");
  const absl::Status failed = c->WriteNow();
  ASSERT_FALSE(failed.ok());
  const std::string m(failed.message());
  std::smatch match;
  ASSERT_TRUE(std::regex_search(m, match,
                                std::regex("room for this one, ([0-9.]+) kB \\(a full buffer's, 64 transitions: about "
                                           "([0-9.]+) kB\\), beside the previous one, ([0-9.]+) kB: [0-9.]+ [kM]B "
                                           "free; the 6 transitions inserted since the previous one are not "
                                           "acknowledged")))
      << m;
  EXPECT_NEAR(std::stod(match[1]), snapshot_kb, 0.051) << m;
  EXPECT_NEAR(std::stod(match[2]), snapshot_kb * 64 / 16, 0.051) << m;
  EXPECT_NEAR(std::stod(match[3]), previous_kb, 0.051) << m;
  EXPECT_EQ(c->state().inserted, 10);  // the previous checkpoint stays the newest

  std::filesystem::remove_all(blocker);
  ASSERT_TRUE(c->WriteNow().ok());
  EXPECT_EQ(c->state().inserted, 16);
  EXPECT_EQ(testing::ReadFile(ReplayCheckpointPath(dir_)), a->Snapshot());
}

TEST_F(ReplayCheckpointerTest, RestoreFromFileSaysWhetherThereWasASnapshot) {
  auto a = Make(64, 0.0, 1, 0.0);
  int64_t done = 0;
  ASSERT_TRUE(a->TryInsert(Numbered(0, 3), &done).ok());
  const std::string path = ReplayCheckpointPath(dir_);
  auto b = Make(64, 0.0, 1, 0.0);
  EXPECT_EQ(RestoreFromFile(b.get(), path).value(), false);  // none: the buffer stays empty
  EXPECT_EQ(b->Info().size, 0);
  std::filesystem::create_directories(dir_);
  ASSERT_TRUE(common::WriteFileAtomically(path, a->Snapshot()).ok());
  EXPECT_EQ(RestoreFromFile(b.get(), path).value(), true);
  EXPECT_EQ(b->Snapshot(), a->Snapshot());
}

TEST_F(ReplayCheckpointerTest, ADamagedCheckpointStopsTheStartAndChangesNothing) {
  std::filesystem::create_directories(dir_);
  std::ofstream(ReplayCheckpointPath(dir_)) << "DESACRPL but then nothing usable";
  auto b = Make(64, 0.0, 1, 0.0);
  int64_t done = 0;
  ASSERT_TRUE(b->TryInsert(Numbered(0, 2), &done).ok());
  const absl::StatusOr<std::unique_ptr<ReplayCheckpointer>> c = ReplayCheckpointer::Start(b.get(), {dir_, 60});
  ASSERT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find(ReplayCheckpointPath(dir_)), std::string::npos) << c.status();
  EXPECT_EQ(b->Info().size, 2);
  EXPECT_EQ(testing::ReadFile(ReplayCheckpointPath(dir_)), "DESACRPL but then nothing usable");  // left for a person
  EXPECT_EQ(ReplayCheckpointer::Start(b.get(), {dir_, 0}).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace desac::replay
