/* Traversal of a BVH for a batch of rays: closest hit or any hit. One source, compile-time options:
 *   LAYOUT          0: TraversalNode (binary, both child boxes in the parent, one 64-byte fetch per visit);
 *                   1: the builders' BvhNode array (binary, each child's box fetched from the child);
 *                   2: WideNode4/WideNode8 (WIDTH children, full-precision boxes);
 *                   3: CompressedNode (8 children, quantised boxes decoded exactly as they were rounded)
 *   WIDTH           children per node of layouts 2 and 3 (4 or 8)
 *   ANY_HIT         0: closest hit; 1: stop at the first hit in [tmin, tmax]
 *   ORDERED         1: visit the nearer child first (wide: sort the hit children by entry distance);
 *                   0: binary: left first; wide: slot order, which 8 wide is the ray's octant order
 *   RAYS_PER_ITEM   rays traced in lockstep by one work-item: independent fetches overlap in the memory
 *                   system (PoCL runs each work-item as scalar code)
 *   PERSISTENT      1: a finished ray's slot takes the next ray from a global counter; 0: fixed batches
 *   STACK_SIZE      traversal stack entries per ray; a deeper tree sets bit 0 of the overflow flags
 *   TRIANGLE_PACK   1: leaf triangles one by one, tris[3*i .. 3*i+2] = the vertices of leaf triangle i (in leaf
 *                   order), v0.w = the triangle id; 4 or 8: leaf triangles in packs of that many, structure
 *                   of arrays (see intersect.h), one vector test per pack; each leaf starts a new pack
 *   PACKET          1 (pairs and wide layouts): the RAYS_PER_ITEM (8) rays of a work-item are one packet, its lanes,
 *                   sharing one traversal stack: each node is fetched once for all of them and its children's
 *                   boxes are tested against the 8 rays at once; leaves are tested ray by ray as without it
 *   PROFILE         measurement variants for bvh-trace --profile (0 in use): 1 every leaf test done twice,
 *                   2 every node's box tests done twice, 3 rays set up and their hits written, no traversal;
 *                   the time they add (or take) against PROFILE 0 is the share of that part
 * A leaf's index is its first triangle (TRIANGLE_PACK 1) or its first pack, its count its triangles. */
#include "bvhkit/types.h"
#include "shared/intersect.h"
#include "shared/lanes.h"
#include "shared/prefetch.h"

#ifndef LAYOUT
#define LAYOUT 0
#endif
#ifndef WIDTH
#define WIDTH 2
#endif
#ifndef ANY_HIT
#define ANY_HIT 0
#endif
#ifndef ORDERED
#define ORDERED 1
#endif
#ifndef RAYS_PER_ITEM
#define RAYS_PER_ITEM 4
#endif
#ifndef PERSISTENT
#define PERSISTENT 1
#endif
#ifndef STACK_SIZE
#define STACK_SIZE 96
#endif
#ifndef TRIANGLE_PACK
#define TRIANGLE_PACK 1
#endif
#ifndef PROFILE
#define PROFILE 0
#endif
#ifndef PACKET
#define PACKET 0
#endif
#if PACKET && ((LAYOUT != 0 && LAYOUT != 2) || RAYS_PER_ITEM != 8 || PROFILE)
#error "packets are 8 rays over the pairs or the wide layout, without profiling variants"
#endif
#if TRIANGLE_PACK > 1
typedef float LeafData;
#else
typedef float4 LeafData;
#endif

/* LeafData elements per step of a leaf index: a pack of floats, or a triangle's three float4 */
#if TRIANGLE_PACK > 1
#define LEAF_STRIDE BVHKIT_PACK_FLOATS
#else
#define LEAF_STRIDE 3
#endif

#if LAYOUT == 3
#define PLANE_ROW 8 /* bytes of q per row */
#else
#define PLANE_ROW WIDTH /* floats per row */
#endif

#if LAYOUT == 0
typedef TraversalNode Node;
#elif LAYOUT == 1
typedef BvhNode Node;
#elif LAYOUT == 2 && WIDTH == 4
typedef WideNode4 Node;
#elif LAYOUT == 2
typedef WideNode8 Node;
#else
typedef CompressedNode Node;
#endif

/* The data one visit of an interior node needs: both children's boxes, indices and leaf counts. Loading it
 * for every slot first, then testing, lets the slots' fetches overlap in the memory system. */
