// The agglomerative builders' clustering on the device against the plain host references: PLOC
// (reference::ploc) for every radius, adaptive or not, with and without the one-work-group tail, and
// H-PLOC (reference::hploc) for several radii and list sizes. The same tree, node for node.
#include "../lib/builders/raw_tree.hpp"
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

// The triangles' boxes in the tree's reference order.
std::vector<reference::Box> sorted_boxes(const Mesh& mesh, const detail::RawTree& t) {
  auto all = reference::triangle_boxes(mesh);
  std::vector<reference::Box> boxes;
  for (std::uint32_t r : t.refs.download()) boxes.push_back(all[r]);
  return boxes;
}

struct Case {
  std::uint32_t triangles, radius;
  bool adaptive;
  std::uint32_t tail;
};

// The raw tree against the reference's children of every interior node; boxes and sizes from the root.
void expect_tree(const detail::RawTree& t, std::uint32_t n,
                 const std::vector<std::pair<std::uint32_t, std::uint32_t>>& expected) {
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
  std::uint32_t root = t.root.download_one(0);
  EXPECT_EQ(parents[root], BVHKIT_INVALID);
  test::expect_consistent_raw_tree(nodes, sizes, root, n);
}

void expect_ploc_matches_reference(const Case& c) {
  SCOPED_TRACE("triangles " + std::to_string(c.triangles) + " radius " + std::to_string(c.radius) +
               (c.adaptive ? " adaptive" : "") + " tail " + std::to_string(c.tail));
  Context& ctx = test::context();
  Mesh mesh = c.triangles == 1 ? scenes::identical_triangles(1) : ploc_mesh(c.triangles);
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions o;
  o.ploc = {c.radius, c.adaptive, c.tail};
  detail::PhaseTimer timer(ctx, nullptr, false);
  detail::RawTree t;
  detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
  detail::morton_order(ctx, in, t, timer);
  detail::ploc_clusters(ctx, dmesh.triangle_count, o, t, timer);
  expect_tree(t, dmesh.triangle_count,
              reference::ploc(sorted_boxes(mesh, t), c.radius, c.adaptive ? std::min(4 * c.radius, 256u) : c.radius));
}

void expect_hploc_matches_reference(std::uint32_t triangles, std::uint32_t radius, std::uint32_t max_clusters) {
  SCOPED_TRACE("triangles " + std::to_string(triangles) + " radius " + std::to_string(radius) + " max clusters " +
               std::to_string(max_clusters));
  Context& ctx = test::context();
  Mesh mesh = triangles == 1 ? scenes::identical_triangles(1) : ploc_mesh(triangles);
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions o;
  o.hploc = {radius, max_clusters};
  detail::PhaseTimer timer(ctx, nullptr, false);
  detail::RawTree t;
  detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
  Buffer<std::uint64_t> keys = detail::morton_order(ctx, in, t, timer);
  detail::hploc_clusters(ctx, keys, dmesh.triangle_count, o, t, timer);
  expect_tree(t, dmesh.triangle_count, reference::hploc(keys.download(), sorted_boxes(mesh, t), radius, max_clusters));
}

}  // namespace

TEST(PlocStages, ClusteringMatchesHostReference) {
  // (Each maximum radius and tail size is a program of its own: few combinations keep compilation short.)
  for (Case c : {Case{1, 16, false, 4096}, Case{2, 16, false, 4096}, Case{3, 1, false, 4096}, Case{500, 16, false, 0},
                 Case{500, 16, false, 4096}, Case{20000, 16, false, 4096}, Case{20000, 16, false, 0},
                 Case{20000, 1, false, 4096}, Case{20000, 5, true, 4096}, Case{20000, 100, false, 0}})
    expect_ploc_matches_reference(c);
}

TEST(HplocStages, ClusteringMatchesHostReference) {
  for (std::uint32_t n : {1u, 2u, 3u, 40u, 20000u}) expect_hploc_matches_reference(n, 8, 16);
  expect_hploc_matches_reference(20000, 3, 4);
  expect_hploc_matches_reference(20000, 16, 32);
  expect_hploc_matches_reference(5000, 1, 2);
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
