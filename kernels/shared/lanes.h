/* Vector lane masks as bit masks: bit c set where lane c of a comparison's result is true (lanes are 0 or
 * -1), and the lowest set bit. Shared by the traversal's node visits and the leaf packs' tests. */
#ifndef BVHKIT_LANES_H
#define BVHKIT_LANES_H

/* On x86 CPU devices one movmsk instruction (clang's builtin, which PoCL's compiler has for its AVX
 * targets); elsewhere a vector AND and a horizontal OR, instead of testing the lanes one by one. The movmsk
 * cut the trace kernel's instructions by 7 % (callgrind, sibenik, SBVH 8-wide); OpenCL's any() on the same
 * masks compiles to a ladder of shuffles and ORs instead. */
#if defined(__has_builtin) && defined(__AVX__)
#if __has_builtin(__builtin_ia32_movmskps256) && __has_builtin(__builtin_ia32_movmskps)
#define BVHKIT_MOVMSK 1
#endif
#endif
inline __attribute__((always_inline)) uint lane_bits4(int4 m) {
#if defined(BVHKIT_MOVMSK)
  return (uint)__builtin_ia32_movmskps(as_float4(m));
#else
  int4 b = m & (int4)(1, 2, 4, 8);
  int2 b2 = b.lo | b.hi;
  return (uint)(b2.x | b2.y);
#endif
}
inline __attribute__((always_inline)) uint lane_bits8(int8 m) {
#if defined(BVHKIT_MOVMSK)
  return (uint)__builtin_ia32_movmskps256(as_float8(m));
#else
  return lane_bits4(m.lo) | lane_bits4(m.hi) << 4;
#endif
}

inline __attribute__((always_inline)) uint lowest_bit(uint bits) { return 31u - clz(bits & (0u - bits)); }

#endif
