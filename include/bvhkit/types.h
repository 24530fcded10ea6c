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

/* A mesh's bad input as the kernels flag it (kernels/shared/mesh_input.h) and the host reports it. */
#define BVHKIT_INPUT_NONFINITE 1u /* a vertex coordinate is infinite or NaN */
#define BVHKIT_INPUT_INDEX 2u     /* a vertex index is out of range */

/* A SIMD leaf pack of P triangles (TraceOptions::triangle_pack): BVHKIT_PACK_ROWS rows of P floats, the
 * nine vertex coordinates (row 3 * vertex + axis) and the reference ids (row 9, as uint bits). */
#define BVHKIT_PACK_ROWS 10

/* A binary BVH node (32 bytes). Interior: left and right are node indices. Leaf: left is the first
 * index into the reference array, right is BVHKIT_LEAF_BIT | count. The root is node 0. */
typedef struct BvhNode {
  float lo[3];
  uint left;
  float hi[3];
  uint right;
} BvhNode;

/* A ray: the segment org + t*dir for t in [tmin, tmax] (32 bytes, the record of ray files). A ray with a
 * non-finite or zero direction, a non-finite origin, tmin < 0, tmin > tmax or a NaN bound is invalid and
 * misses by definition. */
typedef struct Ray {
  float org[3];
  float tmin;
  float dir[3];
  float tmax;
} Ray;

/* A hit (16 bytes, the record of hit files). The hit point is (1-u-v)*v0 + u*v1 + v*v2 (Embree's
 * convention). A miss has id BVHKIT_INVALID and t = +inf. */
typedef struct Hit {
  float t;
  uint id;
  float u, v;
} Hit;

/* A binary traversal node (Aila & Laine 2009): both children's boxes in the parent, so one 64-byte fetch
 * tests both. bounds[axis][0][c] and bounds[axis][1][c] are the low and high plane of child c on that axis
 * (both children side by side, so one vector operation tests both). count[c] = 0: child[c] is a traversal
 * node index; count[c] > 0: a leaf of count[c] triangles from index child[c] of the triangle array. */
typedef struct TraversalNode {
  float bounds[3][2][2];
  uint child[2];
  uint count[2];
} TraversalNode;

/* A wide traversal node of W children (W = 4 or 8), full-precision boxes side by side per axis and plane:
 * lo[axis][c], hi[axis][c]. count[c] = 0: child[c] is a wide traversal node index (or BVHKIT_INVALID for
 * an empty slot, whose box is empty: lo = +inf, hi = -inf); count[c] > 0: a leaf of count[c] triangles from
 * index child[c] of the triangle array. */
#define BVHKIT_WIDE_NODE(W) \
  struct {                  \
    float lo[3][W];         \
    float hi[3][W];         \
    uint child[W];          \
    uint count[W];          \
  }
typedef BVHKIT_WIDE_NODE(4) WideNode4;
typedef BVHKIT_WIDE_NODE(8) WideNode8;

/* The compressed 8-wide node (Ylitie, Karras & Laine 2017), 80 bytes. Child boxes are 8-bit offsets from a
 * common origin in power-of-two steps: plane = origin[axis] + 2^e[axis] * q, rounded outward when built so
 * that the decoded box (computed exactly so in traversal) always encloses the child. Children sit in slots
 * by octant (slot bit k set: the child lies toward +axis k), so a ray visits slot i ^ octant(ray) for
 * i = 0..7 roughly front to back without a sort. Byte fields (little-endian within their uints):
 *   meta: bytes 0..2 the biased exponents e + 127 per axis, byte 3 the mask of interior slots;
 *   counts: byte s the leaf in slot s's triangle count (0: interior or empty slot);
 *   q: six arrays of 8 bytes, lo x, lo y, lo z, hi x, hi y, hi z, byte s for slot s.
 * Interior children are contiguous from child_base in slot order; the triangles of the leaf children are
 * contiguous from triangle_base in slot order. */
typedef struct CompressedNode {
  float origin[3];
  uint meta;
  uint child_base;
  uint triangle_base;
  uint counts[2];
  uint q[12];
} CompressedNode;

/* A light of the path tracer: kind 0 a point light (p0 its position, emission its intensity x colour),
 * kind 1 an emissive triangle (p0, p1, p2 its vertices, emission its radiance, area its area). cdf: the
 * sum of the lights' powers up to and including this one, over the total (lights are picked by power). */
typedef struct RenderLight {
  float p0[3];
  uint kind;
  float p1[3];
  float cdf;
  float p2[3];
  float area;
  float emission[3];
  float probability; /* this light's power over the total */
} RenderLight;

/* A path in flight: what its next vertex's light is multiplied by, its pixel and its depth (0: the camera
 * ray's hit). */
typedef struct PathState {
  float throughput[3];
  uint pixel;
  uint depth;
  uint pad[3];
} PathState;

#ifdef __OPENCL_VERSION__
inline bool is_leaf(BvhNode n) { return (n.right & BVHKIT_LEAF_BIT) != 0; }
inline uint leaf_count(BvhNode n) { return n.right & ~BVHKIT_LEAF_BIT; }
#else
static_assert(sizeof(Ray) == 32 && sizeof(Hit) == 16 && sizeof(TraversalNode) == 64, "host and device layouts differ");
static_assert(sizeof(WideNode4) == 128 && sizeof(WideNode8) == 256 && sizeof(CompressedNode) == 80,
              "wide node layouts differ");
static_assert(sizeof(RenderLight) == 64 && sizeof(PathState) == 32, "render layouts differ");
static_assert(sizeof(BvhNode) == 32, "BvhNode must be 32 bytes on the host as on the device");
inline bool is_leaf(const BvhNode& n) { return (n.right & BVHKIT_LEAF_BIT) != 0; }
inline uint leaf_count(const BvhNode& n) { return n.right & ~BVHKIT_LEAF_BIT; }
} /* namespace bvhkit */
#endif

#endif
