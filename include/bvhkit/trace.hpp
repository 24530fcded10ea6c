#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/mesh_buffer.hpp"
#include "bvhkit/types.h"

namespace bvhkit {

enum class Query {
  Closest,  ///< the nearest hit in [tmin, tmax]
  Any,      ///< occlusion: any hit in [tmin, tmax]; the id is an occluding triangle
};

/// How traversal runs; the defaults are the fastest measured on PoCL with `bvh-trace --sweep` (see README).
/// Each combination is one compile-time variant of kernels/trace/trace_bvh2.cl.
struct TraceOptions {
  enum class Layout {
    Pairs,  ///< TraversalNode: both child boxes in the parent (Aila & Laine 2009)
    Nodes,  ///< the builders' BvhNode array as it is (each child's box read from the child)
  };
  Layout layout = Layout::Pairs;
  bool nearest_first = true;        ///< visit the nearer child first (else left first)
  std::uint32_t rays_per_item = 2;  ///< rays one work-item traces in lockstep (1..8)
  bool persistent = false;          ///< finished rays' slots fetch new rays from a global counter
  std::uint32_t local_size = 32;    ///< work-group size
  std::uint32_t stack_size = 96;    ///< traversal stack entries per ray; deeper trees are an Error
};

/// A binary BVH prepared for traversal: its traversal layout and its triangles in leaf order, on the
/// device. Keeps its own copies: the Bvh2 and DeviceMesh may go away afterwards.
class Tracer {
 public:
  Tracer(Context& ctx, const Bvh2& bvh, const DeviceMesh& mesh, const TraceOptions& options = {});
  ~Tracer();
  Tracer(Tracer&&) noexcept;
  Tracer& operator=(Tracer&&) noexcept;

  /// Traces the first `count` rays of `rays` (all when count is 0) into `hits` on the device, without a
  /// round trip through the host. Invalid rays (see Ray) are misses. Throws Error when `hits` is too small
  /// or the tree is deeper than the stack.
  void trace(const Buffer<Ray>& rays, Buffer<Hit>& hits, Query query = Query::Closest, std::uint32_t count = 0);
  /// The same for host arrays (uploads, traces, downloads).
  std::vector<Hit> trace(const std::vector<Ray>& rays, Query query = Query::Closest);

  const TraceOptions& options() const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

/// The variant's kernel build options (for reports).
std::string describe(const TraceOptions& options);

}  // namespace bvhkit
