#include "bvhkit/bvh.hpp"

#include <string>
#include <utility>

#include "bvhkit/error.hpp"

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
  if (host.width != 2)
    throw Error("Bvh2::from_host: a tree of width " + std::to_string(host.width) + " is not binary (use WideBvh)");
  Bvh2 b;
  b.nodes = Buffer<BvhNode>(ctx, host.nodes);
  b.refs = Buffer<std::uint32_t>(ctx, host.refs);
  b.triangle_count = host.triangle_count;
  b.params = host.params;
  return b;
}

HostBvh WideBvh::to_host() const {
  HostBvh h;
  h.width = width;
  h.compressed = compressed;
  h.nodes = nodes.download();
  h.refs = refs.download();
  h.triangle_count = triangle_count;
  h.params = params;
  return h;
}

WideBvh WideBvh::from_host(Context& ctx, const HostBvh& host) {
  if (host.width != 4 && host.width != 8)
    throw Error("WideBvh::from_host: a tree of width " + std::to_string(host.width) + " (4 or 8 expected)");
  WideBvh b;
  b.width = host.width;
  b.compressed = host.compressed;
  b.nodes = Buffer<BvhNode>(ctx, host.nodes);
  b.refs = Buffer<std::uint32_t>(ctx, host.refs);
  b.triangle_count = host.triangle_count;
  b.params = host.params;
  return b;
}

}  // namespace bvhkit
