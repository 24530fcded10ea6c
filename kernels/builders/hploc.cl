/* H-PLOC (Benthin et al. 2024): PLOC done hierarchically in one bottom-up pass over the LBVH's radix tree
 * (Apetrei's climb, as in lbvh.cl). Each subtree hands up at most MAX_CLUSTERS clusters, stored in order at
 * the start of its own range of leaf positions. The work-item that completes a node gathers its children's
 * clusters and, when there are more than MAX_CLUSTERS (or at the root), runs PLOC on that short list until
 * MAX_CLUSTERS (or one) are left. GPUs do that merge with a warp's ballots and shuffles; OpenCL 1.2 has no
 * subgroups, so here one work-item runs it serially, testing 16 candidates at a time (clusters.h) in its
 * own slice of local memory. No work-item ever waits for another. Nodes are numbered as in PLOC (by the
 * higher cluster's lowest leaf), so the result does not depend on which child finishes first.
 * Compile-time: HGROUP (local size), MAX_CLUSTERS, MAX_RADIUS. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/prefetch.h"
#include "builders/leaf_cost.h"
#include "builders/clusters.h"
#include "builders/radix_tree.h"

#define LIST (2 * MAX_CLUSTERS)
#define PAD NEAREST_REACH(MAX_RADIUS)
#define ROW (LIST + 2 * PAD) /* a cluster list with the padding nearest_neighbours() reads past its ends */
#define NN (LIST + MAX_RADIUS + 8) /* nearest_neighbours' keys, written up to 8 past the radius */

/* nn[p] = nearest(rows, ROW, PAD + p, p, radius, count) for every p < count, with each pair's area computed
 * once instead of once from each side: cluster p's pairs with p+1 .. p+8 (and on, 8 at a time) give p's own
 * candidate keys and, seen from the other end, the partners' keys for p, kept as the least key so far in
 * nn (as bits) until a position's turn comes; by then every left pair of it has been seen. nn must hold
 * count + MAX_RADIUS + 8 entries. */
inline void nearest_neighbours(__local const float* rows, __local int* nn, int count, int radius) {
  const int8 lane = (int8)(1, 2, 3, 4, 5, 6, 7, 8);
  for (int p = 0; p < count + radius + 8; ++p) nn[p] = as_int(UINT_MAX);
  for (int p = 0; p < count; ++p) {
    float4 lo = row_lo(rows, ROW, PAD + p), hi = row_hi(rows, ROW, PAD + p);
    uint own = as_uint(nn[p]);
    for (int k0 = 0; k0 < radius; k0 += 8) {
      float8 area = merged_areas_with8(rows, ROW, PAD + p + k0 + 1, lo, hi);
      int8 k = (int8)(k0) + lane, pv = (int8)(p), j = pv + k;
      int8 valid = (k <= (int8)(radius)) & (j < (int8)(count));
      uint8 mine = select((uint8)(UINT_MAX), PAIR_KEY(8, area, k, j, pv), as_uint8(valid));
      uint8 theirs = select((uint8)(UINT_MAX), PAIR_KEY(8, area, -k, pv, j), as_uint8(valid));
      __local int* at = nn + p + k0 + 1;
      vstore8(as_int8(min(as_uint8(vload8(0, at)), theirs)), 0, at);
      uint4 m4 = min(mine.lo, mine.hi);
      uint2 m2 = min(m4.lo, m4.hi);
      own = min(own, min(m2.x, m2.y));
    }
    nn[p] = neighbour_of_key(own, p);
  }
}

/* PLOC over a list of `count` clusters (cluster p at row position PAD + p), in place and in order, until at
 * most `target` are left. Returns the new count. */
inline int merge_list(__local float* rows, __local uint2* ids, __local int* nn, int count, int target, int radius,
                      __global BvhNode* nodes, __global uint* parents, LeafCost c) {
  while (count > target) {
    nearest_neighbours(rows, nn, count, radius);
    int kept = 0;  /* survivors move down: slot kept <= i, and a partner j > i is read before it is reached */
    for (int i = 0; i < count; ++i) {
      int j = nn[i], mutual = j != i && nn[j] == i;
      if (mutual && j < i) continue;
      float4 lo = row_lo(rows, ROW, PAD + i), hi = row_hi(rows, ROW, PAD + i);
      uint2 id = ids[i];
      if (mutual)
        id = create_node(nodes, parents, id, ids[j], &lo, &hi, row_lo(rows, ROW, PAD + j), row_hi(rows, ROW, PAD + j), c);
      stage_box(rows, ROW, PAD + kept, lo, hi);
      ids[kept++] = id;
    }
    count = kept;
  }
  return count;
}

