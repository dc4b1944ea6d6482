#include "env/curriculum.h"

#include "gtest/gtest.h"

namespace desac::env {
namespace {

TEST(Curriculum, DefaultIsThePapersOneFourNine) {
  const Curriculum c;
  EXPECT_EQ(c.ScaleAt(0), 1.0f);
  EXPECT_EQ(c.ScaleAt(199'999), 1.0f);
  EXPECT_EQ(c.ScaleAt(200'000), 4.0f);
  EXPECT_EQ(c.StageAt(200'000), 1);
  EXPECT_EQ(c.ScaleAt(399'999), 4.0f);
  EXPECT_EQ(c.ScaleAt(400'000), 9.0f);
  EXPECT_EQ(c.StageAt(1'000'000'000), 2);
  EXPECT_EQ(c.ToString(), "1@0,4@200000,9@400000");
}

TEST(Curriculum, ParsesItsOwnFormAndALoneScale) {
  absl::StatusOr<Curriculum> c = Curriculum::Parse("2@0,5.5@10,9@30");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->ScaleAt(9), 2.0f);
  EXPECT_EQ(c->ScaleAt(10), 5.5f);
  EXPECT_EQ(c->ScaleAt(30), 9.0f);
  EXPECT_EQ(Curriculum::Parse(c->ToString())->ToString(), c->ToString());
  absl::StatusOr<Curriculum> constant = Curriculum::Parse("9");
  ASSERT_TRUE(constant.ok());
  EXPECT_EQ(constant->stages().size(), 1u);
  EXPECT_EQ(constant->ScaleAt(5'000'000), 9.0f);
}

TEST(Curriculum, RefusesBadListsWithTheReason) {
  const struct {
    const char* text;
    const char* reason;
  } cases[] = {
      {"1@5,4@10", "must start at update 0"},
      {"1@0,4@10,9@10", "not after stage 1"},
      {"1@0,-4@10", "must be > 0"},
      {"1@0,four@10", "cannot read 'four@10'"},
      {"", "cannot read ''"},
      {"1@0,", "cannot read ''"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<Curriculum> parsed = Curriculum::Parse(c.text);
    ASSERT_FALSE(parsed.ok()) << c.text;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(parsed.status().message().find(c.reason), std::string::npos) << c.text << ": " << parsed.status();
  }
}

}  // namespace
}  // namespace desac::env
