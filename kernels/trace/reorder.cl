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

/* Packets::Auto's test on `samples` evenly spread packets (8 rays in a row, from a multiple of 8): how far
 * apart a packet's first and last ray are, at their origins and where the first one passes the scene box's
 * centre (or ends, if sooner), in units of the tree's typical leaf extent. A packet pays while its rays
 * share nodes down to the leaves: camera and shadow rays over large surfaces stay within about one leaf,
 * scattered bounces and camera rays over a fine mesh at low resolution spread over several. Invalid: -1. */
__kernel void packet_spreads(__global const Ray* rays, uint count, uint samples, float4 scene_lo, float4 scene_hi,
                             float leaf_extent, __global float* spreads) {
  uint j = get_global_id(0);
  if (j >= samples) return;
  uint i = (uint)((ulong)j * (count / 8u) / samples) * 8u;
  Ray a = rays[i], b = rays[i + 7u];
  if (!ray_is_valid(a) || !ray_is_valid(b)) {
    spreads[j] = -1.0f;
    return;
  }
  float3 oa = (float3)(a.org[0], a.org[1], a.org[2]), ob = (float3)(b.org[0], b.org[1], b.org[2]);
  float3 da = (float3)(a.dir[0], a.dir[1], a.dir[2]), db = (float3)(b.dir[0], b.dir[1], b.dir[2]);
  float t = fmin(length(0.5f * (scene_lo.xyz + scene_hi.xyz) - oa), a.tmax * length(da));
  float3 apart = oa - ob;
  spreads[j] = fmax(length(apart), length(apart + t * (normalize(da) - normalize(db)))) / leaf_extent;
}

__kernel void gather_rays(__global const Ray* rays, __global const uint* order, uint count, __global Ray* sorted) {
  uint i = get_global_id(0);
  if (i < count) sorted[i] = rays[order[i]];
}

__kernel void scatter_hits(__global const Hit* sorted, __global const uint* order, uint count, __global Hit* hits) {
  uint i = get_global_id(0);
  if (i < count) hits[order[i]] = sorted[i];
}
