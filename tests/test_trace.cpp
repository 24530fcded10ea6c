// Traversal: hits against Embree (RTC_SCENE_FLAG_ROBUST) on every shared scene, watertightness, the
// numerical corner cases, invalid rays, and every traversal variant agreeing with the default.
#include <array>
#include <cstring>
#include <random>
#include <set>
#include <tuple>

#include "common.hpp"
#include "embree_trace.hpp"
#include "reference/reference.hpp"

using namespace bvhkit;

namespace {

using embree::Agreement;
using embree::agree;

// Camera, shadow and diffuse rays of a scene, padded with random rays through its box to at least `least`.
struct Workload {
  std::vector<Ray> closest, shadow;
};
Workload workload(const Scene& scene, Tracer& tracer, std::uint32_t w, std::uint32_t h, std::size_t least) {
  Workload out;
  for (const auto& cam : scene.cameras) {
    auto r = camera_rays(cam, w, h);
    out.closest.insert(out.closest.end(), r.begin(), r.end());
  }
  std::vector<Ray> primary = out.closest;
  auto hits = tracer.trace(primary);
  out.shadow = shadow_rays(primary, hits, scene.lights.at(0).position).rays;
  auto diffuse = diffuse_rays(primary, hits, scene.mesh).rays;
  out.closest.insert(out.closest.end(), diffuse.begin(), diffuse.end());
  float lo[3], hi[3];
  scenes::bounds(scene.mesh, lo, hi);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0, 1), n(-1, 1);
  while (out.closest.size() + out.shadow.size() < least) {
    Ray r{{lo[0] + u(rng) * (hi[0] - lo[0]), lo[1] + u(rng) * (hi[1] - lo[1]), lo[2] + u(rng) * (hi[2] - lo[2])}, 0,
          {n(rng), n(rng), n(rng)}, INFINITY};
    out.closest.push_back(r);
  }
  return out;
}

class TraceScene : public ::testing::TestWithParam<int> {};

}  // namespace

TEST_P(TraceScene, HitsAgreeWithEmbreeRobust) {
  const auto& info = scenes::shared_scenes[GetParam()];
  if (info.triangles > 1500000) GTEST_SKIP() << info.file << ": the 2.4M-triangle grid is covered by bvh-trace --vs-embree";
  Scene scene = load_scene(scene_dir() + "/" + info.file, LoadOptions{false});
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, scene.mesh);
  Bvh2 bvh = build(ctx, mesh);
  Tracer tracer(ctx, bvh, mesh);
  Workload work = workload(scene, tracer, 256, 192, 200000);
  ASSERT_GE(work.closest.size() + work.shadow.size(), 200000u);

  embree::Scene reference(test::embree_device(), scene.mesh, RTC_SCENE_FLAG_ROBUST);
  // Closest hits through device buffers (the path tracer's way), occlusion through host arrays.
  Buffer<Ray> d_rays(ctx, work.closest);
  Buffer<Hit> d_hits(ctx, work.closest.size());
  tracer.trace(d_rays, d_hits);
  Agreement c = agree(scene.mesh, work.closest, d_hits.download(), reference.trace(work.closest), false);
  Agreement s = agree(scene.mesh, work.shadow, tracer.trace(work.shadow, Query::Any), reference.trace(work.shadow, true, 0, true), true);
  std::string verdict = " (exact arithmetic: " + std::to_string(c.ours_wrong + s.ours_wrong) + " ours wrong, " +
                        std::to_string(c.reference_wrong + s.reference_wrong) + " Embree wrong, " +
                        std::to_string(c.on_edge + s.on_edge) + " on an edge)";
  EXPECT_EQ(c.hit_miss, 0u) << info.file << ": closest hit/miss disagreements of " << c.rays << verdict;
  EXPECT_EQ(c.far_t, 0u) << info.file << ": hits at other distances (max relative error " << c.max_rel_t << ")" << verdict;
  EXPECT_LE(c.max_rel_t, 1e-5) << info.file;
  RecordProperty("id_ties", std::to_string(c.ties));  // equal t, other triangle: coplanar or shared-edge hits
  EXPECT_EQ(s.hit_miss, 0u) << info.file << ": occlusion disagreements of " << s.rays << verdict;

  // Every other traversal: the binary BVH's closest hits at exactly the same distances (the id may differ
  // only where two triangles are hit at the same t), the same occlusion, hence the same agreement.
  std::vector<Hit> closest = d_hits.download(), shadow = tracer.trace(work.shadow, Query::Any);
  for (const auto& t : test::every_traversal()) {
    if (t.layout == TraceOptions::Layout::Pairs) continue;
    Tracer other = test::make_tracer(ctx, bvh, mesh, t);
    auto got = other.trace(work.closest), got_shadow = other.trace(work.shadow, Query::Any);
    std::size_t other_t = 0, other_id = 0, other_occlusion = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
      other_t += !(got[i].t == closest[i].t);
      other_id += got[i].id != closest[i].id;
    }
    for (std::size_t i = 0; i < got_shadow.size(); ++i)
      other_occlusion += (got_shadow[i].id == BVHKIT_INVALID) != (shadow[i].id == BVHKIT_INVALID);
    EXPECT_EQ(other_t, 0u) << info.file << " " << t.name << ": closest hits at other distances";
    EXPECT_EQ(other_occlusion, 0u) << info.file << " " << t.name << ": occlusion differs";
    RecordProperty(std::string(t.name) + "_id_ties", std::to_string(other_id));
  }
}

INSTANTIATE_TEST_SUITE_P(All, TraceScene, ::testing::Range(0, scenes::shared_scene_count), test::scene_test_name);

