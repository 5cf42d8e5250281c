// Configuration: docs/physics.md §3 defaults, round trip of the resolved TOML, overrides,
// and rejection of bad input naming the key.
#include <gtest/gtest.h>

#include <cmath>

#include "config.hpp"
#include "error.hpp"

using namespace drumseg;

namespace {
const double kDeg = M_PI / 180;
}

TEST(Config, DefaultsAreTheReferenceCase) {
  const Config c = parse_config_string("", "empty");
  EXPECT_EQ(c.drum.shape, DrumKind::Triangle);
  EXPECT_DOUBLE_EQ(c.drum.side, 0.257);
  EXPECT_DOUBLE_EQ(c.drum.fill, 0.7);
  EXPECT_NEAR(c.omega(), -M_PI / 12, 1e-15);
  EXPECT_NEAR(c.rheology.mu_s, std::tan(22 * kDeg), 1e-15);
  EXPECT_NEAR(c.rheology.mu_d, std::tan(34 * kDeg), 1e-15);
  EXPECT_NEAR(c.sidewall.friction, std::tan(15.5 * kDeg), 1e-15);
  EXPECT_DOUBLE_EQ(c.mixture.intrinsic_density * c.mixture.packing_fraction, 1500);
  EXPECT_EQ(c.species(), 2);
  EXPECT_EQ(c.mixture.names[0], "small");
  EXPECT_DOUBLE_EQ(c.mixture.diameters[1], 0.7e-3);
}

TEST(Config, ResolvedTomlReadsBackIdentically) {
  const Config a = parse_config_string(
      "[drum]\nshape = \"polygon\"\nsides = 5\nside = 0.2\norientation_deg = 12.5\n"
      "[mixture]\ndiameters = [0.15e-3, 0.45e-3, 0.7e-3]\nfractions = [0.3, 0.4, 0.3]\n",
      "a.toml");
  const std::string text = to_toml(a);
  const Config b = parse_config_string(text, "resolved");
  EXPECT_EQ(to_toml(b), text);
  EXPECT_EQ(b.drum.sides, 5);
  EXPECT_DOUBLE_EQ(b.drum.orientation_deg, 12.5);
  EXPECT_EQ(b.mixture.names, (std::vector<std::string>{"small", "medium", "large"}));
  EXPECT_DOUBLE_EQ(b.mixture.fractions[1], 0.4);
  // Values survive exactly (shortest round-trip formatting).
  EXPECT_EQ(b.rheology.mu_s, a.rheology.mu_s);
}

TEST(Config, OverridesApplyAfterTheFileAndAreTyped) {
  const Config c = parse_config_string("[drum]\nfill = 0.3\n", "f.toml",
                                       {"drum.fill=0.5", "drum.shape=circle", "drum.radius = 0.12",
                                        "sidewall.enabled=false", "numerics.cells_across=64"});
  EXPECT_DOUBLE_EQ(c.drum.fill, 0.5);
  EXPECT_EQ(c.drum.shape, DrumKind::Circle);
  EXPECT_DOUBLE_EQ(c.drum.radius, 0.12);
  EXPECT_FALSE(c.sidewall.enabled);
  EXPECT_EQ(c.numerics.cells_across, 64);
}

TEST(Config, FractionsAreNormalisedExactly) {
  const Config c = parse_config_string("[mixture]\nfractions = [0.1, 0.9]\n", "f.toml");
  EXPECT_EQ(c.mixture.fractions[0] + c.mixture.fractions[1], 1.0);
}

struct Bad {
  const char* toml;
  std::vector<std::string> overrides;
  const char* key;       // the key the message must name
  const char* fragment;  // and a piece of the explanation
};

