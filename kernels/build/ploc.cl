/* PLOC (Meister & Bittner 2018) in the PLOC++ form (Benthin et al. 2022): clusters in Morton order; per
 * iteration each cluster finds its nearest neighbour within `radius` positions (distance = area of the
 * merged box), mutual nearest neighbours merge (the lower position keeps the new cluster), and the
 * survivors keep their order. One fused kernel per iteration does it all for a work-group's chunk (staged
 * in local memory with its halo) and writes the survivors group by group; a one-work-item pass sums the
 * groups' counts; ploc_tail finishes the last TAIL clusters in one work-group without host round trips.
 * Each node gets its box and the leaf collapse's costs when it is created (its children are complete),
 * which replaces the generic bottom-up pass. Equal distances are ordered too (candidate_keys): with that strict order on pairs the globally
 * closest pair is always mutual, so every iteration merges at least once and the loop always ends.
 * Compile-time: GROUP (ploc_step's local size), MAX_RADIUS, TAIL, TAIL_GROUP (ploc_tail's local size). */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "build/leaf_cost.h"

/* Local rows: the staged chunk with its halo, and the tail's clusters, each with the padding that
 * nearest() reads past the ends. */
#define STAGE (GROUP + 4 * MAX_RADIUS + 16)
#define PAD (MAX_RADIUS < 16 ? 16 : MAX_RADIUS)
#define TAIL_ROW (TAIL + 2 * PAD + 16)

/* Boxes here are finite, so plain comparisons replace the NaN-handling fmin/fmax. */
inline float4 min4(float4 a, float4 b) { return select(b, a, isless(a, b)); }
inline float4 max4(float4 a, float4 b) { return select(b, a, isgreater(a, b)); }
inline float16 min16(float16 a, float16 b) { return select(b, a, isless(a, b)); }
inline float16 max16(float16 a, float16 b) { return select(b, a, isgreater(a, b)); }

/* Clusters staged in local memory as eight rows (lo.x, lo.y, lo.z, hi.x, hi.y, hi.z, lo.w, hi.w) of
 * `stride` floats, so that 16 neighbours' coordinates load as one float16: PoCL does not vectorise this
 * loop across work-items, so each work-item tests 16 candidates at once instead. */
inline void stage_box(__local float* rows, int stride, int at, float4 lo, float4 hi) {
  rows[at] = lo.x;
  rows[stride + at] = lo.y;
  rows[2 * stride + at] = lo.z;
  rows[3 * stride + at] = hi.x;
  rows[4 * stride + at] = hi.y;
  rows[5 * stride + at] = hi.z;
  rows[6 * stride + at] = lo.w;
  rows[7 * stride + at] = hi.w;
}

inline float4 row_lo(__local const float* rows, int stride, int at) {
  return (float4)(rows[at], rows[stride + at], rows[2 * stride + at], rows[6 * stride + at]);
}
inline float4 row_hi(__local const float* rows, int stride, int at) {
  return (float4)(rows[3 * stride + at], rows[4 * stride + at], rows[5 * stride + at], rows[7 * stride + at]);
}

/* Keys of 16 candidates at offsets k0 .. k0+15 from the cluster at position p (stored at `at`): the bits
 * of half the merged box's area (>= 0, so they order as the areas) with the low 10 bits replaced by a tie
 * rank, |k| << 1 | side. Candidates outside [-radius, radius], at offset 0 or outside [0, count) get
 * UINT_MAX. Ties follow one strict order on pairs: the nearer offset first, then the pair whose lower
 * position is even, so that equal distances (duplicate triangles) pair up (0,1), (2,3), ... instead of
 * merging one pair per iteration. */
__attribute__((always_inline)) inline uint16 candidate_keys(__local const float* rows, int stride, int at, int p,
                                                             int k0, int radius, int count, float4 lo, float4 hi) {
  const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int16 k = k0 + lane, j = p + k;
  int s = at + k0;
  float16 dx = max16((float16)(hi.x), vload16(0, rows + 3 * stride + s)) - min16((float16)(lo.x), vload16(0, rows + s));
  float16 dy = max16((float16)(hi.y), vload16(0, rows + 4 * stride + s)) -
               min16((float16)(lo.y), vload16(0, rows + stride + s));
  float16 dz = max16((float16)(hi.z), vload16(0, rows + 5 * stride + s)) -
               min16((float16)(lo.z), vload16(0, rows + 2 * stride + s));
  float16 area = dx * dy + dy * dz + dz * dx;
  /* of the two pairs at distance |k|, (p-|k|, p) comes first when the parity of its lower position (that
   * of j for both) is not above p's */
  int16 left_first = (j & 1) <= (p & 1);
  int16 side = select(left_first & 1, ~left_first & 1, k < 0);
  uint16 key = (as_uint16(area) & ~0x3ffu) | as_uint16(as_int16(abs(k)) << 1 | side);
  int16 valid = (k != 0) & (k >= -radius) & (k <= radius) & (j >= 0) & (j < count);
  return select((uint16)(UINT_MAX), key, as_uint16(valid));
}