namespace {
std::vector<Hit> trace_mesh(const Mesh& m, const std::vector<Ray>& rays, Query q = Query::Closest,
                            const TraceOptions& o = {}, const test::Traversal& t = test::every_traversal()[0]) {
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  Bvh2 bvh = build(ctx, mesh);
  Tracer tracer = test::make_tracer(ctx, bvh, mesh, t, o);
  return tracer.trace(rays, q);
}

std::size_t misses(const std::vector<Hit>& hits) {
  std::size_t n = 0;
  for (const Hit& h : hits) n += h.id == BVHKIT_INVALID;
  return n;
}

void expect_watertight_sphere(float cx, float cy, float cz) {
  Mesh sphere = scenes::sphere(720, 360, cx, cy, cz, 1.0f);
  ASSERT_GE(sphere.triangle_count(), 500000u);
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0, 1);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  std::vector<Ray> rays(1000000);
  for (Ray& r : rays) r = Ray{{cx + u(rng), cy + u(rng), cz + u(rng)}, 0, {g(rng), g(rng), g(rng)}, INFINITY};
  for (std::size_t i = 0; i < 3; ++i) rays[i] = Ray{{cx, cy, cz}, 0, {float(i == 0), float(i == 1), float(i == 2)}, INFINITY};
  for (const auto& t : test::every_traversal()) {
    EXPECT_EQ(misses(trace_mesh(sphere, rays, Query::Closest, {}, t)), 0u)
        << t.name << ": rays escaped the closed sphere at " << cx << "," << cy << "," << cz;
    EXPECT_EQ(misses(trace_mesh(sphere, rays, Query::Any, {}, t)), 0u) << t.name;
  }
}
}  // namespace

TEST(Watertight, ClosedSphereAtOrigin) { expect_watertight_sphere(0, 0, 0); }
TEST(Watertight, ClosedSphereFarFromOrigin) { expect_watertight_sphere(148376.0f, 1234.0f, -223423.0f); }

// Rays aimed at the spatial-split planes where they cut slivers: for every plane that clipped a reference
// (from the host reference's clipped boxes, the kernels' own clipper), points along the cut, seen from
// several directions. Every traversal of the device SBVH finds the nearest triangle that exact arithmetic
// finds among all triangles (rays within 1e-4 of an edge, or at two triangles' crossing, are left out).
TEST(Watertight, RaysAtSpatialSplitPlanesThroughSlivers) {
  Mesh m = test::crossing_slivers(400);
  reference::SbvhTree s = reference::sbvh(m);
  ASSERT_GT(s.spatial_splits, 0u);
  auto boxes = reference::triangle_boxes(m);
  auto vertex = [&](std::uint32_t t, int j, int k) { return (long double)m.positions[3 * m.indices[3 * t + j] + k]; };
  std::vector<Ray> rays;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> tilt(-0.5f, 0.5f);
  std::set<std::tuple<std::uint32_t, int, float>> cuts;
  for (std::size_t p = 0; p < s.raw.refs.size(); ++p) {
    std::uint32_t t = s.raw.refs[p];
    for (int a = 0; a < 3; ++a) {
      if (s.ref_boxes[p].lo[a] > boxes[t].lo[a]) cuts.insert({t, a, s.ref_boxes[p].lo[a]});
      if (s.ref_boxes[p].hi[a] < boxes[t].hi[a]) cuts.insert({t, a, s.ref_boxes[p].hi[a]});
    }
  }
  for (const auto& [t, a, plane] : cuts) {
    std::vector<std::array<long double, 3>> ends;  // where the triangle's edges cross the plane
    for (int j = 0; j < 3; ++j) {
      long double pa = vertex(t, j, a), pb = vertex(t, (j + 1) % 3, a);
      if (!((pa < plane && plane < pb) || (pb < plane && plane < pa))) continue;
      long double f = (plane - pa) / (pb - pa);
      std::array<long double, 3> x;
      for (int k = 0; k < 3; ++k) x[k] = vertex(t, j, k) + f * (vertex(t, (j + 1) % 3, k) - vertex(t, j, k));
      ends.push_back(x);
    }
    if (ends.size() != 2) continue;
    for (long double along : {0.02L, 0.5L, 0.98L})
      for (int view = 0; view < 3; ++view) {
        float target[3], dir[3] = {tilt(rng), tilt(rng), -1.0f};  // from above the layer of slivers
        for (int k = 0; k < 3; ++k) target[k] = float(ends[0][k] + along * (ends[1][k] - ends[0][k]));
        rays.push_back(Ray{{target[0] - 3 * dir[0], target[1] - 3 * dir[1], target[2] - 3 * dir[2]}, 0, {dir[0], dir[1], dir[2]}, INFINITY});
      }
  }
  ASSERT_GT(rays.size(), 1000u);
  // The nearest exact hit of each ray among all triangles; BVHKIT_INVALID where the verdict is too close.
  std::vector<std::uint32_t> expected(rays.size(), BVHKIT_INVALID);
  std::size_t judged = 0;
  for (std::size_t i = 0; i < rays.size(); ++i) {
    double best = INFINITY, second = INFINITY, margin = 0;
    std::uint32_t id = BVHKIT_INVALID;
    for (std::uint32_t t = 0; t < m.triangle_count(); ++t) {
      embree::ExactHit h = embree::exact_intersection(m, rays[i], t);
      if (!h.hit && (h.margin < -1e-4 || h.t < 0)) continue;  // near misses count: too close to judge
      if (h.t < best) {
        second = best;
        best = h.t, id = h.hit ? t : BVHKIT_INVALID, margin = h.margin;
      } else {
        second = std::min(second, h.t);
      }
    }
    if (id == BVHKIT_INVALID || margin < 1e-4 || second - best < 1e-6 * best) continue;
    expected[i] = id;
    ++judged;
  }
  EXPECT_GT(judged, rays.size() / 2);
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  BuildOptions o;
  o.method = Method::Sbvh;
  Bvh2 bvh = build(ctx, mesh, o);
  for (const auto& traversal : test::every_traversal()) {
    Tracer tracer = test::make_tracer(ctx, bvh, mesh, traversal);
    std::vector<Hit> hits = tracer.trace(rays);
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) wrong += expected[i] != BVHKIT_INVALID && hits[i].id != expected[i];
    EXPECT_EQ(wrong, 0u) << traversal.name << ": of " << judged << " rays judged";
  }
  std::printf("%zu cuts of slivers by split planes, %zu rays, %zu judged\n", cuts.size(), rays.size(), judged);
}

