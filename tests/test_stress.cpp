// Numerical stress: scenes moved far from the origin and scaled over 12 orders of magnitude, tiny and
// degenerate triangles, 2^20 identical triangles, everything on one plane. Every tree must be valid and
// every hit must equal Embree's robust hit (disagreements judged by exact arithmetic).
#include <random>

#include <map>

#include "common.hpp"
#include "embree_trace.hpp"

using namespace bvhkit;

namespace {

// Rays from random points of the mesh's box in random directions, plus rays aimed at triangle centroids
// from outside (so most of them hit), with random tmax: long, short and infinite.
std::vector<Ray> stress_rays(const Mesh& m, std::size_t count, std::uint32_t seed) {
  float lo[3], hi[3];
  scenes::bounds(m, lo, hi);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
  std::vector<Ray> rays;
  float extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30f});
  for (std::size_t i = 0; i < count; ++i) {
    float o[3], dir[3];
    if (i % 2 && m.triangle_count()) {  // at a centroid from a point outside the box
      std::size_t t = rng() % m.triangle_count();
      float c[3] = {0, 0, 0};
      for (int k = 0; k < 3; ++k)
        for (int v = 0; v < 3; ++v) c[k] += m.positions[3 * m.indices[3 * t + v] + k] / 3.0f;
      for (int k = 0; k < 3; ++k) {
        o[k] = c[k] + d(rng) * extent * 2;
        dir[k] = c[k] - o[k];
      }
    } else {
      for (int k = 0; k < 3; ++k) {
        o[k] = lo[k] + u(rng) * (hi[k] - lo[k]);
        dir[k] = d(rng);
      }
      if (i % 7 == 0) dir[i % 3] = dir[(i + 1) % 3] = (i % 14 == 0) ? 0.0f : -0.0f;  // axis-parallel, signed zeros
    }
    float tmax = i % 3 == 0 ? INFINITY : i % 3 == 1 ? 1e30f : u(rng) * 2.0f;
    rays.push_back(Ray{{o[0], o[1], o[2]}, 0, {dir[0], dir[1], dir[2]}, tmax});
  }
  return rays;
}

void stress(const Mesh& m, const char* what_scene, std::size_t ray_count = 20000) {
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  std::vector<Ray> rays = stress_rays(m, ray_count, 17);
  embree::Scene reference(test::embree_device(), m, RTC_SCENE_FLAG_ROBUST);
  for (Method method : all_methods()) {
    const std::string what = std::string(what_scene) + ", " + method_name(method);
    SCOPED_TRACE(what);
    BuildOptions bo;
    bo.method = method;
    Bvh2 bvh = build(ctx, mesh, bo);
    HostBvh host = bvh.to_host();
    ValidateOptions vo;
    vo.allow_duplicate_references = method == Method::Sbvh;  // spatial splits: clipped parts
    Validation v = validate(host, m, vo);
    ASSERT_TRUE(v.ok) << v.error;
    double cost = sah_cost(host);
    EXPECT_TRUE(std::isfinite(cost)) << cost;
    std::map<std::uint32_t, WideBvh> wide;  // collapsed once per width, validated, traced in each layout
    for (std::uint32_t width : {4u, 8u}) {
      CollapseOptions co;
      co.width = width;
      wide[width] = collapse(ctx, bvh, co);
      HostBvh host_wide = wide[width].to_host();
      Validation wv = validate(host_wide, m, vo);
      ASSERT_TRUE(wv.ok) << width << " wide: " << wv.error;
      EXPECT_LE(sah_cost(host_wide), cost) << width << " wide";
    }
    for (const auto& traversal : test::every_traversal()) {
      TraceOptions o;
      o.layout = traversal.layout;
      Tracer tracer = traversal.width == 2 ? Tracer(ctx, bvh, mesh, o) : Tracer(ctx, wide[traversal.width], mesh, o);
      auto c = embree::agree(m, rays, tracer.trace(rays), reference.trace(rays), false);
      auto a = embree::agree(m, rays, tracer.trace(rays, Query::Any), reference.trace(rays, true, 0, true), true);
      ::testing::Test::RecordProperty(what + " " + traversal.name,
                                      std::to_string(c.mismatches()) + " closest / " + std::to_string(a.mismatches()) +
                                          " occlusion disagreements, " +
                                          std::to_string(c.reference_wrong + a.reference_wrong) + " Embree wrong, " +
                                          std::to_string(c.on_edge + a.on_edge) + " on an edge");
      EXPECT_EQ(c.ours_wrong, 0u) << traversal.name << " closest: " << c.mismatches() << " disagreements, " << c.reference_wrong
                                  << " Embree wrong, " << c.on_edge << " on an edge";
      EXPECT_EQ(a.ours_wrong, 0u) << traversal.name << " occlusion: " << a.mismatches() << " disagreements, " << a.reference_wrong
                                  << " Embree wrong, " << a.on_edge << " on an edge";
      for (const Hit& h : tracer.trace(rays))
        if (h.id != BVHKIT_INVALID) ASSERT_TRUE(std::isfinite(h.t) && std::isfinite(h.u) && std::isfinite(h.v));
    }
  }
}

