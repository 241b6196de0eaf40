#include "engine/version.h"

#include <gtest/gtest.h>

#include <string>

TEST(Version, StringMatchesNumbers) {
  const std::string expected = std::to_string(decant::version_major()) + "." +
                               std::to_string(decant::version_minor()) + "." +
                               std::to_string(decant::version_patch());
  EXPECT_EQ(expected, decant::version_string());
}
