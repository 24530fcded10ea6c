#pragma once
// The kernel sources embedded at build time (generated kernel_sources.cpp).
namespace bvhkit::detail {
struct KernelSource {
  const char* name;  // path below kernels/, e.g. "builders/lbvh.cl"; "bvhkit/types.h" for the shared structs
  const char* text;
};
extern const KernelSource kernel_sources[];
extern const int kernel_source_count;
}  // namespace bvhkit::detail
