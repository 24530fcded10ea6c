// H-PLOC (kernels/builders/hploc.cl): one bottom-up pass over the Morton order, after the shared sort.
#include <string>

#include "../cl.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

namespace {
// Work-items per group: 64, or fewer where the device's work-group or local-memory limits ask for it (each
// work-item has its own slice of local memory, so the tree does not depend on it).
std::uint32_t hploc_group(Context& ctx, std::uint32_t max_clusters, std::uint32_t max_radius) {
  const DeviceInfo& d = ctx.device();
  const std::uint64_t list = 2 * max_clusters, row = list + 2 * (max_radius + 8);
  const std::uint64_t bytes = 32 * row + 8 * list + 4 * (list + max_radius + 8);  // rows, ids, neighbours (hploc.cl)
  std::uint32_t group = 64;
  while (group > 1 && (group > d.max_work_group_size || group * bytes > d.local_memory)) group /= 2;
  if (bytes > d.local_memory)
    throw Error("h-ploc with --max-clusters " + std::to_string(max_clusters) + " needs " + std::to_string(bytes) +
                " bytes of local memory per work-item; the device '" + d.name + "' has " +
                std::to_string(d.local_memory));
  return group;
}
}  // namespace

RawTree hploc(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer) {
  RawTree t;
  Buffer<std::uint64_t> keys = morton_order(ctx, in, t, timer);
  hploc_clusters(ctx, keys, in.count, options, t, timer);
  return t;
}

void hploc_clusters(Context& ctx, const Buffer<std::uint64_t>& keys, std::uint32_t n, const BuildOptions& options,
                    RawTree& t, PhaseTimer& timer) {
  const HplocOptions& ho = options.hploc;
  const std::uint32_t group = hploc_group(ctx, ho.max_clusters, power_of_two_at_least(ho.radius));
  const std::string defines = "-DHGROUP=" + std::to_string(group) + " -DMAX_CLUSTERS=" +
                              std::to_string(ho.max_clusters) +
                              " -DMAX_RADIUS=" + std::to_string(power_of_two_at_least(ho.radius));
  t.allocate_binary(ctx, n);
  t.bottom_up_done = true;
  Buffer<cl_float4> lo(ctx, n), hi(ctx, n);
  Buffer<cl_uint2> id(ctx, n);
  Buffer<std::uint32_t> counts(ctx, n), ends(ctx, n > 1 ? n - 1 : 0);
  ends.fill_words(BVHKIT_INVALID);
  const CostModel& cost = options.cost;
  launch(ctx, ctx.impl().kernel("builders/hploc.cl", "hploc", defines), n, group, keys, n, t.refs, t.prim_lo, t.prim_hi,
         lo, hi, id, counts, ends, t.nodes, t.parents, t.root, t.sizes, t.costs, t.flags, cost.ct, cost.ci,
         options.max_leaf_size, cl_int(ho.radius));
  timer.mark("h-ploc: bottom-up clustering");
}

}  // namespace bvhkit::detail
