/* The device's checks of a caller's mesh, raised as BVHKIT_INPUT_* flags (bvhkit/types.h) that the host
 * reports once the work is done (lib/boxes.hpp's throw_input_errors). Every read stays in bounds. */
#ifndef BVHKIT_MESH_INPUT_H
#define BVHKIT_MESH_INPUT_H

/* Triangle t's vertex indices; where one is out of range, vertex 0 three times and BVHKIT_INPUT_INDEX in
 * *flags. */
inline uint3 checked_indices(__global const uint* indices, uint t, uint vertex_count, uint* flags) {
  uint3 idx = vload3(t, indices);
  if (idx.x < vertex_count && idx.y < vertex_count && idx.z < vertex_count) return idx;
  *flags |= BVHKIT_INPUT_INDEX;
  return (uint3)(0);
}

#include "shared/lanes.h"

/* NaN in some lane when a corner is infinite or NaN, else 0: x - x is 0 for a finite x and NaN otherwise.
 * Sums of these stay NaN, so a loop can add them up and test once. */
inline float4 nonfinite_sum(float4 a, float4 b, float4 c) { return (a - a) + (b - b) + (c - c); }
inline uint nonfinite_flag_of(float4 sum) { return lane_bits4(isnan(sum)) ? BVHKIT_INPUT_NONFINITE : 0u; }
/* BVHKIT_INPUT_NONFINITE when a corner of the triangle is infinite or NaN. */
inline uint nonfinite_flag(float4 a, float4 b, float4 c) { return nonfinite_flag_of(nonfinite_sum(a, b, c)); }

#endif