TEST(Config, BadInputIsRejectedNamingTheKey) {
  const Bad cases[] = {
      {"[drum]\nfill = 1.5\n", {}, "drum.fill", "(0, 1)"},
      {"[drum]\nfil = 0.7\n", {}, "drum.fil", "did you mean 'drum.fill'"},
      {"[drum]\nrotation = -2.5\n", {}, "drum.rotation", "drum.rotation_rpm"},
      {"[mixture]\ndiameters = [-1e-3, 1e-3]\n", {}, "mixture.diameters", "> 0"},
      {"[mixture]\nfractions = [0.5, 0.6]\n", {}, "mixture.fractions", "sum to 1"},
      {"[numerics]\ncells_across = \"many\"\n", {}, "numerics.cells_across", "integer"},
      {"[sidewall]\nenabled = 1\n", {}, "sidewall.enabled", "true or false"},
      {"[rheology]\nlaw = \"bingham\"\n", {}, "rheology.law", "\"jop\""},
      {"[drum]\nshape = \"polygon\"\nsides = 2\n", {}, "drum.sides", "[3, 64]"},
      {"", {"drum.fill=2"}, "drum.fill", "--set"},
      {"", {"drum.fills=0.5"}, "drum.fills", "drum.fill"},
      {"[drum]\nshape = \"vertices\"\nvertices = [[0,0],[1,1],[1,0],[0,1]]\n",
       {},
       "drum.vertices",
       "convex"},
      {"[frobnicate]\nx = 1\n", {}, "frobnicate.x", "unknown key"},
      {"", {"numerics.transport_trace_fraction=1"}, "numerics.transport_trace_fraction", "[0, 1)"},
      {"",
       {"numerics.transport_trace_fraction=0.01", "numerics.transport_integrator=\"ssprk32\""},
       "numerics.transport_trace_fraction",
       "ssprk22"},
      {"",
       {"numerics.transport_streamline_order=true", "numerics.transport_scheme=\"first_order\""},
       "numerics.transport_streamline_order",
       "second_order"},
  };
  for (const auto& b : cases) {
    try {
      parse_config_string(b.toml, "bad.toml", b.overrides);
      ADD_FAILURE() << "accepted: " << b.toml;
    } catch (const InputError& e) {
      EXPECT_EQ(e.key(), b.key) << e.what();
      EXPECT_NE(std::string(e.what()).find(b.fragment), std::string::npos) << e.what();
    }
  }
}

TEST(Config, KeysOfAnotherShapeAreIgnoredWithAWarning) {
  const Config c = parse_config_string("[drum]\nside = 0.2\n", "w.toml", {"drum.shape=circle"});
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_NE(c.warnings[0].find("w.toml:2: drum.side is ignored"), std::string::npos)
      << c.warnings[0];
  EXPECT_EQ(to_toml(c).find("side ="), std::string::npos);
}

TEST(Config, SyntaxErrorNamesFileAndLine) {
  try {
    parse_config_string("[drum]\nfill = 0.7\nshape = triangle\n", "syntax.toml");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("syntax.toml:3"), std::string::npos) << e.what();
  }
}

