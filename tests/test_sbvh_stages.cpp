// The SBVH builder on the device against the plain recursive host reference (reference::sbvh), and the
// host reference itself against the full-sweep SAH and Embree HIGH. (Shared scenes: test_scenes.cpp.)
#include <random>

#include "../kernels/shared/clip.h"
#include "../lib/builders/raw_tree.hpp"
#include "common.hpp"
#include "embree_reference.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

namespace {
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
  detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
  d.raw = detail::sbvh(ctx, in, o, timer, &d.stats);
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

// The clipper (kernels/shared/clip.h, shared by the kernels and the host reference) against the exact part:
// on 200,000 slab clips of slivers at scales 1 to 1e6 and up to 2e6 from the origin, each part's box holds the
// box of the exact part (computed in long double) and is at most 1e-5 of the triangle's size larger.
TEST(SbvhStages, ClippedPartsHoldTheExactPart) {
  using real = long double;
  auto exact_box = [](const float* v, int axis, float lo, float hi, real* blo, real* bhi) {
    bool any = false;
    for (int k = 0; k < 3; ++k) blo[k] = INFINITY, bhi[k] = -INFINITY;
    auto grow = [&](const real* p) {
      any = true;
      for (int k = 0; k < 3; ++k) blo[k] = std::min(blo[k], p[k]), bhi[k] = std::max(bhi[k], p[k]);
    };
    for (int i = 0; i < 3; ++i) {  // the vertices inside, and each edge's crossings of the planes
      const float *a = v + 3 * i, *b = v + 3 * ((i + 1) % 3);
      if (a[axis] >= lo && a[axis] <= hi) {
        real p[3] = {a[0], a[1], a[2]};
        grow(p);
      }
      for (float plane : {lo, hi}) {
        if (!((a[axis] < plane && plane < b[axis]) || (b[axis] < plane && plane < a[axis]))) continue;
        real t = (real(plane) - a[axis]) / (real(b[axis]) - a[axis]), p[3];
        for (int k = 0; k < 3; ++k) p[k] = real(a[k]) + t * (real(b[k]) - a[k]);
        p[axis] = plane;
        grow(p);
      }
    }
    return any;
  };
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1, 1), f(0, 1);
  std::size_t clips = 0;
  for (int c = 0; c < 100000; ++c) {
    float scale = std::pow(10.0f, float(c % 7)), offset = float(c % 3) * 1e6f, v[9], box_lo[3], box_hi[3];
    for (int k = 0; k < 3; ++k) {
      v[k] = offset + scale * u(rng);
      v[3 + k] = v[k] + scale * u(rng);
      v[6 + k] = v[3 + k] + scale * 1e-4f * u(rng);  // a sliver
      box_lo[k] = std::min({v[k], v[3 + k], v[6 + k]});
      box_hi[k] = std::max({v[k], v[3 + k], v[6 + k]});
    }
    int axis = int(rng() % 3);
    float plane = box_lo[axis] + f(rng) * (box_hi[axis] - box_lo[axis]);
    for (int side = 0; side < 2; ++side) {
      float lo = side ? plane : -INFINITY, hi = side ? INFINITY : plane, out_lo[3], out_hi[3];
      real exact_lo[3], exact_hi[3];
      bool part = clip_triangle(v, axis, lo, hi, box_lo, box_hi, out_lo, out_hi) != 0;
      ASSERT_EQ(part, exact_box(v, axis, lo, hi, exact_lo, exact_hi)) << "clip " << c;
      if (!part) continue;
      ++clips;
      for (int k = 0; k < 3; ++k) {
        real noise = 1e-13L * (std::fabs(exact_lo[k]) + std::fabs(exact_hi[k]));  // long double's own rounding
        ASSERT_LE(out_lo[k], exact_lo[k] + noise) << "clip " << c << " axis " << k;
        ASSERT_GE(out_hi[k], exact_hi[k] - noise) << "clip " << c << " axis " << k;
        real loose = 1e-5L * (scale + std::fabs(exact_lo[k]));
        ASSERT_GE(out_lo[k], exact_lo[k] - loose) << "clip " << c << " axis " << k;
        ASSERT_LE(out_hi[k], exact_hi[k] + loose) << "clip " << c << " axis " << k;
      }
    }
  }
  EXPECT_GT(clips, 190000u);
}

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
    detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
    detail::RawTree sah = detail::sah(ctx, in, BuildOptions{}, timer);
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

// With spatial splits (and the host reference's bins, 128 in every node): a consistent raw tree of
// single-reference leaves whose boxes are parts of their triangles, a leaf per reference, duplicates within
// the budget, and a cost within 1 % of the host reference's (the device decides each straddler against the
// split's boxes at once and keeps clipped parts in their parent's order, the reference does both one by one).
TEST(SbvhStages, SpatialSplitsNearHostReference) {
  Mesh slivers = test::crossing_slivers(400), random = scenes::random_triangles(5000, 0.2f, 3);
  Mesh far = slivers;
  scenes::transform(far, 1.0f, 3.0e6f, -1.0e6f, 2.5e6f);
  SbvhOptions host_bins;
  host_bins.bins_per_reference = 0;
  for (const Mesh* mesh : {&slivers, &random, &far}) {
    const std::uint32_t n = std::uint32_t(mesh->triangle_count());
    DeviceSbvh d = device_sbvh(*mesh, host_bins);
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
    o.sbvh = host_bins;
    HostBvh bvh = test::build_host(*mesh, o);
    ValidateOptions dup;
    dup.allow_duplicate_references = true;
    Validation v = validate(bvh, *mesh, dup);
    ASSERT_TRUE(v.ok) << v.error;
    reference::SbvhTree s = reference::sbvh(*mesh, 128, 1e-5f, 48, host_bins.spatial_bias);
    double expected = reference::collapsed_cost(s);
    EXPECT_NEAR(sah_cost(bvh), expected, 0.01 * expected) << "device references " << r << ", host " << s.raw.refs.size();
    std::printf("SBVH: %u triangles, device %u references, %u splits, cost %.4f; host %zu references, %zu splits, %.4f\n",
                n, r, d.stats.spatial_splits, sah_cost(bvh), s.raw.refs.size(), s.spatial_splits, expected);
  }
}