#if LAYOUT == 1
typedef struct Visit {
  BvhNode child[2];
} Visit;
BVHKIT_INLINE Visit load_visit(__global const BvhNode* nodes, uint node) {
  Visit v;
  BvhNode n = nodes[node];
  v.child[0] = nodes[n.left];
  v.child[1] = nodes[n.right];
  v.child[0].left = (v.child[0].right & BVHKIT_LEAF_BIT) ? v.child[0].left : n.left; /* node index when interior */
  v.child[1].left = (v.child[1].right & BVHKIT_LEAF_BIT) ? v.child[1].left : n.right;
  return v;
}
BVHKIT_INLINE void child_of(const Visit* v, int c, uint* index, uint* count) {
  bool leaf = (v->child[c].right & BVHKIT_LEAF_BIT) != 0;
  *index = v->child[c].left;
  *count = leaf ? (v->child[c].right & ~BVHKIT_LEAF_BIT) : 0u;
}
/* Entry distances into both children (+inf: missed). */
BVHKIT_INLINE float2 child_entries(const Visit* v, const PreparedRay* r, float tmax) {
  return (float2)(box_entry(&v->child[0], r, tmax), box_entry(&v->child[1], r, tmax));
}
#elif LAYOUT == 0
typedef TraversalNode Visit;
BVHKIT_INLINE Visit load_visit(__global const TraversalNode* nodes, uint node) { return nodes[node]; }
BVHKIT_INLINE void child_of(const Visit* v, int c, uint* index, uint* count) {
  *index = v->child[c];
  *count = v->count[c];
}
BVHKIT_INLINE float2 child_entries(const Visit* v, const PreparedRay* r, float tmax) { return pair_entry(v, r, tmax); }
#else
typedef __global const Node* Visit; /* wide nodes are read in place: copying 80-256 bytes per visit costs more */
/* ...but on CPU devices every slot's node is prefetched first, so that the slots' fetches overlap as the
 * pairs' copies do (clang's prefetch instruction where the compiler has it: shared/prefetch.h; else
 * OpenCL's prefetch()). */
BVHKIT_INLINE Visit load_visit(__global const Node* nodes, uint node) {
#if defined(BVHKIT_PREFETCH_BUILTIN)
  prefetch_bytes(nodes + node, sizeof(Node));
#elif BVHKIT_CPU_DEVICE
  prefetch((__global const uchar*)(nodes + node), sizeof(Node));
#endif
  return nodes + node;
}
#endif

/* The state of one ray in flight. Slots live in arrays indexed by a compile-time slot number (the slot
 * loop is unrolled), so that everything but the stack stays in registers. */
typedef struct Slot {
  PreparedRay ray;
  uint index; /* the ray's index, BVHKIT_INVALID for an empty slot */
  uint node;  /* the interior node to visit next */
  uint sp;    /* stack depth; BVHKIT_INVALID: the ray is finished */
  uint visits; /* interior nodes visited: a tree visits each at most once, so more means a broken tree */
  float t, u, v;
  uint id;
#if LAYOUT >= 2
  int rows[6]; /* the node's plane rows this ray reads: near x, y, z, far x, y, z (see child_planes) */
#endif
#if PROFILE
  float one, sink; /* PROFILE: 1, unknown to the compiler (so repeated work is not folded), and its results */
#endif
} Slot;

/* A stack entry: a node to visit and, for closest hits, the distance at which the ray enters its box. A
 * popped node entered beyond the ray's current hit is skipped (its children's boxes lie inside its box, so
 * none of them could be hit: the same trees give the same hits, with fewer node fetches). Any-hit rays stop
 * at their first hit, so their t never shrinks: they keep just the node. */
#if ANY_HIT
typedef uint StackEntry;
BVHKIT_INLINE StackEntry stack_entry(uint node, float entry) { return node; }
BVHKIT_INLINE uint entry_node(StackEntry e) { return e; }
BVHKIT_INLINE bool entered_by(StackEntry e, float t) { return true; }
#else
typedef uint2 StackEntry;
BVHKIT_INLINE StackEntry stack_entry(uint node, float entry) { return (uint2)(node, as_uint(entry)); }
BVHKIT_INLINE uint entry_node(StackEntry e) { return e.x; }
BVHKIT_INLINE bool entered_by(StackEntry e, float t) { return as_float(e.y) <= t; }
#endif

