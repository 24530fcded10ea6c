/* Structs shared by the host and the OpenCL kernels: defined once, compiled by both compilers.
 * Only 4-byte scalars and arrays of them, so the layout is the same on both sides. */
#ifndef BVHKIT_TYPES_H
#define BVHKIT_TYPES_H

#ifdef __OPENCL_VERSION__
/* No fused multiply-add behind our back: kernels and their host references must round alike. */
#pragma OPENCL FP_CONTRACT OFF
#else
#include <cstdint>
namespace bvhkit {
typedef std::uint32_t uint;
#endif

/* Marks a leaf in BvhNode::right; the low 31 bits are then the leaf's reference count. */
#define BVHKIT_LEAF_BIT 0x80000000u
/* "No node / no triangle": a parent of the root, the id of a miss. */
#define BVHKIT_INVALID 0xFFFFFFFFu

/* A binary BVH node (32 bytes). Interior: left and right are node indices. Leaf: left is the first
 * index into the reference array, right is BVHKIT_LEAF_BIT | count. The root is node 0. */
typedef struct BvhNode {
  float lo[3];
  uint left;
  float hi[3];
  uint right;
} BvhNode;

#ifndef __OPENCL_VERSION__
static_assert(sizeof(BvhNode) == 32, "BvhNode must be 32 bytes on the host as on the device");
inline bool is_leaf(const BvhNode& n) { return (n.right & BVHKIT_LEAF_BIT) != 0; }
inline uint leaf_count(const BvhNode& n) { return n.right & ~BVHKIT_LEAF_BIT; }
} /* namespace bvhkit */
#endif

#endif