TEST(Watertight, RaysThroughSharedVerticesAndEdges) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh grid = scenes::grid(64);  // integer vertices in y = 0, quads split along their diagonal
    std::vector<Ray> rays;
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-3, 3);
    for (int z = 1; z < 64; ++z)
      for (int x = 1; x < 64; ++x)
        for (auto [tx, tz] : {std::pair<float, float>{0, 0}, {0.5f, 0}, {0, 0.5f}, {0.5f, 0.5f}}) {
          float target[3] = {x + tx, 0, z + tz};  // a vertex, an edge midpoint, or the diagonal's midpoint
          float o[3] = {target[0] + u(rng), 1.0f + std::fabs(u(rng)), target[2] + u(rng)};
          rays.push_back(Ray{{o[0], o[1], o[2]}, 0, {target[0] - o[0], target[1] - o[1], target[2] - o[2]}, INFINITY});
        }
    auto hits = trace_mesh(grid, rays, Query::Closest, {}, t);
    EXPECT_EQ(misses(hits), 0u);
    for (std::size_t i = 0; i < rays.size(); ++i) ASSERT_NEAR(hits[i].t, 1.0f, 1e-6f) << "ray " << i;
  }
}

TEST(Numerics, AxisParallelRaysAndSignedZeros) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh grid = scenes::grid(16);
    std::vector<Ray> rays;
    for (float dx : {0.0f, -0.0f})
      for (float dz : {0.0f, -0.0f})
        for (float x : {0.25f, 3.0f, 7.5f, 15.75f}) rays.push_back(Ray{{x, 2.0f, 5.3f}, 0, {dx, -1.0f, dz}, INFINITY});
    auto hits = trace_mesh(grid, rays, Query::Closest, {}, t);
    for (std::size_t i = 0; i < rays.size(); ++i) {
      EXPECT_NE(hits[i].id, BVHKIT_INVALID) << "ray " << i;
      EXPECT_EQ(hits[i].t, 2.0f) << "ray " << i;
      EXPECT_TRUE(std::isfinite(hits[i].u) && std::isfinite(hits[i].v));
    }
    // Rays parallel to the grid, above it and in its plane: a ray in the plane has a zero determinant
    // (no hit, as in Embree); the slab test must neither produce NaN nor cull anything wrongly.
    std::vector<Ray> parallel = {Ray{{-1, 0.5f, 3.5f}, 0, {1, 0, 0}, INFINITY}, Ray{{-1, 0, 3.5f}, 0, {1, 0, -0.0f}, INFINITY},
                                 Ray{{3.5f, 0, -1}, 0, {0.0f, 0.0f, 1}, INFINITY}};
    auto ph = trace_mesh(grid, parallel, Query::Closest, {}, t);
    auto ref = embree::Scene(test::embree_device(), grid, RTC_SCENE_FLAG_ROBUST).trace(parallel);
    for (std::size_t i = 0; i < parallel.size(); ++i)
      EXPECT_EQ(ph[i].id == BVHKIT_INVALID, ref[i].id == BVHKIT_INVALID) << "parallel ray " << i;
    EXPECT_EQ(ph[0].id, BVHKIT_INVALID);
  }
}

TEST(Numerics, RaysStartingOnATriangle) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh grid = scenes::grid(8);
    std::vector<Ray> rays = {Ray{{2.3f, 0, 4.1f}, 0, {0.1f, 1, 0.2f}, INFINITY},       // leaves the surface, tmin 0
                             Ray{{2.3f, 0, 4.1f}, 1e-4f, {0.1f, 1, 0.2f}, INFINITY},   // tmin > 0: the start is skipped
                             Ray{{2.3f, 0, 4.1f}, 0, {0.1f, -1, 0.2f}, INFINITY},      // into the surface, tmin 0
                             Ray{{2.3f, 0, 4.1f}, 1e-4f, {0.1f, -1, 0.2f}, INFINITY}};
    auto hits = trace_mesh(grid, rays, Query::Closest, {}, t);
    EXPECT_EQ(hits[0].t, 0.0f);  // the start point lies on the surface, and 0 is in [tmin, tmax]
    EXPECT_EQ(hits[1].id, BVHKIT_INVALID);
    EXPECT_EQ(hits[2].t, 0.0f);
    EXPECT_EQ(hits[3].id, BVHKIT_INVALID);
    auto ref = embree::Scene(test::embree_device(), grid, RTC_SCENE_FLAG_ROBUST).trace(rays);
    for (std::size_t i = 0; i < rays.size(); ++i) EXPECT_EQ(hits[i].id == BVHKIT_INVALID, ref[i].id == BVHKIT_INVALID) << "ray " << i;
  }
}

