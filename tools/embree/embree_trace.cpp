#include "embree_trace.hpp"

#include <algorithm>
#include <atomic>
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

Agreement agree(const std::vector<Ray>& rays, const std::vector<Hit>& ours, const std::vector<Hit>& reference,
                bool any_hit, double tolerance) {
  Agreement a;
  a.rays = rays.size();
  for (std::size_t i = 0; i < rays.size(); ++i) {
    bool h1 = ours[i].id != BVHKIT_INVALID, h2 = reference[i].id != BVHKIT_INVALID;
    if (h1 != h2) {
      ++a.hit_miss;
      continue;
    }
    if (!h1 || any_hit) continue;
    double e = relative_t_error(rays[i], ours[i].t, reference[i].t);
    a.max_rel_t = std::max(a.max_rel_t, e);
    if (e > tolerance)
      ++a.far_t;
    else if (ours[i].id != reference[i].id)
      ++a.ties;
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

std::vector<Hit> Scene::trace(const std::vector<Ray>& rays, bool any_hit, unsigned threads) const {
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
          if (rh.ray.tfar == -INFINITY) hits[i] = Hit{r.tmin, 0, 0, 0};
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

}  // namespace bvhkit::embree
