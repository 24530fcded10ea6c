// bvh-report: its arithmetic on hand-made numbers, and a --quick run as CI runs it.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common.hpp"
#include "plots.hpp"
#include "report.hpp"

using namespace bvhkit;

TEST(Report, NormalisesByTheBaselineOfEachScene) {
  std::vector<report::Cell> cells = {
      {"a", "lbvh", 10, 100, {{"shadow", 2}}, 0, 0}, {"a", "ploc", 20, 80, {{"shadow", 3}}, 0, 0},
      {"b", "lbvh", 5, 50, {{"shadow", 4}}, 0, 0},   {"b", "ploc", 5, 45, {{"shadow", 2}}, 0, 0},
      {"c", "ploc", 1, 1, {}, 0, 0},  // no baseline on c: left out of the averages
  };
  auto cost = report::average_relative(cells, "lbvh", [](const report::Cell& c) { return c.cost; });
  EXPECT_DOUBLE_EQ(cost["lbvh"], 1.0);
  EXPECT_DOUBLE_EQ(cost["ploc"], (0.8 + 0.9) / 2);
  auto time = report::average_relative(cells, "lbvh", [](const report::Cell& c) { return c.build_ms; });
  EXPECT_DOUBLE_EQ(time["ploc"], (2.0 + 1.0) / 2);
  auto shadow = report::average_relative(cells, "lbvh", [](const report::Cell& c) { return c.mrays.at("shadow"); });
  EXPECT_DOUBLE_EQ(shadow["ploc"], (1.5 + 0.5) / 2);
}

TEST(Report, WideLayoutsNormaliseCostsBySameWidthAndSpeedsByBinary) {
  std::vector<report::Cell> cells = {
      {"a", "lbvh", 10, 100, {{"shadow", 2}}, 0, 0},          {"a", "ploc", 20, 80, {{"shadow", 3}}, 0, 0},
      {"a", "lbvh", 12, 50, {{"shadow", 4}}, 0, 0, "bvh8", 2}, {"a", "ploc", 22, 45, {{"shadow", 5}}, 0, 0, "bvh8", 2},
  };
  auto cost = report::average_relative(cells, "lbvh", [](const report::Cell& c) { return c.cost; }, true);
  EXPECT_DOUBLE_EQ(cost["ploc"], 0.8);
  EXPECT_DOUBLE_EQ(cost["lbvh bvh8"], 1.0);   // LBVH of the same width
  EXPECT_DOUBLE_EQ(cost["ploc bvh8"], 0.9);
  auto shadow = report::average_relative(cells, "lbvh", [](const report::Cell& c) { return c.mrays.at("shadow"); });
  EXPECT_DOUBLE_EQ(shadow["lbvh bvh8"], 2.0);  // against binary LBVH
  EXPECT_DOUBLE_EQ(shadow["ploc bvh8"], 2.5);
  EXPECT_EQ(report::label(cells[3]), "ploc bvh8");
  EXPECT_EQ(report::label(cells[1]), "ploc");
}

TEST(Report, ParetoFrontAndTimeToImage) {
  std::vector<report::Cell> cells = {{"s", "fast", 1, 10, {}, 0, 0},
                                     {"s", "good", 10, 5, {}, 0, 0},
                                     {"s", "worse", 10, 6, {}, 0, 0},  // dominated by good
                                     {"s", "tie", 1, 10, {}, 0, 0}};   // equal to fast: both stay
  auto front = report::pareto_front(cells);
  EXPECT_EQ(front, (std::vector<std::string>{"fast", "good", "tie"}));
  cells[2].trace_ms = 1;  // "worse" traces fastest: on the front of build time against trace time
  for (int k : {0, 1, 3}) cells[k].trace_ms = 5;
  auto by_trace = report::pareto_front(cells, [](const report::Cell& c) { return c.trace_ms; });
  EXPECT_EQ(by_trace, (std::vector<std::string>{"fast", "worse", "tie"}));
  report::Cell c{"s", "m", 100, 1, {}, 2e6, 500};  // 2M rays in 500 ms
  EXPECT_DOUBLE_EQ(report::time_to_image_ms(c, 1e8), 100 + 1e8 * 500 / 2e6);
}

