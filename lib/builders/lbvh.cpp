#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

static const char* source = "builders/lbvh.cl";

void morton_codes(Context& ctx, const Buffer<cl_float4>& prim_lo, const Buffer<cl_float4>& prim_hi, std::uint32_t n,
                  const Buffer<cl_float4>& centre_bounds, MortonCells cells, Buffer<std::uint64_t>& keys,
                  Buffer<std::uint64_t>& order) {
  keys = Buffer<std::uint64_t>(ctx, n);
  order = Buffer<std::uint64_t>(ctx, n);
  launch(ctx, ctx.impl().kernel(source, "morton_codes"), (n + 7) / 8, 64, prim_lo, prim_hi, n, centre_bounds,
         cl_uint(cells == MortonCells::Cube), keys, order);  // eight triangles a work-item
}

void morton_sort(Context& ctx, const Buffer<std::uint64_t>& keys, Buffer<std::uint64_t>& order, std::uint32_t n,
                 Buffer<std::uint64_t>& sorted_keys, Buffer<std::uint32_t>& refs) {
  radix_sort_keys(ctx, order, n, 32, 64);  // the codes' high bits, above lbvh.cl's MORTON_ID_BITS (32) of id
  sorted_keys = Buffer<std::uint64_t>(ctx, n);
  refs = Buffer<std::uint32_t>(ctx, n);
  Buffer<std::uint32_t> long_run(ctx, 1);
  long_run.fill_zero();
  const std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  launch(ctx, ctx.impl().kernel(source, "morton_runs"), chunks, 1, order, keys, n, chunk, sorted_keys, refs, long_run);
  // One short round trip decides the fallback: many centres in one grid cell.
  if (long_run.download_one(0)) radix_sort(ctx, sorted_keys, refs, n, 60);
}

void hierarchy(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, const BuildOptions& options,
               RawTree& t) {
  t.allocate_binary(ctx, n);
  Buffer<std::uint32_t> ends(ctx, n > 1 ? n - 1 : 0);
  ends.fill_words(BVHKIT_INVALID);
  auto& impl = ctx.impl();
  const float ct = options.cost.ct, ci = options.cost.ci;
  launch(ctx, impl.kernel(source, "leaf_nodes"), n, 64, t.refs, n, t.prim_lo, t.prim_hi, t.nodes, t.sizes, t.costs,
         t.flags, ct, ci, options.max_leaf_size);
  launch(ctx, impl.kernel(source, "hierarchy_bottom_up"), n, 64, sorted_keys, n, t.nodes, t.parents, ends, t.root,
         t.sizes, t.costs, t.flags, ct, ci, options.max_leaf_size);
  t.bottom_up_done = true;
}

Buffer<std::uint64_t> morton_order(Context& ctx, Primitives& in, RawTree& t, PhaseTimer& timer, MortonCells cells) {
  const std::uint32_t n = in.count;
  t.take_primitives(in);
  Buffer<std::uint64_t> keys, order, sorted;
  morton_codes(ctx, t.prim_lo, t.prim_hi, n, in.centre_bounds, cells, keys, order);
  timer.mark("morton codes");
  morton_sort(ctx, keys, order, n, sorted, t.refs);
  timer.mark("radix sort");
  return sorted;
}

RawTree lbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer,
             Buffer<std::uint64_t>* keys_out, MortonCells cells) {
  RawTree t;
  const std::uint32_t n = in.count;
  Buffer<std::uint64_t> keys = morton_order(ctx, in, t, timer, cells);
  hierarchy(ctx, keys, n, options, t);
  timer.mark("hierarchy, boxes and leaf costs (bottom-up)");
  if (keys_out) *keys_out = std::move(keys);
  return t;
}

}  // namespace bvhkit::detail
