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
 *   STACK_SIZE      traversal stack entries per ray; a deeper tree sets the overflow flag
 * Triangles are in leaf order: tris[3*i .. 3*i+2] = vertices of reference i, v0.w = the triangle id. */
#include "bvhkit/types.h"
#include "shared/intersect.h"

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
BVHKIT_INLINE Visit load_visit(__global const Node* nodes, uint node) { return nodes + node; }
#endif

/* The state of one ray in flight. Slots live in arrays indexed by a compile-time slot number (the slot
 * loop is unrolled), so that everything but the stack stays in registers. */
typedef struct Slot {
  PreparedRay ray;
  uint index; /* the ray's index, BVHKIT_INVALID for an empty slot */
  uint node;  /* the interior node to visit next */
  uint sp;    /* stack depth; BVHKIT_INVALID: the ray is finished */
  float t, u, v;
  uint id;
} Slot;

/* Tests a leaf's triangles; true when an any-hit query may stop. */
BVHKIT_INLINE bool intersect_leaf(Slot* s, __global const float4* tris, uint first, uint count) {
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
  return false;
}

BVHKIT_INLINE void start_ray(Slot* s, __global const Ray* rays, uint index) {
  Ray r = rays[index];
  s->index = index;
  s->id = BVHKIT_INVALID;
  s->u = s->v = 0.0f;
  s->sp = ray_is_valid(r) ? 0u : BVHKIT_INVALID; /* an invalid ray is finished before it starts: a miss */
  s->node = 0;
  s->ray = prepare_ray(r);
  s->t = r.tmax;
}

#if LAYOUT < 2
/* One visit of the node loaded into `visit`; false when the ray is finished. */
BVHKIT_INLINE bool step(Slot* s, uint* stack, const Visit* visit, __global const float4* tris, __global uint* overflow) {
  if (s->sp == BVHKIT_INVALID) return false;
  uint index0, index1, count0, count1;
  child_of(visit, 0, &index0, &count0);
  child_of(visit, 1, &index1, &count1);
  float2 entry = child_entries(visit, &s->ray, s->t);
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
    stack[s->sp++] = swap ? index0 : index1;
    s->node = swap ? index1 : index0;
  } else if (hit0 || hit1) {
    s->node = hit0 ? index0 : index1;
  } else {
    if (s->sp == 0) return false;
    s->node = stack[--s->sp];
  }
  return true;
}

#else
/* Wide layouts: all children's slab tests at once as WIDTH-lane vectors, read straight from the node. */
#if WIDTH == 4
typedef float4 floatW;
#define vloadW vload4
#define vstoreW vstore4
#else
typedef float8 floatW;
#define vloadW vload8
#define vstoreW vstore8
#endif

/* The near and far planes of every child on axis k for a ray whose direction on k is negative (neg) or not. */
#if LAYOUT == 2
BVHKIT_INLINE void child_planes(__global const Node* n, int k, int neg, floatW* near, floatW* far) {
  floatW lo = vloadW(0, n->lo[k]), hi = vloadW(0, n->hi[k]);
  *near = neg ? hi : lo;
  *far = neg ? lo : hi;
}
/* Bit c set: slot c holds a leaf (leaf_slots), an interior node (interior_slots). */
BVHKIT_INLINE uint leaf_slots(__global const Node* n) {
  uint bits = 0;
  for (int c = 0; c < WIDTH; ++c) bits |= (n->count[c] != 0u ? 1u : 0u) << c;
  return bits;
}
BVHKIT_INLINE uint interior_slots(__global const Node* n) {
  uint bits = 0;
  for (int c = 0; c < WIDTH; ++c) bits |= (n->count[c] == 0u && n->child[c] != BVHKIT_INVALID ? 1u : 0u) << c;
  return bits;
}
BVHKIT_INLINE uint child_index(__global const Node* n, int c) { return n->child[c]; }
BVHKIT_INLINE uint child_count(__global const Node* n, int c) { return n->count[c]; }
#else
/* plane = origin + 2^e * q, exactly as compressed_nodes rounded it outward (no fused multiply-add). */
BVHKIT_INLINE void child_planes(__global const Node* n, int k, int neg, floatW* near, floatW* far) {
  __global const uchar* q = (__global const uchar*)n->q;
  float scale = as_float(((n->meta >> (8 * k)) & 0xffu) << 23);
  floatW lo = (floatW)(n->origin[k]) + (floatW)(scale) * convert_float8(vload8(0, q + 8 * k));
  floatW hi = (floatW)(n->origin[k]) + (floatW)(scale) * convert_float8(vload8(0, q + 8 * (3 + k)));
  *near = neg ? hi : lo;
  *far = neg ? lo : hi;
}
BVHKIT_INLINE ulong count_bytes(__global const Node* n) { return (ulong)n->counts[0] | (ulong)n->counts[1] << 32; }
BVHKIT_INLINE uint leaf_slots(__global const Node* n) {
  ulong counts = count_bytes(n);
  uint bits = 0;
  for (int c = 0; c < 8; ++c) bits |= (((counts >> (8 * c)) & 0xffUL) != 0UL ? 1u : 0u) << c;
  return bits;
}
BVHKIT_INLINE uint interior_slots(__global const Node* n) { return n->meta >> 24; }
BVHKIT_INLINE uint child_count(__global const Node* n, int c) { return (uint)(count_bytes(n) >> (8 * c)) & 0xffu; }
/* Interior children are contiguous in slot order, so are the leaves' triangles: count what comes before. */
BVHKIT_INLINE uint child_index(__global const Node* n, int c) {
  uint interior = n->meta >> 24;
  if ((interior >> c) & 1u) return n->child_base + popcount(interior & ((1u << c) - 1u));
  ulong below = c ? count_bytes(n) & (0xffffffffffffffffUL >> (64 - 8 * c)) : 0UL;
  return n->triangle_base + (uint)((below * 0x0101010101010101UL) >> 56);
}
#endif