TEST(Report, VariantsAndReorderingGain) {
  EXPECT_EQ(report::parse_variant("sbvh").options.method, Method::Sbvh);
  report::Variant s_a = report::parse_variant("prbvh_s_a");
  EXPECT_EQ(s_a.options.method, Method::Prbvh);
  EXPECT_EQ(s_a.options.prbvh.base, Method::Sbvh);
  EXPECT_TRUE(s_a.options.prbvh.anneal);
  EXPECT_FALSE(report::parse_variant("prbvh_s").options.prbvh.anneal);
  EXPECT_EQ(report::parse_variant("prbvh_a").options.prbvh.base, Method::Lbvh);
  EXPECT_NE(test::error_of([] { report::parse_variant("prbvh_x"); }).find("prbvh_s_a"), std::string::npos);
  EXPECT_EQ(report::all_variants().size(), all_methods().size() + 3);
  std::vector<report::Cell> cells(3);
  cells[0] = {"a", "ploc", 1, 1, {{"shadow", 10}, {"diffuse", 4}}, 0, 0, "bvh2", 0, {{"shadow", 12}, {"diffuse", 2}}};
  cells[1] = {"b", "ploc", 1, 1, {{"shadow", 10}, {"diffuse", 4}}, 0, 0, "bvh2", 0, {{"shadow", 8}, {"diffuse", 4}}};
  cells[2] = {"a", "ploc", 1, 1, {{"shadow", 5}}, 0, 0, "bvh8", 0, {{"shadow", 10}}};
  auto shadow = report::average_reordering_gain(cells, "shadow"), diffuse = report::average_reordering_gain(cells, "diffuse");
  EXPECT_DOUBLE_EQ(shadow["ploc"], (1.2 + 0.8) / 2);
  EXPECT_DOUBLE_EQ(diffuse["ploc"], (0.5 + 1.0) / 2);
  EXPECT_DOUBLE_EQ(shadow["ploc bvh8"], 2.0);
  EXPECT_EQ(diffuse.count("ploc bvh8"), 0u);
}

// The plots' axes and labels: round ticks that cover the data, labels that overlap nothing and stay on
// the canvas where there is room.
TEST(Report, PlotTicksAndLabels) {
  auto expect_ticks = [](const std::vector<double>& got, const std::vector<double>& want) {
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-9 * std::max(1.0, std::fabs(want[i])));
  };
  expect_ticks(report::nice_ticks(0, 9.13, 6), {0, 2, 4, 6, 8, 10});
  expect_ticks(report::nice_ticks(156.4, 288.4, 8), {140, 160, 180, 200, 220, 240, 260, 280, 300});
  expect_ticks(report::nice_ticks(0.8, 1.32, 5), {0.8, 1.0, 1.2, 1.4});
  expect_ticks(report::log_ticks(3, 2000), {10, 100, 1000});
  expect_ticks(report::log_ticks(3, 90), {5, 10, 20, 50});
  // a point at the top-left corner and three crowding the right edge: every label on the canvas, none
  // overlapping another
  std::vector<std::pair<double, double>> pts = {{20, 5}, {500, 100}, {560, 100}, {590, 130}};
  std::vector<std::string> labels = {"lbvh", "prbvh", "prbvh_s", "prbvh_a"};
  auto at = report::place_labels(pts, labels, 600, 200);
  ASSERT_EQ(at.size(), 4u);
  for (std::size_t i = 0; i < at.size(); ++i) {
    double w = 6.2 * labels[i].size();
    EXPECT_GE(at[i].first, 0) << labels[i];
    EXPECT_LE(at[i].first + w, 600) << labels[i];
    for (std::size_t j = 0; j < i; ++j) {
      double wj = 6.2 * labels[j].size();
      bool apart = at[i].first >= at[j].first + wj || at[j].first >= at[i].first + w ||
                   at[i].second - 11 >= at[j].second + 2 || at[j].second - 11 >= at[i].second + 2;
      EXPECT_TRUE(apart) << labels[i] << " overlaps " << labels[j];
    }
  }
}

TEST(Report, SvgTextIsEscaped) {
  EXPECT_EQ(report::xml_escape("a<b & \"c\" 'd'>"), "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;");
  EXPECT_EQ(report::xml_escape("prbvh_s bvh8"), "prbvh_s bvh8");
}

