#pragma once
// Embree 3 traversal as the reference for hits and speed: rtcIntersect1 / rtcOccluded1 on all cores.
#include <embree3/rtcore.h>

#include <vector>

#include "bvhkit/scene.hpp"
#include "bvhkit/types.h"
#include "embree_reference.hpp"

namespace bvhkit::embree {

/// A committed Embree triangle scene of the mesh (build quality and scene flags as given).
class Scene {
 public:
  Scene(const Device& device, const Mesh& mesh, RTCSceneFlags flags = RTC_SCENE_FLAG_NONE,
        Quality quality = Quality::Medium);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  /// Closest hits, or with any_hit occlusion (Embree says only whether a ray is occluded: id 0 for occluded
  /// rays, BVHKIT_INVALID otherwise), on `threads` threads (0: all cores). Rays that bvhkit calls invalid
  /// are misses here too, without reaching Embree.
  std::vector<Hit> trace(const std::vector<Ray>& rays, bool any_hit = false, unsigned threads = 0) const;

 private:
  RTCScene scene_;
  std::vector<float> vertices_;  // padded copy: Embree reads 16 bytes at the last vertex
  std::vector<unsigned> indices_;
};

/// bvhkit's definition of an invalid ray (types.h), for references that need it on the host.
bool ray_is_valid(const Ray& r);

}  // namespace bvhkit::embree
