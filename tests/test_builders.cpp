// Every builder end to end: valid trees on procedural edge cases, determinism, and errors for bad input.
// (Shared scenes: test_scenes.cpp; each device stage against its host reference: test_*_stages.cpp.)
#include "common.hpp"

using namespace bvhkit;

namespace {
class Builder : public ::testing::TestWithParam<Method> {
 protected:
  BuildOptions options() const {
    BuildOptions o;
    o.method = GetParam();
    return o;
  }
  HostBvh build(const Mesh& mesh) const { return test::build_host(mesh, options()); }
  void expect_valid(const Mesh& mesh, std::uint32_t max_leaf = 8) const;
};

void Builder::expect_valid(const Mesh& mesh, std::uint32_t max_leaf) const {
  BuildOptions o = options();
  o.max_leaf_size = max_leaf;
  HostBvh bvh = test::build_host(mesh, o);
  ValidateOptions vo;
  vo.allow_duplicate_references = GetParam() == Method::Sbvh;  // spatial splits: clipped parts
  Validation v = validate(bvh, mesh, vo);
  ASSERT_TRUE(v.ok) << v.error;
  if (GetParam() == Method::Sbvh)
    EXPECT_LE(bvh.refs.size(), 2 * mesh.triangle_count());  // the duplicates' budget
  else
    EXPECT_EQ(bvh.refs.size(), mesh.triangle_count());
  for (const auto& n : bvh.nodes)
    if (is_leaf(n)) EXPECT_LE(leaf_count(n), max_leaf);
  EXPECT_TRUE(std::isfinite(sah_cost(bvh)));
}
}  // namespace

TEST_P(Builder, OneTriangle) {
  Mesh m = scenes::identical_triangles(1);
  HostBvh bvh = build(m);
  ASSERT_TRUE(validate(bvh, m));
  ASSERT_EQ(bvh.nodes.size(), 1u);
  EXPECT_TRUE(is_leaf(bvh.nodes[0]));
  EXPECT_DOUBLE_EQ(sah_cost(bvh), 2.0);  // ci · 1 · A(root) / A(root)
}

TEST_P(Builder, TwoTriangles) { expect_valid(scenes::random_triangles(2, 0.1f)); }
TEST_P(Builder, ThousandIdenticalTriangles) {
  expect_valid(scenes::identical_triangles(1000));
  expect_valid(scenes::identical_triangles(1000), 1);
}
TEST_P(Builder, FlatGrid) { expect_valid(scenes::grid(200)); }
TEST_P(Builder, TessellatedSphere) { expect_valid(scenes::sphere(256, 128)); }
TEST_P(Builder, FarFromOrigin) {
  Mesh m = scenes::sphere(128, 64);
  scenes::transform(m, 1.0f, 148376.0f, 1234.0f, -223423.0f);
  expect_valid(m);
}
TEST_P(Builder, LeafSizes) {
  Mesh m = scenes::random_triangles(30000, 0.01f);
  for (std::uint32_t s : {1u, 2u, 3u, 8u, 31u, 64u}) expect_valid(m, s);
}

TEST_P(Builder, EmptyMeshGivesEmptyTree) {
  Mesh m;
  HostBvh bvh = build(m);
  EXPECT_TRUE(bvh.nodes.empty());
  EXPECT_TRUE(validate(bvh, m));
  EXPECT_EQ(sah_cost(bvh), 0.0);
}

TEST_P(Builder, RejectsNonFinitePositions) {
  Mesh m = scenes::random_triangles(100, 0.1f);
  m.positions[17] = NAN;
  EXPECT_THROW(bvhkit::build(test::context(), m, options()), Error);
  m.positions[17] = INFINITY;
  std::string e = test::error_of([&] { bvhkit::build(test::context(), m, options()); });
  EXPECT_NE(e.find("non-finite"), std::string::npos) << "error: '" << e << "'";
}

TEST_P(Builder, RejectsIndexOutOfRange) {
  Mesh m = scenes::random_triangles(100, 0.1f);
  m.indices[50] = 100000;
  std::string e = test::error_of([&] { bvhkit::build(test::context(), m, options()); });
  EXPECT_NE(e.find("out of range"), std::string::npos) << "error: '" << e << "'";
}

