// The adaptive pipeline: the enclosure on meshes whose solid angles are known, the model's choices at the
// extremes of the workload and inside or outside, Method::Auto end to end, and bad input.
#include <set>

#include "common.hpp"

using namespace bvhkit;

TEST(Plan, EnclosureCountsTheSurfacesAroundTheViewpoints) {
  // A closed surface around the viewpoint covers every direction once; two nested ones twice, also far
  // from the origin.
  Mesh sphere = scenes::sphere(32, 16);
  EXPECT_NEAR(measure_features(sphere, {{0, 0, 0}}).enclosure, 1.0, 1e-9);
  Mesh nested = scenes::sphere(32, 16, 1e5f, 1e5f, 1e5f, 1);
  scenes::append(nested, scenes::sphere(24, 12, 1e5f, 1e5f, 1e5f, 2));
  EXPECT_NEAR(measure_features(nested, {{1e5f, 1e5f, 1e5f}}).enclosure, 2.0, 1e-3);
  // From far outside: the rays that hit cross it twice, 2 pi r^2 / d^2 / (4 pi) = 1 / (2 d^2).
  EXPECT_NEAR(measure_features(sphere, {{1000, 0, 0}}).enclosure, 0.5e-6, 0.05e-6);
  // The mean over viewpoints; none means from outside.
  EXPECT_NEAR(measure_features(sphere, {{0, 0, 0}, {1000, 0, 0}}).enclosure, 0.5, 1e-6);
  EXPECT_EQ(measure_features(sphere).enclosure, 0.0);
  EXPECT_EQ(measure_features(sphere).triangles, sphere.triangle_count());
  // 80000 triangles, sampled: a 200 x 200 square seen from 100 above its centre spans 4 asin(1/2) = 2 pi / 3.
  Mesh grid = scenes::grid(200);
  SceneFeatures f = measure_features(grid, {{100, 100, 100}});
  EXPECT_EQ(f.triangles, 80000u);
  EXPECT_NEAR(f.enclosure, 1.0 / 6, 0.01 / 6);
  EXPECT_EQ(measure_features(Mesh{}, {{0, 0, 0}}).enclosure, 0.0);
  EXPECT_NE(test::error_of([&] { measure_features(sphere, {{0, float(NAN), 0}}); }).find("viewpoint"), std::string::npos);
}

TEST(Plan, InteriorsTraceSlowerAndFavourBetterTrees) {
  Mesh room = scenes::sphere(32, 16);  // seen from inside
  scenes::append(room, scenes::random_triangles(20000, 0.05f));
  bool better_somewhere = false;
  for (double rays = 1e4; rays <= 1e10; rays *= 10) {
    Plan outside = plan_pipeline(room, rays), inside = plan_pipeline(room, rays, {{0, 0, 0}});
    EXPECT_GT(inside.features.enclosure, 0.9);
    EXPECT_GT(inside.choice().trace_ms, outside.choice().trace_ms) << rays;
    // Tracing weighs more inside: never a cheaper build there, and somewhere a dearer one.
    EXPECT_GE(inside.choice().build_ms, outside.choice().build_ms) << rays;
    better_somewhere |= inside.choice().build_ms > outside.choice().build_ms;
    for (std::size_t i = 0; i < inside.candidates.size(); ++i)
      EXPECT_EQ(inside.candidates[i].build_ms, outside.candidates[i].build_ms) << inside.candidates[i].name;
  }
  EXPECT_TRUE(better_somewhere);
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
    for (const PlanCandidate& c : p->candidates) EXPECT_NE(p->explanation().find(c.name), std::string::npos) << c.name;
    EXPECT_NE(p->explanation().find("<- chosen"), std::string::npos);
  }
  // The model checked from its parts, not from its own choice: build estimates do not depend on the rays,
  // trace estimates are proportional to them, and at every workload in between the choice is the candidate
  // with the least build + rays x (trace time of one ray) as this test adds them up.
  ASSERT_EQ(few.candidates.size(), many.candidates.size());
  for (std::size_t i = 0; i < few.candidates.size(); ++i) {
    const PlanCandidate &a = few.candidates[i], &b = many.candidates[i];
    ASSERT_EQ(a.name + a.layout(), b.name + b.layout());
    EXPECT_EQ(a.build_ms, b.build_ms) << a.name << " " << a.layout();
    EXPECT_GT(a.trace_ms, 0.0) << a.name << " " << a.layout();
    EXPECT_NEAR(b.trace_ms / a.trace_ms, 1e15, 1e6) << a.name << " " << a.layout();
  }
  std::set<std::string> chosen;
  for (double rays : {1e2, 1e4, 1e6, 1e8, 1e10, 1e12}) {
    std::size_t least = 0;
    for (std::size_t i = 1; i < few.candidates.size(); ++i) {
      auto total = [&](const PlanCandidate& c) { return c.build_ms + rays * c.trace_ms; };
      if (total(few.candidates[i]) < total(few.candidates[least])) least = i;
    }
    const Plan plan = plan_pipeline(m, rays);
    const PlanCandidate& c = plan.choice();
    EXPECT_EQ(c.name + " " + c.layout(), few.candidates[least].name + " " + few.candidates[least].layout()) << rays << " rays";
    chosen.insert(c.name + " " + c.layout());
  }
  EXPECT_GE(chosen.size(), 3u);  // the choice moves along the workload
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
  // PRBVH under Auto stops by gain against cost, for the planned workload: a huge one seen from inside,
  // where the optimised spatial-split tree traces fastest.
  o.auto_rays = 1e15;
  o.auto_viewpoints = {{0.5f, 0.5f, 0.5f}};
  ASSERT_EQ(plan_pipeline(m, o.auto_rays, o.auto_viewpoints).choice().name, "prbvh_s")
      << plan_pipeline(m, o.auto_rays, o.auto_viewpoints).explanation();
  BuildStats many;
  build(test::context(), m, o, &many);
  EXPECT_EQ(many.auto_choice, "prbvh_s");
  EXPECT_FALSE(many.optimizer_stop.empty());
  EXPECT_NE(many.optimizer_stop, "threshold");  // Auto weighs gains against their cost instead
  o.auto_rays = -5;
  EXPECT_NE(test::error_of([&] { build(test::context(), m, o); }).find("auto_rays"), std::string::npos);
}
