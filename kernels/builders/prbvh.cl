/* PRBVH (Meister & Bittner 2018): parallel reinsertion on a raw binary tree with parent links and boxes.
 * Moving node N removes its parent P (N's sibling S takes P's place) and reinserts P as the new parent of
 * N and a node X. Leaves keep their boxes, so the SAH cost changes by ct times the change of the interior
 * nodes' total area, which is what a move's gain measures (areas absolute, as floats).
 * Per iteration: find_moves (each candidate's best target, by branch and bound), lock_moves and apply_moves
 * (a move applies only if it holds every node it changes: no two moves touch the same node, so no cycle),
 * refit (boxes bottom-up), area_sums (the cost). Simulated annealing (temperature > 0): a candidate draws
 * tau = T ln u (u uniform in (0, 1], seeded per iteration and candidate) and takes its best move if the gain
 * beats tau, so a move that raises the area by d is accepted with probability min(e^(-d/T), 1); the search
 * prunes against tau, which is the stochastic pruning. */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable /* 64-bit atom_min/atom_max */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/handoff.h"

#define SEARCH_STACK 64

inline float4 lo_of(BvhNode n) { return (float4)(n.lo[0], n.lo[1], n.lo[2], 0.0f); }
inline float4 hi_of(BvhNode n) { return (float4)(n.hi[0], n.hi[1], n.hi[2], 0.0f); }
inline float node_area(BvhNode n) { return box_area(lo_of(n), hi_of(n)); }
inline float merged_area(BvhNode n, float4 lo, float4 hi) { return box_area(min4(lo_of(n), lo), max4(hi_of(n), hi)); }

typedef struct Best {
  float gain;
  uint target, top; /* X, and the highest node the move changes (the paths from P and X end there) */
} Best;

/* Positions X in the subtree of c (c itself unless skip_c): the cost of inserting N (box nlo, nhi, area
 * an) above X is removed + induced(X) + A(X u N), induced(X) = the growth of the nodes from c down to X's
 * parent. Branch and bound: a subtree is entered only if its lower bound can beat the best gain. */
inline void search(__global const BvhNode* nodes, uint c, bool skip_c, float removed, float4 nlo, float4 nhi,
                   float an, uint top, Best* best) {
  uint stack_node[SEARCH_STACK];
  float stack_induced[SEARCH_STACK];
  uint sp = 0;
  stack_node[sp] = c;
  stack_induced[sp++] = 0.0f;
  while (sp) {
    uint y = stack_node[--sp];
    float induced = stack_induced[sp];
    BvhNode n = nodes[y];
    float with_n = merged_area(n, nlo, nhi);
    float gain = -(removed + induced + with_n);
    if (gain > best->gain && !(skip_c && y == c)) {
      best->gain = gain;
      best->target = y;
      best->top = top;
    }
    if (is_leaf(n)) continue;
    float child_induced = induced + with_n - node_area(n);
    if (-(removed + child_induced + an) > best->gain && sp + 2 <= SEARCH_STACK) {
      stack_node[sp] = n.right;
      stack_induced[sp++] = child_induced;
      stack_node[sp] = n.left;
      stack_induced[sp++] = child_induced;
    }
  }
}

inline uint sibling_of(__global const BvhNode* nodes, uint parent, uint child) {
  return nodes[parent].left == child ? nodes[parent].right : nodes[parent].left;
}

/* A uniform number in (0, 1] from (seed, iteration, candidate): a hash, so runs repeat. */
inline float uniform(uint seed, uint iteration, uint candidate) {
  uint h = seed * 0x9E3779B9u ^ iteration * 0x85EBCA6Bu ^ candidate * 0xC2B2AE35u;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return ((float)(h >> 8) + 1.0f) * (1.0f / 16777216.0f);
}

/* Candidates first, first + stride, ...: each finds its best move whose gain beats the threshold (min_gain
 * when temperature is 0, else tau as above), else target BVHKIT_INVALID. Moves may change the root: a child
 * of the root moved elsewhere leaves its sibling as the root, and a node reinserted above the root makes
 * its old parent the new root (the root's box, all leaves' union, never changes). */
