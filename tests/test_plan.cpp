// The adaptive pipeline: the features on hand-made meshes, the model's choices at the extremes of the
// workload, Method::Auto end to end, and bad input.
#include "common.hpp"

using namespace bvhkit;

TEST(Plan, FeaturesOfHandMadeMeshes) {
  Mesh right;  // legs along x and y: box area 2, triangle area 1/2
  right.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  right.indices = {0, 1, 2};
  SceneFeatures f = measure_features(right);
  EXPECT_EQ(f.triangles, 1u);
  EXPECT_DOUBLE_EQ(f.box_overlap, 1.0);
  EXPECT_DOUBLE_EQ(f.oblong, 1.0);
  Mesh two = right;  // a second, far away copy: the scene box grows, the boxes' sum doubles
  scenes::append(two, [&] {
    Mesh m = right;
    scenes::transform(m, 1, 9, 0, 0);
    return m;
  }());
  f = measure_features(two);
  EXPECT_NEAR(f.box_overlap, 2 * 2.0 / (2 * 10 * 1), 1e-12);  // 2 boxes of area 2 over a 10 x 1 box
  Mesh grid = scenes::grid(200);  // 80000 triangles: sampled, still every box the same
  f = measure_features(grid);
  EXPECT_EQ(f.triangles, 80000u);
  EXPECT_NEAR(f.oblong, 1.0, 1e-6);
  EXPECT_EQ(measure_features(Mesh{}).triangles, 0u);
}

TEST(Plan, FewRaysTakeTheFastestBuildManyTheFastestTree) {
  Mesh m = scenes::random_triangles(20000, 0.05f);
  Plan few = plan_pipeline(m, 1), many = plan_pipeline(m, 1e15);
  auto fastest_build = std::min_element(few.candidates.begin(), few.candidates.end(),
                                        [](const PlanCandidate& a, const PlanCandidate& b) { return a.build_ms < b.build_ms; });
  auto fastest_trace = std::min_element(many.candidates.begin(), many.candidates.end(),
                                        [](const PlanCandidate& a, const PlanCandidate& b) { return a.trace_ms < b.trace_ms; });
  EXPECT_EQ(few.choice().name, fastest_build->name);
  EXPECT_EQ(many.choice().name, fastest_trace->name);
  EXPECT_NE(few.choice().name, many.choice().name);
  for (const Plan* p : {&few, &many}) {
    for (const PlanCandidate& c : p->candidates) {
      EXPECT_GE(c.total_ms(), p->choice().total_ms()) << c.name;
      EXPECT_NE(p->explanation().find(c.name), std::string::npos) << c.name;
    }
    EXPECT_NE(p->explanation().find("<- chosen"), std::string::npos);
  }
  // Every builder at every width and layout is weighed; the layouts are named as bvh-report names them.
  for (const char* layout : {"bvh2", "bvh4", "bvh8", "cbvh8"})
    EXPECT_EQ(std::count_if(few.candidates.begin(), few.candidates.end(),
                            [&](const PlanCandidate& c) { return c.layout() == layout; }),
              9)
        << layout;
  EXPECT_NE(few.explanation().find("cbvh8"), std::string::npos);
  for (double bad : {0.0, -1.0, double(NAN), double(INFINITY)}) EXPECT_THROW(plan_pipeline(m, bad), Error) << bad;
}

TEST(Plan, AutoBuildsThePlannedMethod) {
  Mesh m = scenes::random_triangles(5000, 0.05f);
  BuildOptions o;
  o.method = parse_method("auto");
  EXPECT_EQ(method_name(o.method), "auto");
  o.auto_rays = 1e6;
  BuildStats stats;
  HostBvh bvh = build(test::context(), m, o, &stats).to_host();
  Plan plan = plan_pipeline(m, 1e6);
  EXPECT_EQ(stats.auto_choice, plan.choice().name);
  EXPECT_EQ(stats.auto_width, plan.choice().width);
  EXPECT_EQ(stats.auto_compressed, plan.choice().compressed);
  EXPECT_NE(stats.auto_explanation.find("<- chosen"), std::string::npos);
  EXPECT_EQ(bvh.params.method, method_name(plan.choice().build.method));
  ValidateOptions vo;
  vo.allow_duplicate_references = true;
  EXPECT_TRUE(validate(bvh, m, vo).ok);
  // PRBVH under Auto stops by gain against cost, for the planned workload.
  o.auto_rays = 1e15;
  BuildStats many;
  build(test::context(), m, o, &many);
  EXPECT_EQ(many.auto_choice.rfind("prbvh", 0), 0u) << many.auto_choice;
  EXPECT_FALSE(many.optimizer_stop.empty());
  EXPECT_NE(many.optimizer_stop, "threshold");  // Auto weighs gains against their cost instead
  o.auto_rays = -5;
  EXPECT_NE(test::error_of([&] { build(test::context(), m, o); }).find("auto_rays"), std::string::npos);
}
