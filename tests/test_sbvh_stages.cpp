// The SBVH builder on the device against the plain recursive host reference (reference::sbvh), and the
// host reference itself against the full-sweep SAH and Embree HIGH. (Shared scenes: test_scenes.cpp.)
#include "../lib/build/raw_tree.hpp"
#include "common.hpp"
#include "embree_reference.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

namespace {
// Long thin diagonal triangles crossing each other: where spatial splits pay off.
Mesh crossing_slivers(int count) {
  Mesh m;
  for (int i = 0; i < count; ++i) {
    float x = float(i % 20), y = float(i / 20), z = float(i % 7) * 0.1f;
    std::uint32_t b = std::uint32_t(m.vertex_count());
    m.positions.insert(m.positions.end(), {x, y, z, x + 15, y + 12, z + 0.05f, x + 0.1f, y, z + 0.3f});
    m.indices.insert(m.indices.end(), {b, b + 1, b + 2});
  }
  return m;
}

struct DeviceSbvh {
  detail::RawTree raw;
  BuildStats stats;
  std::vector<BvhNode> nodes;
  std::vector<std::uint32_t> refs, parents;
  std::vector<cl_float4> lo, hi;  // by reference position
};
DeviceSbvh device_sbvh(const Mesh& mesh, const SbvhOptions& sbvh = {}) {
  Context& ctx = test::context();
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions o;
  o.method = Method::Sbvh;
  o.sbvh = sbvh;
  detail::PhaseTimer timer(ctx, nullptr, false);
  DeviceSbvh d;
  d.raw = detail::sbvh(ctx, dmesh, o, timer, &d.stats);
  const std::uint32_t r = d.stats.references;
  d.nodes = d.raw.nodes.download();
  d.parents = d.raw.parents.download();
  d.refs = d.raw.refs.download();
  d.lo = d.raw.prim_lo.download();
  d.hi = d.raw.prim_hi.download();
  d.refs.resize(r);
  d.lo.resize(r);
  d.hi.resize(r);
  return d;
}
}  // namespace

// With spatial splits off (max_depth 0, or an alpha no overlap reaches) the levels, the final numbering
// and the small segments' finish give the full-sweep SAH's raw tree, node for node.
TEST(SbvhStages, WithoutSpatialSplitsIsTheFullSweepSah) {
  Context& ctx = test::context();
  for (std::uint32_t size : {1u, 2u, 9u, 100u, 20000u}) {
    SCOPED_TRACE("triangles " + std::to_string(size));
    Mesh mesh = test::sweep_test_mesh(size);
    DeviceMesh dmesh(ctx, mesh);
    const std::uint32_t n = dmesh.triangle_count;
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::RawTree sah = detail::sah(ctx, dmesh, BuildOptions{}, timer);
    auto sah_nodes = sah.nodes.download();
    auto sah_refs = sah.refs.download();
    sah_refs.resize(n);
    for (SbvhOptions o : {SbvhOptions{128, 1e-5f, 0}, SbvhOptions{128, 1e30f, 48}}) {
      DeviceSbvh d = device_sbvh(mesh, o);
      ASSERT_EQ(d.stats.references, n);
      EXPECT_EQ(d.stats.spatial_splits, 0u);
      EXPECT_EQ(d.refs, sah_refs);
      for (std::uint32_t p = 0; p + 1 < n; ++p) {
        ASSERT_EQ(d.nodes[p].left, sah_nodes[p].left) << "node " << p;
        ASSERT_EQ(d.nodes[p].right, sah_nodes[p].right) << "node " << p;
      }
      EXPECT_EQ(d.raw.root.download_one(0), sah.root.download_one(0));
    }
  }
}

