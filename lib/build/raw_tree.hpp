#pragma once
// The intermediate form every builder produces before the shared leaf collapse.
#include <chrono>
#include <string>

#include "../cl.hpp"
#include "bvhkit/build.hpp"
#include "bvhkit/context.hpp"

namespace bvhkit::detail {

/// A binary tree whose leaves hold few references: root at node 0, parent links (BVHKIT_INVALID above the
/// root), the list of leaf nodes, and per-triangle boxes the leaf boxes are made of. Interior boxes need
/// not be set yet: collapse_leaves computes them.
struct RawTree {
  Buffer<BvhNode> nodes;
  Buffer<std::uint32_t> parents;
  Buffer<std::uint32_t> leaves;
  Buffer<std::uint32_t> refs;
  Buffer<cl_float4> prim_lo, prim_hi;
  std::uint32_t node_count = 0, leaf_count = 0;
};

/// Records phase times when profiling (waiting for the queue at each mark), else costs nothing.
class PhaseTimer {
 public:
  PhaseTimer(Context& ctx, BuildStats* stats, bool enabled) : ctx_(ctx), stats_(stats), enabled_(enabled && stats) {}
  void mark(const char* phase) {
    if (!enabled_) return;
    ctx_.finish();
    auto now = std::chrono::steady_clock::now();
    stats_->phases.emplace_back(phase, std::chrono::duration<double, std::milli>(now - last_).count());
    last_ = now;
  }

 private:
  Context& ctx_;
  BuildStats* stats_;
  bool enabled_;
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

/// Triangle boxes of the mesh on the device, with the bounds of their centres (bounds[0..1]). Throws
/// Error for a non-finite vertex or an index out of range (one read of a flag).
void triangle_boxes(Context& ctx, const DeviceMesh& mesh, Buffer<cl_float4>& prim_lo, Buffer<cl_float4>& prim_hi,
                    Buffer<cl_float4>& centre_bounds);

/// 60-bit Morton codes of the box centres over `centre_bounds`; values = triangle ids 0..n-1.
void morton_codes(Context& ctx, const Buffer<cl_float4>& prim_lo, const Buffer<cl_float4>& prim_hi, std::uint32_t n,
                  const Buffer<cl_float4>& centre_bounds, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values);

/// The binary radix tree over n sorted keys (Karras 2012): nodes, parents and leaves of `tree` are
/// allocated and filled; leaf i references sorted position i (tree.refs is left to the caller).
void karras_hierarchy(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, RawTree& tree);

/// LBVH topology (Karras 2012) as a raw tree of single-reference leaves: all the stages above.
RawTree lbvh(Context& ctx, const DeviceMesh& mesh, PhaseTimer& timer);

/// The SAH leaf collapse shared by all builders; see kernels/build/collapse_leaves.cl.
Bvh2 collapse_leaves(Context& ctx, RawTree& tree, std::uint32_t triangle_count, const BuildOptions& options,
                     PhaseTimer& timer);

}  // namespace bvhkit::detail
