#pragma once
// Embree 3 traversal as the reference for hits and speed: rtcIntersect1 / rtcOccluded1 on all cores.
#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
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

  /// Closest hits, or with any_hit occlusion, on `threads` threads (0: all cores). Embree says only whether
  /// a ray is occluded: the id is 0 for occluded rays unless name_occluders, which asks rtcIntersect1 for
  /// the nearest occluder of each occluded ray (for judging disagreements; not for timing). Rays that bvhkit
  /// calls invalid are misses here too, without reaching Embree.
  std::vector<Hit> trace(const std::vector<Ray>& rays, bool any_hit = false, unsigned threads = 0,
                         bool name_occluders = false) const;

 private:
  RTCScene scene_;
  std::vector<float> vertices_;  // padded copy: Embree reads 16 bytes at the last vertex
  std::vector<unsigned> indices_;
};

/// bvhkit's definition of an invalid ray (types.h), for references that need it on the host.
bool ray_is_valid(const Ray& r);

/// |t1 − t2| relative to the larger of t and |origin|/|dir|: how far two float implementations may differ,
/// since a distance computed in float is only as precise as the coordinates it starts from (a hit near a
/// far origin carries the origin's rounding). Our own distances are held to the exact one (ExactHit::accurate).
double relative_t_error(const Ray& r, float t1, float t2);

/// The ray's intersection with one triangle in extended precision (long double: products of floats are
/// exact): whether it hits within [tmin, tmax], its t, and its smallest barycentric coordinate relative to
/// the largest (negative outside; near 0 on an edge, where float tests may legitimately differ).
struct ExactHit {
  bool hit = false;
  double t = 0, margin = -1;
  double scale = 0;  ///< |origin − the triangle's first vertex| / |dir|: the local length scale, in units of t
  /// Whether a reported distance is the exact one within `tolerance`, relative to t (and to a thousandth
  /// of the local scale for hits next to the origin): not to the origin's distance from (0, 0, 0).
  bool accurate(float reported, double tolerance) const {
    return std::fabs(double(reported) - t) <= tolerance * std::max(std::fabs(t), 1e-3 * scale);
  }
};
ExactHit exact_intersection(const Mesh& mesh, const Ray& ray, std::uint32_t triangle);

/// How two sets of hits for the same rays agree. Disagreements are judged by exact_intersection of the
/// triangles each side reported: the right answer is the nearest valid hit.
struct Agreement {
  std::size_t rays = 0;
  std::size_t hit_miss = 0;  ///< one hits, the other misses
  std::size_t far_t = 0;     ///< both hit, at distances differing by more than `tolerance` (relative_t_error)
  std::size_t ties = 0;      ///< both hit at the same distance, on different triangles (shared edges, coplanar)
  double max_rel_t = 0;      ///< the largest relative_t_error of rays that both hit
  double max_exact_rel_t = 0;  ///< the largest error of our closest-hit distances against the exact ones
  std::size_t ours_inexact = 0;     ///< our closest hits whose distance is not the exact one (counted in ours_wrong)
  std::size_t ours_wrong = 0;       ///< rays where exact arithmetic sides with the reference, or our distance is inexact
  std::size_t reference_wrong = 0;  ///< disagreements where exact arithmetic sides with us
  std::size_t on_edge = 0;          ///< disagreements decided by a hit within float noise of an edge
  std::size_t mismatches() const { return hit_miss + far_t; }
};
/// Embree on a ray set: the fastest of `repeat` runs of the default and the robust scene (interleaved),
/// and the robust scene's hits as the reference, their occluders named for occlusion (for judging).
struct Timing {
  double ms = 0, robust_ms = 0;
  std::vector<Hit> reference;
};
Timing time_and_reference(const Scene& plain, const Scene& robust, const std::vector<Ray>& rays, bool any_hit,
                          unsigned repeat);

/// Compares hits (for occlusion, only hit vs miss; an occlusion only the reference reports counts as
/// ours_wrong unless the reference names its occluder, see Scene::trace).
Agreement agree(const Mesh& mesh, const std::vector<Ray>& rays, const std::vector<Hit>& ours,
                const std::vector<Hit>& reference, bool any_hit, double tolerance = 1e-5);

}  // namespace bvhkit::embree
