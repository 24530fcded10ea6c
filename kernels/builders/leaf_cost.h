/* The leaf collapse's bottom-up rule (see collapse_leaves.cl), shared with builders that fuse it into
 * their own bottom-up pass. Per node: its box, its reference count (sizes), the cost of the cheaper choice
 * (costs, in area units) and whether its subtree may become one leaf (flags). The passes hand these to
 * each other's work-items, so they move through shared/handoff.h. */
#ifndef BVHKIT_LEAF_COST_H
#define BVHKIT_LEAF_COST_H

#include "shared/handoff.h"

typedef struct LeafCost {
  __global uint* sizes;
  __global float* costs;
  __global uint* flags;
  float ct, ci;
  uint max_leaf;
} LeafCost;

/* A raw leaf of `count` references with box (lo, hi): it stays a leaf. */
inline void finish_leaf(__global BvhNode* nodes, uint node, float4 lo, float4 hi, uint count, LeafCost c) {
  handoff_set_box(nodes + node, lo, hi);
  handoff_store(c.sizes + node, count);
  handoff_storef(c.costs + node, c.ci * (float)count * box_area(lo, hi));
  handoff_store(c.flags + node, count <= c.max_leaf ? 1u : 0u);
}

/* The rule for an interior node of box area `area`, `size` references and children costing `children`
 * (their costs summed): becomes a leaf when size <= max_leaf and ci*size*A <= ct*A + children. Returns
 * the node's cost, *may_be_leaf the decision. */
inline float interior_cost(float area, uint size, float children, LeafCost c, uint* may_be_leaf) {
  float as_interior = c.ct * area + children, as_leaf = c.ci * (float)size * area;
  *may_be_leaf = size <= c.max_leaf && as_leaf <= as_interior;
  return *may_be_leaf ? as_leaf : as_interior;
}

/* An interior node whose children are finished, from their stored boxes, sizes and costs. */
inline void finish_interior(__global BvhNode* nodes, uint node, LeafCost c) {
  __global BvhNode* n = nodes + node;
  uint a = handoff_left(n), b = handoff_right(n);
  float4 lo = fmin(handoff_lo(nodes + a), handoff_lo(nodes + b));
  float4 hi = fmax(handoff_hi(nodes + a), handoff_hi(nodes + b));
  handoff_set_box(n, lo, hi);
  uint size = handoff_load(c.sizes + a) + handoff_load(c.sizes + b), may_be_leaf;
  float children = handoff_loadf(c.costs + a) + handoff_loadf(c.costs + b);
  handoff_storef(c.costs + node, interior_cost(box_area(lo, hi), size, children, c, &may_be_leaf));
  handoff_store(c.sizes + node, size);
  handoff_store(c.flags + node, may_be_leaf);
}

/* The leaf collapse's marks (read by collapse_leaves.cl's scan and emit): marks[i] = (references of a leaf
 * root) << 32 | (1 for a kept node). A node is kept when no ancestor becomes a leaf. Only nodes of at most
 * max_leaf references may become leaves, so every node above that size is kept, and each of their
 * children of at most max_leaf references tops a "zone" that is decided alone, top-down: on each path the
 * first node that may be a leaf (or the raw leaf) becomes the leaf, and the nodes below it are dropped. */
inline ulong leaf_mark(uint kept, uint leaf_refs) { return (ulong)(kept ? leaf_refs : 0u) << 32 | kept; }

/* The marks of the zone below `top` (at most max_leaf references, so at most max_leaf raw leaves of at
 * least one reference and a depth below 64: BuildOptions caps max_leaf at 64). */
inline void mark_zone(__global BvhNode* nodes, uint top, LeafCost c, __global ulong* marks) {
  uint stack[64], top_of_stack = 0;
  uint node = top, covered = 0; /* covered: an ancestor in the zone becomes the leaf */
  for (;;) {
    uint right = handoff_right(nodes + node), flag = handoff_load(c.flags + node);
    uint becomes_leaf = flag || (right & BVHKIT_LEAF_BIT);
    marks[node] = leaf_mark(!covered, becomes_leaf ? handoff_load(c.sizes + node) : 0u);
    if (!(right & BVHKIT_LEAF_BIT) && top_of_stack < 64) {
      covered = covered || flag;
      stack[top_of_stack++] = right << 1 | covered;
      node = handoff_left(nodes + node);
      continue;
    }
    if (!top_of_stack) return;
    uint next = stack[--top_of_stack];
    node = next >> 1;
    covered = next & 1u;
  }
}

/* The marks that finishing `node` decides, called once a node's children, sizes and flags are final: none
 * when the node lies in a zone (its zone's top marks it), else its own and its small children's zones.
 * The tree's root, when it is small itself, is marked by mark_root. */
inline void mark_finished(__global BvhNode* nodes, uint node, LeafCost c, __global ulong* marks) {
  uint size = handoff_load(c.sizes + node);
  if (size <= c.max_leaf) return;
  uint right = handoff_right(nodes + node);
  if (right & BVHKIT_LEAF_BIT) { /* a raw leaf too large to merge: kept as it is */
    marks[node] = leaf_mark(1u, size);
    return;
  }
  marks[node] = leaf_mark(1u, 0u);
  uint left = handoff_left(nodes + node);
  if (handoff_load(c.sizes + left) <= c.max_leaf) mark_zone(nodes, left, c, marks);
  if (handoff_load(c.sizes + right) <= c.max_leaf) mark_zone(nodes, right, c, marks);
}
inline void mark_root(__global BvhNode* nodes, uint root, LeafCost c, __global ulong* marks) {
  if (handoff_load(c.sizes + root) <= c.max_leaf) mark_zone(nodes, root, c, marks);
}

#endif
