// json_field / json_object (core/io/output.cpp): how `drumseg run --restart` and
// `drumseg batch` read a run's summary.json. Only the outermost object's members
// may match: summary.json nests the same key names ("git_hash", "backend",
// "threads", "steps", "wall_s" in each entry of "sessions"; species names in
// "S_species"), and a nested one must never be taken for the run's.
#include <gtest/gtest.h>

#include <string>

#include "output.hpp"

using drumseg::json_field;
using drumseg::json_object;

namespace {

// The shape drivers/run.cpp writes, with the nested copies of the keys placed
// before the top-level ones (an older binary wrote "sessions" mid-file).
const char* kSummary = R"({
  "status": "finished",
  "reason": "a \"quoted\" {brace}, [bracket] and \\ backslash; \"S\": 9",
  "sessions": [
    {"git_hash": "aaaaaaaaaaaa", "backend": "Serial", "threads": 1, "steps": 5, "wall_s": 1.5},
    {"git_hash": "bbbbbbbbbbbb", "backend": null, "threads": null, "steps": 7, "wall_s": 2.5}
  ],
  "checks": {"min_phi": -1e-15, "nested": {"S": 7}},
  "S_species": {"large": 0.25, "small": 0.75},
  "S": 0.1221450925,
  "t_s": 48,
  "grid": [369, 320],
  "threads": 2,
  "steps": 8466,
  "backend": "OpenMP",
  "git_hash": "4f1cebe00000"
})";

}  // namespace

TEST(SummaryJson, TopLevelMembersWinOverNestedOnesOfTheSameName) {
  const std::string s = kSummary;
  EXPECT_EQ(json_field(s, "git_hash"), "4f1cebe00000");
  EXPECT_EQ(json_field(s, "backend"), "OpenMP");
  EXPECT_EQ(json_field(s, "threads"), "2");
  EXPECT_EQ(json_field(s, "steps"), "8466");
  EXPECT_EQ(json_field(s, "S"), "0.1221450925");
  EXPECT_EQ(json_field(s, "t_s"), "48");
  EXPECT_EQ(json_field(s, "status"), "finished");
}

TEST(SummaryJson, KeysOnlyInsideNestedValuesOrStringsAreAbsent) {
  const std::string s = kSummary;
  EXPECT_EQ(json_field(s, "wall_s"), "");   // only in "sessions"
  EXPECT_EQ(json_field(s, "min_phi"), "");  // only in "checks"
  EXPECT_EQ(json_field(s, "small"), "");    // only in "S_species"
  EXPECT_EQ(json_field(s, "quoted"), "");   // only inside a string
  EXPECT_EQ(json_field(s, "sta"), "");      // a prefix of a key is not the key
}

TEST(SummaryJson, StringsAreUnquotedAndStructuredValuesComeWhole) {
  const std::string s = kSummary;
  EXPECT_EQ(json_field(s, "reason"), "a \"quoted\" {brace}, [bracket] and \\ backslash; \"S\": 9");
  EXPECT_EQ(json_field(s, "grid"), "[369, 320]");
  EXPECT_EQ(json_field(s, "checks"), R"({"min_phi": -1e-15, "nested": {"S": 7}})");
  EXPECT_EQ(json_object(s, "S_species"), R"({"large": 0.25, "small": 0.75})");
  EXPECT_EQ(json_field(json_object(s, "S_species"), "small"), "0.75");
  EXPECT_EQ(json_field(json_object(s, "S_species"), "large"), "0.25");
  EXPECT_EQ(json_object(s, "grid"), "");  // an array, not an object
  EXPECT_EQ(json_object(s, "absent"), "");
  EXPECT_EQ(json_field(json_object(s, "absent"), "small"), "");
}

TEST(SummaryJson, SpacingAndTheLastMemberDoNotMatter) {
  EXPECT_EQ(json_field(R"({"a":1,"b":"x"})", "b"), "x");
  EXPECT_EQ(json_field(R"({"a":1,"b":-2.5e-3})", "b"), "-2.5e-3");
  EXPECT_EQ(json_field("{\n\t\"a\" :\tnull\n}", "a"), "null");
  EXPECT_EQ(json_field(R"({"a": {"b": 1}, "b": 2})", "b"), "2");
}

TEST(SummaryJson, TextThatIsNotAnObjectGivesNothing) {
  EXPECT_EQ(json_field("", "S"), "");
  EXPECT_EQ(json_field(R"(["S", 1])", "S"), "");
  EXPECT_EQ(json_field(R"("S": 1)", "S"), "");
  EXPECT_EQ(json_field(R"({"S" 1, "t": 2})", "t"), "");       // no ':' after a key
  EXPECT_EQ(json_field(R"({"a": [1, 2, "S": 3)", "S"), "");   // cut off mid-value
  EXPECT_EQ(json_field(R"({"a": 1, "S": 0.5)", "S"), "0.5");  // cut off after the value
}