// What `drumseg batch` compares a case's earlier run with: exactly the keys
// whose resolved values differ, as TOML writes them, "(unused)" where a key
// does not apply; a text without viscous_link_fraction ran unlinked.
TEST(Config, DifferencesNameExactlyTheChangedKeys) {
  const Config a = parse_config_string("", "a");
  EXPECT_TRUE(config_differences(a, a).empty());
  const Config b = parse_config_string("[numerics]\ncells_across = 96\n[drum]\nfill = 0.5\n", "b");
  const auto d = config_differences(a, b);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].key, "drum.fill");
  EXPECT_EQ(d[0].from, "0.7");
  EXPECT_EQ(d[0].to, "0.5");
  EXPECT_EQ(d[1].key, "numerics.cells_across");
  EXPECT_EQ(d[1].to, "96");
  const Config circle = parse_config_string("[drum]\nshape = \"circle\"\nradius = 0.1\n", "c");
  bool radius = false, side = false;
  for (const auto& x : config_differences(a, circle)) {
    if (x.key == "drum.radius") radius = x.from == "(unused)" && x.to == "0.1";
    if (x.key == "drum.side") side = x.from == "0.257" && x.to == "(unused)";
  }
  EXPECT_TRUE(radius && side);
  EXPECT_EQ(config_value(b, "run.end_time"), "48.0");
  EXPECT_THROW(config_value(b, "run.no_such_key"), std::out_of_range);
  RunConfigNotes notes;
  const Config old = run_config_from_text("[drum]\nfill = 0.5\n", "old", {}, &notes);
  EXPECT_TRUE(notes.predates_linking && notes.predates_check_tolerance);
  EXPECT_TRUE(notes.predates_air_expulsion && notes.predates_solver_levers);
  EXPECT_TRUE(notes.predates_deflation && notes.predates_interface_solve);
  EXPECT_TRUE(notes.predates_viscous_cycle && notes.predates_thinc_still);
  EXPECT_TRUE(notes.predates_streamline_order && notes.predates_refined_stencils);
  EXPECT_EQ(old.numerics.refined_stencils, RefinedStencils::Cubic);
  EXPECT_EQ(old.numerics.thinc_still_cells, 0);
  EXPECT_FALSE(old.numerics.transport_streamline_order);
  EXPECT_EQ(old.numerics.viscous_deflation, 0);
  EXPECT_EQ(old.numerics.viscous_interface_solve, InterfaceSolve::Off);
  EXPECT_EQ(old.numerics.viscous_cycle, ViscousCycle::V);
  EXPECT_EQ(old.numerics.air_expulsion, AirExpulsion::Coupled);
  EXPECT_EQ(old.numerics.viscous_initial_guess, ViscousGuess::Explicit);
  EXPECT_EQ(old.numerics.pressure_tolerance, 1e-12);
  EXPECT_EQ(old.numerics.viscous_link_fraction, 0);
  EXPECT_EQ(old.run.check_tolerance, 1e-10);
  const Config given =
      run_config_from_text("[drum]\nfill = 0.5\n", "old", {"run.check_tolerance=1e-11"}, &notes);
  EXPECT_FALSE(notes.predates_check_tolerance);
  EXPECT_EQ(given.run.check_tolerance, 1e-11);
  // An override of the predated linking key is what the config then has (so a
  // restart can refuse a value other than the run's 0).
  const Config linked =
      run_config_from_text("[drum]\nfill = 0.5\n", "old", {"numerics.viscous_link_fraction=0.5"}, &notes);
  EXPECT_FALSE(notes.predates_linking);
  EXPECT_EQ(linked.numerics.viscous_link_fraction, 0.5);
  const Config current = run_config_from_text(to_toml(b), "new", {}, &notes);
  EXPECT_FALSE(notes.predates_linking || notes.predates_check_tolerance ||
               notes.predates_air_expulsion || notes.predates_solver_levers ||
               notes.predates_deflation || notes.predates_interface_solve ||
               notes.predates_viscous_cycle || notes.predates_thinc_still ||
               notes.predates_streamline_order || notes.predates_refined_stencils);
  EXPECT_EQ(current.numerics.refined_stencils, RefinedStencils::Surface);
  EXPECT_EQ(current.numerics.thinc_still_cells, 1);
  EXPECT_TRUE(current.numerics.transport_streamline_order);
  EXPECT_EQ(current.numerics.viscous_initial_guess, ViscousGuess::Previous);
  EXPECT_EQ(current.numerics.viscous_interface_solve, InterfaceSolve::Auto);
  EXPECT_EQ(current.numerics.viscous_cycle, ViscousCycle::Auto);
  EXPECT_EQ(current.numerics.pressure_tolerance, 1e-9);
  EXPECT_TRUE(config_differences(b, current).empty());
  const Config split = run_config_from_text("[numerics]\nair_expulsion = \"split\"\n", "split", {}, &notes);
  EXPECT_FALSE(notes.predates_air_expulsion);
  EXPECT_EQ(split.numerics.air_expulsion, AirExpulsion::Split);
  // A comment naming a key is not the key.
  EXPECT_FALSE(text_sets_key("# viscous_link_fraction = 0\n[numerics]\n", "numerics.viscous_link_fraction"));
  EXPECT_TRUE(text_sets_key("[numerics]\nviscous_link_fraction = 0\n", "numerics.viscous_link_fraction"));
  EXPECT_TRUE(changeable_on_restart("run.end_time") && !changeable_on_restart("drum.fill"));
}

// The first-order scheme has no face states for numerics.transport_streamline_order
// to order: a configuration that asks for the scheme alone runs it without the
// option (refused only where the option is given, above).
TEST(Config, FirstOrderSchemeRunsWithoutTheStreamlineOrder) {
  const Config c = parse_config_string("", "f", {"numerics.transport_scheme=\"first_order\""});
  EXPECT_FALSE(c.numerics.transport_streamline_order);
  EXPECT_TRUE(parse_config_string("", "s", {}).numerics.transport_streamline_order);
}
