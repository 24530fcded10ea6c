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

#endif