/* One work-item per sorted position i: leaf node n-1+i (referencing refs[i]) becomes a cluster, then the
 * work-item climbs while it is the second child to arrive. counts[l] is the cluster count of the subtree
 * whose range starts at l; ends[] (all BVHKIT_INVALID) is Apetrei's exchange slot per split. */
__kernel __attribute__((reqd_work_group_size(HGROUP, 1, 1)))
void hploc(__global const ulong* keys, uint n, __global const uint* refs, __global const float4* prim_lo,
           __global const float4* prim_hi, __global float4* c_lo, __global float4* c_hi, __global uint2* c_id,
           __global uint* counts, __global uint* ends, __global BvhNode* nodes, __global uint* parents,
           __global uint* root, __global uint* sizes, __global float* costs, __global uint* flags, float ct,
           float ci, uint max_leaf, int radius) {
  __local float all_rows[HGROUP * 8 * ROW];
  __local uint2 all_ids[HGROUP * LIST];
  __local int all_nn[HGROUP * NN];
  uint i = get_global_id(0), lid = get_local_id(0);
  if (i >= n) return;
  __local float* rows = all_rows + lid * 8 * ROW;
  __local uint2* ids = all_ids + lid * LIST;
  __local int* nn = all_nn + lid * NN;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};

  prefetch_sorted_box(refs, i, n, prim_lo, prim_hi);
  uint node = n - 1 + i, t = refs[i];
  float4 lo = prim_lo[t], hi = prim_hi[t];
  finish_leaf(nodes, node, i, lo, hi, 1u, c);
  handoff_store4(c_lo + i, (float4)(lo.xyz, costs[node]));
  handoff_store4(c_hi + i, (float4)(hi.xyz, as_float(1u)));
  handoff_store2(c_id + i, (uint2)(node, i));
  if (n == 1) {
    finish_root(root, parents, node);
    return;
  }
  uint l = i, r = i, count = 1;
  for (;;) {
    handoff_store(counts + l, count);
    uint split, other;  /* our clusters and count are visible to the sibling that goes on */
    if (parent_is_right_split(keys, n, l, r)) {
      split = r;
      other = handoff_exchange(&ends[split], l);
      if (other == BVHKIT_INVALID) return;
      r = other;
    } else {
      split = l - 1;
      other = handoff_exchange(&ends[split], r);
      if (other == BVHKIT_INVALID) return;
      l = other;
    }
    /* [l, r] splits into [l, split] and [split+1, r]: both children's clusters, in order */
    uint left = handoff_load(counts + l), right = handoff_load(counts + split + 1);
    for (uint k = 0; k < left; ++k) {
      stage_box(rows, ROW, PAD + k, handoff_load4(c_lo + l + k), handoff_load4(c_hi + l + k));
      ids[k] = handoff_load2(c_id + l + k);
    }
    for (uint k = 0; k < right; ++k) {
      stage_box(rows, ROW, PAD + left + k, handoff_load4(c_lo + split + 1 + k), handoff_load4(c_hi + split + 1 + k));
      ids[left + k] = handoff_load2(c_id + split + 1 + k);
    }
    count = left + right;
    bool at_root = l == 0 && r == n - 1;
    if (count > MAX_CLUSTERS || at_root)
      count = merge_list(rows, ids, nn, count, at_root ? 1 : MAX_CLUSTERS, radius, nodes, parents, c);
    if (at_root) {
      finish_root(root, parents, ids[0].x);
      return;
    }
    for (uint k = 0; k < count; ++k) {
      handoff_store4(c_lo + l + k, row_lo(rows, ROW, PAD + k));
      handoff_store4(c_hi + l + k, row_hi(rows, ROW, PAD + k));
      handoff_store2(c_id + l + k, ids[k]);
    }
  }
}