__kernel void find_moves(__global const BvhNode* nodes, __global const uint* parents, __global const uint* root_node,
                         uint node_count, uint first, uint stride, uint candidates, float min_gain,
                         float temperature, uint seed, uint iteration, __global float* gains,
                         __global uint* targets, __global uint* tops) {
  uint k = get_global_id(0);
  if (k >= candidates) return;
  uint nn = first + k * stride, root = root_node[0];
  float threshold = temperature > 0.0f ? temperature * log(uniform(seed, iteration, nn)) : min_gain;
  Best best = {threshold, BVHKIT_INVALID, BVHKIT_INVALID}; /* rounding noise is no gain */
  uint p = nn < node_count && nn != root ? parents[nn] : BVHKIT_INVALID;
  if (p != BVHKIT_INVALID) {
    BvhNode n = nodes[nn];
    float4 nlo = lo_of(n), nhi = hi_of(n);
    float an = node_area(n);
    uint s = sibling_of(nodes, p, nn);
    float removed = -node_area(nodes[p]);
    search(nodes, s, true, removed, nlo, nhi, an, p, &best); /* below the sibling */
    BvhNode sb = nodes[s];
    float4 blo = lo_of(sb), bhi = hi_of(sb); /* the box of the current ancestor without N */
    uint prev = p;
    for (uint a = parents[p]; a != BVHKIT_INVALID; prev = a, a = parents[a]) {
      uint c = sibling_of(nodes, a, prev);
      BvhNode cb = nodes[c];
      blo = min4(blo, lo_of(cb));
      bhi = max4(bhi, hi_of(cb));
      search(nodes, c, false, removed, nlo, nhi, an, a, &best); /* in the other subtree of ancestor a */
      float without_n = box_area(blo, bhi);
      /* above a: a shrinks to its part without N, the new parent takes a's old box (above the root: it
       * becomes the root; top is then BVHKIT_INVALID, and the locks' walks end at the root) */
      float gain = -(removed + without_n);
      if (gain > best.gain) {
        best.gain = gain;
        best.target = a;
        best.top = parents[a];
      }
      removed += without_n - node_area(nodes[a]);
    }
  }
  gains[k] = best.gain;
  targets[k] = best.target;
  tops[k] = best.top;
}

/* Calls visit(node) for every node move k changes: N, its sibling and grandparent (none when P is the
 * root), the path from P up to top, and the path from X up to top. A move that changes the root visits
 * it, so at most one such move applies per iteration. */
#define FOR_EACH_LOCKED(visit)                                                            \
  {                                                                                       \
    uint p_ = parents[nn];                                                                \
    visit(nn);                                                                            \
    visit(sibling_of(nodes, p_, nn));                                                     \
    for (uint a_ = p_; a_ != BVHKIT_INVALID; a_ = parents[a_]) {                          \
      visit(a_);                                                                          \
      if (a_ == top) break;                                                               \
    }                                                                                     \
    if (parents[p_] != BVHKIT_INVALID) visit(parents[p_]);                                \
    for (uint a_ = target; a_ != BVHKIT_INVALID; a_ = parents[a_]) {                      \
      visit(a_);                                                                          \
      if (a_ == top) break;                                                               \
    }                                                                                     \
  }

/* Larger gains win; the float's bits made to sort as unsigned (negative gains under annealing). */
inline ulong move_key(float gain, uint candidate) {
  uint bits = as_uint(gain);
  bits ^= (bits & 0x80000000u) ? 0xFFFFFFFFu : 0x80000000u;
  return (ulong)bits << 32 | candidate;
}

__kernel void lock_moves(__global const BvhNode* nodes, __global const uint* parents, uint first, uint stride,
                         uint candidates, __global const float* gains, __global const uint* targets,
                         __global const uint* tops, __global ulong* locks) {
  uint k = get_global_id(0);
  if (k >= candidates || targets[k] == BVHKIT_INVALID) return;
  uint nn = first + k * stride, target = targets[k], top = tops[k];
  ulong key = move_key(gains[k], k);
#define LOCK(x) atom_max(&locks[x], key)
  FOR_EACH_LOCKED(LOCK)
#undef LOCK
}

