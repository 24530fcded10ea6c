/* The wavefront path tracer's stages (the tracer traces between them): start_paths (camera rays),
 * shade (emission seen by camera rays, next-event estimation towards lights picked by power, a
 * cosine-distributed Lambertian continuation), accumulate (the unoccluded shadow rays' light into the
 * image), compact (the continuing paths, in order). Random numbers come from a hash of (seed, sample,
 * pixel, depth, use), so an image does not depend on the order in which paths run. */
#include "bvhkit/types.h"

#define PI 3.14159265358979f

inline uint hash(uint x) {
  x ^= x >> 16;
  x *= 0x7FEB352Du;
  x ^= x >> 15;
  x *= 0x846CA68Bu;
  x ^= x >> 16;
  return x;
}
/* A uniform number in [0, 1) for one use at one path vertex. */
inline float random(uint seed, uint sample, uint pixel, uint depth, uint use) {
  uint h = hash(seed ^ hash(sample * 0x9E3779B9u ^ hash(pixel ^ hash(depth * 0x85EBCA6Bu ^ hash(use)))));
  return (float)(h >> 8) * (1.0f / 16777216.0f);
}

/* a float3 from any float[3] (private or global) */
#define load3(p) ((float3)((p)[0], (p)[1], (p)[2]))

inline Ray make_ray(float3 o, float3 d, float tmin, float tmax) {
  Ray r = {{o.x, o.y, o.z}, tmin, {d.x, d.y, d.z}, tmax};
  return r;
}

inline PathState make_path(float3 throughput, uint pixel, uint depth) {
  PathState p = {{throughput.x, throughput.y, throughput.z}, pixel, depth, {0, 0, 0}};
  return p;
}

__kernel void start_paths(float4 position, float4 forward, float4 right, float4 up, uint width, uint height,
                          uint sample, uint seed, __global Ray* rays, __global PathState* paths) {
  uint i = get_global_id(0);
  if (i >= width * height) return;
  uint x = i % width, y = i / width;
  float sx = 2.0f * ((float)x + random(seed, sample, i, 0, 100)) / (float)width - 1.0f;
  float sy = 1.0f - 2.0f * ((float)y + random(seed, sample, i, 0, 101)) / (float)height;
  float3 d = normalize(forward.xyz + sx * right.xyz + sy * up.xyz); /* right and up carry the field of view */
  rays[i] = make_ray(position.xyz, d, 0.0f, INFINITY);
  paths[i] = make_path((float3)(1.0f), i, 0);
}

/* The light picked by u over the power CDF (binary search). */
inline uint pick_light(__global const RenderLight* lights, uint count, float u) {
  uint lo = 0, hi = count - 1;
  while (lo < hi) {
    uint mid = (lo + hi) / 2;
    if (lights[mid].cdf > u) hi = mid; else lo = mid + 1;
  }
  return lo;
}

/* One path vertex per work-item. Writes SHADOW_RAYS shadow rays (a zero-length, invalid one where no light
 * is sampled) with their would-be contributions, and the continuation ray with keep[k] = 1 when the path
 * goes on. */
