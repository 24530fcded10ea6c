// ATRBVH (kernels/builders/atrbvh.cl): the LBVH, then restructuring passes with a doubling threshold.
#include <string>

#include "../cl.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

RawTree atrbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer) {
  const std::uint32_t n = in.count;
  RawTree t = lbvh(ctx, in, options, timer);
  atrbvh_passes(ctx, n, options, t, timer);
  return t;
}

void atrbvh_passes(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& t, PhaseTimer& timer) {
  const AtrbvhOptions& ao = options.atrbvh;
  const std::string defines = "-DTREELET=" + std::to_string(ao.treelet);
  Kernel& starts_kernel = ctx.impl().kernel("builders/atrbvh.cl", "atrbvh_starts", defines);
  Kernel& pass = ctx.impl().kernel("builders/atrbvh.cl", "atrbvh_pass", defines);
  Buffer<std::uint32_t> counters(ctx, t.node_count);
  Buffer<std::uint8_t> starts(ctx, t.node_count);
  const CostModel& cost = options.cost;
  // Pass k restructures subtrees of at least treelet * 2^k references. Passes stop early, with the same
  // tree, once one replaced no treelet (the next one would try a subset of the same treelets on the same
  // tree) or gamma exceeds the scene.
  Buffer<std::uint32_t> changed(ctx, 1);
  std::uint64_t gamma = ao.treelet;
  for (std::uint32_t k = 0; k < ao.iterations && gamma <= n; ++k, gamma *= 2) {
    counters.fill_zero();
    changed.fill_zero();
    launch(ctx, starts_kernel, t.node_count, 64, t.nodes, t.node_count, t.sizes, std::uint32_t(gamma), starts);
    launch(ctx, pass, t.node_count, 64, t.nodes, t.parents, t.node_count, starts, counters, t.sizes, t.costs, t.flags,
           cost.ct, cost.ci, options.max_leaf_size, changed);
    if (changed.download_one(0) == 0) break;  // one short round trip per pass
  }
  timer.mark("atrbvh: treelet restructuring passes");
}

}  // namespace bvhkit::detail
