/* LBVH: 60-bit Morton codes of the primitives' box centres (primitives.cl) and the binary radix tree over
 * the sorted codes (Karras 2012's tree, built bottom-up in Apetrei 2014's single pass together with the
 * boxes and the leaf collapse's costs). collapse_leaves.cl then chooses the final leaves. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/morton.h"
#include "builders/leaf_cost.h"
#include "builders/radix_tree.h"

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

/* The boxes in sorted order, so that the bottom-up pass reads them one after another: one streaming
 * gather here is much cheaper than the same random reads inside the pass's dependent climb. */
__kernel void gather_boxes(__global const uint* refs, uint n, __global const float4* prim_lo,
                           __global const float4* prim_hi, __global float4* sorted_lo, __global float4* sorted_hi) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint t = refs[i];
  sorted_lo[i] = prim_lo[t];
  sorted_hi[i] = prim_hi[t];
}

/* Apetrei 2014: the binary radix tree over the sorted keys built bottom-up in one pass, fused with the
 * leaf collapse's bottom-up rule (leaf_cost.h). Internal node i splits between keys i and i+1; leaf i is
 * node n-1+i and references sorted position i. A node covering [l, r] hangs below the neighbouring split
 * with the longer common prefix (split r as its left child, else split l-1 as its right child); it records
 * its far end in the parent with an atomic exchange: the first child to arrive stops, the second knows the
 * parent's whole range and continues. No work-item ever waits for another. */
__kernel void hierarchy_bottom_up(__global const ulong* keys, uint n, __global const float4* sorted_lo,
                                  __global const float4* sorted_hi,
                                  __global BvhNode* nodes, __global uint* parents, __global uint* ends,
                                  __global uint* root, __global uint* sizes, __global float* costs,
                                  __global uint* flags, float ct, float ci, uint max_leaf) {
  uint i = get_global_id(0);
  if (i >= n) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint node = n - 1 + i;
  handoff_store(&nodes[node].left, i);
  handoff_store(&nodes[node].right, BVHKIT_LEAF_BIT | 1u);
  finish_leaf(nodes, node, sorted_lo[i], sorted_hi[i], 1u, c);
  uint l = i, r = i;
  while (l != 0 || r != n - 1) {
    uint parent, other;
    if (parent_is_right_split(keys, n, l, r)) {
      parent = r;
      handoff_store(&nodes[parent].left, node);
      parents[node] = parent;
      other = handoff_exchange(&ends[parent], l);  /* our node is complete before the sibling sees it */
      if (other == BVHKIT_INVALID) return;
      r = other;
    } else {
      parent = l - 1;
      handoff_store(&nodes[parent].right, node);
      parents[node] = parent;
      other = handoff_exchange(&ends[parent], r);
      if (other == BVHKIT_INVALID) return;
      l = other;
    }
    finish_interior(nodes, parent, c);
    node = parent;
  }
  parents[node] = BVHKIT_INVALID;
  root[0] = node;
}
