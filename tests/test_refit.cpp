// Refit (lib/refit/refit.cpp): the same topology over moved vertices, every box recomputed on the device,
// against a host refit of the same tree; the tree valid for the moved mesh; binary and wide trees, SBVH's
// duplicated references; hits on the moved mesh as exact as a build's; bad input.
#include <cmath>
#include <cstring>
#include <random>

#include "common.hpp"
#include "embree_trace.hpp"

using namespace bvhkit;

namespace {

// A deterministic deformation: stretched, sheared and wobbled (every vertex moves, the mesh stays valid).
Mesh moved(const Mesh& m) {
  Mesh out = m;
  for (std::size_t v = 0; v < out.vertex_count(); ++v) {
    float* p = &out.positions[3 * v];
    float x = p[0], y = p[1], z = p[2];
    p[0] = 1.5f * x + 0.3f * y + 0.05f * std::sin(7 * y);
    p[1] = y + 0.05f * std::cos(5 * z);
    p[2] = 0.8f * z - 0.2f * x + 2.0f;
  }
  return out;
}

// Rays from random points of the mesh's box in random directions.
std::vector<Ray> random_rays(const Mesh& m, std::size_t count, std::uint32_t seed) {
  float lo[3], hi[3];
  scenes::bounds(m, lo, hi);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
  std::vector<Ray> rays;
  for (std::size_t i = 0; i < count; ++i)
    rays.push_back(Ray{{lo[0] + u(rng) * (hi[0] - lo[0]), lo[1] + u(rng) * (hi[1] - lo[1]), lo[2] + u(rng) * (hi[2] - lo[2])}, 0,
                       {d(rng), d(rng), d(rng)}, INFINITY});
  return rays;
}

// The host reference: each node's box from its subtree, recursively (leaves from their triangles).
void host_refit(HostBvh& bvh, const Mesh& mesh, std::uint32_t i) {
  BvhNode& n = bvh.nodes[i];
  for (int k = 0; k < 3; ++k) n.lo[k] = INFINITY, n.hi[k] = -INFINITY;
  auto grow = [&](const float* lo, const float* hi) {
    for (int k = 0; k < 3; ++k) n.lo[k] = std::min(n.lo[k], lo[k]), n.hi[k] = std::max(n.hi[k], hi[k]);
  };
  if (is_leaf(n)) {
    for (std::uint32_t r = n.left; r < n.left + leaf_count(n); ++r)
      for (int v = 0; v < 3; ++v) {
        const float* p = &mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(bvh.refs[r]) + v])];
        grow(p, p);
      }
    return;
  }
  for (std::uint32_t k = 0; k < child_count(bvh.width, n); ++k) {
    std::uint32_t c = child_index(bvh.width, n, k);
    host_refit(bvh, mesh, c);
    grow(bvh.nodes[c].lo, bvh.nodes[c].hi);
  }
}

void expect_refit(const HostBvh& before, const HostBvh& after, const Mesh& moved_mesh, bool duplicates) {
  ASSERT_EQ(after.nodes.size(), before.nodes.size());
  EXPECT_EQ(after.refs, before.refs);
  HostBvh expect = before;
  host_refit(expect, moved_mesh, 0);
  for (std::size_t i = 0; i < after.nodes.size(); ++i) {
    ASSERT_EQ(after.nodes[i].left, before.nodes[i].left) << "node " << i;
    ASSERT_EQ(after.nodes[i].right, before.nodes[i].right) << "node " << i;
    ASSERT_EQ(std::memcmp(&after.nodes[i], &expect.nodes[i], sizeof(BvhNode)), 0) << "node " << i << "'s box";
  }
  ValidateOptions vo;
  vo.allow_duplicate_references = duplicates;
  Validation v = validate(after, moved_mesh, vo);
  EXPECT_TRUE(v.ok) << v.error;
}

}  // namespace

TEST(Refit, EveryBoxOfBinaryAndWideTreesAsTheHostRefitsIt) {
  Context& ctx = test::context();
  Mesh mesh = scenes::random_triangles(20000, 0.03f, 8);
  scenes::append(mesh, scenes::sphere(48, 24, 0.5f, 0.5f, 0.5f, 0.3f));
  const Mesh after = moved(mesh);
  DeviceMesh d_after(ctx, after);
  for (Method method : {Method::Lbvh, Method::Ploc, Method::Sbvh}) {
    SCOPED_TRACE(method_name(method));
    BuildOptions o;
    o.method = method;
    Bvh2 bvh = build(ctx, mesh, o);
    const bool duplicates = method == Method::Sbvh;
    for (std::uint32_t width : {2u, 4u, 8u}) {
      SCOPED_TRACE(width);
      if (width == 2) {
        Bvh2 copy = Bvh2::from_host(ctx, bvh.to_host());
        HostBvh before = copy.to_host();
        refit(ctx, copy, d_after);
        expect_refit(before, copy.to_host(), after, duplicates);
        // the refitted tree's hits on the moved mesh, as exact as a build's (judged against Embree robust)
        std::vector<Ray> rays = random_rays(after, 20000, 3);
        Tracer tracer(ctx, copy, d_after);
        embree::Scene reference(test::embree_device(), after, RTC_SCENE_FLAG_ROBUST);
        auto a = embree::agree(after, rays, tracer.trace(rays), reference.trace(rays), false);
        EXPECT_EQ(a.ours_wrong, 0u) << a.mismatches() << " disagreements";
      } else {
        CollapseOptions co;
        co.width = width;
        WideBvh wide = collapse(ctx, bvh, co);
        HostBvh before = wide.to_host();
        refit(ctx, wide, d_after);
        expect_refit(before, wide.to_host(), after, duplicates);
      }
    }
  }
}

TEST(Refit, SizesAndBadInput) {
  Context& ctx = test::context();
  Mesh one = scenes::identical_triangles(1);  // a tree that is one leaf
  Bvh2 leaf = build(ctx, one);
  Mesh shifted = one;
  for (float& x : shifted.positions) x += 10;
  refit(ctx, leaf, shifted);
  HostBvh h = leaf.to_host();
  EXPECT_TRUE(validate(h, shifted).ok) << validate(h, shifted).error;
  Mesh two = scenes::random_triangles(2, 0.1f, 1);
  EXPECT_NE(test::error_of([&] { refit(ctx, leaf, two); }).find("the mesh has 2 triangles, the tree was built for 1"),
            std::string::npos);
  // Bad vertices are named, as the build names them, with every read in bounds (the sanitizers and Oclgrind
  // check that).
  Mesh m = scenes::random_triangles(100, 0.1f);
  Bvh2 bvh = build(ctx, m);
  Mesh bad_index = m;
  bad_index.indices[150] = 1000000;
  EXPECT_NE(test::error_of([&] { refit(ctx, bvh, bad_index); }).find("refit: the mesh has a vertex index out of range"),
            std::string::npos);
  Mesh bad_vertex = m;
  bad_vertex.positions[31] = NAN;
  EXPECT_NE(test::error_of([&] { refit(ctx, bvh, bad_vertex); }).find("refit: the mesh has a non-finite vertex"),
            std::string::npos);
  refit(ctx, bvh, m);  // the tree is still usable once the mesh is good
  EXPECT_TRUE(validate(bvh.to_host(), m).ok);
}
