/* The SAH-optimal collapse of a binary BVH into a WIDTH-wide one (Ylitie, Karras & Laine 2017).
 * cost(n, j), j = 1..WIDTH: the cheapest way to represent the subtree of binary node n by at most j roots.
 *   cost(n, 1) = min(leaf(n), ct*A(n) + split(n, WIDTH))      n as one wide child: a leaf or a wide node
 *   cost(n, j) = min(cost(n, j-1), split(n, j))               j > 1: n may hand slots down to its children
 *   split(n, j) = min over 0 < i < j of cost(left, i) + cost(right, j-i)
 * with leaf(n) = ci*A(n)*|n| when |n| <= MAX_LEAF, else +inf; a binary leaf costs leaf(n) for every j.
 * Areas are relative to the root's (1 everywhere for a flat root), as sah_cost reports.
 * The DP records its choices per node in one uint (see decision bits below), so the top-down passes never
 * revisit costs. Passes: parents, dp (bottom-up), emit_root, then per level of wide nodes count_children,
 * a scan, emit_children.
 * Options: WIDTH (4 or 8), MAX_LEAF, LEAF_COST_MULTIPLE (count leaf triangles rounded up to a multiple of it). */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/handoff.h"
#include "shared/parents.h"

#ifndef WIDTH
#define WIDTH 8
#endif
#ifndef MAX_LEAF
#define MAX_LEAF 8
#endif
#ifndef LEAF_COST_MULTIPLE
#define LEAF_COST_MULTIPLE 1
#endif

inline float relative_area(BvhNode n, float inv_root_area, uint flat) {
  return flat ? 1.0f
              : box_area((float4)(n.lo[0], n.lo[1], n.lo[2], 0.0f), (float4)(n.hi[0], n.hi[1], n.hi[2], 0.0f)) *
                    inv_root_area;
}

inline float leaf_cost(float area, uint size, float ci) {
  if (size > MAX_LEAF) return INFINITY;
  uint counted = (size + LEAF_COST_MULTIPLE - 1) / LEAF_COST_MULTIPLE * LEAF_COST_MULTIPLE;
  return ci * area * (float)counted;
}

/* The cost rows of a node's two children (in the dp pass, written by other work-items). */
inline void child_rows(__global float* cost, uint left, uint right, float* l, float* r) {
  for (uint j = 0; j < WIDTH; ++j) {
    l[j] = handoff_loadf(cost + left * WIDTH + j);
    r[j] = handoff_loadf(cost + right * WIDTH + j);
  }
}

/* split(n, j) and its best i (the first one on ties), from the children's cost rows l and r. */
inline float best_split(const float* l, const float* r, uint j, uint* best_i) {
  float best = INFINITY;
  *best_i = 1;
  for (uint i = 1; i < j; ++i) {
    float c = l[i - 1] + r[j - i - 1];
    if (c < best) {
      best = c;
      *best_i = i;
    }
  }
  return best;
}

/* A node's choices: bit 0, it becomes a leaf when it is one wide child; bits 1-3, the slots its left child
 * gets when it is a wide node (split(n, WIDTH)); bits 4 + 3(j-2) .. for j = 2..WIDTH: 0 when cost(n, j) is
 * reached with j-1 slots, else the left child's share of split(n, j). */
#define DECISION_LEAF 1u
inline uint interior_split(uint d) { return (d >> 1) & 7u; }
inline uint slots_split(uint d, uint j) { return (d >> (4 + 3 * (j - 2))) & 7u; }

/* One work-item per binary leaf, climbing while it is the second child to arrive, so each interior node is
 * evaluated once, after both children. sizes: references per subtree; cost: WIDTH floats per node. */
__kernel void dp(__global const BvhNode* nodes, uint n, __global const uint* parent, __global uint* arrivals,
                 __global uint* sizes, __global float* cost, __global uint* decisions, float ct, float ci,
                 float inv_root_area, uint flat) {
  uint i = get_global_id(0);
  if (i >= n) return;
  BvhNode leaf = nodes[i];
  if (!is_leaf(leaf)) return;
  uint size = leaf_count(leaf);
  float c = leaf_cost(relative_area(leaf, inv_root_area, flat), size, ci);
  handoff_store(sizes + i, size);
  for (uint j = 0; j < WIDTH; ++j) handoff_storef(cost + i * WIDTH + j, c);
  decisions[i] = DECISION_LEAF;
  for (uint p = parent[i]; p != BVHKIT_INVALID; p = parent[p]) {
    if (!second_to_arrive(&arrivals[p])) return; /* our row is visible to the sibling */
    BvhNode node = nodes[p];
    uint total = handoff_load(sizes + node.left) + handoff_load(sizes + node.right);
    handoff_store(sizes + p, total);
    float area = relative_area(node, inv_root_area, flat), splits[WIDTH + 1], l[WIDTH], r[WIDTH];
    uint shares[WIDTH + 1];
    child_rows(cost, node.left, node.right, l, r);
    for (uint j = 2; j <= WIDTH; ++j) splits[j] = best_split(l, r, j, &shares[j]);
    float leaf_c = leaf_cost(area, total, ci), interior_c = ct * area + splits[WIDTH];
    float row = leaf_c <= interior_c ? leaf_c : interior_c;
    uint decision = (leaf_c <= interior_c ? DECISION_LEAF : 0u) | shares[WIDTH] << 1;
    handoff_storef(cost + p * WIDTH, row);
    for (uint j = 2; j <= WIDTH; ++j) {
      if (splits[j] < row) { /* ties keep fewer slots */
        row = splits[j];
        decision |= shares[j] << (4 + 3 * (j - 2));
      }
      handoff_storef(cost + p * WIDTH + j - 1, row);
    }
    decisions[p] = decision;
  }
}