// A hit exactly at tmin or tmax is found, one ulp outside it is not, near the origin and far from it: the
// triangle test's distance check (intersect.h) keeps the closed segment [tmin, tmax] and nothing beyond,
// for closest and any hits.
TEST(Numerics, HitsAtTheSegmentsEndsAreKeptOneUlpBeyondAreNot) {
  for (float offset : {0.0f, 1e7f}) {
    Mesh m = scenes::random_triangles(3000, 0.05f, 5);
    scenes::transform(m, 1000.0f, offset, -offset, 0.5f * offset);
    std::mt19937 rng(21);
    std::uniform_real_distribution<float> u(0, 1000), d(-1, 1);
    std::vector<Ray> rays;
    for (int i = 0; i < 4000; ++i)
      rays.push_back(Ray{{offset + u(rng), -offset + u(rng), 0.5f * offset + u(rng)}, 0, {d(rng), d(rng), d(rng)},
                         INFINITY});
    for (const auto& t : test::every_traversal()) {
      SCOPED_TRACE(std::string(t.name) + (offset ? " far" : " near"));
      auto first = trace_mesh(m, rays, Query::Closest, {}, t);
      std::vector<Ray> at_ends, beyond;
      std::vector<std::uint32_t> which;
      for (std::size_t i = 0; i < rays.size(); ++i) {
        if (first[i].id == BVHKIT_INVALID || !(first[i].t > 0)) continue;
        Ray r = rays[i];
        r.tmax = first[i].t;  // the hit at tmax
        at_ends.push_back(r);
        r.tmin = r.tmax;  // the hit at tmin == tmax
        at_ends.push_back(r);
        r = rays[i];
        r.tmax = std::nextafter(first[i].t, 0.0f);  // the hit one ulp beyond tmax, nothing nearer
        beyond.push_back(r);
        which.push_back(std::uint32_t(i));
      }
      ASSERT_GT(which.size(), 1000u);
      for (Query q : {Query::Closest, Query::Any}) {
        auto ends = trace_mesh(m, at_ends, q, {}, t), out = trace_mesh(m, beyond, q, {}, t);
        for (std::size_t k = 0; k < which.size(); ++k) {
          const Hit& h = first[which[k]];
          ASSERT_NE(ends[2 * k].id, BVHKIT_INVALID) << "ray " << which[k] << " hit at t = tmax = " << h.t;
          ASSERT_NE(ends[2 * k + 1].id, BVHKIT_INVALID) << "ray " << which[k] << " hit at t = tmin = tmax";
          if (q == Query::Closest) {
            EXPECT_EQ(ends[2 * k].t, h.t);
            EXPECT_EQ(ends[2 * k + 1].t, h.t);
          }
          ASSERT_EQ(out[k].id, BVHKIT_INVALID) << "ray " << which[k] << " hit one ulp beyond tmax";
        }
      }
    }
  }
}

TEST(Numerics, LongAndShortRaysAndFarGeometry) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh m = scenes::random_triangles(20000, 0.02f);
    scenes::transform(m, 1000.0f, 1e7f, -1e7f, 5e6f);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(0, 1000), d(-1, 1);
    std::vector<Ray> rays;
    for (int i = 0; i < 50000; ++i) {
      float tmax = i % 3 == 0 ? INFINITY : i % 3 == 1 ? 1e-3f : 1e30f;
      rays.push_back(Ray{{1e7f + u(rng), -1e7f + u(rng), 5e6f + u(rng)}, 0, {d(rng), d(rng), d(rng)}, tmax});
    }
    auto ours = trace_mesh(m, rays, Query::Closest, {}, t);
    auto ref = embree::Scene(test::embree_device(), m, RTC_SCENE_FLAG_ROBUST).trace(rays);
    Agreement a = agree(m, rays, ours, ref, false);
    EXPECT_EQ(a.hit_miss, 0u);
    EXPECT_EQ(a.far_t, 0u) << a.max_rel_t;
  }
}

TEST(Rays, InvalidRaysMiss) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh grid = scenes::grid(4);
    std::vector<Ray> rays = {Ray{{1, 1, 1}, 0, {0, 0, 0}, INFINITY},             // zero direction
                             Ray{{NAN, 1, 1}, 0, {0, -1, 0}, INFINITY},          // non-finite origin
                             Ray{{1, 1, 1}, 0, {0, -INFINITY, 0}, INFINITY},     // non-finite direction
                             Ray{{1, 1, 1}, 5, {0, -1, 0}, 2},                   // tmin > tmax
                             Ray{{1, 1, 1}, -1, {0, -1, 0}, INFINITY},           // tmin < 0
                             Ray{{1, 1, 1}, 0, {0, -1, 0}, NAN},                 // NaN tmax
                             Ray{{1, 1, 1}, 0, {0, -1, 0}, INFINITY}};           // valid: hits at t = 1
    for (Query q : {Query::Closest, Query::Any}) {
      auto hits = trace_mesh(grid, rays, q, {}, t);
      for (std::size_t i = 0; i + 1 < rays.size(); ++i) {
        EXPECT_EQ(hits[i].id, BVHKIT_INVALID) << "ray " << i;
        EXPECT_EQ(hits[i].t, INFINITY) << "ray " << i;
      }
      EXPECT_NE(hits.back().id, BVHKIT_INVALID);
    }
  }
}

TEST(Rays, EmptySceneAndSingleLeafTree) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    std::vector<Ray> rays = {Ray{{0.2f, 0.2f, 1}, 0, {0, 0, -1}, INFINITY}, Ray{{5, 5, 1}, 0, {0, 0, -1}, INFINITY}};
    auto empty = trace_mesh(Mesh{}, rays, Query::Closest, {}, t);
    EXPECT_EQ(misses(empty), 2u);
    Mesh one = scenes::identical_triangles(3);  // a tree that is a single leaf
    auto hits = trace_mesh(one, rays, Query::Closest, {}, t);
    EXPECT_NE(hits[0].id, BVHKIT_INVALID);
    EXPECT_FLOAT_EQ(hits[0].t, 1.0f);
    EXPECT_FLOAT_EQ(hits[0].u, 0.2f);  // hit point = (1-u-v) v0 + u v1 + v v2 with v1 = (1,0,0), v2 = (0,1,0)
    EXPECT_FLOAT_EQ(hits[0].v, 0.2f);
    EXPECT_EQ(hits[1].id, BVHKIT_INVALID);
  }
}