/* The nearest neighbour of the cluster at position p (stored at `at`) among positions p-radius ..
 * p+radius inside [0, count); p itself when there is none. The rows must be readable from at-radius to
 * at+radius+15. */
inline int nearest(__local const float* rows, int stride, int at, int p, int radius, int count) {
  float4 lo = row_lo(rows, stride, at), hi = row_hi(rows, stride, at);
  uint16 best = (uint16)(UINT_MAX);
  for (int k0 = -radius; k0 < 0; k0 += 16) best = min(best, candidate_keys(rows, stride, at, p, k0, radius, count, lo, hi));
  for (int k0 = 1; k0 <= radius; k0 += 16) best = min(best, candidate_keys(rows, stride, at, p, k0, radius, count, lo, hi));
  uint8 b8 = min(best.lo, best.hi);
  uint4 b4 = min(b8.lo, b8.hi);
  uint2 b2 = min(b4.lo, b4.hi);
  uint b = min(b2.x, b2.y);
  if (b == UINT_MAX) return p;
  int d = (int)(b & 0x3ffu) >> 1, left_first = ((p - d) & 1) <= (p & 1);
  return ((b & 1u) == 0) == left_first ? p - d : p + d;
}

/* The search radius at `count` of n clusters: `radius`, doubled each time the clusters have quartered, up to
 * max_radius (= radius when not adaptive). */
inline int radius_at(uint count, uint n, int radius, int max_radius) {
  for (ulong c = count; c * 4 <= n && radius * 2 <= max_radius; c *= 4) radius *= 2;
  return radius;
}

/* Clusters carry their node's cost in lo.w and reference count in hi.w (as bits), and (node, rep): rep is
 * the lowest leaf position in the cluster. Merging a with b (a lower) creates node rep_b - 1: every leaf
 * position but 0 is the rep of the higher cluster of exactly one merge, so interior nodes are numbered
 * 0..n-2 without any counter, deterministically, next to their leaves as in LBVH. */
inline uint2 create_node(__global BvhNode* nodes, __global uint* parents, uint2 a, uint2 b, float4* lo, float4* hi,
                         float4 lo_b, float4 hi_b, LeafCost c) {
  uint p = b.y - 1;
  nodes[p].left = a.x;
  nodes[p].right = b.x;
  parents[a.x] = p;
  parents[b.x] = p;
  float4 l = min4(*lo, lo_b), h = max4(*hi, hi_b);
  set_node_box(nodes + p, l, h);
  uint size = as_uint(hi->w) + as_uint(hi_b.w), may_be_leaf;
  float cost = interior_cost(box_area((float4)(l.xyz, 0.0f), (float4)(h.xyz, 0.0f)), size, lo->w + lo_b.w, c,
                             &may_be_leaf);
  c.sizes[p] = size;
  c.flags[p] = may_be_leaf;
  *lo = (float4)(l.xyz, cost);
  *hi = (float4)(h.xyz, as_float(size));
  return (uint2)(p, a.y);
}

/* The last merge makes the root. */
inline void finish_root(__global uint* root, __global uint* parents, uint p) {
  root[0] = p;
  parents[p] = BVHKIT_INVALID;
}

/* Clusters live in groups of GROUP slots: group h holds positions pre[h] .. pre[h]+cnt[h]-1 of the
 * current order in its first cnt[h] slots (each iteration writes its survivors group by group, so no
 * separate compaction pass is needed). The slot of position c, walking forward from group h <= its own. */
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

/* Leaf clusters: sorted position k is leaf node n-1+k referencing refs[k], stored in order (full groups);
 * state[0] = n. The only leaf is the root when n = 1. */
__kernel void ploc_init(__global const uint* refs, uint n, __global const float4* prim_lo,
                        __global const float4* prim_hi, __global float4* c_lo, __global float4* c_hi,
                        __global uint2* c_id, __global uint* cnt, __global uint* pre, __global BvhNode* nodes,
                        __global uint* parents, __global uint* sizes, __global float* costs, __global uint* flags,
                        float ct, float ci, uint max_leaf, __global uint* state, __global uint* root) {
  uint k = get_global_id(0);
  if (k >= n) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint t = refs[k], node = n - 1 + k;
  float4 lo = prim_lo[t], hi = prim_hi[t];
  nodes[node].left = k;
  nodes[node].right = BVHKIT_LEAF_BIT | 1u;
  finish_leaf(nodes, node, lo, hi, 1u, c);
  c_lo[k] = (float4)(lo.xyz, c.costs[node]);
  c_hi[k] = (float4)(hi.xyz, as_float(1u));
  c_id[k] = (uint2)(node, k);
  if (k % GROUP == 0) {
    cnt[k / GROUP] = min((uint)GROUP, n - k);
    pre[k / GROUP] = k;
  }
  if (k == 0) {
    state[0] = n;
    if (n == 1) finish_root(root, parents, 0);
  }
}