/* The wide children of wide node `b` (a binary node that became a wide interior node), in left-to-right
 * order: its WIDTH slots are distributed over its two children as the DP decided, recursively. */
inline uint expand(__global const BvhNode* nodes, __global const uint* decisions, uint b, uint* children) {
  uint stack_node[WIDTH], stack_slots[WIDTH], sp = 0, count = 0;
  BvhNode root = nodes[b];
  uint i = interior_split(decisions[b]);
  stack_node[sp] = root.right;
  stack_slots[sp++] = WIDTH - i;
  stack_node[sp] = root.left;
  stack_slots[sp++] = i;
  while (sp) {
    uint node = stack_node[--sp], j = stack_slots[sp];
    uint d = decisions[node];
    while (j > 1 && slots_split(d, j) == 0) --j; /* a binary leaf records no shares: it ends at j = 1 */
    if (j == 1) {
      children[count++] = node;
      continue;
    }
    BvhNode n = nodes[node];
    i = slots_split(d, j);
    stack_node[sp] = n.right;
    stack_slots[sp++] = j - i;
    stack_node[sp] = n.left;
    stack_slots[sp++] = i;
  }
  return count;
}

/* Wide nodes [first, first + count) of this level: source[w] is the binary node behind wide node w; a wide
 * leaf (already complete) has no children. */
__kernel void count_children(__global const BvhNode* nodes, __global const uint* decisions,
                             __global const BvhNode* wide, __global const uint* source, uint first, uint count,
                             __global uint* child_counts) {
  uint k = get_global_id(0);
  if (k >= count) return;
  uint w = first + k, children[WIDTH];
  child_counts[k] = is_leaf(wide[w]) ? 0u : expand(nodes, decisions, source[w], children);
}

/* Writes binary node b as wide node `at` with its references from `base` on: a leaf gathers its binary
 * subtree's references depth first (the subtree has at most MAX_LEAF binary leaves, so a stack of MAX_LEAF
 * suffices); an interior node gets its children on the next level. Returns true for a leaf. */
inline bool place(__global const BvhNode* nodes, __global const uint* refs, __global const uint* sizes,
                  __global const uint* decisions, uint b, uint base, uint at, __global BvhNode* wide,
                  __global uint* source, __global uint* ref_base, __global uint* wide_refs) {
  BvhNode out = nodes[b];
  bool leaf = (decisions[b] & DECISION_LEAF) != 0;
  if (leaf) {
    uint stack[MAX_LEAF], sp = 0, put = base;
    stack[sp++] = b;
    while (sp) {
      BvhNode s = nodes[stack[--sp]];
      if (is_leaf(s)) {
        for (uint r = 0; r < leaf_count(s); ++r) wide_refs[put++] = refs[s.left + r];
      } else if (sp + 2 <= MAX_LEAF) { /* always in a sound tree (the host checked the DP's root) */
        stack[sp++] = s.right;
        stack[sp++] = s.left;
      }
    }
    out.left = base;
    out.right = BVHKIT_LEAF_BIT | sizes[b];
  } else {
    out.right = 0;
  }
  wide[at] = out;
  source[at] = b;
  ref_base[at] = base;
  return leaf;
}

/* The wide root (one work-item), and the DP's cost of the tree: the root's leaf or interior cost. */
__kernel void emit_root(__global const BvhNode* nodes, __global const uint* refs, __global const uint* sizes,
                        __global float* cost, __global const uint* decisions, float ct, float ci,
                        float inv_root_area, uint flat,
                        __global BvhNode* wide, __global uint* source, __global uint* ref_base,
                        __global uint* wide_refs, __global float* root_cost) {
  if (get_global_id(0) != 0) return;
  BvhNode root = nodes[0];
  float area = relative_area(root, inv_root_area, flat);
  if (place(nodes, refs, sizes, decisions, 0, 0, 0, wide, source, ref_base, wide_refs)) {
    root_cost[0] = leaf_cost(area, sizes[0], ci);
  } else {
    uint unused;
    float l[WIDTH], r[WIDTH];
    child_rows(cost, root.left, root.right, l, r);
    root_cost[0] = ct * area + best_split(l, r, WIDTH, &unused);
  }
}

/* Writes the children of this level's wide nodes from index next on (offsets: the scanned child counts). */
__kernel void emit_children(__global const BvhNode* nodes, __global const uint* refs, __global const uint* sizes,
                            __global const uint* decisions, __global BvhNode* wide, __global uint* source, __global uint* ref_base,
                            __global uint* wide_refs, uint first, uint count, __global const uint* offsets,
                            uint next) {
  uint k = get_global_id(0);
  if (k >= count) return;
  uint w = first + k;
  if (is_leaf(wide[w])) return;
  uint children[WIDTH];
  uint n = expand(nodes, decisions, source[w], children), at = next + offsets[k], base = ref_base[w];
  wide[w].left = at;
  wide[w].right = n;
  for (uint c = 0; c < n; ++c) {
    place(nodes, refs, sizes, decisions, children[c], base, at + c, wide, source, ref_base, wide_refs);
    base += sizes[children[c]];
  }
}