// The spatial bias: a spatial split is taken where it costs less than bias x the object split. A bias
// above 1 takes more of them than 1 does (not monotonically: earlier splits use up the budget), the device
// tree follows the host reference with the same bias, and the levels and the subtrees still agree bit for
// bit (SubtreesBuildTheLevelsTree runs the default, 1.05).
TEST(SbvhStages, SpatialBiasTakesMoreSpatialSplitsAsTheHostReference) {
  Mesh mesh = scenes::random_triangles(5000, 0.2f, 3);
  std::uint32_t unbiased_splits = 0, unbiased_refs = 0;
  for (float bias : {1.0f, 1.05f, 1.2f}) {
    SbvhOptions o;
    o.bins_per_reference = 0;  // the host reference's bins
    o.spatial_bias = bias;
    DeviceSbvh d = device_sbvh(mesh, o);
    if (bias == 1.0f) {
      unbiased_splits = d.stats.spatial_splits;
      unbiased_refs = d.stats.references;
      EXPECT_GT(unbiased_splits, 0u);
    } else {
      EXPECT_GT(d.stats.spatial_splits, unbiased_splits) << "bias " << bias;
      EXPECT_GT(d.stats.references, unbiased_refs) << "bias " << bias;
    }
    BuildOptions b;
    b.method = Method::Sbvh;
    b.sbvh = o;
    HostBvh bvh = test::build_host(mesh, b);
    ValidateOptions dup;
    dup.allow_duplicate_references = true;
    Validation v = validate(bvh, mesh, dup);
    ASSERT_TRUE(v.ok) << v.error;
    reference::SbvhTree s = reference::sbvh(mesh, 128, o.alpha, o.max_depth, bias);
    double expected = reference::collapsed_cost(s);
    EXPECT_NEAR(sah_cost(bvh), expected, 0.01 * expected) << "bias " << bias;
    std::printf("bias %.2f: %u spatial splits, %u references, cost %.4f (host reference %.4f)\n", bias,
                d.stats.spatial_splits, d.stats.references, sah_cost(bvh), expected);
  }
  SbvhOptions bad;
  bad.spatial_bias = 3.0f;
  BuildOptions b;
  b.method = Method::Sbvh;
  b.sbvh = bad;
  EXPECT_THROW(test::build_host(mesh, b), Error);
}

// Subtrees built in one work-item each (SbvhOptions::subtree_size) give the levels' tree bit for bit: its
// nodes, reference order, clipped boxes and counts, whether they take over at the root, at depth 0 of a
// mesh too small for the levels, or at many depths (small thresholds hand over small segments level by
// level, next to larger ones that stay), with spatial splits, far from the origin and without them.
TEST(SbvhStages, SubtreesBuildTheLevelsTree) {
  Mesh slivers = test::crossing_slivers(400), random = scenes::random_triangles(20000, 0.2f, 5);
  Mesh far = slivers, sphere = scenes::sphere(128, 64);
  scenes::transform(far, 1.0f, 3.0e6f, -1.0e6f, 2.5e6f);
  for (const Mesh* mesh : {&slivers, &random, &far, &sphere}) {
    for (std::uint32_t max_depth : {48u, 0u}) {
      SbvhOptions levels;
      levels.subtree_size = 1;  // levels only
      levels.max_depth = max_depth;
      const DeviceSbvh want = device_sbvh(*mesh, levels);
      for (std::uint32_t subtree : {9u, 64u, 1000u, 0u, 1u << 20}) {
        SCOPED_TRACE("triangles " + std::to_string(mesh->triangle_count()) + ", max_depth " +
                     std::to_string(max_depth) + ", subtree " + std::to_string(subtree));
        SbvhOptions o = levels;
        o.subtree_size = subtree;
        const DeviceSbvh got = device_sbvh(*mesh, o);
        ASSERT_EQ(got.stats.references, want.stats.references);
        EXPECT_EQ(got.stats.spatial_splits, want.stats.spatial_splits);
        EXPECT_EQ(got.stats.spatial_axes_skipped, want.stats.spatial_axes_skipped);
        EXPECT_EQ(got.refs, want.refs);
        EXPECT_EQ(got.parents, want.parents);
        ASSERT_EQ(got.nodes.size(), want.nodes.size());
        for (std::size_t i = 0; i < want.nodes.size(); ++i) {
          ASSERT_EQ(got.nodes[i].left, want.nodes[i].left) << "node " << i;
          ASSERT_EQ(got.nodes[i].right, want.nodes[i].right) << "node " << i;
        }
        for (std::size_t p = 0; p < want.lo.size(); ++p)
          for (int k = 0; k < 3; ++k) {
            ASSERT_EQ(got.lo[p].s[k], want.lo[p].s[k]) << "position " << p;
            ASSERT_EQ(got.hi[p].s[k], want.hi[p].s[k]) << "position " << p;
          }
      }
      if (max_depth > 0) EXPECT_GT(want.stats.spatial_splits, 0u);
    }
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
  Mesh thin = test::crossing_slivers(400);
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
