// Every builder on every shared scene, and the Embree tree oracle: Embree's rtcBuildBVH trees (LOW, MEDIUM, and
// HIGH with triangle-clipping spatial splits), scored by bvhkit's own cost function.
#include "common.hpp"
#include "embree_reference.hpp"
#include "../lib/builders/raw_tree.hpp"
#include "reference/reference.hpp"

#include <map>

using namespace bvhkit;

namespace {

// LBVH's cost over Embree LOW's (its Morton builder, same leaf limit and costs), measured on the shared
// scenes: 0.785 (reciprocating_saw) to 0.960 (armadillo), 0.952 on crytek_sponza. Both builders are
// deterministic, so the ratio only moves when one of them changes; 1.05 keeps a margin above the worst
// scene and still fails an LBVH that lost its SAH leaf collapse (one triangle per leaf: 1.09 on Sponza).
constexpr double lbvh_vs_embree_low = 1.05;

class SharedScene : public ::testing::TestWithParam<int> {};

// LBVH's and Embree MEDIUM's costs per scene, computed once.
double lbvh_cost(const Mesh& mesh) {
  static std::map<const Mesh*, double> costs;
  auto it = costs.find(&mesh);
  return it != costs.end() ? it->second : costs[&mesh] = sah_cost(test::build_host(mesh));
}
double embree_medium_cost(const Mesh& mesh) {
  static std::map<const Mesh*, double> costs;
  auto it = costs.find(&mesh);
  if (it != costs.end()) return it->second;
  return costs[&mesh] = sah_cost(embree::build_bvh(test::embree_device(), mesh, embree::Quality::Medium, 8, CostModel{}));
}

// The builders that optimise what LBVH only orders: each must beat LBVH's tree on every scene.
class SceneAndMethod : public ::testing::TestWithParam<std::tuple<int, Method>> {};

}  // namespace

TEST_P(SharedScene, LbvhValidAndNearEmbreeLow) {
  const auto& info = scenes::shared_scenes[GetParam()];
  const Mesh& mesh = test::shared_mesh(info.file);
  HostBvh bvh = test::build_host(mesh);
  Validation v = validate(bvh, mesh);
  ASSERT_TRUE(v.ok) << info.file << ": " << v.error;
  double cost = sah_cost(bvh);

  HostBvh low = embree::build_bvh(test::embree_device(), mesh, embree::Quality::Low, 8, CostModel{});
  ASSERT_TRUE(validate(low, mesh)) << validate(low, mesh).error;
  double low_cost = sah_cost(low);
  EXPECT_LE(cost, lbvh_vs_embree_low * low_cost) << info.file << ": LBVH " << cost << " vs Embree LOW " << low_cost;
  RecordProperty("lbvh_cost", std::to_string(cost));
  RecordProperty("embree_low_cost", std::to_string(low_cost));
}

TEST_P(SceneAndMethod, ValidAndBelowLbvh) {
  const auto& info = scenes::shared_scenes[std::get<0>(GetParam())];
  const Mesh& mesh = test::shared_mesh(info.file);
  BuildOptions o;
  o.method = std::get<1>(GetParam());
  HostBvh bvh = test::build_host(mesh, o);
  ValidateOptions vo;
  vo.allow_duplicate_references = o.method == Method::Sbvh;
  Validation v = validate(bvh, mesh, vo);
  ASSERT_TRUE(v.ok) << info.file << ": " << v.error;
  double cost = sah_cost(bvh), lbvh = lbvh_cost(mesh), medium = embree_medium_cost(mesh);
  EXPECT_LT(cost, lbvh) << info.file << ": " << method_name(o.method) << " " << cost << " vs LBVH " << lbvh;
  RecordProperty("cost", std::to_string(cost));
  RecordProperty("cost_over_lbvh", std::to_string(cost / lbvh));
  RecordProperty("cost_over_embree_medium", std::to_string(cost / medium));
}

// Every registered method but LBVH (each scene's baseline, built in every test), from the registration table.
std::vector<Method> methods_but_lbvh() {
  std::vector<Method> out;
  for (Method m : all_methods())
    if (m != Method::Lbvh) out.push_back(m);
  return out;
}

INSTANTIATE_TEST_SUITE_P(All, SceneAndMethod,
                         ::testing::Combine(::testing::Range(0, scenes::shared_scene_count), ::testing::ValuesIn(methods_but_lbvh())),
                         [](const ::testing::TestParamInfo<std::tuple<int, Method>>& info) {
                           return test::scene_test_name({std::get<0>(info.param), info.index}) + "_" +
                                  method_name(std::get<1>(info.param));
                         });