/* Pops the next node whose box the ray enters before its current hit into s->node; false when none is left. */
BVHKIT_INLINE bool pop_node(Slot* s, const StackEntry* stack) {
  while (s->sp) {
    StackEntry e = stack[--s->sp];
    if (entered_by(e, s->t)) {
      s->node = entry_node(e);
      return true;
    }
  }
  return false;
}

/* The triangles of a leaf, in order. */
BVHKIT_INLINE bool test_leaf(Slot* s, __global const LeafData* tris, uint first, uint count) {
#if TRIANGLE_PACK > 1
  for (uint j = 0; j * TRIANGLE_PACK < count; ++j)
    if (intersect_pack(&s->ray, tris + (first + j) * BVHKIT_PACK_FLOATS, count - j * TRIANGLE_PACK, ANY_HIT, &s->t,
                       &s->u, &s->v, &s->id) && ANY_HIT)
      return true;
#else
  for (uint k = first; k < first + count; ++k) {
    float t, u, v;
    if (intersect_triangle(&s->ray, tris[3 * k], tris[3 * k + 1], tris[3 * k + 2], s->t, &t, &u, &v)) {
      s->t = t;
      s->u = u;
      s->v = v;
      s->id = as_uint(tris[3 * k].w);
      if (ANY_HIT) return true;
    }
  }
#endif
  return false;
}

/* Tests a leaf's triangles; true when an any-hit query may stop. Not inlined: one copy of the leaf test
 * instead of one per slot and call site keeps compilation short (a call per leaf costs little). */
__attribute__((noinline)) bool intersect_leaf(Slot* s, __global const LeafData* tris, uint first, uint count) {
  if (s->ray.kz < 0) prepare_shear(&s->ray);
#if PROFILE == 1
  Slot again = *s;
  again.t *= s->one;
  test_leaf(&again, tris, first, count);
  s->sink += again.t;
#endif
  return test_leaf(s, tris, first, count);
}

BVHKIT_INLINE void start_ray(Slot* s, __global const Ray* rays, uint index) {
  Ray r = rays[index];
  s->index = index;
  s->id = BVHKIT_INVALID;
  s->u = s->v = 0.0f;
  s->sp = ray_is_valid(r) ? 0u : BVHKIT_INVALID; /* an invalid ray is finished before it starts: a miss */
  s->node = 0;
  s->visits = 0;
  prepare_ray(&s->ray, r);
  s->t = r.tmax;
#if LAYOUT >= 2
#pragma unroll
  for (int k = 0; k < 3; ++k) { /* rows: lo x, y, z, then hi x, y, z; a negative direction enters at hi */
    s->rows[k] = (k + 3 * s->ray.neg[k]) * PLANE_ROW;
    s->rows[3 + k] = (k + 3 * (1 - s->ray.neg[k])) * PLANE_ROW;
  }
#endif
#if PROFILE
  s->one = r.tmax == -1.0f ? 2.0f : 1.0f;
  s->sink = 0.0f;
#endif
#if PROFILE == 3
  s->sp = BVHKIT_INVALID;
#endif
}

/* Defence in depth: a loaded tree is checked for structure before it is uploaded, but a node visited more
 * often than the tree has nodes (a cycle) ends the ray and sets bit 1 of the overflow flags. */
BVHKIT_INLINE bool within_visit_limit(Slot* s, uint visit_limit, __global uint* overflow) {
  if (++s->visits <= visit_limit) return true;
  atomic_or(overflow, 2u);
  return false;
}

#if LAYOUT < 2
/* One visit of the node loaded into `visit`; false when the ray is finished. */
BVHKIT_INLINE bool step(Slot* s, StackEntry* stack, const Visit* visit, __global const LeafData* tris, uint visit_limit,
                        __global uint* overflow) {
  if (s->sp == BVHKIT_INVALID || !within_visit_limit(s, visit_limit, overflow)) return false;
  uint index0, index1, count0, count1;
  child_of(visit, 0, &index0, &count0);
  child_of(visit, 1, &index1, &count1);
  float2 entry = child_entries(visit, &s->ray, s->t);
#if PROFILE == 2
  float2 again = child_entries(visit, &s->ray, s->t * s->one);
  s->sink += again.x + again.y;
#endif
  float entry0 = entry.x, entry1 = entry.y;
  if (count0 && entry0 < INFINITY) {
    if (intersect_leaf(s, tris, index0, count0)) return false;
    entry0 = INFINITY;
  }
  if (count1 && entry1 < INFINITY) {
    if (intersect_leaf(s, tris, index1, count1)) return false;
    entry1 = INFINITY;
  }
  bool hit0 = entry0 < INFINITY, hit1 = entry1 < INFINITY;
  if (hit0 && hit1) {
    bool swap = ORDERED && entry1 < entry0;
    if (s->sp == STACK_SIZE) {
      atomic_or(overflow, 1u);
      return false;
    }
    stack[s->sp++] = swap ? stack_entry(index0, entry0) : stack_entry(index1, entry1);
    s->node = swap ? index1 : index0;
  } else if (hit0 || hit1) {
    s->node = hit0 ? index0 : index1;
  } else if (!pop_node(s, stack)) {
    return false;
  }
  return true;
}