Mesh base_scene() {
  Mesh m = scenes::random_triangles(20000, 0.03f, 21);
  scenes::append(m, scenes::sphere(64, 32, 0.5f, 0.5f, 0.5f, 0.3f));
  return m;
}

}  // namespace

TEST(Stress, FarFromTheOrigin) {
  for (float offset : {1e4f, 1e6f, 1e7f}) {
    Mesh m = base_scene();
    scenes::transform(m, 1.0f, offset, -offset, offset * 0.5f);
    stress(m, ("offset " + std::to_string(offset)).c_str());
  }
}

TEST(Stress, ScalesFromMicroToMega) {
  for (float scale : {1e-6f, 1e-3f, 1e3f, 1e6f}) {
    Mesh m = base_scene();
    scenes::transform(m, scale, 0, 0, 0);
    stress(m, ("scale " + std::to_string(scale)).c_str());
  }
}

TEST(Stress, TinyAndDegenerateTrianglesAmongNormalOnes) {
  Mesh m = scenes::random_triangles(20000, 1e-6f, 5);  // tiny
  scenes::append(m, scenes::random_triangles(5000, 0.05f, 6));
  std::uint32_t base = std::uint32_t(m.vertex_count());
  m.positions.insert(m.positions.end(), {0.3f, 0.3f, 0.3f, 0.6f, 0.6f, 0.6f, 0.9f, 0.9f, 0.9f, 0.2f, 0.7f, 0.4f});
  for (int i = 0; i < 300; ++i) {
    m.indices.insert(m.indices.end(), {base, base + 1, base + 2});      // collinear
    m.indices.insert(m.indices.end(), {base + 3, base + 3, base + 3});  // a point
    m.indices.insert(m.indices.end(), {base, base, base + 3});          // repeated vertex
  }
  stress(m, "tiny and degenerate");
}

TEST(Stress, AllOnOnePlane) {
  Mesh m = scenes::grid(150);
  scenes::append(m, scenes::grid(20, 30.5f, 3.25f));  // coplanar overlap
  stress(m, "one plane");
}

// Every distance equal: LBVH splits duplicates by index, PLOC's tie order pairs them up (a balanced tree
// in log n iterations, not one merge per iteration).
TEST(Stress, TwoToTheTwentyIdenticalTriangles) {
  Mesh m = scenes::identical_triangles(1u << 20);
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  for (Method method : all_methods()) {
    SCOPED_TRACE(method_name(method));
    BuildOptions bo;
    bo.method = method;
    Bvh2 bvh = build(ctx, mesh, bo);
    HostBvh host = bvh.to_host();
    ValidateOptions vo;
    vo.allow_duplicate_references = method == Method::Sbvh;  // equal costs may still clip some in two
    ASSERT_TRUE(validate(host, m, vo)) << validate(host, m, vo).error;
    EXPECT_LE(host.refs.size(), 2 * m.triangle_count());
    BvhStats st = statistics(host);
    EXPECT_LE(st.max_depth, 64u);  // a balanced tree, not a chain
    Tracer tracer(ctx, bvh, mesh);
    std::vector<Ray> rays = {Ray{{0.2f, 0.2f, 1}, 0, {0, 0, -1}, INFINITY}, Ray{{0.2f, 0.2f, 1}, 0, {0, 0, -1}, 0.5f}};
    auto hits = tracer.trace(rays);
    EXPECT_EQ(hits[0].t, 1.0f);
    EXPECT_EQ(hits[1].id, BVHKIT_INVALID);
    EXPECT_NE(tracer.trace(rays, Query::Any)[0].id, BVHKIT_INVALID);
  }
}
