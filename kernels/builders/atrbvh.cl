/* ATRBVH (Domingues & Pedrini 2015): treelet restructuring of the LBVH by agglomerative clustering. One
 * pass climbs the tree bottom-up (the second child to arrive goes on, as in collapse_leaves.cl); at every
 * node with at least `gamma` references it forms a treelet of TREELET leaves (expanding the leaf of
 * largest area, from the node's two children), rebuilds it by repeatedly merging the pair whose merged
 * box is smallest, and keeps the new treelet only when its cost drops. The cost is the leaf collapse's
 * (leaf_cost.h), so the optimisation sees the leaves the final tree will have. The treelet's interior
 * nodes are reused (its root stays the root), so the node count never changes. Ties go to the first
 * candidate, so the result does not depend on which work-item arrives first. Compile-time: TREELET. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "builders/leaf_cost.h"

inline bool is_raw_leaf(__global const BvhNode* nodes, uint i) { return (nodes[i].right & BVHKIT_LEAF_BIT) != 0; }

/* Inside a pass, nodes below the climb were written by other work-items: read through shared/handoff.h. A
 * node's area, or -1 for a raw leaf, which cannot expand. */
inline float expandable_area(__global BvhNode* nodes, uint i) {
  return (handoff_right(nodes + i) & BVHKIT_LEAF_BIT) ? -1.0f : box_area(handoff_lo(nodes + i), handoff_hi(nodes + i));
}

/* Restructures the treelet under node `root` (finished: box, size and cost current). */
inline void restructure(__global BvhNode* nodes, __global uint* parents, uint root, LeafCost c,
                        __global uint* changed) {
  /* the treelet: its leaves and the interior nodes above them (the root first) */
  uint leaf[TREELET], interior[TREELET - 1];
  float area[TREELET];  /* a leaf's area, or -1 when it is a raw leaf and cannot expand */
  int leaves = 2, interiors = 1;
  interior[0] = root;
  leaf[0] = handoff_left(nodes + root);
  leaf[1] = handoff_right(nodes + root);
  for (int k = 0; k < 2; ++k) area[k] = expandable_area(nodes, leaf[k]);
  while (leaves < TREELET) {
    int widest = -1;
    float widest_area = -1.0f;
    for (int k = 0; k < leaves; ++k)
      if (area[k] > widest_area) {
        widest_area = area[k];
        widest = k;
      }
    if (widest < 0) break;
    uint x = leaf[widest];
    interior[interiors++] = x;
    leaf[widest] = handoff_left(nodes + x);
    leaf[leaves] = handoff_right(nodes + x);
    area[widest] = expandable_area(nodes, leaf[widest]);
    area[leaves] = expandable_area(nodes, leaf[leaves]);
    ++leaves;
  }
  if (leaves < 3) return;  /* two leaves have one topology */

  /* agglomerative clustering over the leaves; cluster k: node id, box, size, cost */
  uint id[TREELET], size[TREELET];
  float4 lo[TREELET], hi[TREELET];
  float cost[TREELET], dist[TREELET * TREELET];
  for (int k = 0; k < leaves; ++k) {
    id[k] = leaf[k];
    lo[k] = handoff_lo(nodes + leaf[k]);
    hi[k] = handoff_hi(nodes + leaf[k]);
    size[k] = handoff_load(c.sizes + leaf[k]);
    cost[k] = handoff_loadf(c.costs + leaf[k]);
  }
  for (int a = 0; a < leaves; ++a)
    for (int b = a + 1; b < leaves; ++b) dist[a * TREELET + b] = box_area(fmin(lo[a], lo[b]), fmax(hi[a], hi[b]));
  /* the m-th merge creates interior[leaves - 2 - m]: the last one is the root */
  uint new_left[TREELET - 1], new_right[TREELET - 1], new_size[TREELET - 1], new_flag[TREELET - 1];
  float4 new_lo[TREELET - 1], new_hi[TREELET - 1];
  float new_cost[TREELET - 1];
  for (int count = leaves; count > 1; --count) {
    int best_a = 0, best_b = 1;
    float best = INFINITY;
    for (int a = 0; a < count; ++a)
      for (int b = a + 1; b < count; ++b)
        if (dist[a * TREELET + b] < best) {
          best = dist[a * TREELET + b];
          best_a = a;
          best_b = b;
        }
    int slot = count - 2;
    new_left[slot] = id[best_a];
    new_right[slot] = id[best_b];
    new_lo[slot] = fmin(lo[best_a], lo[best_b]);
    new_hi[slot] = fmax(hi[best_a], hi[best_b]);
    new_size[slot] = size[best_a] + size[best_b];
    new_cost[slot] = interior_cost(box_area(new_lo[slot], new_hi[slot]), new_size[slot],
                                   cost[best_a] + cost[best_b], c, &new_flag[slot]);
    /* cluster best_a becomes the merged one, best_b takes the last one's place */
    id[best_a] = interior[slot];
    lo[best_a] = new_lo[slot];
    hi[best_a] = new_hi[slot];
    size[best_a] = new_size[slot];
    cost[best_a] = new_cost[slot];
    int last = count - 1;
    if (best_b != last) {
      id[best_b] = id[last];
      lo[best_b] = lo[last];
      hi[best_b] = hi[last];
      size[best_b] = size[last];
      cost[best_b] = cost[last];
    }
    /* the distances of the two changed clusters, recomputed */
    for (int k = 0; k < last; ++k)
      for (int side = 0; side < 2; ++side) {
        int x = side ? best_b : best_a;
        if (k == x || x == last) continue;
        dist[min(k, x) * TREELET + max(k, x)] = box_area(fmin(lo[k], lo[x]), fmax(hi[k], hi[x]));
      }
  }
  if (!(new_cost[0] < handoff_loadf(c.costs + root))) return;
  atomic_inc(changed);
  for (int slot = 0; slot < leaves - 1; ++slot) {
    uint p = interior[slot];
    handoff_store(&nodes[p].left, new_left[slot]);
    handoff_store(&nodes[p].right, new_right[slot]);
    handoff_store(parents + new_left[slot], p);
    handoff_store(parents + new_right[slot], p);
    handoff_set_box(nodes + p, new_lo[slot], new_hi[slot]);
    handoff_store(c.sizes + p, new_size[slot]);
    handoff_storef(c.costs + p, new_cost[slot]);
    handoff_store(c.flags + p, new_flag[slot]);
  }
}

