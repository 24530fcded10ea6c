#include "../cl.hpp"
#include "../parallel/parallel.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

static const char* source = "builders/lbvh.cl";

void triangle_boxes(Context& ctx, const DeviceMesh& mesh, Buffer<cl_float4>& prim_lo, Buffer<cl_float4>& prim_hi,
                    Buffer<cl_float4>& centre_bounds, Buffer<std::uint32_t>& flags) {
  std::uint32_t n = mesh.triangle_count;
  std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  prim_lo = Buffer<cl_float4>(ctx, n);
  prim_hi = Buffer<cl_float4>(ctx, n);
  centre_bounds = Buffer<cl_float4>(ctx, 2 * chunks);
  flags = Buffer<std::uint32_t>(ctx, chunks);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel(source, "triangle_boxes"), chunks, 1, mesh.positions, mesh.indices, n, mesh.vertex_count,
         chunk, prim_lo, prim_hi, centre_bounds, flags);
  launch(ctx, impl.kernel(source, "reduce_bounds"), 1, 1, centre_bounds, flags, chunks);
}

void throw_input_errors(const Buffer<std::uint32_t>& errors) {
  std::uint32_t flag = errors.download_one(0);
  if (flag & 1u) throw Error("build: the mesh has a non-finite vertex position");
  if (flag & 2u) throw Error("build: the mesh has a vertex index out of range");
}

void morton_codes(Context& ctx, const Buffer<cl_float4>& prim_lo, const Buffer<cl_float4>& prim_hi, std::uint32_t n,
                  const Buffer<cl_float4>& centre_bounds, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values) {
  keys = Buffer<std::uint64_t>(ctx, n);
  values = Buffer<std::uint32_t>(ctx, n);
  launch(ctx, ctx.impl().kernel(source, "morton_codes"), n, 64, prim_lo, prim_hi, n, centre_bounds, keys, values);
}

void hierarchy(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, const BuildOptions& options,
               RawTree& t) {
  t.allocate_binary(ctx, n);
  Buffer<std::uint32_t> ends(ctx, n > 1 ? n - 1 : 0);
  ends.fill_words(BVHKIT_INVALID);
  Buffer<cl_float4> sorted_lo(ctx, n), sorted_hi(ctx, n);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel(source, "gather_boxes"), n, 64, t.refs, n, t.prim_lo, t.prim_hi, sorted_lo, sorted_hi);
  launch(ctx, impl.kernel(source, "hierarchy_bottom_up"), n, 64, sorted_keys, n, sorted_lo, sorted_hi, t.nodes,
         t.parents, ends, t.root, t.sizes, t.costs, t.flags, options.cost.ct, options.cost.ci, options.max_leaf_size);
  t.bottom_up_done = true;
}

Buffer<std::uint64_t> morton_order(Context& ctx, const DeviceMesh& mesh, RawTree& t, PhaseTimer& timer) {
  std::uint32_t n = mesh.triangle_count;
  Buffer<cl_float4> bounds;
  triangle_boxes(ctx, mesh, t.prim_lo, t.prim_hi, bounds, t.input_errors);
  timer.mark("triangle boxes and bounds");
  Buffer<std::uint64_t> keys;
  morton_codes(ctx, t.prim_lo, t.prim_hi, n, bounds, keys, t.refs);
  timer.mark("morton codes");
  radix_sort(ctx, keys, t.refs, n, 60);
  timer.mark("radix sort");
  return keys;
}

RawTree lbvh(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options, PhaseTimer& timer,
             Buffer<std::uint64_t>* keys_out) {
  RawTree t;
  Buffer<std::uint64_t> keys = morton_order(ctx, mesh, t, timer);
  hierarchy(ctx, keys, mesh.triangle_count, options, t);
  timer.mark("hierarchy, boxes and leaf costs (bottom-up)");
  if (keys_out) *keys_out = std::move(keys);
  return t;
}

}  // namespace bvhkit::detail
