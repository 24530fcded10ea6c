/* Whether the kernels can ask a CPU device to prefetch: clang's prefetch instruction, which PoCL's
 * compiler has. GPUs hide the latency with other work-items, and simulators may not know the
 * instruction, so only plain CPU devices use it. */
#ifndef BVHKIT_PREFETCH_H
#define BVHKIT_PREFETCH_H

#if BVHKIT_CPU_DEVICE && defined(__has_builtin)
#if __has_builtin(__builtin_prefetch)
#define BVHKIT_PREFETCH_BUILTIN 1
#endif
#endif

#if defined(BVHKIT_PREFETCH_BUILTIN)
/* The cache lines of the `bytes` bytes from `at` (64-byte lines; callers pass constant sizes, which unroll).
 * A macro, not a function: the function's own copy, with its size unknown, made clang warn that it could
 * not unroll it, and the warning reached the first run's stderr. */
#define prefetch_bytes(at, bytes)                                                       \
  do {                                                                                   \
    __global const char* prefetch_at_ = (__global const char*)(at);                      \
    _Pragma("unroll") for (uint line_ = 0; line_ < (bytes); line_ += 64)                 \
      __builtin_prefetch(prefetch_at_ + line_);                                          \
  } while (0)
#endif

/* Leaf passes read each sorted position's primitive box through refs, a gather that misses the cache:
 * the boxes of the position 16 ahead are asked for first (about half of LBVH's leaf pass). */
inline void prefetch_sorted_box(__global const uint* refs, uint i, uint n, __global const float4* lo,
                                __global const float4* hi) {
#if defined(BVHKIT_PREFETCH_BUILTIN)
  if (i + 16 < n) {
    uint ahead = refs[i + 16];
    __builtin_prefetch(lo + ahead);
    __builtin_prefetch(hi + ahead);
  }
#endif
}

#endif
