#include "../cl.hpp"
#include "../primitives/primitives.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

void triangle_boxes(Context& ctx, const DeviceMesh& mesh, Buffer<cl_float4>& prim_lo, Buffer<cl_float4>& prim_hi,
                    Buffer<cl_float4>& centre_bounds) {
  std::uint32_t n = mesh.triangle_count;
  std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  prim_lo = Buffer<cl_float4>(ctx, n);
  prim_hi = Buffer<cl_float4>(ctx, n);
  centre_bounds = Buffer<cl_float4>(ctx, 2 * chunks);
  Buffer<std::uint32_t> flags(ctx, chunks);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel("build/lbvh.cl", "triangle_boxes"), chunks, 1, mesh.positions, mesh.indices, n,
         mesh.vertex_count, chunk, prim_lo, prim_hi, centre_bounds, flags);
  launch(ctx, impl.kernel("build/lbvh.cl", "reduce_bounds"), 1, 1, centre_bounds, flags, chunks);
  std::uint32_t flag = flags.download_one(0);
  if (flag & 1u) throw Error("build: the mesh has a non-finite vertex position");
  if (flag & 2u) throw Error("build: the mesh has a vertex index out of range");
}

RawTree lbvh(Context& ctx, const DeviceMesh& mesh, PhaseTimer& timer) {
  RawTree t;
  std::uint32_t n = mesh.triangle_count;
  Buffer<cl_float4> bounds;
  triangle_boxes(ctx, mesh, t.prim_lo, t.prim_hi, bounds);
  timer.mark("triangle boxes and bounds");

  auto& impl = ctx.impl();
  Buffer<std::uint64_t> keys(ctx, n);
  t.refs = Buffer<std::uint32_t>(ctx, n);
  launch(ctx, impl.kernel("build/lbvh.cl", "morton_codes"), n, 64, t.prim_lo, t.prim_hi, n, bounds, keys, t.refs);
  timer.mark("morton codes");
  radix_sort(ctx, keys, t.refs, n, 60);
  timer.mark("radix sort");

  t.node_count = 2 * n - 1;
  t.leaf_count = n;
  t.nodes = Buffer<BvhNode>(ctx, t.node_count);
  t.parents = Buffer<std::uint32_t>(ctx, t.node_count);
  t.leaves = Buffer<std::uint32_t>(ctx, n);
  launch(ctx, impl.kernel("build/lbvh.cl", "karras_hierarchy"), n, 64, keys, n, t.nodes, t.parents, t.leaves);
  timer.mark("hierarchy");
  return t;
}

}  // namespace bvhkit::detail