__kernel void shade(__global const Ray* rays, __global const Hit* hits, uint count, __global const PathState* paths,
                    __global const float* positions, __global const uint* indices, __global const float4* albedo,
                    __global const float4* emission, __global const RenderLight* lights, uint light_count,
                    uint shadow_rays, uint bounces, uint roulette, uint seed, uint sample, __global float4* image,
                    __global Ray* shadow, __global float4* shadow_light, __global Ray* next_rays,
                    __global PathState* next_paths, __global uint* keep) {
  uint k = get_global_id(0);
  if (k >= count) return;
  PathState path = paths[k];
  Hit h = hits[k];
  keep[k] = 0;
  Ray invalid = {{0, 0, 0}, 1.0f, {0, 0, 0}, 0.0f}; /* tmin > tmax: misses by definition */
  for (uint s = 0; s < shadow_rays; ++s) {
    shadow[k * shadow_rays + s] = invalid;
    shadow_light[k * shadow_rays + s] = (float4)(0.0f);
  }
  if (h.id == BVHKIT_INVALID) return; /* no environment light */
  Ray r = rays[k];
  float3 throughput = load3(path.throughput);
  float3 o = load3(r.org), d = load3(r.dir);
  float3 p = o + h.t * d;
  uint3 tri = vload3(h.id, indices);
  float3 a = vload3(tri.x, positions), b = vload3(tri.y, positions), c = vload3(tri.z, positions);
  float3 n = cross(b - a, c - a);
  float nl = length(n);
  if (!(nl > 0.0f)) return; /* a degenerate triangle: the path ends */
  n /= nl;
  if (dot(n, d) > 0.0f) n = -n; /* the side the ray came from */
  float3 rho = albedo[h.id].xyz;
  if (path.depth == 0) image[path.pixel] += (float4)(throughput * emission[h.id].xyz, 0.0f);
  /* leave the surface by its rounding error, scaled to the point's magnitude */
  float scale = fmax(fmax(fabs(p.x), fabs(p.y)), fmax(fabs(p.z), h.t * length(d)));
  float3 origin = p + n * (1e-5f * scale + 1e-30f);
  uint pixel = path.pixel, depth = path.depth;
  for (uint s = 0; s < shadow_rays && light_count > 0; ++s) {
    uint l = pick_light(lights, light_count, random(seed, sample, pixel, depth, 2 * s));
    RenderLight light = lights[l];
    float3 q, radiance = load3(light.emission);
    float geometry;
    if (light.kind == 0) {
      q = load3(light.p0);
      float3 w = q - origin;
      float d2 = dot(w, w);
      geometry = fmax(0.0f, dot(n, w)) / (d2 * sqrt(d2));
    } else {
      float u1 = random(seed, sample, pixel, depth, 2 * s + 1), u2 = random(seed, sample, pixel, depth, 2 * s + 41);
      float su = sqrt(u1);
      float3 v0 = load3(light.p0), v1 = load3(light.p1), v2 = load3(light.p2);
      q = (1.0f - su) * v0 + su * (1.0f - u2) * v1 + su * u2 * v2;
      float3 w = q - origin, ln = normalize(cross(v1 - v0, v2 - v0));
      float d2 = dot(w, w);
      geometry = fmax(0.0f, dot(n, w)) * fabs(dot(ln, w)) / (d2 * d2) * light.area;
    }
    float weight = geometry / (light.probability * (float)shadow_rays);
    if (!(weight > 0.0f) || !isfinite(weight)) continue;
    shadow[k * shadow_rays + s] = make_ray(origin, q - origin, 0.0f, 1.0f - 1e-4f); /* short of the light */
    shadow_light[k * shadow_rays + s] = (float4)(throughput * rho * (1.0f / PI) * radiance * weight, 0.0f);
  }
  if (depth + 1 >= bounces) return;
  float3 next = throughput * rho;
  if (roulette) {
    float survive = fmin(0.95f, fmax(rho.x, fmax(rho.y, rho.z)));
    if (random(seed, sample, pixel, depth, 90) >= survive) return;
    next /= survive;
  }
  if (!(fmax(next.x, fmax(next.y, next.z)) > 0.0f)) return;
  /* cosine-distributed about n: the Lambertian BRDF times cos over the pdf is the albedo */
  float u1 = random(seed, sample, pixel, depth, 91), u2 = random(seed, sample, pixel, depth, 92);
  float radius = sqrt(u1), phi = 2.0f * PI * u2;
  float3 t = fabs(n.x) > 0.5f ? (float3)(n.y, -n.x, 0.0f) : (float3)(0.0f, n.z, -n.y);
  t = normalize(t);
  float3 bt = cross(n, t);
  float3 dir = radius * cos(phi) * t + radius * sin(phi) * bt + sqrt(fmax(0.0f, 1.0f - u1)) * n;
  next_rays[k] = make_ray(origin, dir, 0.0f, INFINITY);
  next_paths[k] = make_path(next, pixel, depth + 1);
  keep[k] = 1;
}

/* The light of each path's unoccluded shadow rays, in order (one path per pixel at a time: no races). */
__kernel void accumulate(__global const PathState* paths, uint count, uint shadow_rays, __global const Hit* shadow_hits,
                         __global const float4* shadow_light, __global float4* image) {
  uint k = get_global_id(0);
  if (k >= count) return;
  float4 sum = (float4)(0.0f);
  for (uint s = 0; s < shadow_rays; ++s)
    if (shadow_hits[k * shadow_rays + s].id == BVHKIT_INVALID) sum += shadow_light[k * shadow_rays + s];
  image[paths[k].pixel] += sum;
}

/* The continuing paths to the front, in order (offsets: the scan of keep). */
__kernel void compact(__global const uint* keep, __global const uint* offsets, uint count, __global const Ray* rays,
                      __global const PathState* paths, __global Ray* out_rays, __global PathState* out_paths) {
  uint k = get_global_id(0);
  if (k >= count || !keep[k]) return;
  out_rays[offsets[k]] = rays[k];
  out_paths[offsets[k]] = paths[k];
}
