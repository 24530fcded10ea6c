#include "bvhkit/rays.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace bvhkit {

namespace {
using V3 = std::array<float, 3>;
V3 sub(V3 a, V3 b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
V3 add(V3 a, V3 b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
V3 mul(V3 a, float s) { return {a[0] * s, a[1] * s, a[2] * s}; }
float dot(V3 a, V3 b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
V3 cross(V3 a, V3 b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
V3 normalize(V3 a) {
  float l = std::sqrt(dot(a, a));
  return l > 0 ? mul(a, 1.0f / l) : a;
}
Ray make_ray(V3 o, V3 d, float tmin, float tmax) { return Ray{{o[0], o[1], o[2]}, tmin, {d[0], d[1], d[2]}, tmax}; }

V3 hit_point(const Ray& r, const Hit& h) {
  return {r.org[0] + h.t * r.dir[0], r.org[1] + h.t * r.dir[1], r.org[2] + h.t * r.dir[2]};
}
// The rounding error of a hit point grows with the ray's origin, its length and the point's magnitude.
float offset_for(const Ray& r, const Hit& h, V3 p) {
  float scale = std::fabs(h.t) * std::sqrt(dot({r.dir[0], r.dir[1], r.dir[2]}, {r.dir[0], r.dir[1], r.dir[2]}));
  for (int k = 0; k < 3; ++k) scale = std::max({scale, std::fabs(r.org[k]), std::fabs(p[k])});
  return 1e-5f * std::max(scale, 1e-30f);
}
}  // namespace

CameraFrame camera_frame(const Camera& c, std::uint32_t width, std::uint32_t height) {
  CameraFrame f;
  f.position = c.position;
  f.forward = normalize(c.forward);
  f.right = normalize(cross(f.forward, c.up));
  f.up = cross(f.right, f.forward);
  f.tan_half = std::tan(0.5f * c.yfov);
  f.aspect = c.aspect > 0 ? c.aspect : float(width) / float(height);
  return f;
}

std::vector<Ray> camera_rays(const Camera& c, std::uint32_t width, std::uint32_t height) {
  std::vector<Ray> rays;
  rays.reserve(std::size_t(width) * height);
  const CameraFrame f = camera_frame(c, width, height);
  for (std::uint32_t y = 0; y < height; ++y)
    for (std::uint32_t x = 0; x < width; ++x) {
      float sx = (2.0f * (x + 0.5f) / width - 1.0f) * f.tan_half * f.aspect;
      float sy = (1.0f - 2.0f * (y + 0.5f) / height) * f.tan_half;
      rays.push_back(make_ray(c.position, normalize(add(f.forward, add(mul(f.right, sx), mul(f.up, sy)))), 0.0f, INFINITY));
    }
  return rays;
}

SecondaryRays shadow_rays(const std::vector<Ray>& rays, const std::vector<Hit>& hits, const std::array<float, 3>& light) {
  SecondaryRays out;
  for (std::size_t i = 0; i < rays.size() && i < hits.size(); ++i) {
    if (hits[i].id == BVHKIT_INVALID) continue;
    V3 p = hit_point(rays[i], hits[i]);
    V3 d = sub(light, p);
    float length = std::sqrt(dot(d, d));
    if (!(length > 0)) continue;
    out.rays.push_back(make_ray(p, d, std::min(offset_for(rays[i], hits[i], p) / length, 0.5f), 1.0f - 1e-4f));
    out.source.push_back(std::uint32_t(i));
  }
  return out;
}

SecondaryRays diffuse_rays(const std::vector<Ray>& rays, const std::vector<Hit>& hits, const Mesh& mesh,
                           std::uint32_t seed) {
  SecondaryRays out;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  const float two_pi = 6.2831853f;
  for (std::size_t i = 0; i < rays.size() && i < hits.size(); ++i) {
    if (hits[i].id == BVHKIT_INVALID) continue;
    V3 v[3];
    for (int k = 0; k < 3; ++k) {
      const float* q = &mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(hits[i].id) + k])];
      v[k] = {q[0], q[1], q[2]};
    }
    V3 n = normalize(cross(sub(v[1], v[0]), sub(v[2], v[0])));
    float u1 = uniform(rng), u2 = uniform(rng);
    if (dot(n, n) == 0) continue;  // a degenerate triangle has no normal
    if (dot(n, {rays[i].dir[0], rays[i].dir[1], rays[i].dir[2]}) > 0) n = mul(n, -1.0f);
    V3 a = std::fabs(n[0]) > 0.9f ? V3{0, 1, 0} : V3{1, 0, 0};
    V3 t = normalize(cross(n, a)), b = cross(n, t);
    float r = std::sqrt(u1), phi = two_pi * u2;
    V3 d = normalize(add(add(mul(t, r * std::cos(phi)), mul(b, r * std::sin(phi))), mul(n, std::sqrt(1.0f - u1))));
    V3 p = hit_point(rays[i], hits[i]);
    out.rays.push_back(make_ray(p, d, offset_for(rays[i], hits[i], p), INFINITY));
    out.source.push_back(std::uint32_t(i));
  }
  return out;
}

}  // namespace bvhkit
