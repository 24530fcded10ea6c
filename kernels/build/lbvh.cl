/* LBVH (Karras 2012): triangle boxes, scene bounds, 60-bit Morton codes, and the binary radix tree over
 * the sorted codes. The tree is "raw": internal nodes 0..n-2 (root 0), then n leaves of one reference each;
 * collapse_leaves.cl computes the boxes and the final leaves. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/morton.h"

/* One work-item per contiguous chunk: writes each triangle's box and this chunk's bounds of box centres
 * (bounds[2c], bounds[2c+1]), and flags[c] = 1 for a non-finite vertex, 2 for an index out of range. */
__kernel void triangle_boxes(__global const float* positions, __global const uint* indices, uint n, uint vertex_count,
                             uint chunk, __global float4* prim_lo, __global float4* prim_hi, __global float4* bounds,
                             __global uint* flags) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  float4 clo = (float4)(INFINITY), chi = (float4)(-INFINITY);
  uint flag = 0;
  for (uint t = begin; t < end; ++t) {
    uint3 idx = vload3(t, indices);
    if (idx.x >= vertex_count || idx.y >= vertex_count || idx.z >= vertex_count) {
      flag |= 2u;
      idx = (uint3)(0);
    }
    float4 a = (float4)(vload3(idx.x, positions), 0.0f);
    float4 b = (float4)(vload3(idx.y, positions), 0.0f);
    float4 d = (float4)(vload3(idx.z, positions), 0.0f);
    if (any(isnan(a) | isinf(a) | isnan(b) | isinf(b) | isnan(d) | isinf(d))) flag |= 1u;
    float4 lo = fmin(fmin(a, b), d), hi = fmax(fmax(a, b), d);
    prim_lo[t] = lo;
    prim_hi[t] = hi;
    float4 centre = 0.5f * (lo + hi);
    clo = fmin(clo, centre);
    chi = fmax(chi, centre);
  }
  bounds[2 * c] = clo;
  bounds[2 * c + 1] = chi;
  flags[c] = flag;
}

/* Single work-item: folds the chunk bounds into bounds[0..1] and the flags into flags[0]. */
__kernel void reduce_bounds(__global float4* bounds, __global uint* flags, uint chunks) {
  if (get_global_id(0) != 0) return;
  float4 lo = (float4)(INFINITY), hi = (float4)(-INFINITY);
  uint flag = 0;
  for (uint c = 0; c < chunks; ++c) {
    lo = fmin(lo, bounds[2 * c]);
    hi = fmax(hi, bounds[2 * c + 1]);
    flag |= flags[c];
  }
  bounds[0] = lo;
  bounds[1] = hi;
  flags[0] = flag;
}

/* Morton code of each box centre over the centre bounds; values = triangle ids (the sort permutes them). */
__kernel void morton_codes(__global const float4* prim_lo, __global const float4* prim_hi, uint n,
                           __global const float4* bounds, __global ulong* keys, __global uint* values) {
  uint t = get_global_id(0);
  if (t >= n) return;
  float4 lo = bounds[0], extent = bounds[1] - bounds[0];
  float4 inv = select((float4)(0.0f), 1.0f / extent, extent > (float4)(0.0f));
  keys[t] = morton_code(0.5f * (prim_lo[t] + prim_hi[t]), lo, inv);
  values[t] = t;
}

/* Length of the common prefix of keys i and j; duplicates are told apart by their index (64 + prefix of
 * i ^ j); -1 when j is outside [0, n). */
inline int delta(__global const ulong* keys, uint n, int i, int j) {
  if (j < 0 || j >= (int)n) return -1;
  ulong a = keys[i], b = keys[j];
  if (a == b) return 64 + (int)clz((uint)(i ^ j));
  return (int)clz(a ^ b);
}

/* One work-item per key: work-item i < n-1 builds internal node i, every work-item writes leaf i
 * (node n-1+i, referencing sorted position i, listed in leaves[i]). parents[root] = BVHKIT_INVALID. */
__kernel void karras_hierarchy(__global const ulong* keys, uint n, __global BvhNode* nodes, __global uint* parents,
                               __global uint* leaves) {
  int i = (int)get_global_id(0);
  if (i >= (int)n) return;
  uint leaf_base = n - 1;
  leaves[i] = leaf_base + i;
  __global BvhNode* leaf = nodes + leaf_base + i;
  leaf->left = (uint)i;
  leaf->right = BVHKIT_LEAF_BIT | 1u;
  if (i == 0) parents[0] = BVHKIT_INVALID;
  if (i >= (int)n - 1) return;

  int d = delta(keys, n, i, i + 1) - delta(keys, n, i, i - 1) >= 0 ? 1 : -1;
  int dmin = delta(keys, n, i, i - d);
  int lmax = 2;
  while (delta(keys, n, i, i + lmax * d) > dmin) lmax *= 2;
  int l = 0;
  for (int t = lmax / 2; t >= 1; t /= 2)
    if (delta(keys, n, i, i + (l + t) * d) > dmin) l += t;
  int j = i + l * d;
  int dnode = delta(keys, n, i, j);
  int s = 0;
  for (int t = (l + 1) / 2;; t = (t + 1) / 2) {
    if (delta(keys, n, i, i + (s + t) * d) > dnode) s += t;
    if (t == 1) break;
  }
  int split = i + s * d + min(d, 0);
  int first = min(i, j), last = max(i, j);
  uint left = first == split ? leaf_base + split : (uint)split;
  uint right = last == split + 1 ? leaf_base + split + 1 : (uint)(split + 1);
  nodes[i].left = left;
  nodes[i].right = right;
  parents[left] = (uint)i;
  parents[right] = (uint)i;
}