// The device's full-sweep SAH against the recursive host reference on real geometry: the same raw tree.
TEST_P(SharedScene, SahEqualsHostReference) {
  const auto& info = scenes::shared_scenes[GetParam()];
  const Mesh& mesh = test::shared_mesh(info.file);
  if (mesh.triangle_count() > 1500000) GTEST_SKIP() << info.file << ": the host reference on 2.4M triangles is left out for time";
  Context& ctx = test::context();
  DeviceMesh dmesh(ctx, mesh);
  detail::PhaseTimer timer(ctx, nullptr, false);
  detail::Primitives in = detail::triangle_primitives(ctx, dmesh);
  detail::RawTree t = detail::sah(ctx, in, BuildOptions{}, timer);
  reference::SahTree expected = reference::full_sweep_sah(reference::triangle_boxes(mesh));
  auto nodes = t.nodes.download();
  std::size_t differing = 0;
  for (std::size_t p = 0; p + 1 < mesh.triangle_count(); ++p)
    differing += nodes[p].left != expected.children[p].first || nodes[p].right != expected.children[p].second;
  EXPECT_EQ(differing, 0u) << info.file;
}

// The device's SBVH on real geometry: with the host reference's bins (128 in every node), within 0.15 % of
// its cost, as the README claims (measured: -0.12 % on crytek_sponza, at most 0.05 % on the others; same
// bins, alpha and depth limit); with the default bins (2 per reference, at most 128) within 0.1 % of that;
// never above the full-sweep SAH's, and next to Embree HIGH's clipped-split tree (recorded; the goal, at or
// below it on the interiors, is bvh-build --vs-embree's to show).
TEST_P(SharedScene, SbvhNearHostReferenceAndNotAboveSah) {
  const auto& info = scenes::shared_scenes[GetParam()];
  const Mesh& mesh = test::shared_mesh(info.file);
  if (mesh.triangle_count() > 300000) GTEST_SKIP() << info.file << ": the host reference on 1M+ triangles is left out for time";
  BuildOptions o;
  o.method = Method::Sbvh;
  HostBvh bvh = test::build_host(mesh, o);
  o.sbvh.bins_per_reference = 0;
  double cost = sah_cost(bvh), fixed_bins = sah_cost(test::build_host(mesh, o));
  o.method = Method::Sah;
  double sah = sah_cost(test::build_host(mesh, o));
  reference::SbvhTree s = reference::sbvh(mesh, o.sbvh.bins, o.sbvh.alpha, o.sbvh.max_depth, o.sbvh.spatial_bias);
  double expected = reference::collapsed_cost(s);
  EXPECT_NEAR(fixed_bins, expected, 0.0015 * expected) << info.file;
  EXPECT_NEAR(cost, fixed_bins, 0.001 * fixed_bins) << info.file;
  EXPECT_LE(cost, sah * 1.0001) << info.file << ": SBVH " << cost << " vs SAH " << sah;
  HostBvh high = embree::build_bvh(test::embree_device(), mesh, embree::Quality::High, 8, CostModel{});
  RecordProperty("sbvh_cost", std::to_string(cost));
  RecordProperty("sbvh_128_bins_cost", std::to_string(fixed_bins));
  RecordProperty("host_reference_cost", std::to_string(expected));
  RecordProperty("sbvh_over_embree_high", std::to_string(cost / sah_cost(high)));
  std::printf("%s: SBVH %.3f (%zu references; 128 bins everywhere: %.3f), host reference %.3f (%zu), SAH %.3f, Embree HIGH %.3f\n",
              info.file, cost, bvh.refs.size(), fixed_bins, expected, s.raw.refs.size(), sah, sah_cost(high));
}

TEST_P(SharedScene, EmbreeMediumAndHighTreesAreValidAndBetter) {
  const auto& info = scenes::shared_scenes[GetParam()];
  const Mesh& mesh = test::shared_mesh(info.file);
  if (mesh.triangle_count() > 1500000) GTEST_SKIP() << info.file << ": HIGH on 2.4M triangles is left to bvh-build --vs-embree";
  HostBvh low = embree::build_bvh(test::embree_device(), mesh, embree::Quality::Low, 8, CostModel{});
  HostBvh medium = embree::build_bvh(test::embree_device(), mesh, embree::Quality::Medium, 8, CostModel{});
  HostBvh high = embree::build_bvh(test::embree_device(), mesh, embree::Quality::High, 8, CostModel{});
  ASSERT_TRUE(validate(medium, mesh)) << validate(medium, mesh).error;
  ValidateOptions dup;
  dup.allow_duplicate_references = true;
  ASSERT_TRUE(validate(high, mesh, dup)) << validate(high, mesh, dup).error;
  EXPECT_LT(sah_cost(medium), sah_cost(low)) << info.file;
  EXPECT_LE(sah_cost(high), sah_cost(medium) * 1.02) << info.file;
}

INSTANTIATE_TEST_SUITE_P(All, SharedScene, ::testing::Range(0, scenes::shared_scene_count), test::scene_test_name);
