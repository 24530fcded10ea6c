/* Refit: the same tree over moved primitives. Every box is recomputed bottom-up: a leaf's from its triangles'
 * vertices, or with BOXES from the caller's boxes (min and max: exact), an interior node's as the union of
 * its children's, by the last child to arrive (shared/handoff.h). WIDTH 2: binary nodes (left, right);
 * 4 or 8: wide nodes, children contiguous from `left`, `right` of them. */
#include "bvhkit/types.h"
#include "shared/handoff.h"
#include "shared/mesh_input.h"
#include "shared/parents.h"

#ifndef WIDTH
#define WIDTH 2
#endif

inline bool node_is_leaf(uint right) { return (right & BVHKIT_LEAF_BIT) != 0; }
inline uint children_of(uint right) { return WIDTH == 2 ? 2u : min(right, (uint)WIDTH); }
inline uint child_of(uint left, uint right, uint k) { return WIDTH == 2 ? (k ? right : left) : left + k; }

/* The box of primitive t: its triangle's vertices (positions, indices), or with BOXES the caller's box t
 * (6 floats: lo, hi; indices unused). Returns the mesh's BVHKIT_INPUT_* flags for it (shared/mesh_input.h;
 * the caller's boxes are checked on the host). */
inline uint primitive_bounds(__global const float* positions, __global const uint* indices, uint vertex_count,
                             uint t, float4* lo, float4* hi) {
#ifdef BOXES
  *lo = fmin(*lo, (float4)(vload3(2 * t, positions), 0.0f));
  *hi = fmax(*hi, (float4)(vload3(2 * t + 1, positions), 0.0f));
  return 0;
#else
  uint flag = 0;
  uint3 idx = checked_indices(indices, t, vertex_count, &flag);
  float4 a = (float4)(vload3(idx.x, positions), 0.0f);
  float4 b = (float4)(vload3(idx.y, positions), 0.0f);
  float4 c = (float4)(vload3(idx.z, positions), 0.0f);
  *lo = fmin(fmin(fmin(*lo, a), b), c);
  *hi = fmax(fmax(fmax(*hi, a), b), c);
  return flag | nonfinite_flag(a, b, c);
#endif
}

/* One work-item per node; leaves start the climbs. */
__kernel void refit(__global BvhNode* nodes, uint n, __global const uint* refs, uint ref_count,
                    __global const float* positions, __global const uint* indices, uint vertex_count,
                    __global const uint* parent, __global uint* arrivals, __global uint* errors) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint first = nodes[i].left, right = nodes[i].right;  /* links only: the boxes are the handed-off words */
  if (!node_is_leaf(right)) return;
  float4 lo = (float4)(INFINITY), hi = (float4)(-INFINITY);
  uint count = right & ~BVHKIT_LEAF_BIT;
  uint flag = 0;
  for (uint r = first; r < first + count && r < ref_count; ++r)
    flag |= primitive_bounds(positions, indices, vertex_count, refs[r], &lo, &hi);
  if (flag) atomic_or(errors, flag);
  handoff_set_box(nodes + i, lo, hi);
  for (uint p = parent[i]; p != BVHKIT_INVALID; p = parent[p]) {
    uint left = nodes[p].left, right = nodes[p].right, k_count = children_of(right);
    if (!last_to_arrive(&arrivals[p], k_count)) return;  /* our box is visible to the last sibling */
    float4 plo = (float4)(INFINITY), phi = (float4)(-INFINITY);
    for (uint k = 0; k < k_count; ++k) {
      __global BvhNode* c = nodes + child_of(left, right, k);
      plo = fmin(plo, handoff_lo(c));
      phi = fmax(phi, handoff_hi(c));
    }
    handoff_set_box(nodes + p, plo, phi);
  }
}
