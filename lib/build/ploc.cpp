// PLOC in the PLOC++ form (kernels/build/ploc.cl): the host only enqueues iterations, two kernels each. It
// sizes each one by the cluster count of the iteration before last, read back without draining the queue,
// so the device never waits for the host; the kernels read the exact count from the device.
#include <algorithm>
#include <deque>
#include <memory>
#include <string>

#include "../cl.hpp"
#include "../primitives/primitives.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

namespace {
constexpr std::uint32_t group = 512, tail_group = 256;
constexpr std::uint32_t tail_bytes_per_cluster = 84;  // two copies of (box, cost, size, node, rep) and a neighbour

// The tail the device can hold: local memory for 84 bytes a cluster, less 32 KiB for the rest.
std::uint32_t tail_limit(Context& ctx, std::uint32_t wanted) {
  cl_ulong local_bytes = 0;
  check(clGetDeviceInfo(ctx.impl().device, CL_DEVICE_LOCAL_MEM_SIZE, sizeof local_bytes, &local_bytes, nullptr),
        "clGetDeviceInfo(CL_DEVICE_LOCAL_MEM_SIZE)");
  cl_ulong fits = local_bytes > 32768 ? (local_bytes - 32768) / tail_bytes_per_cluster : 0;
  return std::uint32_t(std::min<cl_ulong>(wanted, fits));
}
}  // namespace

RawTree ploc(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options, PhaseTimer& timer) {
  RawTree t;
  morton_order(ctx, mesh, t, timer);
  ploc_clusters(ctx, mesh.triangle_count, options, t, timer);
  return t;
}

void ploc_clusters(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& t, PhaseTimer& timer) {
  const PlocOptions& po = options.ploc;

  const cl_int radius = cl_int(po.radius), max_radius = po.adaptive ? std::min(4 * radius, 256) : radius;
  const std::uint32_t tail = po.tail > 1 ? tail_limit(ctx, po.tail) : 0;
  const std::string defines = "-DGROUP=" + std::to_string(group) + " -DMAX_RADIUS=" +
                              std::to_string(power_of_two_at_least(std::uint32_t(max_radius))) +
                              " -DTAIL=" + std::to_string(std::max(tail, 1u)) +
                              " -DTAIL_GROUP=" + std::to_string(tail_group);
  const char* src = "build/ploc.cl";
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