#else
/* Wide layouts: all children's slab tests at once as WIDTH-lane vectors, read straight from the node. */
#if WIDTH == 4
typedef float4 floatW;
typedef int4 intW;
typedef uint4 uintW;
#define vloadW vload4
#define vstoreW vstore4
#define lane_bits lane_bits4
#else
typedef float8 floatW;
typedef int8 intW;
typedef uint8 uintW;
#define vloadW vload8
#define vstoreW vstore8
#define lane_bits lane_bits8
#endif

/* The near and far planes of every child on axis k: planes are rows (lo x, y, z, then hi x, y, z) of WIDTH
 * floats, or of 8 quantised bytes, and each ray knows from its signs which rows it reads (Slot::rows), so a
 * visit picks them by offset without a branch or a select. */
#if LAYOUT == 2
BVHKIT_INLINE void child_planes(__global const Node* n, int k, const int* rows, floatW* near, floatW* far) {
  __global const float* planes = n->lo[0];
  *near = vloadW(0, planes + rows[k]);
  *far = vloadW(0, planes + rows[3 + k]);
}
/* Bit c set: slot c holds a leaf (leaf_slots), an interior node (interior_slots). Empty slots are neither:
 * a ray can pass an empty (inverted) box where rounding makes both its planes one distance (compressed
 * boxes far from the origin), so hit slots are always masked by what they hold. */
BVHKIT_INLINE uint leaf_slots(__global const Node* n) { return lane_bits(vloadW(0, n->count) != (uintW)(0u)); }
BVHKIT_INLINE uint interior_slots(__global const Node* n, uint leaves) {
  return lane_bits(vloadW(0, n->child) != (uintW)(BVHKIT_INVALID)) & ~leaves;
}
BVHKIT_INLINE uint child_index(__global const Node* n, int c) { return n->child[c]; }
BVHKIT_INLINE uint child_count(__global const Node* n, int c) { return n->count[c]; }
#else
/* plane = origin + 2^e * q, exactly as compressed_nodes rounded it outward (no fused multiply-add). */
BVHKIT_INLINE void child_planes(__global const Node* n, int k, const int* rows, floatW* near, floatW* far) {
  __global const uchar* q = (__global const uchar*)n->q;
  float scale = as_float(((n->meta >> (8 * k)) & 0xffu) << 23);
  *near = (floatW)(n->origin[k]) + (floatW)(scale) * convert_float8(vload8(0, q + rows[k]));
  *far = (floatW)(n->origin[k]) + (floatW)(scale) * convert_float8(vload8(0, q + rows[3 + k]));
}
BVHKIT_INLINE ulong count_bytes(__global const Node* n) { return (ulong)n->counts[0] | (ulong)n->counts[1] << 32; }
BVHKIT_INLINE uint leaf_slots(__global const Node* n) {
  return lane_bits(convert_int8(vload8(0, (__global const uchar*)n->counts) != (uchar8)(0)));
}
BVHKIT_INLINE uint interior_slots(__global const Node* n, uint leaves) { return n->meta >> 24; }
BVHKIT_INLINE uint child_count(__global const Node* n, int c) { return (uint)(count_bytes(n) >> (8 * c)) & 0xffu; }
/* Interior children are contiguous in slot order, so are the leaves' triangles (or packs, each leaf
 * starting a new one): count what comes before. */
