/* Refit: the same tree over moved primitives. Every box is recomputed bottom-up: a leaf's from its triangles'
 * vertices, or with BOXES from the caller's boxes (min and max: exact), an interior node's as the union of
 * its children's, by the last child to arrive (shared/handoff.h). WIDTH 2: binary nodes (left, right);
 * 4 or 8: wide nodes, children contiguous from `left`, `right` of them. */
#include "bvhkit/types.h"
#include "shared/handoff.h"
#include "shared/parents.h"

#ifndef WIDTH
#define WIDTH 2
#endif

inline bool node_is_leaf(uint right) { return (right & BVHKIT_LEAF_BIT) != 0; }
inline uint children_of(uint right) { return WIDTH == 2 ? 2u : min(right, (uint)WIDTH); }
inline uint child_of(uint left, uint right, uint k) { return WIDTH == 2 ? (k ? right : left) : left + k; }

/* The box of primitive t: its triangle's vertices (positions, indices), or with BOXES the caller's box t
 * (6 floats: lo, hi; indices unused). Returns the input flags of primitives.cl's triangle_boxes: 1 for a
 * non-finite vertex, 2 for an index out of range (vertex 0 read instead, so every read stays in bounds). */
inline uint primitive_bounds(__global const float* positions, __global const uint* indices, uint vertex_count,
                             uint t, float4* lo, float4* hi) {
#ifdef BOXES
  *lo = fmin(*lo, (float4)(vload3(2 * t, positions), 0.0f));
  *hi = fmax(*hi, (float4)(vload3(2 * t + 1, positions), 0.0f));
  return 0;
#else
  uint flag = 0;
  for (uint v = 0; v < 3; ++v) {
    uint index = indices[3 * t + v];
    if (index >= vertex_count) {
      flag |= 2u;
      index = 0;
    }
    float4 p = (float4)(vload3(index, positions), 0.0f);
    if (any(isnan(p - p))) flag |= 1u;
    *lo = fmin(*lo, p);
    *hi = fmax(*hi, p);
  }
  return flag;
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
