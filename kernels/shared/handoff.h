/* Data that one work-item writes and another reads in the same launch: the "second to arrive goes on"
 * bottom-up passes, where the first child to reach a node leaves its results for the second.
 *
 * OpenCL 1.2 promises nothing about plain global accesses between work-groups of one launch; it only
 * makes each atomic operation on a location atomic. So with BVHKIT_ATOMIC_HANDOFF (set by the host on
 * every device that is not a plain CPU, see Context) each word that crosses work-items goes through an
 * atomic operation, on both sides. On CPU devices (coherent caches) plain accesses are enough once the
 * compiler cannot move them across the arrival: a write fence before it, a read fence after it. Both
 * forms move the same values, so the trees are the same bit for bit.
 *
 * Rule for every kernel that uses these: a word written in the pass and read by another work-item in
 * the same pass is read and written only through handoff_load/handoff_store. */
#ifndef BVHKIT_HANDOFF_H
#define BVHKIT_HANDOFF_H

#if BVHKIT_ATOMIC_HANDOFF
inline uint handoff_load(__global uint* p) { return atomic_or((volatile __global uint*)p, 0u); }
inline void handoff_store(__global uint* p, uint v) { atomic_xchg((volatile __global uint*)p, v); }
inline float handoff_loadf(__global float* p) { return as_float(atomic_or((volatile __global uint*)p, 0u)); }
inline void handoff_storef(__global float* p, float v) { atomic_xchg((volatile __global uint*)p, as_uint(v)); }
#else
inline uint handoff_load(__global uint* p) { return *p; }
inline void handoff_store(__global uint* p, uint v) { *p = v; }
inline float handoff_loadf(__global float* p) { return *p; }
inline void handoff_storef(__global float* p, float v) { *p = v; }
#endif

/* Vectors as handed-off words. */
inline float4 handoff_load4(__global float4* p) {
  __global float* f = (__global float*)p;
  return (float4)(handoff_loadf(f), handoff_loadf(f + 1), handoff_loadf(f + 2), handoff_loadf(f + 3));
}
inline void handoff_store4(__global float4* p, float4 v) {
  __global float* f = (__global float*)p;
  handoff_storef(f, v.x);
  handoff_storef(f + 1, v.y);
  handoff_storef(f + 2, v.z);
  handoff_storef(f + 3, v.w);
}
inline uint2 handoff_load2(__global uint2* p) {
  __global uint* u = (__global uint*)p;
  return (uint2)(handoff_load(u), handoff_load(u + 1));
}
inline void handoff_store2(__global uint2* p, uint2 v) {
  __global uint* u = (__global uint*)p;
  handoff_store(u, v.x);
  handoff_store(u + 1, v.y);
}

/* A node's box and children as handed-off words. */
inline float4 handoff_lo(__global BvhNode* n) {
  return (float4)(handoff_loadf(n->lo), handoff_loadf(n->lo + 1), handoff_loadf(n->lo + 2), 0.0f);
}
inline float4 handoff_hi(__global BvhNode* n) {
  return (float4)(handoff_loadf(n->hi), handoff_loadf(n->hi + 1), handoff_loadf(n->hi + 2), 0.0f);
}
inline void handoff_set_box(__global BvhNode* n, float4 lo, float4 hi) {
  handoff_storef(n->lo, lo.x);
  handoff_storef(n->lo + 1, lo.y);
  handoff_storef(n->lo + 2, lo.z);
  handoff_storef(n->hi, hi.x);
  handoff_storef(n->hi + 1, hi.y);
  handoff_storef(n->hi + 2, hi.z);
}
/* A node's box and children at once: two 16-byte stores where plain stores hand off (fewer stores to drain
 * before the next arrival's atomic), one per word otherwise. */
inline void handoff_set_node(__global BvhNode* n, float4 lo, float4 hi, uint left, uint right) {
#if BVHKIT_ATOMIC_HANDOFF
  handoff_set_box(n, lo, hi);
  handoff_store(&n->left, left);
  handoff_store(&n->right, right);
#else
  __global float4* words = (__global float4*)n; /* BvhNode: lo[3], left, hi[3], right */
  words[0] = (float4)(lo.x, lo.y, lo.z, as_float(left));
  words[1] = (float4)(hi.x, hi.y, hi.z, as_float(right));
#endif
}
inline uint handoff_left(__global BvhNode* n) { return handoff_load(&n->left); }
inline uint handoff_right(__global BvhNode* n) { return handoff_load(&n->right); }

/* Arrival at a node of `children` children through its counter (zeroed): true for the last child to arrive,
 * which then sees everything the others wrote before their own arrival. An arrival past the last (a node
 * reached twice: a broken tree) stops as well, so a climb passes each node at most once and ends within
 * the node count. */
inline bool last_to_arrive(__global uint* counter, uint children) {
  write_mem_fence(CLK_GLOBAL_MEM_FENCE);
  if (atomic_inc(counter) != children - 1u) return false;
  read_mem_fence(CLK_GLOBAL_MEM_FENCE);
  return true;
}
inline bool second_to_arrive(__global uint* counter) { return last_to_arrive(counter, 2u); }

/* Arrival through an exchange slot (BVHKIT_INVALID at first): leaves `mine` for the other child and
 * returns what it left, or BVHKIT_INVALID for the first to arrive. */
inline uint handoff_exchange(__global uint* slot, uint mine) {
  write_mem_fence(CLK_GLOBAL_MEM_FENCE);
  uint other = atomic_xchg(slot, mine);
  if (other != BVHKIT_INVALID) read_mem_fence(CLK_GLOBAL_MEM_FENCE);
  return other;
}

#endif