BVHKIT_INLINE uint child_index(__global const Node* n, int c) {
  uint interior = n->meta >> 24;
  if ((interior >> c) & 1u) return n->child_base + popcount(interior & ((1u << c) - 1u));
#if TRIANGLE_PACK > 1
  uint packs = 0;
  for (int d = 0; d < c; ++d) packs += (child_count(n, d) + TRIANGLE_PACK - 1) / TRIANGLE_PACK;
  return n->triangle_base + packs;
#else
  ulong below = c ? count_bytes(n) & (0xffffffffffffffffUL >> (64 - 8 * c)) : 0UL;
  return n->triangle_base + (uint)((below * 0x0101010101010101UL) >> 56);
#endif
}
#endif

/* Every child's entry and exit distance at once (a child is hit where entry <= exit). */
BVHKIT_INLINE void child_slabs(__global const Node* n, const PreparedRay* r, const int* rows, float tmax,
                               floatW* entry_out, floatW* exit_out) {
  floatW entry = (floatW)(r->tmin), exit = (floatW)(INFINITY);
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    floatW near, far;
    child_planes(n, k, rows, &near, &far);
    floatW tn = (near - r->org[k]) * r->inv[k], tf = (far - r->org[k]) * r->inv[k];
    entry = select(entry, tn, isgreater(tn, entry)); /* a NaN lane never wins, as in box_entry */
    exit = select(exit, tf, isless(tf, exit));
  }
  exit *= BVHKIT_BOX_EXIT_SCALE;
  *exit_out = select(exit, (floatW)(tmax), isless((floatW)(tmax), exit));
  *entry_out = entry;
}

/* One visit of a wide node: leaf children hit are intersected at once, interior children hit are pushed so
 * that the nearest (ORDERED) or the first in the ray's octant order is popped first. */
BVHKIT_INLINE bool step(Slot* s, StackEntry* stack, const Visit* visit, __global const LeafData* tris, uint visit_limit,
                        __global uint* overflow) {
  if (s->sp == BVHKIT_INVALID || !within_visit_limit(s, visit_limit, overflow)) return false;
  __global const Node* n = *visit;
  floatW entry, exit;
  child_slabs(n, &s->ray, s->rows, s->t, &entry, &exit);
#if PROFILE == 2
  floatW entry2, exit2;
  child_slabs(n, &s->ray, s->rows, s->t * s->one, &entry2, &exit2);
  s->sink += (float)lane_bits(islessequal(entry2, exit2));
#endif
  float entries[WIDTH];
  vstoreW(entry, 0, entries);
  uint hits = lane_bits(islessequal(entry, exit)), leaf = leaf_slots(n);
  uint leaves = hits & leaf, interior = hits & interior_slots(n, leaf);
#if defined(BVHKIT_PREFETCH_BUILTIN)
  /* where several leaves are hit, each one's first triangles before the first test, so that their cache
   * misses overlap: a leaf's first read stalled in about half of the leaf test's samples (diffuse rays) */
  if (popcount(leaves) > 1u)
    for (uint rest = leaves; rest; rest &= rest - 1u) prefetch_bytes(tris + child_index(n, lowest_bit(rest)) * LEAF_STRIDE, 192);
#endif
  while (leaves) {
    uint c = lowest_bit(leaves);
#if ORDERED && !ANY_HIT /* the nearest leaf first: its hit can rule out the farther ones */
    for (uint rest = leaves & (leaves - 1u); rest; rest &= rest - 1u) {
      uint r = lowest_bit(rest);
      if (entries[r] < entries[c]) c = r;
    }
#endif
    leaves &= ~(1u << c);
    if (entries[c] <= s->t && intersect_leaf(s, tris, child_index(n, c), child_count(n, c))) return false;
  }
  uint count = 0, order[WIDTH];
#if ORDERED
  /* children entered beyond a hit the leaves just found are dropped, all lanes at once */
  interior &= lane_bits(islessequal(entry, (floatW)(s->t)));
  uint first = lowest_bit(interior), rest = interior & (interior - 1u);
  if (!rest) { /* one child or none, the commonest visits: no ordering */
    if (interior) {
      s->node = child_index(n, first);
      return true;
    }
    return pop_node(s, stack);
  }
  /* two: the nearer next, the farther pushed (popcount: see the packets' lane test). Its own push, not the
   * shared one below: going through the shared check and loop cost 1.8 % more trace instructions (callgrind,
   * crytek_sponza diffuse, 292.2 -> 297.6 M). */
  if (popcount(rest) == 1u) {
    if (s->sp == STACK_SIZE) {
      atomic_or(overflow, 1u);
      return false;
    }
    uint second = lowest_bit(rest);
    bool swap = entries[second] < entries[first];
    uint near = swap ? second : first, far = swap ? first : second;
    stack[s->sp++] = stack_entry(child_index(n, far), entries[far]);
    s->node = child_index(n, near);
    return true;
  }
  float order_entry[WIDTH];
  while (interior) {
    uint c = lowest_bit(interior);
    interior &= interior - 1u;
    uint j = count++;
    for (; j > 0 && order_entry[j - 1] > entries[c]; --j) { /* insertion sort, nearest first */
      order_entry[j] = order_entry[j - 1];
      order[j] = order[j - 1];
    }
    order_entry[j] = entries[c];
    order[j] = c;
  }
#else
  uint octant = WIDTH == 8 ? (uint)(s->ray.neg[0] | s->ray.neg[1] << 1 | s->ray.neg[2] << 2) : 0u;
  for (uint i = 0; i < WIDTH; ++i) {
    uint c = i ^ octant;
    if ((interior >> c) & 1u && entries[c] <= s->t) order[count++] = c;
  }
#endif
  if (s->sp + count > STACK_SIZE) {
    atomic_or(overflow, 1u);
    return false;
  }
  for (uint j = count; j > 1; --j) stack[s->sp++] = stack_entry(child_index(n, order[j - 1]), entries[order[j - 1]]);
  if (count) {
    s->node = child_index(n, order[0]);
    return true;
  }
  return pop_node(s, stack);
}
#endif

