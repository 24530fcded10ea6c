// Builders over boxes (build(boxes)): the same tree as from the triangles whose boxes they are, with every
// method that takes boxes; valid trees over primitives that are not triangles; refit of such a tree after
// its boxes move; and clear errors for what boxes cannot do (SBVH, auto) or bad boxes.
#include <random>

#include "common.hpp"

using namespace bvhkit;

namespace {

// The bounds of `count` spheres of varied radii (0.001 to 0.05) in the unit cube, a tenth of them points.
std::vector<Aabb> sphere_boxes(std::size_t count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1), r(0.001f, 0.05f);
  std::vector<Aabb> boxes(count);
  for (std::size_t i = 0; i < count; ++i) {
    float radius = i % 10 == 0 ? 0.0f : r(rng);
    for (int k = 0; k < 3; ++k) {
      float c = u(rng);
      boxes[i].lo[k] = c - radius;
      boxes[i].hi[k] = c + radius;
    }
  }
  return boxes;
}

std::vector<Method> box_methods() {
  std::vector<Method> out;
  for (Method m : all_methods())
    if (m != Method::Sbvh) out.push_back(m);
  return out;
}

}  // namespace

TEST(Boxes, TheSameTreeAsFromTheTrianglesWithEveryMethodButSbvh) {
  Context& ctx = test::context();
  Mesh mesh = scenes::random_triangles(12000, 0.03f, 5);
  scenes::append(mesh, scenes::identical_triangles(200));  // equal boxes, equal Morton codes
  scenes::append(mesh, scenes::grid(30, 0.2f, 0.2f));       // flat boxes
  const std::vector<Aabb> boxes = scenes::triangle_aabbs(mesh);
  for (Method method : box_methods()) {
    SCOPED_TRACE(method_name(method));
    BuildOptions o;
    o.method = method;
    HostBvh from_mesh = build(ctx, mesh, o).to_host();
    BuildStats stats;
    HostBvh from_boxes = build(ctx, boxes, o, &stats).to_host();
    EXPECT_GT(stats.build_ms, 0);
    ASSERT_EQ(from_boxes.nodes.size(), from_mesh.nodes.size());
    EXPECT_EQ(from_boxes.refs, from_mesh.refs);
    std::size_t differing = 0;
    for (std::size_t i = 0; i < from_mesh.nodes.size(); ++i)
      differing += std::memcmp(&from_boxes.nodes[i], &from_mesh.nodes[i], sizeof(BvhNode)) != 0;
    EXPECT_EQ(differing, 0u);
    EXPECT_EQ(from_boxes.triangle_count, boxes.size());
    Validation v = validate(from_boxes, boxes);
    EXPECT_TRUE(v.ok) << v.error;
  }
}

TEST(Boxes, ValidTreesOverSpheresWithEveryMethodButSbvh) {
  Context& ctx = test::context();
  const std::vector<Aabb> boxes = sphere_boxes(30000, 2);
  double lbvh_cost = 0;
  for (Method method : box_methods()) {
    SCOPED_TRACE(method_name(method));
    BuildOptions o;
    o.method = method;
    HostBvh h = build(ctx, boxes, o).to_host();
    Validation v = validate(h, boxes);
    ASSERT_TRUE(v.ok) << v.error;
    double cost = sah_cost(h);
    if (method == Method::Lbvh) lbvh_cost = cost;
    // The SAH-driven builders make better trees than the LBVH over boxes as over triangles.
    if (method == Method::Sah || method == Method::Ploc || method == Method::Prbvh) EXPECT_LT(cost, lbvh_cost);
  }
  // The check can fail: a box moved away from its leaf.
  HostBvh h = build(ctx, boxes).to_host();
  std::vector<Aabb> moved = boxes;
  moved[17].hi[0] += 2;
  Validation v = validate(h, moved);
  EXPECT_FALSE(v.ok);
  EXPECT_NE(v.error.find("does not enclose box 17"), std::string::npos) << v.error;
}