BVHKIT_INLINE uint lowest_bit(uint bits) { return 31u - clz(bits & (0u - bits)); }

/* One visit of a wide node: leaf children hit are intersected at once, interior children hit are pushed so
 * that the nearest (ORDERED) or the first in the ray's octant order is popped first. */
BVHKIT_INLINE bool step(Slot* s, uint* stack, const Visit* visit, __global const float4* tris, __global uint* overflow) {
  if (s->sp == BVHKIT_INVALID) return false;
  __global const Node* n = *visit;
  floatW entry = (floatW)(s->ray.tmin), exit = (floatW)(INFINITY);
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    floatW near, far;
    child_planes(n, k, s->ray.neg[k], &near, &far);
    floatW tn = (near - s->ray.org[k]) * s->ray.inv[k], tf = (far - s->ray.org[k]) * s->ray.inv[k];
    entry = select(entry, tn, isgreater(tn, entry)); /* a NaN lane never wins, as in box_entry */
    exit = select(exit, tf, isless(tf, exit));
  }
  exit *= BVHKIT_BOX_EXIT_SCALE;
  exit = select(exit, (floatW)(s->t), isless((floatW)(s->t), exit));
  int hit_lane[WIDTH];
  float entries[WIDTH];
  vstoreW(islessequal(entry, exit), 0, hit_lane);
  vstoreW(entry, 0, entries);
  uint hits = 0;
#pragma unroll
  for (int c = 0; c < WIDTH; ++c) hits |= (hit_lane[c] ? 1u : 0u) << c;
  uint leaves = hits & leaf_slots(n), interior = hits & interior_slots(n);
  while (leaves) {
    uint c = lowest_bit(leaves);
    leaves &= leaves - 1u;
    if (entries[c] <= s->t && intersect_leaf(s, tris, child_index(n, c), child_count(n, c))) return false;
  }
  uint count = 0, order[WIDTH];
#if ORDERED
  float order_entry[WIDTH];
  while (interior) {
    uint c = lowest_bit(interior);
    interior &= interior - 1u;
    if (!(entries[c] <= s->t)) continue;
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
  for (uint j = count; j > 1; --j) stack[s->sp++] = child_index(n, order[j - 1]);
  if (count) {
    s->node = child_index(n, order[0]);
  } else {
    if (s->sp == 0) return false;
    s->node = stack[--s->sp];
  }
  return true;
}
#endif

BVHKIT_INLINE void finish_ray(const Slot* s, __global Hit* hits) {
  Hit h;
  bool hit = s->id != BVHKIT_INVALID;
  h.t = hit ? s->t : INFINITY;
  h.id = s->id;
  h.u = hit ? s->u : 0.0f;
  h.v = hit ? s->v : 0.0f;
  hits[s->index] = h;
}

/* root_leaf_count > 0: the whole tree is one leaf of that many triangles (no interior node to visit).
 * next_ray: the persistent mode's counter, starting at get_global_size(0) * RAYS_PER_ITEM. */
__kernel void trace(__global const Node* nodes, __global const float4* tris, uint root_leaf_count,
                    __global const Ray* rays, uint ray_count, __global Hit* hits, __global uint* next_ray,
                    __global uint* overflow) {
  Slot slot[RAYS_PER_ITEM];
  uint stack[RAYS_PER_ITEM][STACK_SIZE];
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
      if (!step(&slot[r], stack[r], &visit[r], tris, overflow)) {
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
