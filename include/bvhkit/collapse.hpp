#pragma once
#include <cstdint>

#include "bvhkit/bvh.hpp"
#include "bvhkit/context.hpp"

namespace bvhkit {

/// The SAH-optimal collapse of a binary BVH into a 4- or 8-wide one (Ylitie, Karras & Laine 2017).
struct CollapseOptions {
  std::uint32_t width = 8;          ///< children per node: 4 or 8
  /// Most references per wide leaf, 1..32; 0: the binary tree's own max_leaf_size. Binary leaves are kept
  /// whole, so it may not be below the binary tree's largest leaf.
  std::uint32_t max_leaf_size = 0;
  /// Count a leaf's triangles rounded up to a multiple of this in the DP's leaf cost, 1..32: 1 does not
  /// round; the width is the comparison's option for SIMD triangle tests; TraceOptions::triangle_pack
  /// matches the tracer's triangle packs. Reported costs (sah_cost) never round.
  std::uint32_t leaf_cost_multiple = 1;
  bool compressed = false;  ///< width 8: mark the tree for the compressed traversal layout
};

/// What the collapse measured.
struct CollapseStats {
  double ms = 0;            ///< wall time of the whole collapse, uploads and downloads included
  double dp_cost = 0;       ///< the DP's cost of the root (normalised by the root's area, as sah_cost)
  std::uint32_t levels = 0; ///< levels of wide nodes emitted (one pass each)
};

/// Collapses `bvh` (any builder's output, duplicated references included) on the device: a bottom-up
/// dynamic program over the number of child slots each subtree may use, then a top-down emission level by
/// level. The wide tree's nodes are in breadth-first order with each node's children contiguous; the
/// references of every subtree are contiguous, a node's leaf children's first. Costs use bvh.params.cost.
/// Throws Error for a width other than 4 or 8, a bad leaf size or a compressed layout not 8 wide.
WideBvh collapse(Context& ctx, const Bvh2& bvh, const CollapseOptions& options = {}, CollapseStats* stats = nullptr);

}  // namespace bvhkit