BVHKIT_INLINE void finish_ray(const Slot* s, __global Hit* hits) {
  Hit h;
  bool hit = s->id != BVHKIT_INVALID;
  h.t = hit ? s->t : INFINITY;
  h.id = s->id;
  h.u = hit ? s->u : 0.0f;
  h.v = hit ? s->v : 0.0f;
#if PROFILE
  if (s->sink == 1.25e-30f) h.u = s->sink; /* keeps the repeated work alive */
#endif
  hits[s->index] = h;
}

#if PACKET
/* ---- Packets: lane j of a vector is ray j of the work-item. ---- */
/* Lanes back from bits (lane_bits8 the other way). */
BVHKIT_INLINE int8 hit_mask(uint bits) { return ((int8)(bits) & (int8)(1, 2, 4, 8, 16, 32, 64, 128)) != (int8)(0); }
/* Lane j of v set to x with a blend: writing it through memory made the next vector load wait for the
 * scalar store (store forwarding fails). */
BVHKIT_INLINE void set_lane(float8* v, uint j, float x) { *v = select(*v, (float8)(x), hit_mask(1u << j)); }

/* Child c's low and high plane on axis k, in the pairs' and the wide nodes' layouts. */
#if LAYOUT == 0
#define PLANE_LO(n, k, c) ((n)->bounds[k][0][c])
#define PLANE_HI(n, k, c) ((n)->bounds[k][1][c])
#else
#define PLANE_LO(n, k, c) ((n)->lo[k][c])
#define PLANE_HI(n, k, c) ((n)->hi[k][c])
#endif
typedef struct Packet {
  float8 org[3], inv[3], tmin, t; /* tmin +inf: a finished or empty lane, which no box test passes */
  int8 neg[3];
} Packet;

/* Every ray's entry and exit distance into child c of node n, with the same arithmetic as child_slabs. */
BVHKIT_INLINE int8 packet_hits(__global const Node* n, uint c, const Packet* p, float8* entry_out) {
  float8 entry = p->tmin, exit = (float8)(INFINITY);
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    float8 tl = ((float8)(PLANE_LO(n, k, c)) - p->org[k]) * p->inv[k];
    float8 th = ((float8)(PLANE_HI(n, k, c)) - p->org[k]) * p->inv[k];
    float8 tn = select(tl, th, p->neg[k]), tf = select(th, tl, p->neg[k]);
    entry = select(entry, tn, isgreater(tn, entry));
    exit = select(exit, tf, isless(tf, exit));
  }
  exit *= BVHKIT_BOX_EXIT_SCALE;
  exit = select(exit, p->t, isless(p->t, exit));
  *entry_out = entry;
  return islessequal(entry, exit);
}

/* A packet's stack entry: the node and each ray's entry distance (+inf: the ray misses it). */
typedef struct PacketEntry {
  float8 entry;
  uint node;
} PacketEntry;