TEST(Rays, AnyHitAgreesWithClosestHit) {
  for (const auto& t : test::every_traversal()) {
    SCOPED_TRACE(t.name);
    Mesh m = scenes::random_triangles(30000, 0.02f);
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
    std::vector<Ray> rays;
    for (int i = 0; i < 100000; ++i) rays.push_back(Ray{{u(rng), u(rng), u(rng)}, 0, {d(rng), d(rng), d(rng)}, 0.05f + u(rng) * 0.1f});
    auto closest = trace_mesh(m, rays, Query::Closest, {}, t);
    auto any = trace_mesh(m, rays, Query::Any, {}, t);
    for (std::size_t i = 0; i < rays.size(); ++i)
      ASSERT_EQ(closest[i].id == BVHKIT_INVALID, any[i].id == BVHKIT_INVALID) << "ray " << i;
  }
}

TEST(Exact, ArbiterJudgesDisagreements) {
  Mesh grid = scenes::grid(4);
  Ray down{{1.25f, 1, 2.4f}, 0, {0, -1, 0}, INFINITY};
  Hit real_hit{1.0f, 0, 0, 0}, miss{INFINITY, BVHKIT_INVALID, 0, 0};
  // find the triangle the ray really hits
  for (std::uint32_t t = 0; t < grid.triangle_count(); ++t)
    if (embree::exact_intersection(grid, down, t).hit) real_hit.id = t;
  ASSERT_TRUE(embree::exact_intersection(grid, down, real_hit.id).hit);
  Hit wrong = real_hit;
  wrong.id = (real_hit.id + 5) % std::uint32_t(grid.triangle_count());
  auto a = agree(grid, {down, down, down}, {real_hit, miss, wrong}, {miss, real_hit, real_hit}, false);
  EXPECT_EQ(a.hit_miss, 2u);
  EXPECT_EQ(a.reference_wrong, 1u);  // the reference missed a real hit
  EXPECT_EQ(a.ours_wrong, 1u);       // we missed it
  EXPECT_EQ(a.ties, 1u);             // same t, another triangle: not judged
  // Far from the origin two float implementations may differ by |origin|/|dir| x 1e-5 (14 units here), but
  // our distances are held to the exact one: 10 % off is wrong, even where the reference is off as much.
  Mesh far = grid;
  scenes::transform(far, 1.0f, 1e6f, 0, 1e6f);
  Ray far_down{{1e6f + 1.25f, 1, 1e6f + 2.4f}, 0, {0, -1, 0}, INFINITY};
  Hit exact{1.0f, BVHKIT_INVALID, 0, 0};
  for (std::uint32_t t = 0; t < far.triangle_count(); ++t)
    if (embree::exact_intersection(far, far_down, t).hit) exact.id = t;
  ASSERT_NE(exact.id, BVHKIT_INVALID);
  ASSERT_DOUBLE_EQ(embree::exact_intersection(far, far_down, exact.id).t, 1.0);
  Hit off = exact;
  off.t = 1.1f;
  auto f = agree(far, {far_down, far_down}, {exact, off}, {off, off}, false);
  EXPECT_EQ(f.mismatches(), 0u);  // within the float comparison's tolerance
  EXPECT_EQ(f.ours_inexact, 1u);
  EXPECT_EQ(f.ours_wrong, 1u);
  EXPECT_NEAR(f.max_exact_rel_t, 0.1, 1e-6);
}

TEST(Variants, EveryVariantGivesTheDefaultsHits) {
  const Mesh& mesh = test::shared_mesh("stanford_dragon_100k.glb");
  std::mt19937 rng(4);
  std::normal_distribution<float> g(0, 1);
  std::vector<Ray> rays;
  for (int i = 0; i < 40000; ++i) rays.push_back(Ray{{0.05f * g(rng), 0.1f + 0.05f * g(rng), 0.05f * g(rng)}, 0, {g(rng), g(rng), g(rng)}, INFINITY});
  auto expect = trace_mesh(mesh, rays);
  auto expect_any = trace_mesh(mesh, rays, Query::Any);
  // Each combination is a compilation (two with any hit), so not all 12 per layout: the binary layouts take
  // 6 that hold every pair of option values (ordering x rays per item, rays per item x persistence, ordering
  // x persistence); the wide layouts share the binary layouts' ray loop and take 2 (every value of each).
  struct Combination {
    bool ordered;
    unsigned rpi;
    bool persistent;
  };
  const std::vector<Combination> pairwise = {{true, 1, true},  {false, 1, false}, {true, 3, false},
                                             {false, 3, true}, {true, 8, true},   {false, 8, false}};
  const std::vector<Combination> wide = {{true, 3, false}, {false, 8, true}};
  for (const auto& t : test::every_traversal())
    for (const auto& [ordered, rpi, persistent] : t.width > 2 ? wide : pairwise) {
      if (t.packets) continue;  // packets take none of these options (see Variants.PacketsGiveTheSameHits)
      TraceOptions o;
      o.nearest_first = ordered;
      o.rays_per_item = rpi;
      o.persistent = persistent;
      o.local_size = rpi == 3 ? 7 : 32;
      auto got = trace_mesh(mesh, rays, Query::Closest, o, t);
      auto got_any = trace_mesh(mesh, rays, Query::Any, o, t);
      for (std::size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ(got[i].t, expect[i].t) << t.name << " " << describe(o) << " ray " << i;
        ASSERT_EQ(got_any[i].id == BVHKIT_INVALID, expect_any[i].id == BVHKIT_INVALID) << t.name << " " << describe(o);
      }
    }
}

