// Each LBVH stage on the device against its host reference.
#include <algorithm>
#include <numeric>

#include "../lib/build/raw_tree.hpp"
#include "../lib/primitives/primitives.hpp"
#include "common.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

namespace {

Mesh stage_mesh() {
  Mesh m = scenes::random_triangles(20000, 0.02f, 7);
  scenes::append(m, scenes::identical_triangles(300));  // duplicate Morton codes
  scenes::append(m, scenes::grid(40, 0.25f, 0.25f));      // flat, axis-aligned boxes
  return m;
}

struct Stages {
  Mesh mesh = stage_mesh();
  DeviceMesh dmesh{test::context(), mesh};
  Buffer<cl_float4> lo, hi, bounds;
  Stages() { detail::triangle_boxes(test::context(), dmesh, lo, hi, bounds); }
};

}  // namespace

TEST(LbvhStages, TriangleBoxesAndCentreBounds) {
  Stages s;
  auto expect = reference::triangle_boxes(s.mesh);
  auto lo = s.lo.download(), hi = s.hi.download();
  ASSERT_EQ(lo.size(), expect.size());
  float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t t = 0; t < expect.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(lo[t].s[k], expect[t].lo[k]) << "triangle " << t;
      ASSERT_EQ(hi[t].s[k], expect[t].hi[k]) << "triangle " << t;
      float c = 0.5f * (expect[t].lo[k] + expect[t].hi[k]);
      clo[k] = std::min(clo[k], c);
      chi[k] = std::max(chi[k], c);
    }
  auto b = s.bounds.download();
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(b[0].s[k], clo[k]);
    EXPECT_EQ(b[1].s[k], chi[k]);
  }
}

TEST(LbvhStages, MortonCodesMatchBitByBitReference) {
  Stages s;
  Buffer<std::uint64_t> keys;
  Buffer<std::uint32_t> values;
  std::uint32_t n = s.dmesh.triangle_count;
  detail::morton_codes(test::context(), s.lo, s.hi, n, s.bounds, keys, values);
  auto boxes = reference::triangle_boxes(s.mesh);
  auto b = s.bounds.download();
  float lo[3] = {b[0].s[0], b[0].s[1], b[0].s[2]}, hi[3] = {b[1].s[0], b[1].s[1], b[1].s[2]};
  auto got = keys.download();
  auto ids = values.download();
  for (std::uint32_t t = 0; t < n; ++t) {
    float c[3];
    for (int k = 0; k < 3; ++k) c[k] = 0.5f * (boxes[t].lo[k] + boxes[t].hi[k]);
    ASSERT_EQ(got[t], reference::morton_code(c, lo, hi)) << "triangle " << t;
    ASSERT_EQ(ids[t], t);
    ASSERT_LT(got[t], 1ull << 60);
  }
}

// Keys with long runs of duplicates and a few distinct values: the tree must split duplicates by index.
TEST(LbvhStages, HierarchyMatchesRadixTreeReference) {
  for (std::uint32_t n : {2u, 3u, 17u, 1000u, 40000u}) {
    std::vector<std::uint64_t> keys(n);
    for (std::uint32_t i = 0; i < n; ++i) keys[i] = (std::uint64_t(i) / 7) * 0x1234567ull;  // sorted, runs of 7
    Buffer<std::uint64_t> dkeys(test::context(), keys);
    detail::RawTree tree;
    detail::karras_hierarchy(test::context(), dkeys, n, tree);
    auto nodes = tree.nodes.download();
    auto parents = tree.parents.download();
    // The device tree's leaf range of every node, by walking down from the root.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> range(nodes.size());
    std::function<void(std::uint32_t)> walk = [&](std::uint32_t i) {
      const BvhNode& nd = nodes[i];
      if (is_leaf(nd)) {
        range[i] = {nd.left, nd.left};
        return;
      }
      ASSERT_EQ(parents[nd.left], i);
      ASSERT_EQ(parents[nd.right], i);
      walk(nd.left);
      walk(nd.right);
      ASSERT_EQ(range[nd.left].second + 1, range[nd.right].first);
      range[i] = {range[nd.left].first, range[nd.right].second};
    };
    walk(0);
    EXPECT_EQ(range[0].first, 0u);
    EXPECT_EQ(range[0].second, n - 1);
    // Every reference split appears as a device node with the same children ranges.
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> device_split;
    for (std::uint32_t i = 0; i + 1 < n; ++i) device_split[range[i]] = range[nodes[i].left].second;
    std::size_t count = 0;
    reference::radix_tree(keys, 0, n - 1, [&](std::uint32_t first, std::uint32_t last, std::uint32_t split) {
      ++count;
      auto it = device_split.find({first, last});
      ASSERT_NE(it, device_split.end()) << "n=" << n << " range [" << first << "," << last << "] missing";
      EXPECT_EQ(it->second, split) << "n=" << n << " range [" << first << "," << last << "]";
    });
    EXPECT_EQ(count, n - 1);
  }
}

TEST(LbvhStages, LeafCollapseMatchesHostReference) {
  Mesh mesh = stage_mesh();
  auto boxes = reference::triangle_boxes(mesh);
  for (std::uint32_t max_leaf : {1u, 4u, 8u, 16u}) {
    for (CostModel cost : {CostModel{3, 2}, CostModel{1, 8}, CostModel{5, 1}}) {
      DeviceMesh dmesh(test::context(), mesh);
      detail::PhaseTimer timer(test::context(), nullptr, false);
      detail::RawTree raw = detail::lbvh(test::context(), dmesh, timer);
      HostBvh raw_host;
      raw_host.nodes = raw.nodes.download();
      raw_host.refs = raw.refs.download();
      BuildOptions options;
      options.max_leaf_size = max_leaf;
      options.cost = cost;
      Bvh2 bvh = detail::collapse_leaves(test::context(), raw, dmesh.triangle_count, options, timer);
      HostBvh host = bvh.to_host();
      auto expect = reference::collapse_leaves(raw_host, boxes, cost.ct, cost.ci, max_leaf);
      EXPECT_EQ(reference::leaf_sets(host), expect.leaves) << "max_leaf " << max_leaf << " ct " << cost.ct;
      // The device's raw boxes (after bottom_up) are the reference's: the collapsed root box is exact.
      ASSERT_TRUE(validate(host, mesh)) << validate(host, mesh).error;
      for (const auto& node : host.nodes)
        if (is_leaf(node)) ASSERT_LE(leaf_count(node), max_leaf);
    }
  }
}
