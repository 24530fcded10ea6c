// Each LBVH stage on the device against its host reference.
#include <algorithm>
#include <numeric>
#include <random>

#include "../lib/boxes.hpp"
#include "../lib/builders/raw_tree.hpp"
#include "../lib/algorithms/algorithms.hpp"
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
  detail::Primitives in = detail::triangle_primitives(test::context(), dmesh);
  Buffer<cl_float4>&lo = in.lo, &hi = in.hi, &bounds = in.centre_bounds;
  Buffer<std::uint32_t>& errors = in.errors;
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
  EXPECT_EQ(s.errors.download_one(0), 0u);
  EXPECT_NO_THROW(detail::throw_input_errors(s.errors, "build"));
}

TEST(LbvhStages, MortonCodesMatchBitByBitReference) {
  Stages s;
  auto boxes = reference::triangle_boxes(s.mesh);
  auto b = s.bounds.download();
  float lo[3] = {b[0].s[0], b[0].s[1], b[0].s[2]}, hi[3] = {b[1].s[0], b[1].s[1], b[1].s[2]};
  std::size_t cube_differs = 0;  // triangles whose code differs between the two grids (the bounds are not a cube)
  // Both grids; the whole mesh (its count 4 past a multiple of 8) and prefixes around the kernel's groups of eight.
  for (auto cells : {detail::MortonCells::Cube, detail::MortonCells::CentreBounds})
    for (std::uint32_t n : {s.dmesh.triangle_count, 1u, 7u, 8u, 9u, 17u}) {
      const bool cube = cells == detail::MortonCells::Cube;
      Buffer<std::uint64_t> keys, order;
      detail::morton_codes(test::context(), s.lo, s.hi, n, s.bounds, cells, keys, order);
      auto got = keys.download();
      auto words = order.download();
      for (std::uint32_t t = 0; t < n; ++t) {
        float c[3];
        for (int k = 0; k < 3; ++k) c[k] = 0.5f * (boxes[t].lo[k] + boxes[t].hi[k]);
        ASSERT_EQ(got[t], reference::morton_code(c, lo, hi, cube)) << "triangle " << t << " of " << n << ", cube " << cube;
        ASSERT_LT(got[t], 1ull << 60);
        ASSERT_EQ(words[t], (got[t] >> 28) << 32 | t) << "triangle " << t << " of " << n;
        if (cube && n == s.dmesh.triangle_count) cube_differs += got[t] != reference::morton_code(c, lo, hi, false);
      }
    }
  EXPECT_GT(cube_differs, s.dmesh.triangle_count / 2);
}

// The Morton sort (four passes over the codes' high bits, then the runs of equal high bits) against a stable
// sort by the whole codes: random codes, codes that share their high bits in short runs with random low
// bits (and equal codes among them: sorted by insertion), one run of 300 (heapsort), every centre in one
// cell (a run longer than the kernel sorts: the whole-code radix sort), every code equal.
TEST(LbvhStages, MortonSortIsTheStableSortByTheWholeCode) {
  struct Case {
    const char* name;
    std::uint32_t n;
    std::uint64_t high_mask, low_mask;  // the code: (random & high_mask) << 28 | (random & low_mask)
    std::uint32_t long_run;             // this many leading triangles share one high part (0: none)
  };
  for (Case c : {Case{"random", 50000, (1ull << 32) - 1, (1ull << 28) - 1, 0},
                 Case{"short runs", 50000, 4095, 7, 0}, Case{"a long run", 20000, 4095, 255, 300},
                 Case{"one cell", 70000, 0, (1ull << 28) - 1, 0}, Case{"all equal", 5000, 0, 0, 0}, Case{"one", 1, 5, 5, 0}, Case{"two", 2, 0, 3, 0}}) {
    SCOPED_TRACE(c.name);
    std::mt19937_64 rng(c.n);
    std::vector<std::uint64_t> keys(c.n), order(c.n);
    for (std::uint32_t t = 0; t < c.n; ++t) {
      std::uint64_t high = t < c.long_run ? 77 : rng() & c.high_mask;
      keys[t] = high << 28 | (rng() & c.low_mask);
      order[t] = (keys[t] >> 28) << 32 | t;
    }
    Context& ctx = test::context();
    Buffer<std::uint64_t> dkeys(ctx, keys), dorder(ctx, order), sorted;
    Buffer<std::uint32_t> refs;
    detail::morton_sort(ctx, dkeys, dorder, c.n, sorted, refs);
    std::vector<std::uint32_t> expect(c.n);
    std::iota(expect.begin(), expect.end(), 0u);
    std::stable_sort(expect.begin(), expect.end(), [&](auto a, auto b) { return keys[a] < keys[b]; });
    auto got_refs = refs.download();
    auto got_keys = sorted.download();
    for (std::uint32_t i = 0; i < c.n; ++i) {
      ASSERT_EQ(got_refs[i], expect[i]) << "at " << i;
      ASSERT_EQ(got_keys[i], keys[expect[i]]) << "at " << i;
    }
  }
}

