#include "embree_trace.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include "bvhkit/error.hpp"

namespace bvhkit::embree {

bool ray_is_valid(const Ray& r) {
  bool nonzero = false;
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(r.org[k]) || !std::isfinite(r.dir[k])) return false;
    nonzero |= r.dir[k] != 0;
  }
  return nonzero && !std::isnan(r.tmin) && !std::isnan(r.tmax) && r.tmin >= 0 && r.tmin <= r.tmax;
}

double relative_t_error(const Ray& r, float t1, float t2) {
  double o = std::max({std::fabs(r.org[0]), std::fabs(r.org[1]), std::fabs(r.org[2])});
  double d = std::sqrt(double(r.dir[0]) * r.dir[0] + double(r.dir[1]) * r.dir[1] + double(r.dir[2]) * r.dir[2]);
  double scale = std::max({double(std::fabs(t1)), double(std::fabs(t2)), o / d, 1e-30});
  return std::fabs(double(t1) - double(t2)) / scale;
}

ExactHit exact_intersection(const Mesh& mesh, const Ray& r, std::uint32_t triangle) {
  using real = long double;
  real v[3][3];
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c) v[k][c] = mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(triangle) + k]) + c];
  real e1[3], e2[3], s[3], d[3] = {r.dir[0], r.dir[1], r.dir[2]};
  for (int c = 0; c < 3; ++c) {
    e1[c] = v[1][c] - v[0][c];
    e2[c] = v[2][c] - v[0][c];
    s[c] = real(r.org[c]) - v[0][c];
  }
  real p[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]};
  real det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
  ExactHit h;
  h.scale = double(std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]));
  if (det == 0) return h;
  real q[3] = {s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0]};
  real u = (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]) / det;
  real w = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) / det;
  real t = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) / det;
  real b0 = 1 - u - w;
  h.t = double(t);
  h.margin = double(std::min({b0, u, w}) / std::max({b0, u, w, real(1e-30)}));
  h.hit = h.margin >= 0 && t >= r.tmin && t <= r.tmax;
  return h;
}

namespace {
// Within this relative barycentric distance of an edge, float tests may legitimately differ.
constexpr double edge_noise = 1e-5;

enum class Verdict { Ours, Reference, Edge };

// Which side is right about ray r: the nearest hit that exact arithmetic confirms, at the distance it gives
// (within `tolerance`; occlusion reports no distance to check).
Verdict judge(const Mesh& mesh, const Ray& r, const Hit& ours, const Hit& ref, bool any_hit, double tolerance) {
  bool h1 = ours.id != BVHKIT_INVALID, h2 = ref.id != BVHKIT_INVALID;
  // Embree's occlusion test names no occluder unless asked to (id 0 is then ambiguous): such a disagreement
  // cannot show us right.
  bool ref_named = h2 && (!any_hit || ref.t != r.tmin || ref.id != 0);
  if (any_hit && h2 && !h1 && !ref_named) return Verdict::Reference;
  ExactHit e1 = h1 ? exact_intersection(mesh, r, ours.id) : ExactHit{};
  ExactHit e2 = ref_named ? exact_intersection(mesh, r, ref.id) : ExactHit{};
  bool near_edge = (h1 && std::fabs(e1.margin) < edge_noise) || (ref_named && std::fabs(e2.margin) < edge_noise);
  bool ours_valid = h1 && e1.hit && (any_hit || e1.accurate(ours.t, tolerance));
  bool ref_valid = ref_named && e2.hit && (any_hit || e2.accurate(ref.t, tolerance));
  bool ours_right, ref_right;
  if (!h1) {  // we missed: right unless the reference's hit is real
    ours_right = !ref_valid;
    ref_right = ref_valid;
  } else if (!h2 || (any_hit && !ref_named)) {
    ours_right = ours_valid;
    ref_right = !ours_valid;
  } else {  // both hit at different distances: the nearer valid hit is right
    ours_right = ours_valid && (!ref_valid || e1.t <= e2.t);
    ref_right = ref_valid && (!ours_valid || e2.t < e1.t);
  }
  if (near_edge) return Verdict::Edge;
  return ours_right && !ref_right ? Verdict::Ours : Verdict::Reference;
}
}  // namespace