TEST(BuildOptions, RejectsInvalidOptions) {
  Mesh m = scenes::random_triangles(10, 0.1f);
  BuildOptions o;
  o.max_leaf_size = 0;
  EXPECT_THROW(build(test::context(), m, o), Error);
  o.max_leaf_size = 65;
  EXPECT_THROW(build(test::context(), m, o), Error);
  o = {};
  o.cost.ct = -1;
  EXPECT_THROW(build(test::context(), m, o), Error);
  EXPECT_THROW(parse_method("nope"), Error);
  o = {};
  o.method = Method::Sbvh;
  for (std::uint32_t bins : {0u, 1u, 257u}) {
    o.sbvh.bins = bins;
    EXPECT_NE(test::error_of([&] { build(test::context(), m, o); }).find("sbvh.bins"), std::string::npos) << bins;
  }
  o.sbvh.bins = 128;
  for (float alpha : {-1.0f, NAN, INFINITY}) {
    o.sbvh.alpha = alpha;
    EXPECT_NE(test::error_of([&] { build(test::context(), m, o); }).find("sbvh.alpha"), std::string::npos) << alpha;
  }
}

TEST_P(Builder, DeterministicAcrossBuilds) {
  Mesh m = scenes::random_triangles(50000, 0.01f);
  HostBvh a = build(m), b = build(m);
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  EXPECT_EQ(0, std::memcmp(a.nodes.data(), b.nodes.data(), a.nodes.size() * sizeof(BvhNode)));
  EXPECT_EQ(a.refs, b.refs);
}

INSTANTIATE_TEST_SUITE_P(AllMethods, Builder, ::testing::ValuesIn(all_methods()),
                         [](const ::testing::TestParamInfo<Method>& info) { return method_name(info.param); });

TEST(Validate, CatchesBrokenTrees) {
  Mesh m = scenes::random_triangles(1000, 0.01f);
  HostBvh good = test::build_host(m);
  ASSERT_TRUE(validate(good, m));
  auto broken = [&](auto mutate, const char* expect) {
    HostBvh b = good;
    mutate(b);
    Validation v = validate(b, m);
    EXPECT_FALSE(v.ok) << expect;
    EXPECT_NE(v.error.find(expect), std::string::npos) << "expected \"" << expect << "\", got: " << v.error;
  };
  broken([](HostBvh& b) { b.nodes[0].lo[0] += 0.5f; }, "not inside its parent");
  broken([](HostBvh& b) {  // a duplicate inside one leaf, so every box still encloses its triangles
    for (auto& n : b.nodes)
      if (is_leaf(n) && leaf_count(n) > 1) {
        b.refs[n.left] = b.refs[n.left + 1];
        break;
      }
  }, "referenced");
  broken([](HostBvh& b) { b.refs[3] = 5000; }, "out of range");
  broken([](HostBvh& b) { b.nodes[0].right = b.nodes[0].left; }, "more than once");
  broken([](HostBvh& b) { b.triangle_count = 5; }, "triangle count");
  broken([](HostBvh& b) {
    for (auto& n : b.nodes)
      if (is_leaf(n) && leaf_count(n) > 1) {
        n.right = BVHKIT_LEAF_BIT | (leaf_count(n) - 1);
        break;
      }
  }, "references");
  broken([](HostBvh& b) {
    for (auto& n : b.nodes)
      if (is_leaf(n)) {
        n.hi[1] = n.lo[1];
        n.lo[1] -= 0.0f;
        break;
      }
  }, "enclose");
}

// A build from a host mesh reads it in place on a CPU device (no copy) and makes the same tree as a build
// from the mesh uploaded first (SBVH reads the triangles themselves to clip them).
TEST(BuildFromHostMesh, InPlaceGivesTheUploadedMeshsTree) {
  Context& ctx = test::context();
  Mesh mesh = scenes::sphere(64, 32);
  DeviceMesh uploaded(ctx, mesh);
  for (Method m : {Method::Lbvh, Method::Ploc, Method::Sbvh}) {
    BuildOptions o;
    o.method = m;
    HostBvh expect = build(ctx, uploaded, o).to_host();
    HostBvh got = build(ctx, mesh, o).to_host();
    ASSERT_EQ(got.nodes.size(), expect.nodes.size()) << method_name(m);
    EXPECT_EQ(0, std::memcmp(got.nodes.data(), expect.nodes.data(), got.nodes.size() * sizeof(BvhNode))) << method_name(m);
    EXPECT_EQ(got.refs, expect.refs) << method_name(m);
  }
}