/* The leaf in child c for every ray that enters it before its current hit. */
BVHKIT_INLINE void packet_leaf(Slot* slot, Packet* p, uint hit_lanes, float8 entry, __global const LeafData* tris,
                               uint first, uint count) {
  float e[8];
  vstore8(entry, 0, e);
  for (; hit_lanes; hit_lanes &= hit_lanes - 1u) {
    uint j = lowest_bit(hit_lanes);
    if (!(e[j] <= slot[j].t)) continue;
    bool done = intersect_leaf(&slot[j], tris, first, count);
    set_lane(&p->t, j, slot[j].t);
    if (done) set_lane(&p->tmin, j, INFINITY); /* an any-hit ray is done */
  }
}

/* One visit of node n for the whole packet; pushes the interior children some ray enters, nearest last. */
BVHKIT_INLINE bool packet_step(Slot* slot, Packet* p, __global const Node* n, PacketEntry* stack, uint* sp,
                               __global const LeafData* tris, __global uint* overflow) {
  uint order[WIDTH], count = 0;
  float key[WIDTH];
  float8 entries[WIDTH];
  for (uint c = 0; c < WIDTH; ++c) {
    if (n->child[c] == BVHKIT_INVALID) continue;
    float8 entry;
    uint hit = lane_bits8(packet_hits(n, c, p, &entry));
    if (!hit) continue;
    if (n->count[c]) {
      packet_leaf(slot, p, hit, entry, tris, n->child[c], n->count[c]);
      continue;
    }
    entry = select((float8)(INFINITY), entry, hit_mask(hit));
    float8 m = fmin(entry, entry.s10325476); /* the nearest ray's entry orders the children */
    m = fmin(m, m.s23016745);
    m = fmin(m, m.s45670123);
    uint j = count++;
    for (; j > 0 && key[j - 1] < m.s0; --j) { /* farthest first: the nearest is pushed last, popped first */
      key[j] = key[j - 1];
      order[j] = order[j - 1];
      entries[j] = entries[j - 1];
    }
    key[j] = m.s0;
    order[j] = n->child[c];
    entries[j] = entry;
  }
  if (*sp + count > STACK_SIZE) {
    atomic_or(overflow, 1u);
    return false;
  }
  for (uint j = 0; j < count; ++j) {
    stack[*sp].node = order[j];
    stack[*sp].entry = entries[j];
    ++*sp;
  }
  return true;
}

/* The subtree under `node` for one ray alone, with the single-ray step and a stack of its own. */
BVHKIT_INLINE void solo_subtree(Slot* s, uint node, __global const Node* nodes, __global const LeafData* tris,
                                uint visit_limit, __global uint* overflow) {
  StackEntry stack[STACK_SIZE];
  s->node = node;
  s->sp = 0;
  Visit visit = load_visit(nodes, node);
  while (step(s, stack, &visit, tris, visit_limit, overflow)) visit = load_visit(nodes, s->node);
}

/* A popped node that one ray of the packet enters alone is traced by that ray alone: packets pay while their
 * rays share nodes, and where they part (near the leaves of fine meshes) a node fetched for one ray and
 * tested against eight costs more than the single-ray visit. */
BVHKIT_INLINE void solo_lane(Slot* slot, Packet* p, uint j, uint node, __global const Node* nodes,
                             __global const LeafData* tris, uint visit_limit, __global uint* overflow) {
  solo_subtree(&slot[j], node, nodes, tris, visit_limit, overflow);
  set_lane(&p->t, j, slot[j].t);
  if (ANY_HIT && slot[j].id != BVHKIT_INVALID) set_lane(&p->tmin, j, INFINITY); /* an any-hit ray is done */
}