TEST(Boxes, RefitAfterTheBoxesMove) {
  Context& ctx = test::context();
  std::vector<Aabb> boxes = sphere_boxes(20000, 3);
  BuildOptions o;
  o.method = Method::Ploc;
  Bvh2 bvh = build(ctx, boxes, o);
  CollapseOptions co;
  co.width = 8;
  WideBvh wide = collapse(ctx, bvh, co);
  std::vector<Aabb> moved = boxes;
  for (std::size_t i = 0; i < moved.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      float d = 0.1f * std::sin(float(i) * 0.37f + float(k));
      moved[i].lo[k] += d;
      moved[i].hi[k] += d + (i % 3 == 0 ? 0.02f : 0.0f);  // some grow
    }
  EXPECT_FALSE(validate(bvh.to_host(), moved).ok);  // the old boxes do not hold the moved ones
  HostBvh before = bvh.to_host();
  refit(ctx, bvh, moved);
  refit(ctx, wide, moved);
  HostBvh after = bvh.to_host(), wide_after = wide.to_host();
  Validation v = validate(after, moved), w = validate(wide_after, moved);
  EXPECT_TRUE(v.ok) << v.error;
  EXPECT_TRUE(w.ok) << w.error;
  EXPECT_EQ(after.refs, before.refs);
  for (std::size_t i = 0; i < after.nodes.size(); ++i) {
    ASSERT_EQ(after.nodes[i].left, before.nodes[i].left);
    ASSERT_EQ(after.nodes[i].right, before.nodes[i].right);
  }
  // A leaf's box is exactly the union of its boxes.
  for (const BvhNode& n : after.nodes) {
    if (!is_leaf(n)) continue;
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (std::uint32_t r = n.left; r < n.left + leaf_count(n); ++r)
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], moved[after.refs[r]].lo[k]);
        hi[k] = std::max(hi[k], moved[after.refs[r]].hi[k]);
      }
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(n.lo[k], lo[k]);
      ASSERT_EQ(n.hi[k], hi[k]);
    }
  }
  moved.pop_back();
  EXPECT_NE(test::error_of([&] { refit(ctx, bvh, moved); }).find("the box list has 19999 boxes, the tree was built for 20000"),
            std::string::npos);
}

TEST(Boxes, WhatBoxesCannotDoIsAClearError) {
  Context& ctx = test::context();
  std::vector<Aabb> boxes = sphere_boxes(100, 4);
  BuildOptions o;
  o.method = Method::Sbvh;
  EXPECT_NE(test::error_of([&] { build(ctx, boxes, o); }).find("sbvh needs triangles"), std::string::npos);
  o.method = Method::Prbvh;
  o.prbvh.base = Method::Sbvh;
  EXPECT_NE(test::error_of([&] { build(ctx, boxes, o); }).find("sbvh needs triangles"), std::string::npos);
  o.method = Method::Auto;
  EXPECT_NE(test::error_of([&] { build(ctx, boxes, o); }).find("auto plans its pipeline from triangles"), std::string::npos);

  std::vector<Aabb> bad = boxes;
  bad[42].lo[1] = NAN;
  EXPECT_NE(test::error_of([&] { build(ctx, bad); }).find("box 42 is not finite"), std::string::npos);
  bad = boxes;
  bad[7].lo[2] = bad[7].hi[2] + 1;
  EXPECT_NE(test::error_of([&] { build(ctx, bad); }).find("box 7 has lo > hi on axis z"), std::string::npos);
  bad = boxes;
  bad[3].hi[0] = INFINITY;
  Bvh2 tree = build(ctx, boxes);
  EXPECT_NE(test::error_of([&] { refit(ctx, tree, bad); }).find("refit: box 3 is not finite"), std::string::npos);

  Bvh2 empty = build(ctx, std::vector<Aabb>{});
  EXPECT_EQ(empty.nodes.size(), 0u);
  EXPECT_TRUE(validate(empty.to_host(), std::vector<Aabb>{}).ok);
  // One box: a single leaf.
  HostBvh one = build(ctx, std::vector<Aabb>{boxes[0]}).to_host();
  ASSERT_EQ(one.nodes.size(), 1u);
  EXPECT_TRUE(validate(one, std::vector<Aabb>{boxes[0]}).ok);
}
