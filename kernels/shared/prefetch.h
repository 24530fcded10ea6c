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
/* The cache lines of the `bytes` bytes from `at` (64-byte lines; a constant size unrolls). */
inline __attribute__((always_inline)) void prefetch_bytes(__global const void* at, uint bytes) {
  __global const char* p = (__global const char*)at;
#pragma unroll
  for (uint line = 0; line < bytes; line += 64) __builtin_prefetch(p + line);
}
#endif

#endif