__kernel void trace(__global const Node* nodes, __global const LeafData* tris, uint root_leaf_count,
                    __global const Ray* rays, uint ray_count, __global Hit* hits, __global uint* next_ray,
                    uint visit_limit, __global uint* overflow) {
  Slot slot[8];
  Packet p;
  float org[3][8], inv[3][8], tmin[8], t[8];
  int neg[3][8];
  uint first = get_global_id(0) * 8;
  for (uint j = 0; j < 8; ++j) {
    slot[j].index = BVHKIT_INVALID;
    if (first + j < ray_count) start_ray(&slot[j], rays, first + j);
    bool live = slot[j].index != BVHKIT_INVALID && slot[j].sp != BVHKIT_INVALID;
    for (int k = 0; k < 3; ++k) {
      org[k][j] = live ? slot[j].ray.org[k] : 0.0f;
      inv[k][j] = live ? slot[j].ray.inv[k] : 1.0f;
      neg[k][j] = live && slot[j].ray.neg[k] ? -1 : 0;
    }
    tmin[j] = live ? slot[j].ray.tmin : INFINITY;
    t[j] = live ? slot[j].t : -INFINITY;
  }
  for (int k = 0; k < 3; ++k) {
    p.org[k] = vload8(0, org[k]);
    p.inv[k] = vload8(0, inv[k]);
    p.neg[k] = vload8(0, neg[k]);
  }
  p.tmin = vload8(0, tmin);
  p.t = vload8(0, t);
  if (root_leaf_count) {
    packet_leaf(slot, &p, lane_bits8(islessequal(p.tmin, p.t)), p.tmin, tris, 0, root_leaf_count);
  } else {
    PacketEntry stack[STACK_SIZE];
    uint sp = 1, visits = 0;
    stack[0].node = 0;
    stack[0].entry = p.tmin;
    while (sp) {
      PacketEntry e = stack[--sp];
      uint lanes = lane_bits8(islessequal(e.entry, p.t) & isless(p.tmin, (float8)(INFINITY)));
      if (!lanes) continue; /* no ray enters it in time */
      if (popcount(lanes) == 1u) { /* not !(lanes & (lanes - 1)): LLVM makes that an intrinsic Oclgrind lacks */
        solo_lane(slot, &p, lowest_bit(lanes), e.node, nodes, tris, visit_limit, overflow);
        continue;
      }
      if (++visits > visit_limit) {
        atomic_or(overflow, 2u);
        break;
      }
      if (!packet_step(slot, &p, nodes + e.node, stack, &sp, tris, overflow)) break;
    }
  }
  for (uint j = 0; j < 8; ++j)
    if (slot[j].index != BVHKIT_INVALID) finish_ray(&slot[j], hits);
}

#else
/* root_leaf_count > 0: the whole tree is one leaf of that many triangles (no interior node to visit).
 * next_ray: the persistent mode's counter, starting at get_global_size(0) * RAYS_PER_ITEM. visit_limit: the
 * number of nodes; overflow: bit 0 the stack overflowed, bit 1 a ray visited more nodes than the tree has. */
__kernel void trace(__global const Node* nodes, __global const LeafData* tris, uint root_leaf_count,
                    __global const Ray* rays, uint ray_count, __global Hit* hits, __global uint* next_ray,
                    uint visit_limit, __global uint* overflow) {
  Slot slot[RAYS_PER_ITEM];
  StackEntry stack[RAYS_PER_ITEM][STACK_SIZE];
  uint first = get_global_id(0) * RAYS_PER_ITEM;
#pragma unroll
  for (int r = 0; r < RAYS_PER_ITEM; ++r) {
    slot[r].index = BVHKIT_INVALID;
    if (first + r < ray_count) start_ray(&slot[r], rays, first + r);
  }
  if (root_leaf_count) {
#pragma unroll
    for (int r = 0; r < RAYS_PER_ITEM; ++r)
      if (slot[r].index != BVHKIT_INVALID) {
        if (slot[r].sp != BVHKIT_INVALID) intersect_leaf(&slot[r], tris, 0, root_leaf_count);
        finish_ray(&slot[r], hits);
      }
    return;
  }
  bool active = true;
  while (active) {
    active = false;
    Visit visit[RAYS_PER_ITEM];
#pragma unroll
    for (int r = 0; r < RAYS_PER_ITEM; ++r)
      if (slot[r].index != BVHKIT_INVALID && slot[r].sp != BVHKIT_INVALID) visit[r] = load_visit(nodes, slot[r].node);
#pragma unroll
    for (int r = 0; r < RAYS_PER_ITEM; ++r) {
      if (slot[r].index == BVHKIT_INVALID) continue;
      if (!step(&slot[r], stack[r], &visit[r], tris, visit_limit, overflow)) {
        finish_ray(&slot[r], hits);
        slot[r].index = BVHKIT_INVALID;
#if PERSISTENT
        uint next = atomic_inc(next_ray);
        if (next < ray_count) start_ray(&slot[r], rays, next);
#endif
      }
      active |= slot[r].index != BVHKIT_INVALID;
    }
  }
}

#endif
