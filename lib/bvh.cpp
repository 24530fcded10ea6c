#include "bvhkit/bvh.hpp"

#include <utility>

namespace bvhkit {

HostBvh Bvh2::to_host() const {
  HostBvh h;
  h.nodes = nodes.download();
  h.refs = refs.download();
  h.triangle_count = triangle_count;
  h.params = params;
  return h;
}

Bvh2 Bvh2::from_host(Context& ctx, const HostBvh& host) {
  Bvh2 b;
  b.nodes = Buffer<BvhNode>(ctx, host.nodes);
  b.refs = Buffer<std::uint32_t>(ctx, host.refs);
  b.triangle_count = host.triangle_count;
  b.params = host.params;
  return b;
}

}  // namespace bvhkit
