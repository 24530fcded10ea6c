/* Ray reordering (Meister et al. 2020): rays sorted by a Morton-style key of their origin and end point
 * before tracing, so that neighbouring work-items trace similar rays. The end point is org + t dir with t
 * the ray's tmax or, if sooner, where it leaves the scene's box. Both points are quantised over the scene's
 * box, 11 bits per axis for the origin and 10 for the end point, interleaved ox oy oz ex ey ez from the
 * top bit down: 63 bits. Invalid rays (they miss anyway) get key 0. */
#include "bvhkit/types.h"
#include "shared/intersect.h"

inline uint quantise(float x, float lo, float inv_extent, uint levels) {
  float q = (x - lo) * inv_extent * (float)levels;
  q = q > 0.0f ? q : 0.0f; /* also catches NaN */
  return min((uint)q, levels - 1u);
}

inline ulong spread(uint v, uint bits, uint stride, uint offset) { /* bit b of v to bit b * stride + offset */
  ulong out = 0;
  for (uint b = 0; b < bits; ++b) out |= (ulong)((v >> b) & 1u) << (b * stride + offset);
  return out;
}

inline ulong ray_key(Ray r, float4 scene_lo, float4 scene_hi) {
  if (!ray_is_valid(r)) return 0;
  float lo[3] = {scene_lo.x, scene_lo.y, scene_lo.z}, hi[3] = {scene_hi.x, scene_hi.y, scene_hi.z};
  float exit = r.tmax;
  for (int k = 0; k < 3; ++k) { /* where the ray leaves the scene's box */
    float inv = 1.0f / r.dir[k];
    float far = ((inv < 0.0f ? lo[k] : hi[k]) - r.org[k]) * inv;
    exit = far < exit ? far : exit; /* NaN (origin on a plane of a parallel ray) never wins */
  }
  exit = exit > r.tmin ? exit : r.tmin;
  ulong key = 0;
  for (int k = 0; k < 3; ++k) {
    float extent = hi[k] - lo[k];
    float inv_extent = extent > 0.0f ? 1.0f / extent : 0.0f;
    uint o = quantise(r.org[k], lo[k], inv_extent, 1u << 11);
    uint e = quantise(r.org[k] + exit * r.dir[k], lo[k], inv_extent, 1u << 10);
    /* bit level L < 10 holds ox oy oz ex ey ez at 6L + 5 .. 6L; the origin's top bits (level 10) sit above */
    key |= spread(o & 0x3FFu, 10, 6, 5 - k) | spread(e, 10, 6, 2 - k) | (ulong)(o >> 10) << (62 - k);
  }
  return key;
}

__kernel void ray_keys(__global const Ray* rays, uint count, float4 scene_lo, float4 scene_hi, __global ulong* keys,
                       __global uint* order) {
  uint i = get_global_id(0);
  if (i >= count) return;
  order[i] = i;
  keys[i] = ray_key(rays[i], scene_lo, scene_hi);
}

/* Reorder::Auto's test on `samples` evenly spread pairs of neighbouring rays: 1 when the pair shares fewer
 * than 24 top key bits (4 levels of the 6-d grid; bit 63 is always 0). Camera and shadow rays in pixel
 * order give nearly none, scattered bounces nearly all. */
__kernel void incoherent_pairs(__global const Ray* rays, uint count, uint samples, float4 scene_lo, float4 scene_hi,
                               __global uint* incoherent) {
  uint j = get_global_id(0);
  if (j >= samples) return;
  uint i = (uint)((ulong)j * (count - 1u) / samples);
  ulong a = ray_key(rays[i], scene_lo, scene_hi), b = ray_key(rays[i + 1], scene_lo, scene_hi);
  incoherent[j] = clz(a ^ b) < 25u;
}

__kernel void gather_rays(__global const Ray* rays, __global const uint* order, uint count, __global Ray* sorted) {
  uint i = get_global_id(0);
  if (i < count) sorted[i] = rays[order[i]];
}

__kernel void scatter_hits(__global const Hit* sorted, __global const uint* order, uint count, __global Hit* hits) {
  uint i = get_global_id(0);
  if (i < count) hits[order[i]] = sorted[i];
}