/* Which moves hold all their locks: owned[k] = 1. Only reads, so that no relink can change the chains of
 * parents another move's check walks (apply_moves runs after it, in the next launch). */
__kernel void own_moves(__global const BvhNode* nodes, __global const uint* parents, uint first, uint stride,
                        uint candidates, __global const float* gains, __global const uint* targets,
                        __global const uint* tops, __global const ulong* locks, __global uint* owned) {
  uint k = get_global_id(0);
  if (k >= candidates) return;
  bool owns = targets[k] != BVHKIT_INVALID;
  if (owns) {
    uint nn = first + k * stride, target = targets[k], top = tops[k];
    ulong key = move_key(gains[k], k);
#define CHECK(x) owns &= locks[x] == key
    FOR_EACH_LOCKED(CHECK)
#undef CHECK
  }
  owned[k] = owns;
}

/* Node `to` takes the place of child `from` of `parent` (of the root, when there is no parent). */
inline void replace_child(__global BvhNode* nodes, __global uint* root_node, uint parent, uint from, uint to) {
  if (parent == BVHKIT_INVALID)
    root_node[0] = to;
  else if (nodes[parent].left == from)
    nodes[parent].left = to;
  else
    nodes[parent].right = to;
}

/* A move that holds all its locks relinks: P leaves (S takes its place under G, or becomes the root), then
 * P becomes the parent of X and N in X's place (the root's, when X was the root); it reads and writes only
 * nodes it has locked. applied[0] counts the moves. */
__kernel void apply_moves(__global BvhNode* nodes, __global uint* parents, __global uint* root_node, uint first,
                          uint stride, uint candidates, __global const uint* targets, __global const uint* owned,
                          __global uint* applied) {
  uint k = get_global_id(0);
  if (k >= candidates || !owned[k]) return;
  uint nn = first + k * stride, target = targets[k];
  uint p = parents[nn], s = sibling_of(nodes, p, nn), g = parents[p];
  replace_child(nodes, root_node, g, p, s);
  parents[s] = g;
  uint q = parents[target];
  replace_child(nodes, root_node, q, target, p);
  parents[p] = q;
  nodes[p].left = target;
  nodes[p].right = nn;
  parents[target] = p;
  atomic_inc(applied);
}

/* Interior boxes from the leaves up (one work-item per leaf, the second child to arrive goes on). */
__kernel void refit(__global BvhNode* nodes, __global const uint* parents, __global const uint* leaves,
                    uint leaf_count, __global uint* arrivals) {
  uint l = get_global_id(0);
  if (l >= leaf_count) return;
  for (uint p = parents[leaves[l]]; p != BVHKIT_INVALID; p = parents[p]) {
    if (!second_to_arrive(&arrivals[p])) return;
    __global BvhNode *a = nodes + nodes[p].left, *b = nodes + nodes[p].right;
    handoff_set_box(nodes + p, fmin(handoff_lo(a), handoff_lo(b)), fmax(handoff_hi(a), handoff_hi(b)));
  }
}

/* Per chunk of nodes: the interior nodes' total area (what moves change) and the leaves' area times their
 * reference count, for the raw tree's SAH cost. */
__kernel void area_sums(__global const BvhNode* nodes, uint node_count, uint chunk, uint chunks,
                        __global float* sums) {
  uint c = get_global_id(0);
  if (c >= chunks) return;
  uint begin = c * chunk, end = min(node_count, begin + chunk);
  float interior = 0.0f, leaves = 0.0f;
  for (uint i = begin; i < end; ++i) {
    BvhNode n = nodes[i];
    if (is_leaf(n))
      leaves += node_area(n) * (float)leaf_count(n);
    else
      interior += node_area(n);
  }
  sums[2 * c] = interior;
  sums[2 * c + 1] = leaves;
}

/* The leaf list of a tree whose leaf k is node first + k (the builders that allocate_binary). */
__kernel void leaf_list(uint first, uint count, __global uint* leaves) {
  uint k = get_global_id(0);
  if (k < count) leaves[k] = first + k;
}