Agreement agree(const Mesh& mesh, const std::vector<Ray>& rays, const std::vector<Hit>& ours,
                const std::vector<Hit>& reference, bool any_hit, double tolerance) {
  Agreement a;
  a.rays = rays.size();
  for (std::size_t i = 0; i < rays.size(); ++i) {
    bool h1 = ours[i].id != BVHKIT_INVALID, h2 = reference[i].id != BVHKIT_INVALID;
    bool disagree = h1 != h2, inexact = false;
    if (h1 && !any_hit) {  // our distance against the exact one, wherever we hit
      ExactHit e = exact_intersection(mesh, rays[i], ours[i].id);
      a.max_exact_rel_t = std::max(a.max_exact_rel_t, std::fabs(double(ours[i].t) - e.t) / std::max(std::fabs(e.t), 1e-3 * e.scale));
      inexact = !e.accurate(ours[i].t, tolerance);
      a.ours_inexact += inexact;
    }
    if (!disagree && h1 && !any_hit) {
      double e = relative_t_error(rays[i], ours[i].t, reference[i].t);
      a.max_rel_t = std::max(a.max_rel_t, e);
      if (e > tolerance)
        disagree = true;
      else if (ours[i].id != reference[i].id)
        ++a.ties;
    }
    if (!disagree) {
      a.ours_wrong += inexact;
      continue;
    }
    ++(h1 != h2 ? a.hit_miss : a.far_t);
    if (inexact) {  // whoever is right about the triangle, our distance is wrong
      ++a.ours_wrong;
      continue;
    }
    switch (judge(mesh, rays[i], ours[i], reference[i], any_hit, tolerance)) {
      case Verdict::Ours: ++a.reference_wrong; break;
      case Verdict::Reference: ++a.ours_wrong; break;
      case Verdict::Edge: ++a.on_edge; break;
    }
  }
  return a;
}

Scene::Scene(const Device& device, const Mesh& mesh, RTCSceneFlags flags, Quality quality)
    : vertices_(mesh.positions), indices_(mesh.indices.begin(), mesh.indices.end()) {
  vertices_.push_back(0);
  scene_ = rtcNewScene(device.get());
  rtcSetSceneFlags(scene_, flags);
  RTCBuildQuality q = quality == Quality::Low ? RTC_BUILD_QUALITY_LOW
                      : quality == Quality::High ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  rtcSetSceneBuildQuality(scene_, q);
  if (mesh.triangle_count()) {
    RTCGeometry g = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices_.data(), 0, 12, mesh.vertex_count());
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, indices_.data(), 0, 12, mesh.triangle_count());
    rtcSetGeometryBuildQuality(g, q);
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene_, g);
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(scene_);
}

Scene::~Scene() { rtcReleaseScene(scene_); }

std::vector<Hit> Scene::trace(const std::vector<Ray>& rays, bool any_hit, unsigned threads, bool name_occluders) const {
  std::vector<Hit> hits(rays.size(), Hit{INFINITY, BVHKIT_INVALID, 0, 0});
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  std::atomic<std::size_t> next{0};
  const std::size_t batch = 1024;
  auto work = [&] {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    for (;;) {
      std::size_t begin = next.fetch_add(batch);
      if (begin >= rays.size()) return;
      std::size_t end = std::min(rays.size(), begin + batch);
      for (std::size_t i = begin; i < end; ++i) {
        const Ray& r = rays[i];
        if (!ray_is_valid(r)) continue;
        RTCRayHit rh;
        rh.ray.org_x = r.org[0];
        rh.ray.org_y = r.org[1];
        rh.ray.org_z = r.org[2];
        rh.ray.tnear = r.tmin;
        rh.ray.dir_x = r.dir[0];
        rh.ray.dir_y = r.dir[1];
        rh.ray.dir_z = r.dir[2];
        rh.ray.time = 0;
        rh.ray.tfar = r.tmax;
        rh.ray.mask = ~0u;
        rh.ray.id = 0;
        rh.ray.flags = 0;
        if (any_hit) {
          rtcOccluded1(scene_, &context, &rh.ray);
          if (rh.ray.tfar != -INFINITY) continue;
          hits[i] = Hit{r.tmin, 0, 0, 0};
          if (!name_occluders) continue;
          rh.ray.tfar = r.tmax;
          rh.hit.geomID = rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
          rtcIntersect1(scene_, &context, &rh);
          if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) hits[i] = Hit{rh.ray.tfar, rh.hit.primID, rh.hit.u, rh.hit.v};
        } else {
          rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
          rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
          rtcIntersect1(scene_, &context, &rh);
          if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) hits[i] = Hit{rh.ray.tfar, rh.hit.primID, rh.hit.u, rh.hit.v};
        }
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return hits;
}

Timing time_and_reference(const Scene& plain, const Scene& robust, const std::vector<Ray>& rays, bool any_hit,
                          unsigned repeat) {
  auto now = [] { return std::chrono::steady_clock::now(); };
  auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  Timing t{INFINITY, INFINITY, {}};
  for (unsigned r = 0; r < std::max(repeat, 1u); ++r) {
    auto t0 = now();
    plain.trace(rays, any_hit);
    auto t1 = now();
    t.reference = robust.trace(rays, any_hit);
    t.ms = std::min(t.ms, ms(t0, t1));
    t.robust_ms = std::min(t.robust_ms, ms(t1, now()));
  }
  if (any_hit) t.reference = robust.trace(rays, true, 0, true);  // name the occluders for judging
  return t;
}

}  // namespace bvhkit::embree