TEST(Variants, ReorderingChangesNoHit) {
  // Big enough in triangles and rays, and the rays incoherent, so that Auto sorts too; some rays invalid.
  Mesh mesh = scenes::random_triangles(auto_reorder_min_triangles + 1000, 0.004f, 6);
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
  std::vector<Ray> rays;
  for (std::uint32_t i = 0; i < auto_reorder_min_rays + 1000; ++i)
    rays.push_back(Ray{{u(rng), u(rng), u(rng)}, 0, {d(rng), d(rng), d(rng)}, i % 97 == 0 ? -1.0f : INFINITY});
  for (const auto& t : test::every_traversal()) {
    if (t.layout == TraceOptions::Layout::Nodes) continue;
    auto expect = trace_mesh(mesh, rays, Query::Closest, {}, t);
    auto expect_any = trace_mesh(mesh, rays, Query::Any, {}, t);
    for (auto mode : {TraceOptions::Reorder::On, TraceOptions::Reorder::Auto}) {
      TraceOptions o;
      o.reorder = mode;
      auto got = trace_mesh(mesh, rays, Query::Closest, o, t);
      auto got_any = trace_mesh(mesh, rays, Query::Any, o, t);
      for (std::size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ(got[i].t, expect[i].t) << t.name << " ray " << i;
        ASSERT_EQ(got[i].id, expect[i].id) << t.name << " ray " << i;
        ASSERT_EQ(got[i].u, expect[i].u) << t.name << " ray " << i;
        ASSERT_EQ(got_any[i].id == BVHKIT_INVALID, expect_any[i].id == BVHKIT_INVALID) << t.name << " ray " << i;
      }
    }
  }
  // A small batch under Auto is not sorted, and still right.
  std::vector<Ray> few(rays.begin(), rays.begin() + 1000);
  TraceOptions o;
  o.reorder = TraceOptions::Reorder::Auto;
  auto small = trace_mesh(mesh, few, Query::Closest, o);
  auto plain = trace_mesh(mesh, few);
  for (std::size_t i = 0; i < few.size(); ++i) ASSERT_EQ(small[i].t, plain[i].t);
  // Each decision is counted: Auto sorts the big incoherent batch and keeps the small one and a big batch
  // of coherent rays (a pinhole camera's, in pixel order) as they are; On sorts everything.
  Context& ctx = test::context();
  DeviceMesh dmesh(ctx, mesh);
  Bvh2 bvh = build(ctx, dmesh);
  Tracer automatic(ctx, bvh, dmesh, o);
  automatic.trace(rays);
  automatic.trace(few);
  std::vector<Ray> coherent;
  for (std::uint32_t y = 0; y < 320; ++y)
    for (std::uint32_t x = 0; x < 320; ++x)
      coherent.push_back(Ray{{0.5f, 0.5f, -1}, 0, {(x - 160.0f) / 320, (y - 160.0f) / 320, 1}, INFINITY});
  automatic.trace(coherent);
  EXPECT_EQ(automatic.reorder_counts().sorted, 1u);
  EXPECT_EQ(automatic.reorder_counts().kept_in_order, 2u);
  TraceOptions on;
  on.reorder = TraceOptions::Reorder::On;
  Tracer always(ctx, bvh, dmesh, on);
  always.trace(few);
  EXPECT_EQ(always.reorder_counts().sorted, 1u);
  EXPECT_EQ(always.reorder_counts().kept_in_order, 0u);
}

TEST(Variants, TreeDeeperThanTheStackIsAnError) {
  // A caterpillar: each level has the rest of the chain (left) and an interior "pair" node (right), all
  // boxes on the ray at the same distance, so the pair is pushed at every level while the chain descends.
  const int depth = 120;
  Mesh m = scenes::identical_triangles(2 * depth + 1);
  HostBvh h;
  h.triangle_count = std::uint32_t(m.triangle_count());
  auto box = [](BvhNode& n) {
    n.lo[0] = n.lo[1] = n.lo[2] = 0;
    n.hi[0] = n.hi[1] = 1;
    n.hi[2] = 0;
  };
  for (std::uint32_t t = 0; t < m.triangle_count(); ++t) h.refs.push_back(t);
  std::uint32_t ref = 0;
  h.nodes.resize(1);
  std::uint32_t chain = 0;
  for (int level = 0; level < depth; ++level) {
    std::uint32_t pair = std::uint32_t(h.nodes.size()), next = pair + 1, a = pair + 2, b = pair + 3;
    h.nodes.resize(h.nodes.size() + 4);
    for (auto i : {chain, pair, next, a, b}) box(h.nodes[i]);
    h.nodes[chain].left = next;
    h.nodes[chain].right = pair;
    h.nodes[pair].left = a;
    h.nodes[pair].right = b;
    h.nodes[a].left = ref++;
    h.nodes[a].right = BVHKIT_LEAF_BIT | 1;
    h.nodes[b].left = ref++;
    h.nodes[b].right = BVHKIT_LEAF_BIT | 1;
    chain = next;
  }
  h.nodes[chain].left = ref++;
  h.nodes[chain].right = BVHKIT_LEAF_BIT | 1;
  ASSERT_TRUE(validate(h, m)) << validate(h, m).error;
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  Bvh2 bvh = Bvh2::from_host(ctx, h);
  std::vector<Ray> rays = {Ray{{0.2f, 0.2f, 1}, 0, {0, 0, -1}, INFINITY}};
  Tracer shallow(ctx, bvh, mesh);
  EXPECT_THROW(shallow.trace(rays), Error);
  TraceOptions deep;
  deep.stack_size = 256;
  Tracer ok(ctx, bvh, mesh, deep);
  EXPECT_EQ(ok.trace(rays)[0].t, 1.0f);
}

