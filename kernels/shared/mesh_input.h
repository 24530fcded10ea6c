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

/* BVHKIT_INPUT_NONFINITE when a corner is infinite or NaN: x - x is 0 for a finite x and NaN otherwise, one
 * test for the three corners. */
inline uint nonfinite_flag(float4 a, float4 b, float4 c) {
  return any(isnan((a - a) + (b - b) + (c - c))) ? BVHKIT_INPUT_NONFINITE : 0u;
}

#endif
