// HLBVH (kernels/builders/hlbvh.cl): the LBVH, then its levels above the top-bit clusters rebuilt by binned
// SAH, one level of tasks per launch, then their boxes and costs bottom-up.
#include <string>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

RawTree hlbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer) {
  Buffer<std::uint64_t> keys;
  const std::uint32_t n = in.count;
  RawTree t = lbvh(ctx, in, options, timer, &keys, MortonCells::CentreBounds);
  hlbvh_top(ctx, keys, n, options, t, timer);
  return t;
}

void hlbvh_top(Context& ctx, const Buffer<std::uint64_t>& keys, std::uint32_t n, const BuildOptions& options,
               RawTree& t, PhaseTimer& timer) {
  if (n < 2) return;

  const char* src = "builders/hlbvh.cl";
  const std::string defines = "-DTOP_BITS=" + std::to_string(options.hlbvh.top_bits);
  auto& impl = ctx.impl();
  Buffer<std::uint64_t> marks(ctx, n), scanned(ctx, n);
  launch(ctx, impl.kernel(src, "cluster_marks", defines), n, 64, keys, n, marks);
  const std::uint32_t clusters = std::uint32_t(exclusive_scan(ctx, marks, n, scanned));
  timer.mark("hlbvh: clusters");
  if (clusters < 2) return;

  Buffer<std::uint32_t> root(ctx, clusters), cell(ctx, clusters), top_nodes(ctx, clusters - 1);
  Buffer<cl_float4> lo(ctx, clusters), hi(ctx, clusters);
  launch(ctx, impl.kernel(src, "cluster_info", defines), n, 64, keys, n, marks, scanned, t.nodes, t.parents, t.sizes,
         root, lo, hi, cell, top_nodes);

  // Tasks of one level in, the next level's out; a level never has more tasks than clusters / 2.
  Buffer<cl_uint4> tasks[2] = {{ctx, clusters / 2 + 1}, {ctx, clusters / 2 + 1}};
  Buffer<std::uint32_t> order[2] = {{ctx, clusters}, {ctx, clusters}}, next_count(ctx, 1);
  std::vector<std::uint32_t> identity(clusters);
  for (std::uint32_t c = 0; c < clusters; ++c) identity[c] = c;
  order[0].upload(identity);
  tasks[0].upload(std::vector<cl_uint4>{{{0, clusters, BVHKIT_INVALID, 0}}});
  std::uint32_t task_count = 1;
  for (int level = 0; task_count > 0; ++level) {
    int in = level & 1, out = 1 - in;
    next_count.fill_zero();
    launch(ctx, impl.kernel(src, "top_level", defines), task_count, 64, tasks[in], task_count, tasks[out], next_count,
           order[in], order[out], root, lo, hi, cell, top_nodes, t.nodes, t.parents, t.root);
    task_count = next_count.download_one(0);  // one short round trip per level (a few dozen levels)
  }
  timer.mark("hlbvh: binned SAH over the clusters");

  Buffer<std::uint32_t> counters(ctx, t.node_count);
  counters.fill_zero();
  const CostModel& cost = options.cost;
  launch(ctx, impl.kernel(src, "top_bottom_up", defines), clusters, 64, root, clusters, t.nodes, t.parents, counters,
         t.sizes, t.costs, t.flags, cost.ct, cost.ci, options.max_leaf_size);
  timer.mark("hlbvh: top boxes and leaf costs (bottom-up)");
}

}  // namespace bvhkit::detail