// Defence in depth behind the structure checks of loaded trees: a device tree with a cycle (node 1's right
// child set to the root, so a ray through triangle 0 goes round root -> 1 -> root with nothing to push) is
// an error from the traversal in both binary layouts and from the collapse, not a hang.
TEST(Variants, CycleInADeviceTreeIsAnErrorNotAHang) {
  Mesh m;
  for (int t = 0; t < 4; ++t) {  // four unit triangles in a row along x, 2 apart
    std::uint32_t b = std::uint32_t(m.vertex_count());
    float x = 2.0f * float(t);
    m.positions.insert(m.positions.end(), {x, 0, 0, x + 1, 0, 0, x, 1, 0});
    m.indices.insert(m.indices.end(), {b, b + 1, b + 2});
  }
  HostBvh h;
  h.triangle_count = 4;
  h.refs = {0, 1, 2, 3};
  h.nodes.resize(7);
  auto set = [&](std::uint32_t i, float x0, float x1, std::uint32_t left, std::uint32_t right) {
    h.nodes[i] = BvhNode{{x0, 0, 0}, left, {x1, 1, 0}, right};
  };
  set(0, 0, 7, 1, 2);
  set(1, 0, 3, 3, 4);
  set(2, 4, 7, 5, 6);
  for (std::uint32_t t = 0; t < 4; ++t) set(3 + t, 2.0f * float(t), 2.0f * float(t) + 1, t, BVHKIT_LEAF_BIT | 1);
  ASSERT_TRUE(validate(h, m)) << validate(h, m).error;
  Context& ctx = test::context();
  DeviceMesh mesh(ctx, m);
  std::vector<Ray> rays = {Ray{{0.25f, 0.25f, 1}, 0, {0, 0, -1}, INFINITY}};
  Bvh2 bvh = Bvh2::from_host(ctx, h);
  EXPECT_EQ(Tracer(ctx, bvh, mesh).trace(rays)[0].id, 0u);  // the sound tree
  h.nodes[1].right = 0;
  bvh.nodes.upload(h.nodes);
  for (TraceOptions::Layout layout : {TraceOptions::Layout::Pairs, TraceOptions::Layout::Nodes}) {
    TraceOptions o;
    o.layout = layout;
    Tracer tracer(ctx, bvh, mesh, o);
    EXPECT_NE(test::error_of([&] { tracer.trace(rays); }).find("visited more nodes than the tree has"), std::string::npos)
        << layout_name(layout);
  }
  EXPECT_NE(test::error_of([&] { collapse(ctx, bvh); }).find("structure is broken"), std::string::npos);
}

TEST(Variants, InvalidOptionsAreErrors) {
  Context& ctx = test::context();
  Mesh m = scenes::grid(2);
  DeviceMesh mesh(ctx, m);
  Bvh2 bvh = build(ctx, mesh);
  TraceOptions o;
  o.rays_per_item = 0;
  EXPECT_THROW(Tracer(ctx, bvh, mesh, o), Error);
  o = {};
  o.local_size = 0;
  EXPECT_THROW(Tracer(ctx, bvh, mesh, o), Error);
  DeviceMesh other(ctx, scenes::grid(3));
  EXPECT_THROW(Tracer(ctx, bvh, other), Error);
  o = {};
  o.packets = TraceOptions::Packets::On;  // packets need the pairs or the wide layout
  o.layout = TraceOptions::Layout::Nodes;
  EXPECT_NE(test::error_of([&] { Tracer(ctx, bvh, mesh, o); }).find("packets"), std::string::npos);
  o.layout = TraceOptions::Layout::Compressed;
  EXPECT_NE(test::error_of([&] { Tracer(ctx, collapse(ctx, bvh), mesh, o); }).find("packets"), std::string::npos);
  // a mesh with the tree's triangle count but an index out of range: named, every read in bounds, in every
  // layout's gather and pack width
  Mesh bad = m;
  bad.indices[4] = 1000000;
  DeviceMesh bad_mesh(ctx, bad);
  for (std::uint32_t pack : {1u, 4u}) {
    o = {};
    o.triangle_pack = pack;
    EXPECT_NE(test::error_of([&] { Tracer(ctx, bvh, bad_mesh, o); }).find("trace: the mesh has a vertex index out of range"),
              std::string::npos);
    EXPECT_NE(test::error_of([&] { Tracer(ctx, collapse(ctx, bvh), bad_mesh, o); }).find("out of range"),
              std::string::npos);
  }
}

// Random triangles and a grid of shared edges and vertices (scaled into the same unit cube).
static Mesh triangles_and_grid() {
  Mesh mesh = scenes::random_triangles(20000, 0.05f, 9);
  Mesh grid = scenes::grid(24);  // shared edges and vertices
  std::uint32_t base = std::uint32_t(mesh.positions.size() / 3);
  for (float p : grid.positions) mesh.positions.push_back(p * 0.04f);
  for (std::uint32_t i : grid.indices) mesh.indices.push_back(base + i);
  return mesh;
}
// Rays at the grid's vertices and edge midpoints, from random points above it.
static std::vector<Ray> grazing_rays(std::mt19937& rng) {
  std::uniform_real_distribution<float> d(-1, 1);
  std::vector<Ray> rays;
  for (int z = 1; z < 24; ++z)
    for (int x = 1; x < 24; ++x) {
      float target[3] = {0.04f * x, 0, 0.04f * (z + 0.5f * (x & 1))};
      float o[3] = {target[0] + 0.1f * d(rng), 0.5f, target[2] + 0.1f * d(rng)};
      rays.push_back(Ray{{o[0], o[1], o[2]}, 0, {target[0] - o[0], -0.5f, target[2] - o[2]}, INFINITY});
    }
  return rays;
}

