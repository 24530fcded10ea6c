#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "bvhkit/context.hpp"
#include "bvhkit/cost.hpp"
#include "bvhkit/types.h"

namespace bvhkit {

/// What a BVH was built with; stored in .bvh files.
struct BuildParams {
  std::string method = "lbvh";
  std::string settings;  ///< the method's own parameters as "key=value ..." (empty when it has none)
  std::uint32_t max_leaf_size = 8;
  CostModel cost;
};

/// A binary BVH on the host: nodes (root 0) and the reference array that leaves index into
/// (a reference is a triangle id).
struct HostBvh {
  std::vector<BvhNode> nodes;
  std::vector<std::uint32_t> refs;
  std::uint32_t triangle_count = 0;  ///< triangles of the mesh it was built for
  BuildParams params;
};

/// A binary BVH on the device, as every builder produces it. Host copy on demand.
struct Bvh2 {
  Buffer<BvhNode> nodes;
  Buffer<std::uint32_t> refs;
  std::uint32_t triangle_count = 0;
  BuildParams params;

  HostBvh to_host() const;
  static Bvh2 from_host(Context& ctx, const HostBvh& host);
};

/// Shape of a tree, computed on the host.
struct BvhStats {
  std::size_t nodes = 0, interior = 0, leaves = 0, references = 0;
  std::uint32_t max_depth = 0;  ///< edges from the root to the deepest leaf
  double average_leaf_size = 0;
};
BvhStats statistics(const HostBvh& bvh);

}  // namespace bvhkit
