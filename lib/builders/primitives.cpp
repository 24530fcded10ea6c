#include <algorithm>
#include <cmath>

#include "../boxes.hpp"
#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"  // chunk_count
#include "raw_tree.hpp"

namespace bvhkit::detail {

Primitives triangle_primitives(Context& ctx, const DeviceMesh& mesh) {
  Primitives p;
  const std::uint32_t n = p.count = mesh.triangle_count;
  p.mesh = &mesh;
  std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  p.lo = Buffer<cl_float4>(ctx, n);
  p.hi = Buffer<cl_float4>(ctx, n);
  p.centre_bounds = Buffer<cl_float4>(ctx, 2 * chunks);
  p.errors = Buffer<std::uint32_t>(ctx, chunks);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel("builders/primitives.cl", "triangle_boxes"), chunks, 1, mesh.positions, mesh.indices, n, mesh.vertex_count,
         chunk, p.lo, p.hi, p.centre_bounds, p.errors);
  launch(ctx, impl.kernel("builders/primitives.cl", "reduce_bounds"), 1, 1, p.centre_bounds, p.errors, chunks);
  return p;
}

Primitives box_primitives(Context& ctx, const std::vector<Aabb>& boxes) {
  if (boxes.size() >= (std::size_t(1) << 31))
    throw Error("build: at most 2^31 - 1 boxes are supported, got " + std::to_string(boxes.size()));
  check_boxes(boxes, "build");
  const std::uint32_t n = std::uint32_t(boxes.size());
  std::vector<cl_float4> lo(n), hi(n), bounds(2);
  for (int k = 0; k < 4; ++k) {
    bounds[0].s[k] = k < 3 ? INFINITY : 0.0f;
    bounds[1].s[k] = k < 3 ? -INFINITY : 0.0f;
  }
  for (std::uint32_t i = 0; i < n; ++i) {
    const Aabb& b = boxes[i];
    for (int k = 0; k < 3; ++k) {
      // The centre as the kernels take it (morton.h, sah.cl: (lo + hi) / 2 in float).
      float c = 0.5f * (b.lo[k] + b.hi[k]);
      bounds[0].s[k] = std::min(bounds[0].s[k], c);
      bounds[1].s[k] = std::max(bounds[1].s[k], c);
      lo[i].s[k] = b.lo[k];
      hi[i].s[k] = b.hi[k];
    }
    lo[i].s[3] = hi[i].s[3] = 0.0f;
  }
  Primitives p;
  p.count = n;
  p.lo = Buffer<cl_float4>(ctx, lo);
  p.hi = Buffer<cl_float4>(ctx, hi);
  p.centre_bounds = Buffer<cl_float4>(ctx, bounds);
  return p;
}

}  // namespace bvhkit::detail
