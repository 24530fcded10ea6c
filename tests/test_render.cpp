// The path tracer: a furnace whose radiance is known in closed form, repeatability, ray counts, and every
// shared scene rendered without NaN or Inf.
#include "common.hpp"

using namespace bvhkit;

namespace {

// Inside a closed, uniformly emitting (E) and reflecting (albedo a) sphere every surface point receives
// irradiance pi E, so a path with B vertices of next-event estimation sees E (1 + a + ... + a^B).
Scene furnace(float albedo, float emitted) {
  Scene s;
  s.mesh = scenes::sphere(48, 24, 0, 0, 0, 1.0f);
  s.materials.push_back(Material{"furnace", {albedo, albedo, albedo}, {emitted, emitted, emitted}});
  s.material_ids.assign(s.mesh.triangle_count(), 0);
  s.cameras.push_back(Camera{"inside", {0.1f, -0.2f, 0.05f}, {0, 0, -1}, {0, 1, 0}, 1.2f, 0});
  return s;
}

struct Rendered {
  Image image;
  RenderStats stats;
};

Rendered render_scene(const Scene& s, const RenderOptions& o) {
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, s.mesh);
  Bvh2 bvh = build(ctx, mesh);
  Tracer tracer(ctx, bvh, mesh);
  Rendered r;
  r.image = render(ctx, tracer, mesh, s, s.cameras.at(0), o, &r.stats);
  return r;
}

double mean(const Image& im) {
  double sum = 0;
  for (float v : im.rgb) sum += v;
  return sum / im.rgb.size();
}

}  // namespace

TEST(Render, FurnaceConvergesToItsClosedForm) {
  for (bool roulette : {false, true}) {
    RenderOptions o;
    o.width = 64;
    o.height = 48;
    o.samples = 16;
    o.bounces = 4;
    o.russian_roulette = roulette;
    Rendered r = render_scene(furnace(0.5f, 1.0f), o);
    double expected = 1 + 0.5 + 0.25 + 0.125 + 0.0625;
    // 49k paths: the mean's standard error is far below the 1 % asked for
    EXPECT_NEAR(mean(r.image), expected, 0.01 * expected) << (roulette ? "with" : "without") << " Russian roulette";
  }
}

TEST(Render, SameSeedSameImageAndCountsAddUp) {
  RenderOptions o;
  o.width = 40;
  o.height = 30;
  o.samples = 3;
  o.bounces = 3;
  o.shadow_rays = 2;
  Scene s = furnace(0.7f, 0.5f);
  s.lights.push_back(Light{Light::Type::Point, "point", {0.2f, 0.3f, -0.1f}, {0, 0, -1}, {1, 0.5f, 0.25f}, 2.0f});
  Rendered a = render_scene(s, o), b = render_scene(s, o);
  ASSERT_EQ(a.image.rgb.size(), 40u * 30u * 3u);
  EXPECT_EQ(0, std::memcmp(a.image.rgb.data(), b.image.rgb.data(), a.image.rgb.size() * sizeof(float)));
  o.seed = 2;
  Rendered c = render_scene(s, o);
  EXPECT_NE(0, std::memcmp(a.image.rgb.data(), c.image.rgb.data(), a.image.rgb.size() * sizeof(float)));
  EXPECT_EQ(a.stats.primary, 40u * 30u * 3u);
  // inside a closed sphere every path survives to the last vertex: bounces - 1 secondary rays each
  EXPECT_EQ(a.stats.secondary, a.stats.primary * 2);
  EXPECT_EQ(a.stats.shadow, 2 * (a.stats.primary + a.stats.secondary));
  EXPECT_GT(a.stats.render_ms, 0);
}

TEST(Render, BadOptionsAreErrors) {
  Scene s = furnace(0.5f, 1.0f);
  RenderOptions o;
  o.width = 0;
  EXPECT_NE(test::error_of([&] { render_scene(s, o); }).find("image size"), std::string::npos);
  o = {};
  o.samples = 0;
  EXPECT_NE(test::error_of([&] { render_scene(s, o); }).find("samples"), std::string::npos);
  // a scene mesh with an emissive triangle's index out of range (the device mesh, built from a good copy,
  // has the same triangle count): named, not read
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, s.mesh);
  Tracer tracer(ctx, build(ctx, mesh), mesh);
  Scene bad = s;
  bad.mesh.indices[10] = 1000000;
  o = {};
  EXPECT_NE(test::error_of([&] { render(ctx, tracer, mesh, bad, bad.cameras.at(0), o); })
                .find("render: emissive triangle 3 has a vertex index out of range"),
            std::string::npos);
}

class RenderScene : public ::testing::TestWithParam<int> {};

TEST_P(RenderScene, NoNanOrInf) {
  const auto& info = scenes::shared_scenes[GetParam()];
  Scene scene = load_scene(scene_dir() + "/" + info.file);
  RenderOptions o;
  o.width = 32;
  o.height = 24;
  o.samples = 1;
  o.bounces = 3;
  Rendered r = render_scene(scene, o);
  std::size_t bad = 0;
  for (float v : r.image.rgb) bad += !std::isfinite(v) || v < 0;
  EXPECT_EQ(bad, 0u) << info.file;
  EXPECT_GT(mean(r.image), 0) << info.file << ": a black image (no light reached the camera)";
}

INSTANTIATE_TEST_SUITE_P(All, RenderScene, ::testing::Range(0, scenes::shared_scene_count), test::scene_test_name);
