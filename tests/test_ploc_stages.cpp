// PLOC's clustering on the device against the plain host reference (reference::ploc): the same tree,
// node for node, for every radius, adaptive or not, with and without the one-work-group tail.
#include <functional>

#include "../lib/build/raw_tree.hpp"
#include "common.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

namespace {

Mesh ploc_mesh(std::uint32_t n) {
  Mesh m = scenes::random_triangles(n, 0.03f, 11);
  scenes::append(m, scenes::identical_triangles(n / 20 + 1));  // equal distances: the tie-break decides
  scenes::append(m, scenes::grid(8, 0.5f, 0.5f));               // flat boxes, zero-area merges
  return m;
}

struct Case {
  std::uint32_t triangles, radius;
  bool adaptive;
  std::uint32_t tail;
};

void expect_matches_reference(const Case& c) {
  SCOPED_TRACE("triangles " + std::to_string(c.triangles) + " radius " + std::to_string(c.radius) +
               (c.adaptive ? " adaptive" : "") + " tail " + std::to_string(c.tail));
  Context& ctx = test::context();
  Mesh mesh = c.triangles == 1 ? scenes::identical_triangles(1) : ploc_mesh(c.triangles);
  DeviceMesh dmesh(ctx, mesh);
  const std::uint32_t n = dmesh.triangle_count;
  BuildOptions o;
  o.method = Method::Ploc;
  o.ploc = {c.radius, c.adaptive, c.tail};
  detail::PhaseTimer timer(ctx, nullptr, false);
  detail::RawTree t;
  detail::morton_order(ctx, dmesh, t, timer);
  detail::ploc_clusters(ctx, n, o, t, timer);

  auto refs = t.refs.download();
  auto all_boxes = reference::triangle_boxes(mesh);
  std::vector<reference::Box> boxes;
  for (std::uint32_t r : refs) boxes.push_back(all_boxes[r]);
  auto expected = reference::ploc(boxes, c.radius, c.adaptive ? std::min(4 * c.radius, 256u) : c.radius);

  auto nodes = t.nodes.download();
  auto parents = t.parents.download();
  auto sizes = t.sizes.download();
  ASSERT_EQ(nodes.size(), 2 * n - 1);
  for (std::uint32_t k = 0; k < n; ++k) {
    const BvhNode& leaf = nodes[n - 1 + k];
    ASSERT_TRUE(is_leaf(leaf));
    ASSERT_EQ(leaf.left, k);
    ASSERT_EQ(leaf_count(leaf), 1u);
    ASSERT_EQ(sizes[n - 1 + k], 1u);
  }
  for (std::uint32_t p = 0; p + 1 < n; ++p) {
    const BvhNode& nd = nodes[p];
    ASSERT_FALSE(is_leaf(nd)) << "node " << p;
    ASSERT_EQ(nd.left, expected[p].first) << "node " << p;
    ASSERT_EQ(nd.right, expected[p].second) << "node " << p;
    ASSERT_EQ(parents[nd.left], p);
    ASSERT_EQ(parents[nd.right], p);
  }
  // From the root down: every node's box is its children's union and its size their sum.
  std::uint32_t root = t.root.download_one(0);
  ASSERT_LT(root, nodes.size());
  EXPECT_EQ(parents[root], BVHKIT_INVALID);
  std::function<std::uint32_t(std::uint32_t)> check = [&](std::uint32_t i) -> std::uint32_t {
    const BvhNode& nd = nodes[i];
    if (is_leaf(nd)) return 1;
    std::uint32_t size = check(nd.left) + check(nd.right);
    EXPECT_EQ(sizes[i], size) << "node " << i;
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(nd.lo[k], std::min(nodes[nd.left].lo[k], nodes[nd.right].lo[k])) << "node " << i;
      EXPECT_EQ(nd.hi[k], std::max(nodes[nd.left].hi[k], nodes[nd.right].hi[k])) << "node " << i;
    }
    return size;
  };
  EXPECT_EQ(check(root), n);
}

}  // namespace

TEST(PlocStages, ClusteringMatchesHostReference) {
  // (Each maximum radius and tail size is a program of its own: few combinations keep compilation short.)
  for (Case c : {Case{1, 16, false, 4096}, Case{2, 16, false, 4096}, Case{3, 1, false, 4096}, Case{500, 16, false, 0},
                 Case{500, 16, false, 4096}, Case{20000, 16, false, 4096}, Case{20000, 16, false, 0},
                 Case{20000, 1, false, 4096}, Case{20000, 5, true, 4096}, Case{20000, 100, false, 0}})
    expect_matches_reference(c);
}

TEST(PlocStages, TailDoesNotChangeTheTree) {
  Mesh mesh = ploc_mesh(30000);
  BuildOptions o;
  o.method = Method::Ploc;
  o.ploc.tail = 0;
  HostBvh without = test::build_host(mesh, o);
  o.ploc.tail = 4096;
  HostBvh with = test::build_host(mesh, o);
  ASSERT_EQ(without.nodes.size(), with.nodes.size());
  EXPECT_EQ(0, std::memcmp(without.nodes.data(), with.nodes.data(), with.nodes.size() * sizeof(BvhNode)));
  EXPECT_EQ(without.refs, with.refs);
}
