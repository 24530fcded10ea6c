/* PLOC (Meister & Bittner 2018) in the PLOC++ form (Benthin et al. 2022): clusters in Morton order; per
 * iteration each cluster finds its nearest neighbour within `radius` positions (distance = area of the
 * merged box), mutual nearest neighbours merge (the lower position keeps the new cluster), and the
 * survivors keep their order. One fused kernel per iteration does it all for a work-group's chunk (staged
 * in local memory with its halo) and writes the survivors group by group; one small scan of the groups'
 * counts places them; ploc_tail finishes the last TAIL clusters in one work-group without host round trips.
 * Each node gets its box and the leaf collapse's costs when it is created (its children are complete),
 * which replaces the generic bottom-up pass. Equal distances are ordered too (candidate_keys, clusters.h):
 * with that strict order on pairs the globally closest pair is always mutual, so every iteration merges
 * at least once and the loop always ends.
 * Compile-time: GROUP (ploc_step's local size), MAX_RADIUS, PAIR_ROWS (offsets per block of ploc_step's pair
 * areas: 8, fewer where local memory is short), TAIL, TAIL_GROUP (ploc_tail's local size). */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/prefetch.h"
#include "builders/leaf_cost.h"
#include "builders/clusters.h"

/* Local rows: the staged chunk with its halo (and 8 more for the last area vectors of find_neighbours), and the tail's
 * clusters, each with the padding that nearest() reads past the ends. */
#define PAD NEAREST_REACH(MAX_RADIUS)
#define STAGE (GROUP + 2 * MAX_RADIUS + 2 * PAD + 8)
/* Positions whose neighbours ploc_step finds (in vectors of 8), and the columns of its pair areas. */
#define SEARCHED (GROUP + 2 * MAX_RADIUS + 8)
#define COLUMNS (GROUP + 3 * MAX_RADIUS + 16)
#define TAIL_ROW (TAIL + 2 * PAD)

/* The search radius at `count` of n clusters: `radius`, doubled each time the clusters have quartered, up to
 * max_radius (= radius when not adaptive). */
inline int radius_at(uint count, uint n, int radius, int max_radius) {
  for (ulong c = count; c * 4 <= n && radius * 2 <= max_radius; c *= 4) radius *= 2;
  return radius;
}

/* One work-item's exclusive scan of a work-group's counts, in place; returns the total. A serial scan of a
 * few hundred values is cheap next to the neighbour search. */
inline uint exclusive_scan_local(__local uint* v, int count) {
  uint total = 0;
  for (int k = 0; k < count; ++k) {
    uint x = v[k];
    v[k] = total;
    total += x;
  }
  return total;
}

/* Clusters live in groups of GROUP slots: group h of `groups` holds positions pre[h] .. pre[h+1]-1 of the
 * current order in its first slots, and pre[groups] is the cluster count (each iteration writes its
 * survivors group by group and their counts, which one exclusive scan turns into pre: no compaction). The slot of position c, walking forward from group h <= its own. */
inline uint slot_of(__global const uint* pre, uint groups, uint h, uint c) {
  while (h + 1 < groups && pre[h + 1] <= c) ++h;
  return h * GROUP + (c - pre[h]);
}
/* The last group h with pre[h] <= c (empty groups share the next group's prefix, so it is never empty). */
inline uint group_of(__global const uint* pre, uint groups, uint c) {
  uint lo = 0, hi = groups;
  while (hi - lo > 1) {
    uint mid = (lo + hi) / 2;
    if (pre[mid] <= c) lo = mid; else hi = mid;
  }
  return lo;
}

/* Leaf clusters: sorted position k is leaf node n-1+k referencing refs[k], stored in order (full groups,
 * pre[groups] = n). The only leaf is the root when n = 1. */
__kernel void ploc_init(__global const uint* refs, uint n, __global const float4* prim_lo,
                        __global const float4* prim_hi, __global float4* c_lo, __global float4* c_hi,
                        __global uint2* c_id, __global uint* pre, uint groups, __global BvhNode* nodes,
                        __global uint* parents, __global uint* sizes, __global float* costs, __global uint* flags,
                        float ct, float ci, uint max_leaf, __global uint* root) {
  uint k = get_global_id(0);
  if (k >= n) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  prefetch_sorted_box(refs, k, n, prim_lo, prim_hi);
  uint t = refs[k], node = n - 1 + k;
  float4 lo = prim_lo[t], hi = prim_hi[t];
  finish_leaf(nodes, node, k, lo, hi, 1u, c);
  c_lo[k] = (float4)(lo.xyz, c.costs[node]);
  c_hi[k] = (float4)(hi.xyz, as_float(1u));
  c_id[k] = (uint2)(node, k);
  if (k % GROUP == 0) pre[k / GROUP] = k;
  if (k == 0) {
    pre[groups] = n;
    if (n == 1) finish_root(root, parents, 0);
  }
}

