// ATRBVH's restructuring passes on the device against the plain host reference (reference::atrbvh_pass),
// pass by pass on the same LBVH: the same nodes, boxes, sizes and costs, bit for bit.
#include "../lib/builders/raw_tree.hpp"
#include "common.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

TEST(AtrbvhStages, PassesMatchHostReference) {
  Context& ctx = test::context();
  Mesh mesh = scenes::random_triangles(20000, 0.03f, 3);
  scenes::append(mesh, scenes::identical_triangles(500));
  scenes::append(mesh, scenes::grid(30, 0.5f, 0.5f));
  DeviceMesh dmesh(ctx, mesh);
  const std::uint32_t n = dmesh.triangle_count;
  for (std::uint32_t treelet : {3u, 9u, 16u}) {
    SCOPED_TRACE("treelet " + std::to_string(treelet));
    BuildOptions o;
    o.atrbvh = {treelet, 3};
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::RawTree t;
    detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
    Buffer<std::uint64_t> keys = detail::morton_order(ctx, in, t, timer);
    detail::hierarchy(ctx, keys, n, o, t);
    reference::RawTree expected{t.nodes.download(), t.parents.download(), t.sizes.download(), t.flags.download(),
                                t.costs.download(), t.root.download_one(0)};
    const float before = expected.costs[expected.root];
    detail::atrbvh_passes(ctx, n, o, t, timer);
    for (std::uint32_t k = 0, gamma = treelet; k < 3; ++k, gamma *= 2)
      reference::atrbvh_pass(expected, gamma, treelet, o.cost.ct, o.cost.ci, o.max_leaf_size);
    auto nodes = t.nodes.download();
    auto parents = t.parents.download();
    auto sizes = t.sizes.download();
    auto costs = t.costs.download();
    auto flags = t.flags.download();
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      ASSERT_EQ(nodes[i].left, expected.nodes[i].left) << "node " << i;
      ASSERT_EQ(nodes[i].right, expected.nodes[i].right) << "node " << i;
      ASSERT_EQ(parents[i], expected.parents[i]) << "node " << i;
      ASSERT_EQ(0, std::memcmp(nodes[i].lo, expected.nodes[i].lo, sizeof nodes[i].lo)) << "node " << i;
      ASSERT_EQ(0, std::memcmp(nodes[i].hi, expected.nodes[i].hi, sizeof nodes[i].hi)) << "node " << i;
      ASSERT_EQ(sizes[i], expected.sizes[i]) << "node " << i;
      ASSERT_EQ(costs[i], expected.costs[i]) << "node " << i;
      ASSERT_EQ(flags[i], expected.flags[i]) << "node " << i;
    }
    test::expect_consistent_raw_tree(nodes, sizes, expected.root, n);
    EXPECT_LT(costs[expected.root], before) << "restructuring should lower the cost of this scene";
  }
}
