// PLOC in the PLOC++ form (kernels/builders/ploc.cl): the host only enqueues iterations, two kernels each. It
// sizes each one by the cluster count of the iteration before last, read back without draining the queue,
// so the device never waits for the host; the kernels read the exact count from the device.
#include <algorithm>
#include <deque>
#include <memory>
#include <string>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

namespace {
// Local memory of ploc_step and ploc_tail (ploc.cl) for a group of `group` work-items (tail clusters) and
// neighbour search up to `max_radius`: staged rows and ids with halo and padding, neighbours and their
// keys, `pair_rows` rows of pair areas, scan.
std::uint64_t step_bytes(std::uint64_t group, std::uint64_t max_radius, std::uint64_t pair_rows) {
  const std::uint64_t stage = group + 4 * max_radius + 24, searched = group + 2 * max_radius + 8;
  const std::uint64_t columns = group + 3 * max_radius + 16;
  return 40 * stage + 8 * searched + 4 * pair_rows * columns + 4 * group + 4;
}
std::uint64_t tail_bytes(std::uint64_t tail, std::uint64_t tail_group, std::uint64_t max_radius) {
  return 84 * tail + 128 * (max_radius + 8) + 4 * tail_group + 4;
}

// ploc_step's shape: 512 work-items and 8 rows of pair areas, or fewer of either where the device's limits
// ask, rows last (the tree depends on neither).
struct StepShape {
  std::uint32_t group, pair_rows;
};
StepShape step_shape(const DeviceInfo& d, std::uint32_t max_radius) {
  for (std::uint32_t rows = 8; rows >= 1; rows /= 2)
    for (std::uint32_t group = 512; group >= 32; group /= 2)
      if (group <= d.max_work_group_size && step_bytes(group, max_radius, rows) <= d.local_memory) return {group, rows};
  throw Error("ploc with a search radius up to " + std::to_string(max_radius) + " needs " +
              std::to_string(step_bytes(32, max_radius, 1)) + " bytes of local memory and 32 work-items per group; the device '" +
              d.name + "' has " + std::to_string(d.local_memory) + " bytes and " +
              std::to_string(d.max_work_group_size) + " (try a smaller --radius or --fixed-radius)");
}

// The tail the device can hold in local memory (0: no tail kernel, the iterations go on to the root).
std::uint32_t tail_limit(const DeviceInfo& d, std::uint32_t wanted, std::uint32_t tail_group, std::uint32_t max_radius) {
  std::uint32_t tail = wanted;
  while (tail > 1 && tail_bytes(tail, tail_group, max_radius) > d.local_memory) tail /= 2;
  return tail > 1 ? tail : 0;
}
}  // namespace

RawTree ploc(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer) {
  RawTree t;
  morton_order(ctx, in, t, timer);
  ploc_clusters(ctx, in.count, options, t, timer);
  return t;
}

void ploc_clusters(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& t, PhaseTimer& timer) {
  const PlocOptions& po = options.ploc;

  const cl_int radius = cl_int(po.radius), max_radius = po.adaptive ? std::min(4 * radius, 256) : radius;
  const std::uint32_t staged_radius = power_of_two_at_least(std::uint32_t(max_radius));
  const DeviceInfo& device = ctx.device();
  const StepShape shape = step_shape(device, staged_radius);
  const std::uint32_t group = shape.group;
  const std::uint32_t tail_group = std::uint32_t(std::min<std::size_t>(256, device.max_work_group_size));
  const std::uint32_t tail = po.tail > 1 ? tail_limit(device, po.tail, tail_group, staged_radius) : 0;
  const std::string defines = "-DGROUP=" + std::to_string(group) + " -DMAX_RADIUS=" +
                              std::to_string(staged_radius) + " -DPAIR_ROWS=" + std::to_string(shape.pair_rows) +
                              " -DTAIL=" + std::to_string(std::max(tail, 1u)) +
                              " -DTAIL_GROUP=" + std::to_string(tail_group);
  const char* src = "builders/ploc.cl";
  auto& impl = ctx.impl();
  const CostModel& cost = options.cost;
  const std::uint32_t leaf = options.max_leaf_size;

  t.allocate_binary(ctx, n);
  t.bottom_up_done = true;
  // Clusters, twice (each iteration reads one copy and writes the other), in groups (see ploc.cl), with
  // each group's first position and the count at pre[groups].
  const std::uint32_t max_groups = (n + group - 1) / group;
  Buffer<cl_float4> lo[2] = {{ctx, n}, {ctx, max_groups * group}}, hi[2] = {{ctx, n}, {ctx, max_groups * group}};
  Buffer<cl_uint2> id[2] = {{ctx, n}, {ctx, max_groups * group}};
  Buffer<std::uint32_t> pre[2] = {{ctx, max_groups + 1}, {ctx, max_groups + 1}};
  launch(ctx, impl.kernel(src, "ploc_init", defines), n, 64, t.refs, n, t.prim_lo, t.prim_hi, lo[0], hi[0], id[0],
         pre[0], max_groups, t.nodes, t.parents, t.sizes, t.costs, t.flags, cost.ct, cost.ci, leaf, t.root);
  timer.mark("ploc: leaf clusters");

  std::uint32_t bound = n;  // an upper bound on the current cluster count
  std::uint32_t in_groups = max_groups;
  int cur = 0;
  if (bound > std::max(tail, 1u)) {
    struct Pending {
      std::uint32_t count = 0;
      std::unique_ptr<AsyncRead> read;
    };
    std::deque<Pending> pending;
    std::uint32_t iterations = 0, last_bound = 0, stalled = 0;
    while (bound > std::max(tail, 1u)) {
      const std::uint32_t groups = (bound + group - 1) / group;
      const int out = 1 - cur;
      launch(ctx, impl.kernel(src, "ploc_step", defines), groups * group, group, n, radius, max_radius, pre[cur],
             in_groups, lo[cur], hi[cur], id[cur], pre[out], lo[out], hi[out], id[out], t.nodes, t.parents, t.root,
             t.sizes, t.costs, t.flags, cost.ct, cost.ci, leaf);
      exclusive_scan_small(ctx, pre[out], groups);  // counts -> first positions, the total at [groups]
      cur = out;
      in_groups = groups;
      pending.emplace_back();
      pending.back().read =
          std::make_unique<AsyncRead>(ctx, pre[cur].raw(), std::size_t(groups) * 4, 4, &pending.back().count);
      if (pending.size() > 1) {  // the count of the iteration before this one: already done or nearly
        pending.front().read->wait();
        bound = pending.front().count;
        pending.pop_front();
      }
      // Every iteration merges at least one pair (see ploc.cl); guard the loop all the same.
      stalled = bound == last_bound ? stalled + 1 : 0;
      last_bound = bound;
      if (++iterations > n + 2 || stalled > 2) throw Error("ploc: clustering made no progress (internal error)");
    }
  }
  timer.mark("ploc: iterations");
  if (tail > 1 && n > 1)
    launch(ctx, impl.kernel(src, "ploc_tail", defines), tail_group, tail_group, n, radius, max_radius, pre[cur],
           in_groups, lo[cur], hi[cur], id[cur], t.nodes, t.parents, t.root, t.sizes, t.costs, t.flags, cost.ct,
           cost.ci, leaf);
  timer.mark("ploc: tail in one work-group");
}

}  // namespace bvhkit::detail