/* Where pass `gamma` starts: nodes of at least gamma references that have a child below gamma (smaller
 * subtrees did not change since the last pass, so their costs are current). starts[p] = 1 when both
 * children are small, 2 when one is (the other's climb arrives too), else 0. A snapshot before the pass,
 * so that restructuring cannot change which nodes start. */
__kernel void atrbvh_starts(__global const BvhNode* nodes, uint node_count, __global const uint* sizes, uint gamma,
                            __global uchar* starts) {
  uint p = get_global_id(0);
  if (p >= node_count) return;
  uchar start = 0;
  if (!is_raw_leaf(nodes, p) && sizes[p] >= gamma) {
    uint small = (sizes[nodes[p].left] < gamma) + (sizes[nodes[p].right] < gamma);
    start = small == 2 ? 1 : small == 1 ? 2 : 0;
  }
  starts[p] = start;
}

/* One pass: one work-item per start node, climbing while it is the second child to arrive (counters
 * zeroed; a start with one small child counts that child's arrival itself), refreshing each node's box
 * and cost and restructuring it (every node it reaches has at least gamma references). */
__kernel void atrbvh_pass(__global BvhNode* nodes, __global uint* parents, uint node_count,
                          __global const uchar* starts, __global uint* counters, __global uint* sizes,
                          __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf,
                          __global uint* changed) {
  uint p = get_global_id(0);
  if (p >= node_count || starts[p] == 0) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  if (starts[p] == 2 && !second_to_arrive(&counters[p])) return;
  for (;;) {
    finish_interior(nodes, p, c);
    restructure(nodes, parents, p, c, changed);
    p = handoff_load(parents + p);
    if (p == BVHKIT_INVALID) return;
    if (!second_to_arrive(&counters[p])) return;  /* our subtree is complete before the sibling goes on */
  }
}