/* One iteration for positions g*GROUP .. g*GROUP+GROUP-1 of the current order (in_groups groups of input).
 * Stages the chunk with 2*radius clusters on each side, finds neighbours for the chunk with radius on each
 * side (so that every partner's own neighbour is known), merges mutual pairs (the lower position creates
 * the node) and writes the survivors, in order, to output group g: out_cnt[g] of them. */
__kernel __attribute__((reqd_work_group_size(GROUP, 1, 1)))
void ploc_step(__global const uint* state, uint n, int base_radius, int max_radius, __global const uint* in_cnt,
               __global const uint* in_pre, uint in_groups, __global const float4* in_lo,
               __global const float4* in_hi, __global const uint2* in_id, __global uint* out_cnt,
               __global float4* out_lo, __global float4* out_hi, __global uint2* out_id,
               __global BvhNode* nodes, __global uint* parents, __global uint* root, __global uint* sizes,
               __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf) {
  __local float rows[8 * STAGE];
  __local uint2 ids[STAGE];
  __local int nn[GROUP + 2 * MAX_RADIUS];
  __local uint survive_before[GROUP];
  __local uint first_group;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  int count = (int)state[0], radius = radius_at(count, n, base_radius, max_radius);
  int g = get_group_id(0), lid = get_local_id(0), base = g * GROUP;
  if (base >= count) {  /* the whole group: the grid is sized by an upper bound of count */
    if (lid == 0) out_cnt[g] = 0;
    return;
  }
  int first = base - 2 * radius, span = GROUP + 4 * radius;
  if (lid == 0) first_group = group_of(in_pre, in_groups, (uint)max(first, 0));
  barrier(CLK_LOCAL_MEM_FENCE);
  for (int s = lid; s < span; s += GROUP) {
    /* out-of-range slots hold a valid cluster that is never chosen */
    uint slot = slot_of(in_pre, in_groups, first_group, (uint)clamp(first + s, 0, count - 1));
    stage_box(rows, STAGE, s, in_lo[slot], in_hi[slot]);
    ids[s] = in_id[slot];
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  /* positions base-radius .. base+GROUP+radius-1 (position base-radius+q is staged at q+radius) */
  for (int q = lid; q < GROUP + 2 * radius; q += GROUP)
    nn[q] = nearest(rows, STAGE, q + radius, base - radius + q, radius, count);
  barrier(CLK_LOCAL_MEM_FENCE);
  int i = base + lid, j = nn[lid + radius];
  int mutual = i < count && j != i && nn[j - base + radius] == i;
  int survives = i < count && !(mutual && j < i);
  survive_before[lid] = survives;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid == 0) {  /* a serial scan of GROUP flags is cheap next to the neighbour search */
    uint total = 0;
    for (int k = 0; k < GROUP; ++k) {
      uint v = survive_before[k];
      survive_before[k] = total;
      total += v;
    }
    out_cnt[g] = total;
  }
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

/* Single work-item: the groups' first positions from their counts, and the new cluster count. */
__kernel void ploc_offsets(__global const uint* cnt, uint groups, __global uint* pre, __global uint* state) {
  if (get_global_id(0) != 0) return;
  uint total = 0;
  for (uint h = 0; h < groups; ++h) {
    pre[h] = total;
    total += cnt[h];
  }
  state[0] = total;
}

/* The last state[0] <= TAIL clusters, to the root, in one work-group: the same iteration with the
 * clusters in local memory (two copies, swapped each round; cluster i at row position PAD + i) and each
 * work-item deciding a contiguous chunk of positions. */
__kernel __attribute__((reqd_work_group_size(TAIL_GROUP, 1, 1)))
void ploc_tail(__global const uint* state, uint n, int base_radius, int max_radius, __global const uint* in_pre,
               uint in_groups, __global const float4* in_lo, __global const float4* in_hi,
               __global const uint2* in_id, __global BvhNode* nodes, __global uint* parents, __global uint* root,
               __global uint* sizes, __global float* costs, __global uint* flags, float ct, float ci,
               uint max_leaf) {
  __local float rows_a[8 * TAIL_ROW], rows_b[8 * TAIL_ROW];
  __local uint2 id_a[TAIL], id_b[TAIL];
  __local int nn[TAIL];
  __local uint survive_before[TAIL_GROUP], total;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  int lid = get_local_id(0);
  int count = (int)state[0];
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
      uint t = 0;
      for (int k = 0; k < TAIL_GROUP; ++k) {
        uint v = survive_before[k];
        survive_before[k] = t;
        t += v;
      }
      total = t;  /* read by all after the next barriers, rewritten only after two more */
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
