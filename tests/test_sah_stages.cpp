// The full-sweep SAH builder on the device against the plain recursive host reference
// (reference::full_sweep_sah): the same tree, node for node, and the same reference order.
#include "../lib/build/raw_tree.hpp"
#include "common.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

TEST(SahStages, LevelsMatchRecursiveHostReference) {
  Context& ctx = test::context();
  for (std::uint32_t size : {1u, 2u, 3u, 100u, 20000u}) {
    SCOPED_TRACE("triangles " + std::to_string(size));
    Mesh mesh = size == 1 ? scenes::identical_triangles(1) : scenes::random_triangles(size, 0.03f, 5);
    if (size > 3) {
      scenes::append(mesh, scenes::identical_triangles(size / 10));  // equal costs: the balanced split wins
      scenes::append(mesh, scenes::grid(20, 0.5f, 0.5f));            // flat boxes
    }
    DeviceMesh dmesh(ctx, mesh);
    const std::uint32_t n = dmesh.triangle_count;
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::RawTree t = detail::sah(ctx, dmesh, BuildOptions{}, timer);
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

namespace {
// A tree of single-reference leaves over (clipped) reference boxes, collapsed as the builders' trees are
// (reference::collapse_leaves over the references' own boxes); returns its normalised SAH cost.
double collapsed_cost(const HostBvh& raw, std::uint32_t root, const std::vector<reference::Box>& ref_boxes) {
  HostBvh by_position = raw;
  for (std::uint32_t p = 0; p < by_position.refs.size(); ++p) by_position.refs[p] = p;
  reference::Collapsed c = reference::collapse_leaves(by_position, root, ref_boxes, 3, 2, 8);
  const BvhNode& r = raw.nodes[root];
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = double(r.hi[k]) - double(r.lo[k]);
  return c.root_cost / (2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]));
}
}  // namespace

// The host SBVH that the device SBVH will be held to: valid with duplicated references, never above the
// full-sweep SAH's cost, and near Embree HIGH's clipped-split tree.
TEST(SbvhReference, ValidNotAboveSahNearEmbreeHigh) {
  Mesh thin;  // long thin diagonal triangles crossing each other: where spatial splits pay off
  for (int i = 0; i < 400; ++i) {
    float x = float(i % 20), y = float(i / 20), z = float(i % 7) * 0.1f;
    std::uint32_t b = std::uint32_t(thin.vertex_count());
    thin.positions.insert(thin.positions.end(), {x, y, z, x + 15, y + 12, z + 0.05f, x + 0.1f, y, z + 0.3f});
    thin.indices.insert(thin.indices.end(), {b, b + 1, b + 2});
  }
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
    double sbvh_cost = collapsed_cost(s.raw, s.root, s.ref_boxes);
    HostBvh sah = test::build_host(*mesh, [] {
      BuildOptions o;
      o.method = Method::Sah;
      return o;
    }());
    HostBvh high = embree::build_bvh(test::embree_device(), *mesh, embree::Quality::High, 8, CostModel{});
    EXPECT_LE(sbvh_cost, sah_cost(sah) * 1.0001) << "SBVH " << sbvh_cost << " vs SAH " << sah_cost(sah);
    EXPECT_LE(sbvh_cost, sah_cost(high) * 1.05) << "SBVH " << sbvh_cost << " vs Embree HIGH " << sah_cost(high);
    RecordProperty("sbvh_cost", std::to_string(sbvh_cost));
    RecordProperty("sah_cost", std::to_string(sah_cost(sah)));
    RecordProperty("embree_high_cost", std::to_string(sah_cost(high)));
    RecordProperty("spatial_splits", std::to_string(s.spatial_splits));
    RecordProperty("references", std::to_string(s.raw.refs.size()));
    std::printf("SBVH reference: %zu triangles, %zu references, %zu spatial splits, cost %.3f (SAH %.3f, Embree HIGH %.3f)\n",
                mesh->triangle_count(), s.raw.refs.size(), s.spatial_splits, sbvh_cost, sah_cost(sah), sah_cost(high));
  }
}
