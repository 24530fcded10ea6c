#include "bvhkit/collapse.hpp"

#include <chrono>
#include <algorithm>
#include <cmath>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"

namespace bvhkit {

namespace {
float relative_area_base(const BvhNode& root, bool& flat) {  // as box_area in kernels/shared/aabb.h
  float d[3];
  for (int k = 0; k < 3; ++k) d[k] = std::max(root.hi[k] - root.lo[k], 0.0f);
  float a = 2.0f * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
  flat = !(a > 0.0f) || !std::isfinite(a);
  return flat ? 1.0f : 1.0f / a;
}
}  // namespace

WideBvh collapse(Context& ctx, const Bvh2& bvh, const CollapseOptions& options, CollapseStats* stats) {
  auto start = std::chrono::steady_clock::now();
  const std::uint32_t w = options.width;
  if (w != 4 && w != 8) throw Error("collapse: width must be 4 or 8, got " + std::to_string(w));
  if (options.compressed && w != 8) throw Error("collapse: the compressed layout is 8 wide, not " + std::to_string(w));
  std::uint32_t max_leaf = options.max_leaf_size ? options.max_leaf_size : bvh.params.max_leaf_size;
  if (max_leaf < 1 || max_leaf > 32)
    throw Error("collapse: max_leaf_size must be in 1..32, got " + std::to_string(max_leaf));
  if (options.leaf_cost_multiple < 1 || options.leaf_cost_multiple > 32)
    throw Error("collapse: leaf_cost_multiple must be in 1..32, got " + std::to_string(options.leaf_cost_multiple));

  WideBvh out;
  out.width = w;
  out.compressed = options.compressed;
  out.triangle_count = bvh.triangle_count;
  out.params = bvh.params;
  out.params.max_leaf_size = max_leaf;
  const std::uint32_t n = std::uint32_t(bvh.nodes.size()), refs = std::uint32_t(bvh.refs.size());
  CollapseStats local;
  CollapseStats& st = stats ? *stats : local;
  st = {};
  if (n == 0) {
    out.nodes = Buffer<BvhNode>(ctx, 0);
    out.refs = Buffer<std::uint32_t>(ctx, 0);
    return out;
  }

  detail::AllocationPurpose purpose(ctx, "the wide BVH collapse");
  auto& impl = ctx.impl();
  const char* src = "collapse/collapse.cl";
  std::string defines = "-DWIDTH=" + std::to_string(w) + " -DMAX_LEAF=" + std::to_string(max_leaf) +
                        " -DLEAF_COST_MULTIPLE=" + std::to_string(options.leaf_cost_multiple);
  bool flat_root;
  const BvhNode root = bvh.nodes.download_one(0);
  float inv_root_area = relative_area_base(root, flat_root);
  cl_uint flat = flat_root;
  const float ct = bvh.params.cost.ct, ci = bvh.params.cost.ci;

  Buffer<std::uint32_t> parent(ctx, n), arrivals(ctx, n), sizes(ctx, n);
  Buffer<float> cost(ctx, std::size_t(n) * w);
  Buffer<std::uint32_t> decisions(ctx, n);
  arrivals.fill_zero();
  parent.fill_words(BVHKIT_INVALID);
  detail::launch(ctx, impl.kernel(src, "parents", defines), n, 64, bvh.nodes, n, std::uint32_t(2), parent);
  detail::launch(ctx, impl.kernel(src, "dp", defines), n, 64, bvh.nodes, n, parent, arrivals, sizes, cost, decisions,
                 ct, ci, inv_root_area, flat);
  // A sound tree's DP reaches the root once from each child, over every reference. Trees loaded from files
  // are checked for structure before upload; this catches a broken device tree before anything loops on it.
  if (!is_leaf(root) && (arrivals.download_one(0) != 2 || sizes.download_one(0) != refs))
    throw Error("collapse: the binary tree's structure is broken (its nodes do not form one tree over its " +
                std::to_string(refs) + " references)");

  // A wide tree has at most one node per binary node (each wide node stands for a distinct binary one).
  Buffer<BvhNode> wide(ctx, n);
  Buffer<std::uint32_t> source(ctx, n), ref_base(ctx, n), child_counts(ctx, n), offsets(ctx, n);
  out.refs = Buffer<std::uint32_t>(ctx, refs);
  Buffer<float> root_cost(ctx, 1);
  detail::launch(ctx, impl.kernel(src, "emit_root", defines), 1, 1, bvh.nodes, bvh.refs, sizes, cost, decisions,
                 ct, ci, inv_root_area, flat, wide, source, ref_base, out.refs, root_cost);
  st.dp_cost = root_cost.download_one(0);
  if (!std::isfinite(st.dp_cost))
    throw Error("collapse: the binary tree has a leaf of more than " + std::to_string(max_leaf) +
                " references (binary leaves are kept whole: build it with a max leaf size of at most " +
                std::to_string(max_leaf) + ")");

  std::uint32_t first = 0, count = is_leaf(wide.download_one(0)) ? 0 : 1;
  std::uint32_t total_nodes = 1;
  auto& count_kernel = impl.kernel(src, "count_children", defines);
  auto& emit_kernel = impl.kernel(src, "emit_children", defines);
  while (count) {
    detail::launch(ctx, count_kernel, count, 64, bvh.nodes, decisions, wide, source, first, count, child_counts);
    std::uint32_t children = detail::exclusive_scan(ctx, child_counts, count, offsets);
    std::uint32_t next = first + count;
    if (std::uint64_t(next) + children > n) throw Error("collapse: internal error (more wide nodes than binary ones)");
    detail::launch(ctx, emit_kernel, count, 64, bvh.nodes, bvh.refs, sizes, decisions, wide, source, ref_base,
                   out.refs, first, count, offsets, next);
    first = next;
    count = children;
    total_nodes = next + children;
    ++st.levels;
  }
  out.nodes = Buffer<BvhNode>(ctx, total_nodes);
  out.nodes.copy_from(wide);
  ctx.finish();
  st.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace bvhkit
