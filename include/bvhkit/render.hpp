#pragma once
#include <cstdint>
#include <functional>
#include <vector>

#include "bvhkit/mesh_buffer.hpp"
#include "bvhkit/scene.hpp"
#include "bvhkit/trace.hpp"

namespace bvhkit {

/// The wavefront path tracer's parameters (the comparison's workload).
struct RenderOptions {
  std::uint32_t width = 1024, height = 768;
  std::uint32_t samples = 32;      ///< paths per pixel
  std::uint32_t bounces = 8;       ///< path vertices with next-event estimation, the camera ray's hit included
  std::uint32_t shadow_rays = 2;   ///< next-event estimation rays per vertex
  bool russian_roulette = false;   ///< end paths by chance (throughput-preserving) instead of only at `bounces`
  std::uint32_t seed = 1;          ///< the same seed gives the same image
  /// Called after each sample pass with the fraction done (a progress bar).
  std::function<void(double done)> on_progress;
};

/// The most rays one render traces: width x height x samples x bounces x (1 + shadow_rays), a camera or
/// continuation ray and the shadow rays at each path vertex (paths that leave the scene end sooner): the
/// workload Method::Auto plans a render's tree for.
double render_ray_budget(const RenderOptions& options);

/// Rays traced per type and their trace time (the tracer's, reordering included when it is on).
struct RenderStats {
  std::uint64_t primary = 0, secondary = 0, shadow = 0;  ///< shadow: samples x shadow_rays per path vertex
  double primary_ms = 0, secondary_ms = 0, shadow_ms = 0;
  double render_ms = 0;  ///< the whole render, uploads and the image's download included, kernel compilation not
};

/// Linear RGB radiance per pixel, rows from the top.
struct Image {
  std::uint32_t width = 0, height = 0;
  std::vector<float> rgb;
};

/// Renders `camera`'s view of `scene` (whose mesh is `mesh` on the device, traced by `tracer`): Lambertian
/// surfaces with the materials' base colours, light from the scene's point lights and emissive triangles
/// (picked by power for next-event estimation), no environment. Rays stay on the device between stages;
/// finished paths are compacted away. Throws Error for bad options or a mesh that is not the tracer's.
Image render(Context& ctx, Tracer& tracer, const DeviceMesh& mesh, const Scene& scene, const Camera& camera,
             const RenderOptions& options = {}, RenderStats* stats = nullptr);

}  // namespace bvhkit