/* nn[q] = the nearest neighbour of position p0 + q, for q < GROUP + 2 * radius, with the staged rows'
 * position p0 + q at q + radius + 8: nearest()'s result, with each pair's area computed once instead of
 * once from each side. Offsets go in blocks of PAIR_ROWS from k0: pair_area row r, column c holds the area
 * of positions p0 - radius + c and p0 - radius + c + k0 + r (8 columns per vector), so that position p0 + q
 * finds its pair at offset +k in column q + radius and the one at -k in column q + radius - k. A work-item
 * then takes 8 consecutive positions, one vector per offset and side, their least keys kept in best. */
inline void find_neighbours(__local const float* rows, __local float* pair_area, __local uint* best, __local int* nn,
                            int p0, int radius, int count) {
  const int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
  int lid = get_local_id(0), searched = (GROUP + 2 * radius + 7) & ~7, columns = (searched + radius + 7) & ~7;
  for (int q = 8 * lid; q < searched; q += 8 * GROUP) vstore8((uint8)(UINT_MAX), 0, best + q);
  for (int k0 = 1; k0 <= radius; k0 += PAIR_ROWS) {
    for (int t = lid; t < PAIR_ROWS * columns / 8; t += GROUP) {
      int c = 8 * (t / PAIR_ROWS), r = t % PAIR_ROWS;
      if (k0 + r <= radius) vstore8(merged_areas8(rows, STAGE, c + 8, c + 8 + k0 + r), 0, pair_area + r * COLUMNS + c);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int q = 8 * lid; q < searched; q += 8 * GROUP) {
      int8 p = (int8)(p0 + q) + lane;
      uint8 b = vload8(0, best + q);
      for (int r = 0; r < PAIR_ROWS && k0 + r <= radius; ++r) {
        int k = k0 + r;
        __local const float* row = pair_area + r * COLUMNS + q + radius;
        int8 right = (int8)(k), left = (int8)(-k), jr = p + right, jl = p + left;
        uint8 kr = PAIR_KEY(8, vload8(0, row), right, jr, p), kl = PAIR_KEY(8, vload8(0, row - k), left, jl, p);
        b = min(b, select((uint8)(UINT_MAX), kr, as_uint8((jr >= (int8)(0)) & (jr < (int8)(count)))));
        b = min(b, select((uint8)(UINT_MAX), kl, as_uint8((jl >= (int8)(0)) & (jl < (int8)(count)))));
      }
      vstore8(b, 0, best + q);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  for (int q = lid; q < searched; q += GROUP) nn[q] = neighbour_of_key(best[q], p0 + q);
  barrier(CLK_LOCAL_MEM_FENCE);
}

/* One iteration for positions g*GROUP .. g*GROUP+GROUP-1 of the current order (in_groups groups of input).
 * Stages the chunk with its halo, finds neighbours for the chunk with radius on each side (so that every
 * partner's own neighbour is known), merges mutual pairs (the lower position creates the node) and
 * writes the survivors, in order, to output group g and their number to out_counts[g]. */
__kernel __attribute__((reqd_work_group_size(GROUP, 1, 1)))
void ploc_step(uint n, int base_radius, int max_radius, __global const uint* in_pre, uint in_groups,
               __global const float4* in_lo, __global const float4* in_hi, __global const uint2* in_id,
               __global uint* out_counts,
               __global float4* out_lo, __global float4* out_hi, __global uint2* out_id,
               __global BvhNode* nodes, __global uint* parents, __global uint* root, __global uint* sizes,
               __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf) {
  __local float rows[8 * STAGE];
  __local uint2 ids[STAGE];
  __local int nn[SEARCHED];
  __local uint best[SEARCHED];
  __local float pair_area[PAIR_ROWS * COLUMNS];
  __local uint survive_before[GROUP];
  __local uint first_group;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  int count = (int)in_pre[in_groups], radius = radius_at(count, n, base_radius, max_radius);
  int g = get_group_id(0), lid = get_local_id(0), base = g * GROUP;
  if (base >= count) {  /* the whole group: the grid is sized by an upper bound of count */
    if (lid == 0) out_counts[g] = 0;
    return;
  }
  /* positions first .. first+span-1 are staged; neighbours are found for base-radius .. base+GROUP+radius-1
   * (position base-radius+q is staged at q+reach) */
  int reach = NEAREST_REACH(radius), first = base - radius - reach, span = GROUP + 2 * (radius + reach) + 8;
  if (lid == 0) first_group = group_of(in_pre, in_groups, (uint)max(first, 0));
  barrier(CLK_LOCAL_MEM_FENCE);
  for (int s = lid; s < span; s += GROUP) {
    /* out-of-range slots hold a valid cluster that is never chosen */
    uint slot = slot_of(in_pre, in_groups, first_group, (uint)clamp(first + s, 0, count - 1));
    stage_box(rows, STAGE, s, in_lo[slot], in_hi[slot]);
    ids[s] = in_id[slot];
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  find_neighbours(rows, pair_area, best, nn, base - radius, radius, count);
  /* j is within radius of i, so its entry is staged; the clamp keeps even a wrong j inside the array (the
   * rule for masked and speculative reads: no access outside an array, whatever the value) */
  int i = base + lid, j = nn[lid + radius];
  int mutual = i < count && j != i && nn[clamp(j - base + radius, 0, GROUP + 2 * radius - 1)] == i;
  int survives = i < count && !(mutual && j < i);
  survive_before[lid] = survives;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid == 0) out_counts[g] = exclusive_scan_local(survive_before, GROUP);
  barrier(CLK_LOCAL_MEM_FENCE);
  if (!survives) return;
  int qi = i - first, qj = j - first;
  float4 lo = row_lo(rows, STAGE, qi), hi = row_hi(rows, STAGE, qi);
  uint2 id = ids[qi];
  if (mutual) {
    id = create_node(nodes, parents, id, ids[qj], &lo, &hi, row_lo(rows, STAGE, qj), row_hi(rows, STAGE, qj), c);
    if (count == 2) finish_root(root, parents, id.x);
  }
  uint at = g * GROUP + survive_before[lid];
  out_lo[at] = lo;
  out_hi[at] = hi;
  out_id[at] = id;
}

/* The last (at most TAIL) clusters, to the root, in one work-group: the same iteration with the
 * clusters in local memory (two copies, swapped each round; cluster i at row position PAD + i) and each
 * work-item deciding a contiguous chunk of positions. */
__kernel __attribute__((reqd_work_group_size(TAIL_GROUP, 1, 1)))
void ploc_tail(uint n, int base_radius, int max_radius, __global const uint* in_pre, uint in_groups, __global const float4* in_lo, __global const float4* in_hi,
               __global const uint2* in_id, __global BvhNode* nodes, __global uint* parents, __global uint* root,
               __global uint* sizes, __global float* costs, __global uint* flags, float ct, float ci,
               uint max_leaf) {
  __local float rows_a[8 * TAIL_ROW], rows_b[8 * TAIL_ROW];
  __local uint2 id_a[TAIL], id_b[TAIL];
  __local int nn[TAIL];
  __local uint survive_before[TAIL_GROUP], total;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  int lid = get_local_id(0);
  int count = (int)in_pre[in_groups];
  for (int i = lid; i < count; i += TAIL_GROUP) {
    uint slot = slot_of(in_pre, in_groups, group_of(in_pre, in_groups, (uint)i), (uint)i);
    stage_box(rows_a, TAIL_ROW, PAD + i, in_lo[slot], in_hi[slot]);
    id_a[i] = in_id[slot];
  }
  __local float *rows = rows_a, *next_rows = rows_b;
  __local uint2 *id = id_a, *next_id = id_b;
  barrier(CLK_LOCAL_MEM_FENCE);
  while (count > 1) {
    int radius = radius_at(count, n, base_radius, max_radius);
    for (int p = lid; p < count; p += TAIL_GROUP) nn[p] = nearest(rows, TAIL_ROW, PAD + p, p, radius, count);
    barrier(CLK_LOCAL_MEM_FENCE);
    int chunk = (count + TAIL_GROUP - 1) / TAIL_GROUP, begin = min(count, lid * chunk);
    int end = min(count, begin + chunk);
    uint s = 0;
    for (int i = begin; i < end; ++i) s += !(nn[i] < i && nn[nn[i]] == i);
    survive_before[lid] = s;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0) {
      /* read by all after the next barriers, rewritten only after two more */
      total = exclusive_scan_local(survive_before, TAIL_GROUP);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    uint at = survive_before[lid];
    for (int i = begin; i < end; ++i) {
      int j = nn[i], mutual = j != i && nn[j] == i;
      if (mutual && j < i) continue;
      float4 lo = row_lo(rows, TAIL_ROW, PAD + i), hi = row_hi(rows, TAIL_ROW, PAD + i);
      uint2 out = id[i];
      if (mutual) {
        out = create_node(nodes, parents, out, id[j], &lo, &hi, row_lo(rows, TAIL_ROW, PAD + j),
                          row_hi(rows, TAIL_ROW, PAD + j), c);
        if (count == 2) finish_root(root, parents, out.x);
      }
      stage_box(next_rows, TAIL_ROW, PAD + at, lo, hi);
      next_id[at++] = out;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    count = (int)total;
    __local float* tr = rows; rows = next_rows; next_rows = tr;
    __local uint2* tu = id; id = next_id; next_id = tu;
  }
}