// With spatial splits: a consistent raw tree of single-reference leaves whose boxes are parts of their
// triangles, a leaf per reference, duplicates within the budget, and a cost within 1 % of the host
// reference's (the device decides each straddler against the split's boxes at once and keeps clipped
// parts in their parent's order, the reference does both one by one).
TEST(SbvhStages, SpatialSplitsNearHostReference) {
  Mesh slivers = crossing_slivers(400), random = scenes::random_triangles(5000, 0.2f, 3);
  Mesh far = slivers;
  scenes::transform(far, 1.0f, 3.0e6f, -1.0e6f, 2.5e6f);
  for (const Mesh* mesh : {&slivers, &random, &far}) {
    const std::uint32_t n = std::uint32_t(mesh->triangle_count());
    DeviceSbvh d = device_sbvh(*mesh);
    const std::uint32_t r = d.stats.references;
    EXPECT_GT(d.stats.spatial_splits, 0u);
    EXPECT_GT(r, n);
    EXPECT_LE(r, 2 * n);
    // parents and children agree, every reference position is one leaf
    std::vector<int> leaf_of(r, 0);
    for (std::uint32_t i = 0; i < 2 * r - 1; ++i) {
      const BvhNode& nd = d.nodes[i];
      if (is_leaf(nd)) {
        ASSERT_EQ(leaf_count(nd), 1u);
        ++leaf_of[nd.left];
      } else {
        ASSERT_EQ(d.parents[nd.left], i);
        ASSERT_EQ(d.parents[nd.right], i);
      }
    }
    for (std::uint32_t p = 0; p < r; ++p) ASSERT_EQ(leaf_of[p], 1) << "position " << p;
    // each reference's box is a part of its triangle's, and every triangle is referenced
    auto boxes = reference::triangle_boxes(*mesh);
    std::vector<int> referenced(n, 0);
    for (std::uint32_t p = 0; p < r; ++p) {
      const reference::Box& b = boxes[d.refs[p]];
      ++referenced[d.refs[p]];
      for (int k = 0; k < 3; ++k) {
        ASSERT_LE(d.lo[p].s[k], d.hi[p].s[k]) << "position " << p;
        ASSERT_GE(d.lo[p].s[k], b.lo[k]);
        ASSERT_LE(d.hi[p].s[k], b.hi[k]);
      }
    }
    for (std::uint32_t t = 0; t < n; ++t) ASSERT_GE(referenced[t], 1) << "triangle " << t;
    // the final tree is valid and near the host reference
    BuildOptions o;
    o.method = Method::Sbvh;
    HostBvh bvh = test::build_host(*mesh, o);
    ValidateOptions dup;
    dup.allow_duplicate_references = true;
    Validation v = validate(bvh, *mesh, dup);
    ASSERT_TRUE(v.ok) << v.error;
    reference::SbvhTree s = reference::sbvh(*mesh, 128, 1e-5f, 48);
    double expected = reference::collapsed_cost(s);
    EXPECT_NEAR(sah_cost(bvh), expected, 0.01 * expected) << "device references " << r << ", host " << s.raw.refs.size();
    std::printf("SBVH: %u triangles, device %u references, %u splits, cost %.4f; host %zu references, %zu splits, %.4f\n",
                n, r, d.stats.spatial_splits, sah_cost(bvh), s.raw.refs.size(), s.spatial_splits, expected);
  }
}

// On small triangles (a tessellated sphere) the whole-box bound rules out spatial splits on many node
// axes before any clipping, and the tree is still valid.
TEST(SbvhStages, BoundSkipsBinningOnSmallTriangles) {
  Mesh sphere = scenes::sphere(128, 64);
  DeviceSbvh d = device_sbvh(sphere);
  EXPECT_GT(d.stats.spatial_axes_skipped, 100u);
  BuildOptions o;
  o.method = Method::Sbvh;
  HostBvh bvh = test::build_host(sphere, o);
  ValidateOptions dup;
  dup.allow_duplicate_references = true;
  EXPECT_TRUE(validate(bvh, sphere, dup).ok);
}

// The host SBVH that the device SBVH is held to: valid with duplicated references, never above the
// full-sweep SAH's cost, and near Embree HIGH's clipped-split tree.
TEST(SbvhReference, ValidNotAboveSahNearEmbreeHigh) {
  Mesh thin = crossing_slivers(400);
  for (const Mesh* mesh : std::vector<const Mesh*>{&thin, &test::shared_mesh("stanford_bunny.glb")}) {
    reference::SbvhTree s = reference::sbvh(*mesh);
    ValidateOptions dup;
    dup.allow_duplicate_references = true;
    Validation v = validate(s.raw, *mesh, dup);
    ASSERT_TRUE(v.ok) << v.error;
    // every reference's box lies inside its triangle's box
    auto boxes = reference::triangle_boxes(*mesh);
    for (std::size_t p = 0; p < s.raw.refs.size(); ++p)
      for (int k = 0; k < 3; ++k) {
        ASSERT_GE(s.ref_boxes[p].lo[k], boxes[s.raw.refs[p]].lo[k]);
        ASSERT_LE(s.ref_boxes[p].hi[k], boxes[s.raw.refs[p]].hi[k]);
      }
    double sbvh_cost = reference::collapsed_cost(s);
    HostBvh sah = test::build_host(*mesh, [] {
      BuildOptions o;
      o.method = Method::Sah;
      return o;
    }());
    HostBvh high = embree::build_bvh(test::embree_device(), *mesh, embree::Quality::High, 8, CostModel{});
    EXPECT_LE(sbvh_cost, sah_cost(sah) * 1.0001) << "SBVH " << sbvh_cost << " vs SAH " << sah_cost(sah);
    EXPECT_LE(sbvh_cost, sah_cost(high) * 1.05) << "SBVH " << sbvh_cost << " vs Embree HIGH " << sah_cost(high);
    std::printf("SBVH reference: %zu triangles, %zu references, %zu spatial splits, cost %.3f (SAH %.3f, Embree HIGH %.3f)\n",
                mesh->triangle_count(), s.raw.refs.size(), s.spatial_splits, sbvh_cost, sah_cost(sah), sah_cost(high));
  }
}