TEST(Report, QuickRunHasARowForEveryCell) {
  namespace fs = std::filesystem;
  const std::string tool = std::string(BVHKIT_BIN_DIR) + "/bvh-report";
  EXPECT_EQ(std::system((tool + " --help > /dev/null 2>&1").c_str()), 0);
  EXPECT_NE(std::system((tool + " --no-such-option > /dev/null 2>&1").c_str()), 0);
  EXPECT_NE(std::system((tool + " --quick --methods nope --out /tmp/bvhkit_report_bad > /dev/null 2>&1").c_str()), 0);
  fs::path out = fs::temp_directory_path() / ("bvhkit_report_" + std::to_string(::getpid()));
  std::string cmd = std::string(BVHKIT_BIN_DIR) + "/bvh-report --quick --out " + out.string() + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  for (const char* f : {"index.md", "builds.csv", "traces.csv", "embree.csv", "machine.txt",
                        "cost_vs_build_time_stanford_bunny.svg", "cost_vs_build_time_sibenik.svg"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  auto lines = [&](const char* f) {
    std::ifstream in(out / f);
    std::vector<std::string> v;
    for (std::string l; std::getline(in, l);) v.push_back(l);
    return v;
  };
  auto builds = lines("builds.csv"), traces = lines("traces.csv"), machine = lines("machine.txt");
  EXPECT_TRUE(std::any_of(machine.begin(), machine.end(), [](const std::string& l) {
    return l.rfind("bvhkit: " + std::string(version_string) + " (commit ", 0) == 0;
  }));
  const std::size_t variants = report::all_variants().size(), layouts = 4;
  EXPECT_EQ(builds.size(), 1 + 2 * variants * layouts);
  // both quick scenes have a light: three ray types, the two secondary ones also reordered
  EXPECT_EQ(traces.size(), 1 + 2 * variants * layouts * 5);
  for (const report::Variant& v : report::all_variants())
    for (const char* scene : {"stanford_bunny", "sibenik"})
      for (const char* layout : {"bvh2", "bvh4", "bvh8", "cbvh8"}) {
        std::string key = std::string(scene) + "," + v.name + "," + layout + ",";
        EXPECT_EQ(std::count_if(builds.begin(), builds.end(), [&](const std::string& l) { return l.rfind(key, 0) == 0; }),
                  1)
            << key;
        auto rows = [&](const std::string& prefix) {
          return std::count_if(traces.begin(), traces.end(), [&](const std::string& l) { return l.rfind(prefix, 0) == 0; });
        };
        for (const char* type : {"primary", "shadow", "diffuse"}) EXPECT_EQ(rows(key + type + ",off,"), 1) << key << type;
        for (const char* type : {"shadow", "diffuse"}) EXPECT_EQ(rows(key + type + ",on,"), 1) << key << type;
      }
  for (const char* f : {"speed_sibenik.svg", "reordering_sibenik.svg"}) EXPECT_TRUE(fs::exists(out / f)) << f;
  // the plots drawn again from the CSV files alone: the same files, the bars in one panel per layout
  const std::string speed_before = [&] {
    std::ifstream in(out / "speed_sibenik.svg");
    return std::string((std::istreambuf_iterator<char>(in)), {});
  }();
  fs::remove(out / "speed_sibenik.svg");
  ASSERT_EQ(std::system((tool + " --replot " + out.string() + " > /dev/null 2>&1").c_str()), 0);
  std::ifstream replotted(out / "speed_sibenik.svg");
  const std::string speed_after((std::istreambuf_iterator<char>(replotted)), {});
  for (const char* layout : {">bvh2<", ">bvh4<", ">bvh8<", ">cbvh8<"}) EXPECT_NE(speed_after.find(layout), std::string::npos) << layout;
  EXPECT_EQ(speed_after.size(), speed_before.size()) << "the replot differs from the run's own plot";
  // auto's choice against the best fixed one, from the cells and head to head
  std::vector<std::string> autos = lines("auto.csv");
  ASSERT_EQ(autos.size(), 1u + 2 * 3);
  EXPECT_NE(autos[0].find("head_to_head_best_ms"), std::string::npos) << autos[0];
  // Each row's best fixed pipeline and both times to image, recomputed here from builds.csv (time to image =
  // build + rays x trace time per ray), so a wrong best or a wrong time fails; auto's time adds the planner's.
  auto split = [](const std::string& line) {
    std::vector<std::string> f;
    std::stringstream row(line);
    for (std::string x; std::getline(row, x, ',');) f.push_back(x);
    return f;
  };
  for (std::size_t i = 1; i < autos.size(); ++i) {
    std::vector<std::string> a = split(autos[i]);
    ASSERT_EQ(a.size(), 10u) << autos[i];
    const double rays = std::stod(a[1]);
    std::string best;
    double best_ms = INFINITY, chosen_ms = NAN;
    for (std::size_t j = 1; j < builds.size(); ++j) {
      std::vector<std::string> b = split(builds[j]);
      if (b[0] != a[0]) continue;
      std::string label = b[2] == "bvh2" ? b[1] : b[1] + " " + b[2];
      double ms = std::stod(b[3]) + rays * std::stod(b[6]) / std::stod(b[7]);
      if (ms < best_ms) best = label, best_ms = ms;
      if (label == a[3]) chosen_ms = ms;
    }
    EXPECT_EQ(a[5], best) << autos[i];
    EXPECT_NEAR(std::stod(a[6]), best_ms, 1e-4 * best_ms) << autos[i];
    ASSERT_FALSE(std::isnan(chosen_ms)) << "auto's choice has no cell: " << autos[i];
    EXPECT_GE(std::stod(a[4]), chosen_ms * (1 - 1e-4)) << autos[i];
    EXPECT_LE(std::stod(a[4]), chosen_ms * (1 + 1e-4) + 1000) << "more than a second of planning: " << autos[i];
    for (int column : {7, 9}) EXPECT_GT(std::stod(a[column]), 0.0) << autos[i];
    EXPECT_FALSE(a[8].empty()) << autos[i];
  }
  // every build row has the path tracer's speed, reordering off and on (the last two columns); counts
  // are integers and nothing is cut to 6 digits
  for (std::size_t i = 1; i < builds.size(); ++i) {
    std::string row = builds[i];
    EXPECT_EQ(row.find("e+"), std::string::npos) << row;
    std::size_t last = row.rfind(','), before = row.rfind(',', last - 1);
    EXPECT_GT(std::stod(row.substr(before + 1, last - before - 1)), 0.0) << row;
    EXPECT_GT(std::stod(row.substr(last + 1)), 0.0) << row;
  }
  fs::remove_all(out);
}

// --scaling: one row per method, size and Embree quality, with the tiled triangle counts, valid trees, and
// plots that --replot draws again; bad sizes are usage errors.
TEST(Report, ScalingRunHasEverySizeAndMethod) {
  namespace fs = std::filesystem;
  const std::string tool = std::string(BVHKIT_BIN_DIR) + "/bvh-report";
  fs::path out = fs::temp_directory_path() / ("bvhkit_scaling_" + std::to_string(::getpid()));
  std::string cmd = tool + " --scaling --scenes stanford_bunny --tiles 1,2 --methods lbvh,hploc --out " + out.string() +
                    " > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::vector<report::ScalingRow> rows = report::read_scaling(out.string());
  ASSERT_EQ(rows.size(), 2u * (2 + 3));
  for (const auto& r : rows) {
    EXPECT_EQ(r.triangles, r.tiles == 1 ? 69451 : 4 * 69451) << r.method;
    EXPECT_TRUE(r.valid) << r.method;
    EXPECT_GT(r.build_ms, 0) << r.method;
    EXPECT_GT(r.peak_bytes, r.method.rfind("embree", 0) == 0 ? 0 : 32.0 * r.triangles) << r.method;  // at least the triangle boxes
    EXPECT_GT(r.cost, 0) << r.method;
  }
  for (const char* f : {"scaling.csv", "scaling.md", "scaling_time.svg", "scaling_memory.svg"}) EXPECT_TRUE(fs::exists(out / f)) << f;
  fs::remove(out / "scaling_time.svg");
  EXPECT_EQ(std::system((tool + " --replot " + out.string() + " > /dev/null 2>&1").c_str()), 0);
  EXPECT_TRUE(fs::exists(out / "scaling_time.svg"));
  EXPECT_EQ(WEXITSTATUS(std::system((tool + " --scaling --tiles 0 --out " + out.string() + " > /dev/null 2>&1").c_str())), 2);
  EXPECT_EQ(WEXITSTATUS(std::system((tool + " --replot " + (out / "nothing").string() + " > /dev/null 2>&1").c_str())), 1);
  fs::remove_all(out);
}
