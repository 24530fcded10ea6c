#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

void bottom_up(Context& ctx, RawTree& t, const BuildOptions& options, PhaseTimer& timer) {
  if (t.bottom_up_done) return;
  auto& impl = ctx.impl();
  std::string defines = "-DMAX_LEAF=" + std::to_string(options.max_leaf_size);
  const char* src = "builders/collapse_leaves.cl";
  std::uint32_t n = t.node_count;
  t.sizes = Buffer<std::uint32_t>(ctx, n);
  t.flags = Buffer<std::uint32_t>(ctx, n);
  t.costs = Buffer<float>(ctx, n);
  Buffer<std::uint32_t> counters(ctx, n);
  counters.fill_zero();
  launch(ctx, impl.kernel(src, "bottom_up", defines + (t.boxes_by_reference ? " -DBOXES_BY_REFERENCE" : "")),
         t.leaf_count, 64, t.nodes, t.parents, t.leaves, t.leaf_count, t.refs, t.prim_lo, t.prim_hi, counters, t.sizes,
         t.costs, t.flags, options.cost.ct, options.cost.ci, options.max_leaf_size);
  t.bottom_up_done = true;
  timer.mark("boxes and leaf costs (bottom-up)");
}

Bvh2 collapse_leaves(Context& ctx, RawTree& t, std::uint32_t triangle_count, const BuildOptions& options,
                     PhaseTimer& timer) {
  auto& impl = ctx.impl();
  std::string defines = "-DMAX_LEAF=" + std::to_string(options.max_leaf_size);
  const char* src = "builders/collapse_leaves.cl";
  std::uint32_t n = t.node_count;
  bottom_up(ctx, t, options, timer);

  Buffer<std::uint64_t> marks(ctx, n), scanned(ctx, n);
  launch(ctx, impl.kernel(src, "mark", defines), n, 64, t.nodes, t.parents, t.sizes, t.flags, n,
         options.max_leaf_size, marks);
  std::uint64_t totals = exclusive_scan(ctx, marks, n, scanned);  // kept nodes (low), leaf references (high)
  std::uint32_t node_count = std::uint32_t(totals), ref_count = std::uint32_t(totals >> 32);
  timer.mark("collapse decisions and scan");

  Bvh2 bvh;
  bvh.triangle_count = triangle_count;
  bvh.nodes = Buffer<BvhNode>(ctx, node_count);
  if (t.leaves_in_order) {  // every triangle in one leaf, in t.refs' order: the references as they are
    launch(ctx, impl.kernel(src, "emit", defines + " -DLEAVES_IN_ORDER"), n, 64, t.nodes, t.refs, marks, scanned, n,
           t.root, bvh.nodes, t.refs);
    bvh.refs = std::move(t.refs);
  } else {
    bvh.refs = Buffer<std::uint32_t>(ctx, ref_count);
    launch(ctx, impl.kernel(src, "emit", defines), n, 64, t.nodes, t.refs, marks, scanned, n, t.root, bvh.nodes,
           bvh.refs);
  }
  timer.mark("emit");
  return bvh;
}

}  // namespace bvhkit::detail
