// ATRBVH (kernels/build/atrbvh.cl): the LBVH, then restructuring passes with a doubling threshold.
#include <string>

#include "../cl.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

RawTree atrbvh(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options, PhaseTimer& timer) {
  RawTree t = lbvh(ctx, mesh, options, timer);
  atrbvh_passes(ctx, mesh.triangle_count, options, t, timer);
  return t;
}

void atrbvh_passes(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& t, PhaseTimer& timer) {
  const AtrbvhOptions& ao = options.atrbvh;
  Kernel& pass = ctx.impl().kernel("build/atrbvh.cl", "atrbvh_pass", "-DTREELET=" + std::to_string(ao.treelet));
  Buffer<std::uint32_t> counters(ctx, t.node_count);
  const CostModel& cost = options.cost;
  // Pass k restructures subtrees of at least treelet * 2^k references; once that exceeds the scene, the
  // remaining passes would change nothing and are skipped.
  std::uint64_t gamma = ao.treelet;
  for (std::uint32_t k = 0; k < ao.iterations && gamma <= n; ++k, gamma *= 2) {
    counters.fill_zero();
    launch(ctx, pass, n, 64, t.nodes, t.parents, n, counters, t.sizes, t.costs, t.flags, cost.ct, cost.ci,
           options.max_leaf_size, std::uint32_t(gamma));
  }
  timer.mark("atrbvh: treelet restructuring passes");
}

}  // namespace bvhkit::detail
