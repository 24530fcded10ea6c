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

/* A raw leaf of `count` references from `first` on, with box (lo, hi): it stays a leaf. */
inline void finish_leaf(__global BvhNode* nodes, uint node, uint first, float4 lo, float4 hi, uint count,
                        LeafCost c) {
  handoff_set_node(nodes + node, lo, hi, first, BVHKIT_LEAF_BIT | count);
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
  handoff_set_node(n, lo, hi, a, b);
  uint size = handoff_load(c.sizes + a) + handoff_load(c.sizes + b), may_be_leaf;
  float children = handoff_loadf(c.costs + a) + handoff_loadf(c.costs + b);
  handoff_storef(c.costs + node, interior_cost(box_area(lo, hi), size, children, c, &may_be_leaf));
  handoff_store(c.sizes + node, size);
  handoff_store(c.flags + node, may_be_leaf);
}

#endif
