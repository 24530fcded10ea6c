/* Every builder's first stage: each triangle's box and the bounds of the box centres, with the mesh's
 * input checked on the way (primitives.cpp). */
#include "bvhkit/types.h"
#include "shared/mesh_input.h"

/* One work-item per contiguous chunk: writes each triangle's box and this chunk's bounds of box centres
 * (bounds[2c], bounds[2c+1]), and flags[c]: the chunk's BVHKIT_INPUT_* flags (shared/mesh_input.h). */
__kernel void triangle_boxes(__global const float* positions, __global const uint* indices, uint n, uint vertex_count,
                             uint chunk, __global float4* prim_lo, __global float4* prim_hi, __global float4* bounds,
                             __global uint* flags) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  float4 clo = (float4)(INFINITY), chi = (float4)(-INFINITY), nonfinite = (float4)(0.0f);
  uint flag = 0;
  for (uint t = begin; t < end; ++t) {
    uint3 idx = checked_indices(indices, t, vertex_count, &flag);
    float4 a = (float4)(vload3(idx.x, positions), 0.0f);
    float4 b = (float4)(vload3(idx.y, positions), 0.0f);
    float4 d = (float4)(vload3(idx.z, positions), 0.0f);
    nonfinite += nonfinite_sum(a, b, d); /* tested once per chunk */
    float4 lo = fmin(fmin(a, b), d), hi = fmax(fmax(a, b), d);
    prim_lo[t] = lo;
    prim_hi[t] = hi;
    float4 centre = 0.5f * (lo + hi);
    clo = fmin(clo, centre);
    chi = fmax(chi, centre);
  }
  bounds[2 * c] = clo;
  bounds[2 * c + 1] = chi;
  flags[c] = flag | nonfinite_flag_of(nonfinite);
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
