#include "bvhkit/bvh.hpp"

#include <string>
#include <utility>

#include "bvhkit/error.hpp"
#include "bvhkit/validate.hpp"

namespace bvhkit {

namespace {
// The host copy and the device copy of a tree of either kind (Bvh2 or WideBvh share the fields).
template <class Tree>
HostBvh download(const Tree& t, std::uint32_t width, bool compressed) {
  HostBvh h;
  h.width = width;
  h.compressed = compressed;
  h.nodes = t.nodes.download();
  h.refs = t.refs.download();
  h.triangle_count = t.triangle_count;
  h.params = t.params;
  return h;
}
template <class Tree>
Tree upload(Context& ctx, const HostBvh& host) {
  Tree t;
  t.nodes = Buffer<BvhNode>(ctx, host.nodes);
  t.refs = Buffer<std::uint32_t>(ctx, host.refs);
  t.triangle_count = host.triangle_count;
  t.params = host.params;
  return t;
}
}  // namespace

HostBvh Bvh2::to_host() const { return download(*this, 2, false); }

namespace {
// No kernel ever sees a tree that could make it loop or read out of bounds (a cycle, a shared child, ...).
void refuse_bad_structure(const char* who, const HostBvh& host) {
  if (Validation v = validate_structure(host); !v) throw Error(std::string(who) + ": invalid tree: " + v.error);
}
}  // namespace

Bvh2 Bvh2::from_host(Context& ctx, const HostBvh& host) {
  if (host.width != 2)
    throw Error("Bvh2::from_host: a tree of width " + std::to_string(host.width) + " is not binary (use WideBvh)");
  refuse_bad_structure("Bvh2::from_host", host);
  return upload<Bvh2>(ctx, host);
}

HostBvh WideBvh::to_host() const { return download(*this, width, compressed); }

WideBvh WideBvh::from_host(Context& ctx, const HostBvh& host) {
  if (host.width != 4 && host.width != 8)
    throw Error("WideBvh::from_host: a tree of width " + std::to_string(host.width) + " (4 or 8 expected)");
  refuse_bad_structure("WideBvh::from_host", host);
  WideBvh b = upload<WideBvh>(ctx, host);
  b.width = host.width;
  b.compressed = host.compressed;
  return b;
}

}  // namespace bvhkit