// SIMD leaf packs run the scalar test's arithmetic lane by lane, in the scalar loop's order, so every pack
// width gives every ray the same hit bit for bit (t, id, u, v) in every layout; the tree has duplicated
// references (SBVH) and leaves of every size, the rays graze shared edges and vertices as well as
// crossing at random.
TEST(Variants, EveryTrianglePackGivesTheSameHitsBitForBit) {
  Context& ctx = test::context();
  Mesh mesh = triangles_and_grid();
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions bo;
  bo.method = Method::Sbvh;
  Bvh2 bvh = build(ctx, dmesh, bo);
  ASSERT_GT(bvh.refs.size(), mesh.triangle_count()) << "the test wants duplicated references";
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
  std::vector<Ray> rays;
  for (int i = 0; i < 30000; ++i) rays.push_back(Ray{{u(rng), u(rng), u(rng)}, 0, {d(rng), d(rng), d(rng)}, INFINITY});
  for (const Ray& r : grazing_rays(rng)) rays.push_back(r);
  for (const auto& t : test::every_traversal()) {
    if (t.layout == TraceOptions::Layout::Nodes) continue;  // always one by one
    TraceOptions scalar;
    scalar.triangle_pack = 1;
    Tracer one = test::make_tracer(ctx, bvh, dmesh, t, scalar);
    std::vector<Hit> expect = one.trace(rays), expect_any = one.trace(rays, Query::Any);
    std::size_t hits = rays.size() - misses(expect);
    EXPECT_GT(hits, rays.size() / 4) << t.name;
    for (std::uint32_t pack : {4u, 8u}) {
      TraceOptions o;
      o.triangle_pack = pack;
      Tracer packed = test::make_tracer(ctx, bvh, dmesh, t, o);
      std::vector<Hit> got = packed.trace(rays), got_any = packed.trace(rays, Query::Any);
      for (std::size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ(std::memcmp(&got[i], &expect[i], sizeof(Hit)), 0)
            << t.name << " pack " << pack << " ray " << i << ": t " << got[i].t << " vs " << expect[i].t << ", id "
            << got[i].id << " vs " << expect[i].id;
        ASSERT_EQ(std::memcmp(&got_any[i], &expect_any[i], sizeof(Hit)), 0) << t.name << " pack " << pack << " any hit, ray " << i;
      }
    }
  }
}

// Packets (binary pairs, 4- and 8-wide) test each ray against the same boxes with the same arithmetic and its leaves with the same test,
// only the order of the leaves differs: every ray's closest distance is the same bit for bit, and so is its
// hit where no other triangle lies at that distance (the rays aimed at shared vertices and edges may take
// another of the triangles there); any-hit rays are occluded exactly when they were. Auto takes packets for
// batches of at least auto_packet_min_rays rays whose packets span about a leaf, and traces coarse, scattered
// or small ones ray by ray.
TEST(Variants, PacketsGiveTheSameHits) {
  Context& ctx = test::context();
  Mesh mesh = triangles_and_grid();
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions bo;
  bo.method = Method::Sbvh;
  Bvh2 bvh = build(ctx, dmesh, bo);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0, 1), d(-1, 1);
  std::vector<Ray> camera, coarse, scattered;
  for (int y = 0; y < 96; ++y)  // a pinhole camera's rays in pixel order, some of them invalid
    for (int x = 0; x < 128; ++x) {
      camera.push_back(Ray{{0.5f, 0.5f, -1.0f}, (x + y) % 97 == 0 ? -1.0f : 0.0f,
                           {(x - 64) / 128.0f, (y - 48) / 128.0f, 1.0f}, INFINITY});
      coarse.push_back(Ray{{0.5f + (x - 64) / 8.0f, 0.5f + (y - 48) / 8.0f, -1.0f}, 0.0f, {0, 0, 1}, INFINITY});
    }
  for (int i = 0; i < 10000; ++i) scattered.push_back(Ray{{u(rng), u(rng), u(rng)}, 0, {d(rng), d(rng), d(rng)}, INFINITY});
  std::vector<Ray> grazing = grazing_rays(rng);
  for (std::uint32_t width : {2u, 4u, 8u}) {
    const TraceOptions::Layout layout = width == 2 ? TraceOptions::Layout::Pairs : TraceOptions::Layout::Wide;
    test::Traversal single{"single", width, layout}, packets{"packets", width, layout, true};
    Tracer one = test::make_tracer(ctx, bvh, dmesh, single), packed = test::make_tracer(ctx, bvh, dmesh, packets);
    for (const auto* set : {&camera, &scattered, &grazing}) {
      bool ties_allowed = set == &grazing;
      std::vector<Hit> expect = one.trace(*set), got = packed.trace(*set);
      std::vector<Hit> expect_any = one.trace(*set, Query::Any), got_any = packed.trace(*set, Query::Any);
      EXPECT_GT(set->size() - misses(expect), set->size() / 4) << width;
      std::size_t other_triangle = 0;
      for (std::size_t i = 0; i < set->size(); ++i) {
        ASSERT_EQ(got[i].t, expect[i].t) << width << "-wide ray " << i;
        if (got[i].id != expect[i].id) {
          ASSERT_TRUE(ties_allowed) << width << "-wide ray " << i << ": id " << got[i].id << " vs " << expect[i].id;
          ++other_triangle;
        } else {
          ASSERT_EQ(std::memcmp(&got[i], &expect[i], sizeof(Hit)), 0) << width << "-wide ray " << i;
        }
        ASSERT_EQ(got_any[i].id == BVHKIT_INVALID, expect_any[i].id == BVHKIT_INVALID) << width << "-wide ray " << i;
      }
      EXPECT_LT(other_triangle, set->size() / 4) << width;
    }
    EXPECT_EQ(packed.packet_counts().in_packets, 6u);
  }
  std::vector<Ray> small(camera.begin(), camera.begin() + 4096);
  Tracer binary(ctx, bvh, dmesh), wide(ctx, collapse(ctx, bvh), dmesh);  // the default: Packets::Auto
  for (Tracer* chooser : {&binary, &wide}) {
    chooser->trace(camera);
    // the camera's 12288 rays: a packet spans about a leaf
    EXPECT_EQ(chooser->packet_counts().in_packets, 1u) << chooser->width();
    for (const auto* set : {&coarse, &scattered, &small}) chooser->trace(*set);
    EXPECT_EQ(chooser->packet_counts().in_packets, 1u) << chooser->width();
    // ray by ray: parallel rays 1/8 apart (a packet spans several leaves), scattered rays, and too few rays
    EXPECT_EQ(chooser->packet_counts().ray_by_ray, 3u) << chooser->width();
  }
}