// Keys with long runs of duplicates and a few distinct values: the tree must split duplicates by index.
// The bottom-up pass must also give every node the union box and the reference count of its range.
TEST(LbvhStages, HierarchyMatchesRadixTreeReference) {
  for (std::uint32_t n : {1u, 2u, 3u, 17u, 1000u, 40000u}) {
    std::vector<std::uint64_t> keys(n);
    std::vector<cl_float4> lo(n), hi(n);
    std::vector<std::uint32_t> refs(n);
    for (std::uint32_t i = 0; i < n; ++i) {
      keys[i] = (std::uint64_t(i) / 7) * 0x1234567ull;  // sorted, runs of 7
      refs[i] = (i * 7919u) % n;                         // a permutation
      float x = float(refs[i]);
      lo[refs[i]] = {{x, -x, 0, 0}};
      hi[refs[i]] = {{x + 1, 1, x * 0.5f + 1, 0}};
    }
    if (n > 1) ASSERT_NE(refs[1], refs[0]);
    detail::RawTree tree;
    tree.refs = Buffer<std::uint32_t>(test::context(), refs);
    tree.prim_lo = Buffer<cl_float4>(test::context(), lo);
    tree.prim_hi = Buffer<cl_float4>(test::context(), hi);
    Buffer<std::uint64_t> dkeys(test::context(), keys);
    detail::hierarchy(test::context(), dkeys, n, BuildOptions{}, tree);
    auto nodes = tree.nodes.download();
    auto parents = tree.parents.download();
    auto sizes = tree.sizes.download();
    std::uint32_t root = tree.root.download_one(0);
    ASSERT_EQ(parents[root], BVHKIT_INVALID);
    // The device tree's leaf range of every node, by walking down from the root; boxes are the unions.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> range(nodes.size());
    std::function<void(std::uint32_t)> walk = [&](std::uint32_t i) {
      const BvhNode& nd = nodes[i];
      if (is_leaf(nd)) {
        range[i] = {nd.left, nd.left};
        ASSERT_EQ(i, n - 1 + nd.left);
        ASSERT_EQ(nd.lo[0], lo[refs[nd.left]].s[0]);
        ASSERT_EQ(nd.hi[2], hi[refs[nd.left]].s[2]);
        return;
      }
      ASSERT_EQ(parents[nd.left], i);
      ASSERT_EQ(parents[nd.right], i);
      walk(nd.left);
      walk(nd.right);
      ASSERT_EQ(range[nd.left].second + 1, range[nd.right].first);
      range[i] = {range[nd.left].first, range[nd.right].second};
      ASSERT_EQ(sizes[i], range[i].second - range[i].first + 1);
      for (int k = 0; k < 3; ++k) {
        ASSERT_EQ(nd.lo[k], std::min(nodes[nd.left].lo[k], nodes[nd.right].lo[k]));
        ASSERT_EQ(nd.hi[k], std::max(nodes[nd.left].hi[k], nodes[nd.right].hi[k]));
      }
    };
    walk(root);
    EXPECT_EQ(range[root].first, 0u);
    EXPECT_EQ(range[root].second, n - 1);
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
      BuildOptions options;
      options.max_leaf_size = max_leaf;
      options.cost = cost;
      detail::Primitives in = detail::triangle_primitives(test::context(), dmesh);
      detail::RawTree raw = detail::lbvh(test::context(), in, options, timer);
      HostBvh raw_host;
      raw_host.nodes = raw.nodes.download();
      raw_host.refs = raw.refs.download();
      std::uint32_t root = raw.root.download_one(0);
      // The generic path (collapse_leaves' own bottom-up pass, used by builders that do not fuse it) on
      // the same raw tree, its boxes and costs recomputed from scratch.
      detail::RawTree generic;
      generic.nodes = Buffer<BvhNode>(test::context(), raw_host.nodes);
      generic.parents = Buffer<std::uint32_t>(test::context(), raw.parents.download());
      generic.root = Buffer<std::uint32_t>(test::context(), std::vector<std::uint32_t>{root});
      generic.refs = Buffer<std::uint32_t>(test::context(), raw_host.refs);
      std::vector<std::uint32_t> leaves(dmesh.triangle_count);
      std::iota(leaves.begin(), leaves.end(), dmesh.triangle_count - 1);
      generic.leaves = Buffer<std::uint32_t>(test::context(), leaves);
      generic.prim_lo = std::move(raw.prim_lo);
      generic.prim_hi = std::move(raw.prim_hi);
      generic.node_count = raw.node_count;
      generic.leaf_count = raw.leaf_count;
      // LBVH's own path keeps the sorted references (leaves_in_order); the generic one gathers each leaf's.
      raw.leaves_in_order = true;
      Bvh2 bvh = detail::collapse_leaves(test::context(), raw, dmesh.triangle_count, options, timer);
      Bvh2 bvh_generic = detail::collapse_leaves(test::context(), generic, dmesh.triangle_count, options, timer);
      HostBvh host = bvh.to_host();
      auto expect = reference::collapse_leaves(raw_host, root, boxes, cost.ct, cost.ci, max_leaf);
      EXPECT_EQ(reference::leaf_sets(host), expect.leaves) << "max_leaf " << max_leaf << " ct " << cost.ct;
      HostBvh host_generic = bvh_generic.to_host();
      EXPECT_EQ(reference::leaf_sets(host_generic), expect.leaves) << "max_leaf " << max_leaf << " ct " << cost.ct;
      EXPECT_EQ(host.refs, raw_host.refs);  // kept as sorted
      // The same nodes; leaves differ only in where their references start.
      ASSERT_EQ(host_generic.nodes.size(), host.nodes.size());
      for (std::size_t k = 0; k < host.nodes.size(); ++k) {
        BvhNode a = host.nodes[k], g = host_generic.nodes[k];
        if (is_leaf(a)) a.left = g.left = 0;
        ASSERT_EQ(0, std::memcmp(&a, &g, sizeof(BvhNode))) << "node " << k;
      }
      ASSERT_TRUE(validate(host, mesh)) << validate(host, mesh).error;
      ASSERT_TRUE(validate(host_generic, mesh)) << validate(host_generic, mesh).error;
      for (const auto& node : host.nodes)
        if (is_leaf(node)) ASSERT_LE(leaf_count(node), max_leaf);
    }
  }
}

