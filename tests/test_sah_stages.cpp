// The full-sweep SAH builder on the device against the plain recursive host reference
// (reference::full_sweep_sah): the same tree, node for node, and the same reference order.
#include "../lib/builders/raw_tree.hpp"
#include "common.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

TEST(SahStages, LevelsMatchRecursiveHostReference) {
  Context& ctx = test::context();
  for (std::uint32_t size : {1u, 2u, 3u, 100u, 20000u}) {
    SCOPED_TRACE("triangles " + std::to_string(size));
    Mesh mesh = test::sweep_test_mesh(size);
    DeviceMesh dmesh(ctx, mesh);
    const std::uint32_t n = dmesh.triangle_count;
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
    detail::RawTree t = detail::sah(ctx, in, BuildOptions{}, timer);
    reference::SahTree expected = reference::full_sweep_sah(reference::triangle_boxes(mesh));
    auto nodes = t.nodes.download();
    auto parents = t.parents.download();
    auto refs = t.refs.download();
    refs.resize(n);
    EXPECT_EQ(refs, expected.refs);
    for (std::uint32_t p = 0; p + 1 < n; ++p) {
      ASSERT_EQ(nodes[p].left, expected.children[p].first) << "node " << p;
      ASSERT_EQ(nodes[p].right, expected.children[p].second) << "node " << p;
      ASSERT_EQ(parents[nodes[p].left], p);
      ASSERT_EQ(parents[nodes[p].right], p);
    }
    for (std::uint32_t k = 0; k < n; ++k) {
      ASSERT_TRUE(is_leaf(nodes[n - 1 + k]));
      ASSERT_EQ(nodes[n - 1 + k].left, k);
    }
    EXPECT_EQ(parents[t.root.download_one(0)], BVHKIT_INVALID);
  }
}
