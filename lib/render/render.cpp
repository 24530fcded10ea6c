#include "bvhkit/render.hpp"

#include <chrono>
#include <cmath>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "bvhkit/rays.hpp"

namespace bvhkit {

namespace {
using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }
float luminance(const float* c) { return 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2]; }

// Point lights and emissive triangles with their share of the total power.
std::vector<RenderLight> scene_lights(const Scene& scene) {
  std::vector<RenderLight> lights;
  std::vector<double> power;
  for (const Light& l : scene.lights) {
    if (l.type != Light::Type::Point) continue;  // spot and directional lights are not sampled
    RenderLight r{};
    r.kind = 0;
    for (int k = 0; k < 3; ++k) r.p0[k] = l.position[k], r.emission[k] = l.color[k] * l.intensity;
    power.push_back(4 * M_PI * luminance(r.emission));
    lights.push_back(r);
  }
  const Mesh& m = scene.mesh;
  for (std::size_t t = 0; t < scene.material_ids.size() && t < m.triangle_count(); ++t) {
    const Material& mat = scene.materials.at(scene.material_ids[t]);
    if (!(luminance(mat.emission.data()) > 0)) continue;
    RenderLight r{};
    r.kind = 1;
    float* p[3] = {r.p0, r.p1, r.p2};
    for (int v = 0; v < 3; ++v) {
      const std::size_t index = m.indices[3 * t + v];
      if (index >= m.vertex_count())
        throw Error("render: emissive triangle " + std::to_string(t) + " has a vertex index out of range");
      for (int k = 0; k < 3; ++k) p[v][k] = m.positions[3 * index + k];
    }
    double e1[3], e2[3];
    for (int k = 0; k < 3; ++k) e1[k] = r.p1[k] - r.p0[k], e2[k] = r.p2[k] - r.p0[k];
    double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
    r.area = float(0.5 * std::sqrt(cx * cx + cy * cy + cz * cz));
    if (!(r.area > 0)) continue;
    for (int k = 0; k < 3; ++k) r.emission[k] = mat.emission[k];
    power.push_back(M_PI * r.area * luminance(r.emission));
    lights.push_back(r);
  }
  double total = 0;
  for (double p : power) total += p;
  double running = 0;
  for (std::size_t i = 0; i < lights.size(); ++i) {
    running += power[i];
    lights[i].cdf = float(running / total);
    lights[i].probability = float(power[i] / total);
  }
  if (!lights.empty()) lights.back().cdf = 1.0f;
  return lights;
}
}  // namespace

double render_ray_budget(const RenderOptions& o) {
  return double(o.width) * o.height * o.samples * o.bounces * (1.0 + o.shadow_rays);
}