// HLBVH's rebuild of the levels above the clusters, on the LBVH raw tree, against reference::hlbvh_top;
// the subtrees below the clusters stay the LBVH's.
TEST(HlbvhStages, TopLevelsMatchHostReference) {
  Context& ctx = test::context();
  for (std::uint32_t top_bits : {6u, 9u, 15u}) {
    SCOPED_TRACE("top bits " + std::to_string(top_bits));
    Mesh mesh = stage_mesh();
    DeviceMesh dmesh(ctx, mesh);
    const std::uint32_t n = dmesh.triangle_count;
    BuildOptions o;
    o.hlbvh.top_bits = top_bits;
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::RawTree t;
    detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
    Buffer<std::uint64_t> keys = detail::morton_order(ctx, in, t, timer);
    detail::hierarchy(ctx, keys, n, o, t);
    auto lbvh = t.nodes.download();
    auto lbvh_parents = t.parents.download();
    auto sizes = t.sizes.download();
    auto k = keys.download();
    const std::uint32_t shift = 60 - top_bits;
    auto top = [&](std::uint32_t i) { return (k[i] >> shift) != (k[i + 1] >> shift); };
    std::vector<std::uint32_t> roots, cluster_sizes;
    std::vector<reference::Box> boxes;
    for (std::uint32_t i = 0; i < n; ++i) {
      if (i > 0 && !top(i - 1)) continue;
      std::uint32_t node = n - 1 + i;
      while (lbvh_parents[node] != BVHKIT_INVALID && !top(lbvh_parents[node])) node = lbvh_parents[node];
      roots.push_back(node);
      cluster_sizes.push_back(sizes[node]);
      reference::Box b;
      for (int a = 0; a < 3; ++a) {
        b.lo[a] = lbvh[node].lo[a];
        b.hi[a] = lbvh[node].hi[a];
      }
      boxes.push_back(b);
    }
    ASSERT_GT(roots.size(), 1u);
    reference::TopTree expected = reference::hlbvh_top(k, top_bits, roots, boxes, cluster_sizes);
    ASSERT_EQ(expected.nodes.size(), roots.size() - 1);

    detail::hlbvh_top(ctx, keys, n, o, t, timer);
    auto nodes = t.nodes.download();
    auto parents = t.parents.download();
    ASSERT_EQ(t.root.download_one(0), expected.root);
    EXPECT_EQ(parents[expected.root], BVHKIT_INVALID);
    for (const auto& [node, left, right] : expected.nodes) {
      ASSERT_EQ(nodes[node].left, left) << "node " << node;
      ASSERT_EQ(nodes[node].right, right) << "node " << node;
      ASSERT_EQ(parents[left], node);
      ASSERT_EQ(parents[right], node);
    }
    // Below the clusters nothing changed.
    std::vector<bool> is_top_node(nodes.size(), false);
    for (const auto& e : expected.nodes) is_top_node[e[0]] = true;
    for (std::uint32_t i = 0; i + 1 < n; ++i)
      if (!is_top_node[i]) {
        ASSERT_EQ(nodes[i].left, lbvh[i].left) << "node " << i;
        ASSERT_EQ(nodes[i].right, lbvh[i].right) << "node " << i;
      }
    test::expect_consistent_raw_tree(nodes, t.sizes.download(), expected.root, n);
  }
}

