/* The leaf collapse shared by every builder: from a raw binary tree (leaves of few references, parent
 * links, the root's index in a one-element buffer) to SAH-chosen leaves. A subtree N becomes one leaf when |N| <= MAX_LEAF and
 * ci*|N|*A(N) <= ct*A(N) + c(left) + c(right), where c is the cheaper of the two for each child.
 * Three passes: bottom_up (boxes, sizes, costs, decisions), mark (which nodes the final tree keeps), and
 * after one scan of mark's output, emit (the compacted tree, root at 0, leaves' references contiguous). */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "builders/leaf_cost.h"

/* One work-item per raw leaf, climbing while it is the second child to arrive (the first one stops), so
 * each node is finished exactly once after both children. Builders that fuse this pass into their own
 * bottom-up pass (LBVH) skip it. BOXES_BY_REFERENCE: the boxes are per reference position. */
__kernel void bottom_up(__global BvhNode* nodes, __global const uint* parents, __global const uint* leaves,
                        uint raw_leaf_count, __global const uint* refs, __global const float4* prim_lo,
                        __global const float4* prim_hi, __global uint* counters, __global uint* sizes,
                        __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf) {
  uint l = get_global_id(0);
  if (l >= raw_leaf_count) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint node = leaves[l];
  uint first = nodes[node].left, count = nodes[node].right & ~BVHKIT_LEAF_BIT;
  float4 lo = (float4)(INFINITY), hi = (float4)(-INFINITY);
  for (uint k = 0; k < count; ++k) {
#ifdef BOXES_BY_REFERENCE  /* clipped references (spatial splits): one box per reference position */
    uint t = first + k;
#else
    uint t = refs[first + k];
#endif
    lo = fmin(lo, prim_lo[t]);
    hi = fmax(hi, prim_hi[t]);
  }
  finish_leaf(nodes, node, first, lo, hi, count, c);
  for (uint p = parents[node]; p != BVHKIT_INVALID; p = parents[p]) {
    if (!second_to_arrive(&counters[p])) return;  /* our results are visible to the sibling */
    finish_interior(nodes, p, c);
  }
}

/* A node is kept when no ancestor becomes a leaf; a kept node is a leaf root when it becomes a leaf. Only
 * ancestors with at most MAX_LEAF references can become leaves, and sizes grow upwards, so the climb stops
 * after at most MAX_LEAF steps. marks[i] = (references of a leaf root) << 32 | (1 for a kept node), so one
 * 64-bit scan numbers the kept nodes (low half) and places the leaves' references (high half). */
__kernel void mark(__global const BvhNode* nodes, __global const uint* parents, __global const uint* sizes,
                   __global const uint* flags, uint node_count, uint max_leaf, __global ulong* marks) {
  uint i = get_global_id(0);
  if (i >= node_count) return;
  uint kept = 1;
  for (uint p = parents[i]; p != BVHKIT_INVALID && sizes[p] <= max_leaf; p = parents[p])
    if (flags[p]) {
      kept = 0;
      break;
    }
  uint becomes_leaf = flags[i] || (nodes[i].right & BVHKIT_LEAF_BIT);
  marks[i] = (ulong)(kept && becomes_leaf ? sizes[i] : 0u) << 32 | kept;
}

/* The final index of kept node i from the scanned marks: the root goes first, the others keep their order. */
inline uint final_index(__global const ulong* scanned, uint i, uint root) {
  uint k = (uint)scanned[i], r = (uint)scanned[root];
  return i == root ? 0u : k + (k < r ? 1u : 0u);
}

/* Writes kept node i at its final index (the root at 0). A leaf root gathers the references of its subtree
 * depth first (left before right) from new_ref[i] on, with a small stack: its subtree has at most MAX_LEAF
 * raw leaves. LEAVES_IN_ORDER (LBVH's radix tree: every subtree covers consecutive references): a leaf
 * root's references already lie together from its leftmost raw leaf's on, so it points there and the
 * references are kept as they are (out_refs is not written). */
__kernel void emit(__global const BvhNode* nodes, __global const uint* refs, __global const ulong* marks,
                   __global const ulong* scanned, uint node_count, __global const uint* root_node,
                   __global BvhNode* out_nodes, __global uint* out_refs) {
  uint i = get_global_id(0);
  if (i >= node_count || !(marks[i] & 1u)) return;
  uint root = root_node[0];
  uint leaf_refs = (uint)(marks[i] >> 32);
  __global const BvhNode* n = nodes + i;
  __global BvhNode* o = out_nodes + final_index(scanned, i, root);
  *o = *n;
  if (leaf_refs == 0) {
    o->left = final_index(scanned, n->left, root);
    o->right = final_index(scanned, n->right, root);
    return;
  }
  o->right = BVHKIT_LEAF_BIT | leaf_refs;
#ifdef LEAVES_IN_ORDER
  uint s = i;
  while (!(nodes[s].right & BVHKIT_LEAF_BIT)) s = nodes[s].left;
  o->left = nodes[s].left;
#else
  uint at = (uint)(scanned[i] >> 32);
  o->left = at;
  uint stack[MAX_LEAF + 1];
  uint top = 0;
  stack[top++] = i;
  while (top) {
    __global const BvhNode* s = nodes + stack[--top];
    if (s->right & BVHKIT_LEAF_BIT) {
      uint count = s->right & ~BVHKIT_LEAF_BIT;
      for (uint k = 0; k < count; ++k) out_refs[at++] = refs[s->left + k];
    } else {
      stack[top++] = s->right;
      stack[top++] = s->left;
    }
  }
#endif
}
