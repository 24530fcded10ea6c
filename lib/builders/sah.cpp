// Full-sweep SAH (kernels/builders/sah.cl): three centroid orders, then one level of nodes per round of
// launches until every segment holds one reference; the shared leaf collapse does the rest.
#include <string>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

void centroid_orders(Context& ctx, const std::string& defines, const Buffer<cl_float4>& prim_lo,
                     const Buffer<cl_float4>& prim_hi, std::uint32_t n, Buffer<std::uint32_t>& order,
                     Buffer<cl_float4>& olo, Buffer<cl_float4>& ohi) {
  auto& impl = ctx.impl();
  Buffer<std::uint64_t> keys(ctx, n);
  Buffer<std::uint32_t> values(ctx, n);
  for (cl_int axis = 0; axis < 3; ++axis) {
    launch(ctx, impl.kernel("builders/sah.cl", "centroid_keys", defines), n, 64, prim_lo, prim_hi, n, axis, keys,
           values);
    radix_sort(ctx, keys, values, n, 32);
    launch(ctx, impl.kernel("builders/sah.cl", "store_order", defines), n, 64, values, n, std::uint32_t(axis), prim_lo,
           prim_hi, order, olo, ohi);
  }
}

RawTree sah(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer) {
  (void)options;
  RawTree t;
  const std::uint32_t n = in.count;
  if (n >= (1u << 28)) throw Error("sah: at most 2^28 primitives are supported, got " + std::to_string(n));
  t.take_primitives(in);
  const char* src = "builders/sah.cl";
  constexpr std::uint32_t small = 64;  // segments this small finish in one work-item (see sah.cl)
  const std::string defines = "-DSMALL=" + std::to_string(small);
  auto& impl = ctx.impl();

  // The references in the three orders, each with its box (so the sweeps read them in order), twice.
  Buffer<std::uint32_t> order[2] = {{ctx, 3 * std::size_t(n)}, {ctx, 3 * std::size_t(n)}};
  Buffer<cl_float4> olo[2] = {{ctx, 3 * std::size_t(n)}, {ctx, 3 * std::size_t(n)}};
  Buffer<cl_float4> ohi[2] = {{ctx, 3 * std::size_t(n)}, {ctx, 3 * std::size_t(n)}};
  centroid_orders(ctx, defines, t.prim_lo, t.prim_hi, n, order[0], olo[0], ohi[0]);
  timer.mark("sah: centroid orders (3 sorts)");

  t.allocate_binary(ctx, n);
  t.leaves = Buffer<std::uint32_t>(ctx, n);
  const std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  Buffer<cl_uint2> seg(ctx, n), parent_at(ctx, n);
  Buffer<std::uint64_t> best(ctx, n);
  Buffer<cl_float4> carry(ctx, 12 * chunks), carry_in(ctx, 12 * chunks);
  Buffer<std::uint32_t> count_carry(ctx, 3 * chunks), count_in(ctx, 3 * chunks), active(ctx, 1);
  Buffer<float> left_area(ctx, 3 * std::size_t(n));
  Buffer<std::uint8_t> left(ctx, n);
  launch(ctx, impl.kernel(src, "init_segments", defines), n, 64, n, seg, parent_at);
  if (n == 1) {  // the only leaf is the root
    t.root.upload(std::vector<std::uint32_t>{0});
    t.parents.upload(std::vector<std::uint32_t>{BVHKIT_INVALID});
  }
  int cur = 0;
  for (std::uint32_t segments = n > small ? 1 : 0; segments > 0;) {
    const int out = 1 - cur;
    best.fill_words(0xffffffffu);
    active.fill_zero();
    launch(ctx, impl.kernel(src, "sweep_chunks", defines), 3 * chunks, 1, n, chunk, seg, olo[cur], ohi[cur], carry);
    launch(ctx, impl.kernel(src, "sweep_carries", defines), 1, 1, n, chunk, chunks, seg, carry, carry_in);
    launch(ctx, impl.kernel(src, "sweep_costs", defines), 3 * chunks, 1, n, chunk, seg, olo[cur], ohi[cur], carry_in,
           left_area, best);
    launch(ctx, impl.kernel(src, "mark_sides", defines), n, 64, order[cur], n, seg, best, left);
    launch(ctx, impl.kernel(src, "partition_chunks", defines), 3 * chunks, 1, order[cur], n, chunk, seg, left, count_carry);
    launch(ctx, impl.kernel(src, "partition_carries", defines), 1, 1, n, chunk, chunks, seg, count_carry, count_in);
    launch(ctx, impl.kernel(src, "partition_scatter", defines), 3 * chunks, 1, order[cur], olo[cur], ohi[cur], n, chunk,
           seg, best, left, count_in, order[out], olo[out], ohi[out]);
    launch(ctx, impl.kernel(src, "split_nodes", defines), n, 64, n, seg, best, parent_at, t.nodes, t.parents, t.root, active);
    cur = out;
    segments = active.download_one(0);  // one short round trip per level
  }
  timer.mark("sah: levels of full sweeps and partitions");
  launch(ctx, impl.kernel(src, "finish_small", defines), n, 64, n, seg, parent_at, olo[cur], ohi[cur], order[cur],
         t.nodes, t.parents, t.root);
  launch(ctx, impl.kernel(src, "finish_leaves", defines), n, 64, n, t.nodes, t.leaves);
  t.refs = std::move(order[cur]);  // its first n entries: every order is the same once segments are single
  timer.mark("sah: segments of at most 64 references, one work-item each");
  return t;
}

}  // namespace bvhkit::detail
