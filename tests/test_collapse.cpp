// The optimal collapse to wide BVHs against host references: the DP's cost equals the host DP's bit for
// bit, the emitted tree realises it, it is never above a greedy collapse and equals an exhaustive search on
// small trees; every collapsed tree is valid.
#include "common.hpp"
#include "reference/reference.hpp"

namespace bvhkit::test {
namespace {

struct Collapsed {
  HostBvh tree;
  CollapseStats stats;
};

Collapsed collapse_host(const HostBvh& binary, const CollapseOptions& options) {
  Collapsed c;
  Bvh2 b = Bvh2::from_host(context(), binary);
  c.tree = collapse(context(), b, options, &c.stats).to_host();
  return c;
}

// A binary tree whose leaves all hold one reference (max_leaf_size 1), so the DP has room to choose.
HostBvh binary_tree(const Mesh& mesh, Method method, std::uint32_t max_leaf) {
  BuildOptions o;
  o.method = method;
  o.max_leaf_size = max_leaf;
  return build_host(mesh, o);
}

TEST(Collapse, DpCostEqualsHostReferenceAndTreeRealisesIt) {
  for (std::uint32_t seed : {1u, 2u, 3u})
    for (Method method : {Method::Lbvh, Method::Sah})
      for (std::uint32_t binary_leaf : {1u, 4u})
        for (std::uint32_t width : {4u, 8u})
          for (std::uint32_t multiple : {1u, 4u, width}) {
            Mesh mesh = scenes::random_triangles(300 * seed, 0.05f, seed);
            HostBvh binary = binary_tree(mesh, method, binary_leaf);
            CollapseOptions o;
            o.width = width;
            o.max_leaf_size = 8;
            o.leaf_cost_multiple = multiple;
            Collapsed c = collapse_host(binary, o);
            std::string what = method_name(method) + " seed " + std::to_string(seed) + " width " +
                               std::to_string(width) + " leaf " + std::to_string(binary_leaf) +
                               " leaf cost multiple " + std::to_string(multiple);
            ASSERT_TRUE(validate(c.tree, mesh)) << what << ": " << validate(c.tree, mesh).error;
            EXPECT_EQ(c.tree.width, width);
            EXPECT_EQ(float(c.stats.dp_cost), reference::collapse_dp_cost(binary, width, 8, multiple)) << what;
            if (multiple == 1) EXPECT_NEAR(sah_cost(c.tree), c.stats.dp_cost, 1e-5 * c.stats.dp_cost) << what;
            EXPECT_LE(sah_cost(c.tree), sah_cost(binary) * (1 + 1e-6)) << what;
            for (const BvhNode& n : c.tree.nodes)
              if (is_leaf(n)) EXPECT_LE(leaf_count(n), 8u) << what;
          }
}

TEST(Collapse, NeverAboveGreedyAndEqualToExhaustiveSearchOnSmallTrees) {
  for (std::uint32_t seed = 1; seed <= 12; ++seed)
    for (std::uint32_t width : {4u, 8u}) {
      Mesh mesh = scenes::random_triangles(6 + seed, 0.3f, seed);
      HostBvh binary = binary_tree(mesh, Method::Lbvh, 1);
      CollapseOptions o;
      o.width = width;
      o.max_leaf_size = 4;
      Collapsed c = collapse_host(binary, o);
      std::string what = "seed " + std::to_string(seed) + " width " + std::to_string(width);
      ASSERT_TRUE(validate(c.tree, mesh)) << what << ": " << validate(c.tree, mesh).error;
      double exhaustive = reference::exhaustive_collapse_cost(binary, width, 4);
      EXPECT_NEAR(sah_cost(c.tree), exhaustive, 1e-5 * exhaustive) << what;
      HostBvh greedy = reference::greedy_collapse(binary, width);
      ASSERT_TRUE(validate(greedy, mesh)) << what << ": " << validate(greedy, mesh).error;
      EXPECT_LE(sah_cost(c.tree), sah_cost(greedy) * (1 + 1e-6)) << what;
    }
}

TEST(Collapse, SharedSceneNotAboveGreedyNorBinary) {
  const Mesh& mesh = shared_mesh("stanford_bunny.glb");
  HostBvh binary = binary_tree(mesh, Method::Ploc, 8);
  for (std::uint32_t width : {4u, 8u}) {
    CollapseOptions o;
    o.width = width;
    Collapsed c = collapse_host(binary, o);
    ASSERT_TRUE(validate(c.tree, mesh)) << validate(c.tree, mesh).error;
    EXPECT_LE(sah_cost(c.tree), sah_cost(reference::greedy_collapse(binary, width)));
    EXPECT_LT(sah_cost(c.tree), sah_cost(binary));
    EXPECT_EQ(c.tree.refs.size(), binary.refs.size());
  }
}

// References duplicated by spatial splits (a triangle in several leaves) stay duplicated, each occurrence
// reachable once.
TEST(Collapse, KeepsDuplicatedReferences) {
  Mesh mesh = scenes::random_triangles(64, 0.1f, 7);
  HostBvh binary = binary_tree(mesh, Method::Lbvh, 2);
  // Grow the first leaf by a copy of a triangle from another leaf, enlarging the boxes on its path.
  std::vector<std::vector<std::uint32_t>> leaf_refs(binary.nodes.size());
  for (std::size_t i = 0; i < binary.nodes.size(); ++i)
    if (is_leaf(binary.nodes[i]))
      leaf_refs[i].assign(binary.refs.begin() + binary.nodes[i].left,
                          binary.refs.begin() + binary.nodes[i].left + leaf_count(binary.nodes[i]));
  std::uint32_t first_leaf = 0;
  while (!is_leaf(binary.nodes[first_leaf])) first_leaf = binary.nodes[first_leaf].left;
  if (leaf_refs[first_leaf].size() > 1) leaf_refs[first_leaf].pop_back();  // keep the leaf within 2
  std::uint32_t copied = binary.refs.back();
  leaf_refs[first_leaf].push_back(copied);
  binary.refs.clear();
  for (std::size_t i = 0; i < binary.nodes.size(); ++i)
    if (is_leaf(binary.nodes[i])) {
      binary.nodes[i].left = std::uint32_t(binary.refs.size());
      binary.nodes[i].right = BVHKIT_LEAF_BIT | std::uint32_t(leaf_refs[i].size());
      binary.refs.insert(binary.refs.end(), leaf_refs[i].begin(), leaf_refs[i].end());
    }
  std::function<reference::Box(std::uint32_t)> refit = [&](std::uint32_t i) {
    BvhNode& n = binary.nodes[i];
    reference::Box b{{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
    auto grow = [&](const reference::Box& x) {
      for (int k = 0; k < 3; ++k) b.lo[k] = std::min(b.lo[k], x.lo[k]), b.hi[k] = std::max(b.hi[k], x.hi[k]);
    };
    if (is_leaf(n)) {
      auto boxes = reference::triangle_boxes(mesh);
      for (std::uint32_t r = n.left; r < n.left + leaf_count(n); ++r) grow(boxes[binary.refs[r]]);
    } else {
      grow(refit(n.left));
      grow(refit(n.right));
    }
    std::copy(b.lo, b.lo + 3, n.lo);
    std::copy(b.hi, b.hi + 3, n.hi);
    return b;
  };
  refit(0);
  ValidateOptions dup{true};
  ASSERT_TRUE(validate(binary, mesh, dup)) << validate(binary, mesh, dup).error;
  for (std::uint32_t width : {4u, 8u}) {
    CollapseOptions o;
    o.width = width;
    o.max_leaf_size = 4;
    HostBvh wide = collapse_host(binary, o).tree;
    EXPECT_TRUE(validate(wide, mesh, dup)) << validate(wide, mesh, dup).error;
    EXPECT_EQ(wide.refs.size(), binary.refs.size());
    EXPECT_EQ(std::count(wide.refs.begin(), wide.refs.end(), copied), 2);
  }
}

TEST(Collapse, EdgeCases) {
  for (std::uint32_t width : {4u, 8u}) {
    CollapseOptions o;
    o.width = width;
    // no triangles
    HostBvh empty = collapse_host(binary_tree(Mesh{}, Method::Lbvh, 8), o).tree;
    EXPECT_TRUE(empty.nodes.empty());
    // one triangle: the root is a leaf
    Mesh one = scenes::random_triangles(1, 1.0f, 3);
    HostBvh single = collapse_host(binary_tree(one, Method::Lbvh, 8), o).tree;
    ASSERT_EQ(single.nodes.size(), 1u);
    EXPECT_TRUE(validate(single, one));
    // a binary tree of single-reference leaves that the collapse turns back into one leaf
    Mesh few = scenes::random_triangles(5, 0.5f, 4);
    HostBvh few_wide = collapse_host(binary_tree(few, Method::Lbvh, 1), o).tree;
    EXPECT_TRUE(validate(few_wide, few)) << validate(few_wide, few).error;
    // identical triangles, degenerate triangles on a line (a zero-area root: every node counts with area
    // 1) and geometry far from the origin
    Mesh line;
    for (std::uint32_t i = 0; i < 50; ++i) {
      line.positions.insert(line.positions.end(), {float(i), 0, 0, float(i) + 0.5f, 0, 0, float(i) + 1, 0, 0});
      line.indices.insert(line.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
    }
    for (Mesh m : {scenes::identical_triangles(200), line, scenes::grid(20, 1e7f, -3e7f)}) {
      HostBvh binary = binary_tree(m, Method::Lbvh, 1);
      Collapsed c = collapse_host(binary, o);
      EXPECT_TRUE(validate(c.tree, m)) << validate(c.tree, m).error;
      EXPECT_TRUE(std::isfinite(c.stats.dp_cost));
      EXPECT_NEAR(sah_cost(c.tree), c.stats.dp_cost, 1e-4 * c.stats.dp_cost);
    }
  }
}

TEST(Collapse, BadOptionsAreErrors) {
  Mesh mesh = scenes::random_triangles(100, 0.1f, 5);
  Bvh2 binary = build(context(), mesh);  // leaves of up to 8
  CollapseOptions o;
  o.width = 3;
  EXPECT_NE(error_of([&] { collapse(context(), binary, o); }).find("width must be 4 or 8"), std::string::npos);
  o.width = 4;
  o.compressed = true;
  EXPECT_NE(error_of([&] { collapse(context(), binary, o); }).find("compressed layout is 8 wide"), std::string::npos);
  o = {};
  o.max_leaf_size = 33;
  EXPECT_NE(error_of([&] { collapse(context(), binary, o); }).find("max_leaf_size"), std::string::npos);
  BuildOptions big;
  big.max_leaf_size = 16;
  big.cost.ci = 0.01f;  // leaves as large as allowed
  Bvh2 big_leaves = build(context(), mesh, big);
  o = {};
  o.max_leaf_size = 2;
  EXPECT_NE(error_of([&] { collapse(context(), big_leaves, o); }).find("leaf of more than 2 references"),
            std::string::npos);
}

}  // namespace
}  // namespace bvhkit::test