// Spatial splits give a triangle references with boxes smaller than its own: with boxes_by_reference the
// shared collapse takes each leaf's box from its references' boxes (by position), not its triangles'.
TEST(LbvhStages, LeafCollapseWithBoxesPerReference) {
  Context& ctx = test::context();
  // Triangle 0 referenced twice (its two halves), triangle 1 once: root -> (leaf ref 0, interior -> (ref 1, ref 2)).
  std::vector<BvhNode> nodes(5);
  nodes[0].left = 1;
  nodes[0].right = 2;
  nodes[2].left = 3;
  nodes[2].right = 4;
  for (std::uint32_t leaf : {1u, 3u, 4u}) nodes[leaf].right = BVHKIT_LEAF_BIT | 1u;
  nodes[1].left = 0;
  nodes[3].left = 1;
  nodes[4].left = 2;
  std::vector<cl_float4> lo = {{{0, 0, 0, 0}}, {{0.5f, 0, 0, 0}}, {{2, 0, 0, 0}}};
  std::vector<cl_float4> hi = {{{0.5f, 1, 1, 0}}, {{1, 1, 1, 0}}, {{3, 0.5f, 0.25f, 0}}};
  detail::RawTree t;
  t.node_count = 5;
  t.leaf_count = 3;
  t.nodes = Buffer<BvhNode>(ctx, nodes);
  t.parents = Buffer<std::uint32_t>(ctx, std::vector<std::uint32_t>{BVHKIT_INVALID, 0, 0, 2, 2});
  t.root = Buffer<std::uint32_t>(ctx, std::vector<std::uint32_t>{0});
  t.leaves = Buffer<std::uint32_t>(ctx, std::vector<std::uint32_t>{1, 3, 4});
  t.refs = Buffer<std::uint32_t>(ctx, std::vector<std::uint32_t>{0, 0, 1});  // triangle ids
  t.prim_lo = Buffer<cl_float4>(ctx, lo);  // by reference position
  t.prim_hi = Buffer<cl_float4>(ctx, hi);
  t.boxes_by_reference = true;
  BuildOptions o;
  o.max_leaf_size = 1;  // keep every leaf, so each leaf's box is one reference's
  detail::PhaseTimer timer(ctx, nullptr, false);
  HostBvh bvh = detail::collapse_leaves(ctx, t, 2, o, timer).to_host();
  ASSERT_EQ(bvh.nodes.size(), 5u);
  std::map<std::uint32_t, int> seen;
  for (const BvhNode& n : bvh.nodes) {
    if (!is_leaf(n)) continue;
    std::uint32_t p = n.left;  // a reference position: the collapse keeps the order of the raw leaves
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(n.lo[k], lo[p].s[k]) << "leaf of reference " << p;
      EXPECT_EQ(n.hi[k], hi[p].s[k]) << "leaf of reference " << p;
    }
    ++seen[p];
  }
  EXPECT_EQ(seen.size(), 3u);
  EXPECT_EQ(bvh.nodes[0].hi[0], 3.0f);
  EXPECT_EQ(bvh.nodes[0].hi[1], 1.0f);
}
