#pragma once
// The comparison's ray workload, generated on the host: camera rays, shadow rays to a light, and
// cosine-distributed diffuse rays from the camera rays' hits.
#include <array>
#include <cstdint>
#include <vector>

#include "bvhkit/scene.hpp"
#include "bvhkit/types.h"

namespace bvhkit {

/// A camera's frame for an image of width x height: unit forward, right and up vectors, tan(yfov / 2) and
/// the aspect ratio (the camera's when it has one, else width / height). The point (sx, sy) of [-1, 1]^2
/// on the image plane (sy up) lies along forward + sx tan_half aspect right + sy tan_half up.
struct CameraFrame {
  std::array<float, 3> position, forward, right, up;
  float tan_half, aspect;
};
CameraFrame camera_frame(const Camera& camera, std::uint32_t width, std::uint32_t height);

/// One primary ray per pixel through its centre, rows from the top; the camera's aspect ratio when it has
/// one, else width/height. tmin 0, tmax +inf.
std::vector<Ray> camera_rays(const Camera& camera, std::uint32_t width, std::uint32_t height);

/// Secondary rays and the index of the ray whose hit each one starts from.
struct SecondaryRays {
  std::vector<Ray> rays;
  std::vector<std::uint32_t> source;
};

/// From every hit towards `light`: dir = light − p (not normalised), t in [offset, 1 − 1e-4], where the
/// offset covers the hit point's rounding error (1e-5 of its distance travelled and magnitude).
SecondaryRays shadow_rays(const std::vector<Ray>& rays, const std::vector<Hit>& hits, const std::array<float, 3>& light);

/// From every hit, one cosine-distributed direction about the geometric normal on the side the ray came
/// from (fixed seed: reproducible), t in [offset, +inf).
SecondaryRays diffuse_rays(const std::vector<Ray>& rays, const std::vector<Hit>& hits, const Mesh& mesh,
                           std::uint32_t seed = 1);

}  // namespace bvhkit