Image render(Context& ctx, Tracer& tracer, const DeviceMesh& mesh, const Scene& scene, const Camera& camera,
             const RenderOptions& o, RenderStats* stats) {
  if (o.width == 0 || o.height == 0 || std::uint64_t(o.width) * o.height > (1u << 26))
    throw Error("render: the image size must be between 1x1 and 2^26 pixels");
  if (o.samples == 0 || o.bounces == 0 || o.shadow_rays > 16)
    throw Error("render: samples and bounces must be at least 1, shadow_rays at most 16");
  if (mesh.triangle_count != scene.mesh.triangle_count())
    throw Error("render: the device mesh is not the scene's (" + std::to_string(mesh.triangle_count) + " vs " +
                std::to_string(scene.mesh.triangle_count()) + " triangles)");
  {  // compile the traversal kernels first: compilation is not part of any timing (Context::compile_ms)
    Buffer<Ray> one(ctx, std::vector<Ray>{Ray{{0, 0, 0}, 0, {0, 0, 1}, 1}});
    Buffer<Hit> hit(ctx, 1);
    tracer.trace(one, hit, Query::Closest);
    tracer.trace(one, hit, Query::Any);
    for (const char* k : {"start_paths", "shade", "accumulate", "compact"}) ctx.impl().kernel("render/path.cl", k);
  }
  auto start = Clock::now();
  detail::AllocationPurpose purpose(ctx, "the path tracer's rays and image");
  RenderStats local;
  RenderStats& st = stats ? *stats : local;
  st = {};
  const std::uint32_t pixels = o.width * o.height, s_rays = o.shadow_rays;
  const std::size_t shadow_slots = std::size_t(pixels) * std::max(1u, s_rays);
  // Per-triangle materials: base colour and emission (grey and none when the scene has no materials).
  std::size_t nt = scene.mesh.triangle_count();
  std::vector<cl_float4> albedo(std::max<std::size_t>(nt, 1), cl_float4{{0.8f, 0.8f, 0.8f, 0}}),
      emission(std::max<std::size_t>(nt, 1), cl_float4{{0, 0, 0, 0}});
  for (std::size_t t = 0; t < scene.material_ids.size() && t < nt; ++t) {
    const Material& m = scene.materials.at(scene.material_ids[t]);
    albedo[t] = cl_float4{{m.base_color[0], m.base_color[1], m.base_color[2], 0}};
    emission[t] = cl_float4{{m.emission[0], m.emission[1], m.emission[2], 0}};
  }
  std::vector<RenderLight> lights = scene_lights(scene);
  Buffer<cl_float4> d_albedo(ctx, albedo), d_emission(ctx, emission);
  Buffer<RenderLight> d_lights(ctx, std::max<std::size_t>(lights.size(), 1));
  if (!lights.empty()) d_lights.upload(lights);
  Buffer<cl_float4> image(ctx, pixels);
  image.fill_zero();
  Buffer<Ray> rays(ctx, pixels), next_rays(ctx, pixels), shadow(ctx, shadow_slots);
  Buffer<Hit> hits(ctx, pixels), shadow_hits(ctx, shadow_slots);
  Buffer<PathState> paths(ctx, pixels), next_paths(ctx, pixels);
  Buffer<cl_float4> shadow_light(ctx, shadow_slots);
  Buffer<std::uint32_t> keep(ctx, pixels), offsets(ctx, pixels);

  // The camera frame, with the field of view in the lengths of right and up.
  const CameraFrame f = camera_frame(camera, o.width, o.height);
  const float sx = f.tan_half * f.aspect, sy = f.tan_half;
  cl_float4 position{{f.position[0], f.position[1], f.position[2], 0}},
      forward{{f.forward[0], f.forward[1], f.forward[2], 0}},
      right{{f.right[0] * sx, f.right[1] * sx, f.right[2] * sx, 0}}, up{{f.up[0] * sy, f.up[1] * sy, f.up[2] * sy, 0}};

  auto& impl = ctx.impl();
  const char* src = "render/path.cl";
  auto timed_trace = [&](const Buffer<Ray>& in, Buffer<Hit>& out, Query q, std::uint32_t n, double& ms) {
    ctx.finish();
    auto t = Clock::now();
    tracer.trace(in, out, q, n);
    ctx.finish();
    ms += ms_since(t);
  };
  for (std::uint32_t sample = 0; sample < o.samples; ++sample) {
    detail::launch(ctx, impl.kernel(src, "start_paths"), pixels, 64, position, forward, right, up, o.width, o.height,
                   sample, o.seed, rays, paths);
    std::uint32_t count = pixels;
    for (std::uint32_t depth = 0; count > 0; ++depth) {
      timed_trace(rays, hits, Query::Closest, count, depth == 0 ? st.primary_ms : st.secondary_ms);
      (depth == 0 ? st.primary : st.secondary) += count;
      detail::launch(ctx, impl.kernel(src, "shade"), count, 64, rays, hits, count, paths, mesh.positions, mesh.indices,
                     d_albedo, d_emission, d_lights, std::uint32_t(lights.size()), s_rays, o.bounces,
                     std::uint32_t(o.russian_roulette), o.seed, sample, image, shadow, shadow_light, next_rays,
                     next_paths, keep);
      if (s_rays > 0 && !lights.empty()) {
        timed_trace(shadow, shadow_hits, Query::Any, count * s_rays, st.shadow_ms);
        st.shadow += std::uint64_t(count) * s_rays;
        detail::launch(ctx, impl.kernel(src, "accumulate"), count, 64, paths, count, s_rays, shadow_hits, shadow_light,
                       image);
      }
      std::uint32_t next = detail::exclusive_scan(ctx, keep, count, offsets);
      detail::launch(ctx, impl.kernel(src, "compact"), count, 64, keep, offsets, count, next_rays, next_paths, rays,
                     paths);
      count = next;
    }
    if (o.on_progress) o.on_progress(double(sample + 1) / o.samples);
  }
  std::vector<cl_float4> sum = image.download();
  Image out;
  out.width = o.width;
  out.height = o.height;
  out.rgb.resize(std::size_t(pixels) * 3);
  for (std::size_t i = 0; i < pixels; ++i)
    for (int k = 0; k < 3; ++k) out.rgb[3 * i + k] = sum[i].s[k] / float(o.samples);
  st.render_ms = ms_since(start);
  return out;
}

}  // namespace bvhkit
