/* The parent links of a tree, one work-item per node: parent[] is filled with BVHKIT_INVALID first, so the
 * root, and any node no child link reaches, has none. Links out of range are skipped (the host's structure
 * checks refuse such a tree). width 2: binary nodes (left, right); 4 or 8: wide nodes, `right` children
 * contiguous from `left`. Shared by the collapse and the refit, which climb these links bottom-up. */
#ifndef BVHKIT_SHARED_PARENTS_H
#define BVHKIT_SHARED_PARENTS_H
#include "bvhkit/types.h"

__kernel void parents(__global const BvhNode* nodes, uint n, uint width, __global uint* parent) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint left = nodes[i].left, right = nodes[i].right;
  if (right & BVHKIT_LEAF_BIT) return;
  uint children = width == 2 ? 2u : min(right, width);
  for (uint k = 0; k < children; ++k) {
    uint c = width == 2 ? (k ? right : left) : left + k;
    if (c < n) parent[c] = i;
  }
}

#endif
