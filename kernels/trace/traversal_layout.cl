/* From a Bvh2 (nodes + references) to what traversal reads: TraversalNodes (interior nodes only, both
 * child boxes in the parent) and the triangles' vertices in reference order. */
#include "bvhkit/types.h"

__kernel void interior_flags(__global const BvhNode* nodes, uint n, __global uint* flags) {
  uint i = get_global_id(0);
  if (i < n) flags[i] = (nodes[i].right & BVHKIT_LEAF_BIT) ? 0u : 1u;
}

/* new_index: exclusive scan of interior_flags (the root, node 0, stays 0). */
__kernel void traversal_nodes(__global const BvhNode* nodes, uint n, __global const uint* new_index,
                              __global TraversalNode* out) {
  uint i = get_global_id(0);
  if (i >= n || (nodes[i].right & BVHKIT_LEAF_BIT)) return;
  TraversalNode t;
  for (int c = 0; c < 2; ++c) {
    __global const BvhNode* child = nodes + (c ? nodes[i].right : nodes[i].left);
    for (int k = 0; k < 3; ++k) {
      t.bounds[k][0][c] = child->lo[k];
      t.bounds[k][1][c] = child->hi[k];
    }
    bool leaf = (child->right & BVHKIT_LEAF_BIT) != 0;
    t.child[c] = leaf ? child->left : new_index[c ? nodes[i].right : nodes[i].left];
    t.count[c] = leaf ? (child->right & ~BVHKIT_LEAF_BIT) : 0u;
  }
  out[new_index[i]] = t;
}

/* tris[3*i + k] = vertex k of the triangle of reference i; the first vertex's w holds the triangle id. */
__kernel void gather_triangles(__global const uint* refs, uint ref_count, __global const float* positions,
                               __global const uint* indices, __global float4* tris) {
  uint i = get_global_id(0);
  if (i >= ref_count) return;
  uint t = refs[i];
  uint3 idx = vload3(t, indices);
  tris[3 * i] = (float4)(vload3(idx.x, positions), as_float(t));
  tris[3 * i + 1] = (float4)(vload3(idx.y, positions), 0.0f);
  tris[3 * i + 2] = (float4)(vload3(idx.z, positions), 0.0f);
}
