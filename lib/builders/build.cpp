// Entry point of every builder: checks options, runs the method's raw-tree builder and the leaf collapse.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "../boxes.hpp"
#include "../cl.hpp"
#include "methods.hpp"
#include "raw_tree.hpp"
#include "bvhkit/plan.hpp"

namespace bvhkit {

using detail::Primitives;

// The options every method shares, then each method's own (every row's, so that a bad value is an error
// whatever the method).
static void check_options(const BuildOptions& o) {
  if (o.max_leaf_size < 1 || o.max_leaf_size > 64)
    throw Error("build: max_leaf_size must be in 1..64, got " + std::to_string(o.max_leaf_size));
  if (!(o.cost.ct > 0) || !(o.cost.ci > 0) || !std::isfinite(o.cost.ct) || !std::isfinite(o.cost.ci))
    throw Error("build: cost constants ct and ci must be finite and positive");
  for (const detail::MethodRow& row : detail::method_table())
    if (row.check) row.check(o);
}

// Method::Auto: the options of the planned pipeline, the choice and its explanation in stats.
static BuildOptions resolve_auto(const Mesh& mesh, const BuildOptions& options, BuildStats* stats) {
  Plan plan = plan_pipeline(mesh, options.auto_rays, options.auto_viewpoints);
  BuildOptions o = plan.choice().build;
  o.max_leaf_size = options.max_leaf_size;
  o.cost = options.cost;
  o.profile = options.profile;
  o.prbvh.workload_trace_ms = plan.choice().trace_ms;  // PRBVH stops when an iteration costs more than it saves
  if (stats) {
    stats->auto_choice = plan.choice().name;
    stats->auto_width = plan.choice().width;
    stats->auto_compressed = plan.choice().compressed;
    stats->auto_explanation = plan.explanation();
  }
  return o;
}

// Method::Auto: plans on `host`, then builds the planned pipeline from `mesh` (the same geometry, on the
// host or the device); the time from `started` to the plan is added to build_ms.
template <class AnyMesh>
static Bvh2 build_planned(Context& ctx, const Mesh& host, const AnyMesh& mesh, const BuildOptions& options,
                          BuildStats* stats, std::chrono::steady_clock::time_point started) {
  BuildOptions o = resolve_auto(host, options, stats);
  double plan_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count();
  Bvh2 bvh = build(ctx, mesh, o, stats);
  if (stats) stats->build_ms += plan_ms;
  return bvh;
}

// The build from the builders' input on: the method's raw tree, the leaf collapse and the input checks; the
// time since `started` goes to build_ms.
static Bvh2 build_primitives(Context& ctx, Primitives& in, const BuildOptions& options, detail::PhaseTimer& timer,
                             BuildStats* stats, std::chrono::steady_clock::time_point started) {
  Bvh2 bvh;
  if (in.count == 0) {
    bvh.nodes = Buffer<BvhNode>(ctx, 0);
    bvh.refs = Buffer<std::uint32_t>(ctx, 0);
  } else {
    detail::RawTree raw = detail::method_row(options.method).raw_tree(ctx, in, options, timer, stats);
    bvh = detail::collapse_leaves(ctx, raw, in.count, options, timer);
    detail::throw_input_errors(raw.input_errors, "build");
  }
  ctx.finish();
  bvh.triangle_count = in.count;
  bvh.params = BuildParams{method_name(options.method), method_settings(options), options.max_leaf_size, options.cost};
  if (stats)
    stats->build_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count();
  return bvh;
}

Bvh2 build(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options, BuildStats* stats) {
  check_options(options);
  if (options.method == Method::Auto) {  // the features need the mesh on the host: its download is counted
    auto t0 = std::chrono::steady_clock::now();
    Mesh host;
    host.positions = mesh.positions.download();
    host.indices = mesh.indices.download();
    return build_planned(ctx, host, mesh, options, stats, t0);
  }
  auto t0 = std::chrono::steady_clock::now();
  detail::PhaseTimer timer(ctx, stats, options.profile);
  detail::AllocationPurpose purpose(
      ctx, "the " + method_name(options.method) + " build of " + std::to_string(mesh.triangle_count) + " triangles");
  Primitives in;
  if (mesh.triangle_count > 0) {
    in = detail::triangle_primitives(ctx, mesh);
    timer.mark("triangle boxes and bounds");
  }
  return build_primitives(ctx, in, options, timer, stats, t0);
}

Bvh2 build(Context& ctx, const std::vector<Aabb>& boxes, const BuildOptions& options, BuildStats* stats) {
  check_options(options);
  if (options.method == Method::Auto)
    throw Error("build: auto plans its pipeline from triangles; build boxes with a method (any but sbvh)");
  if (options.method == Method::Sbvh || (options.method == Method::Prbvh && options.prbvh.base == Method::Sbvh))
    throw Error("build: sbvh needs triangles (its spatial splits clip them), not boxes; every other method takes boxes");
  auto t0 = std::chrono::steady_clock::now();
  detail::PhaseTimer timer(ctx, stats, options.profile);
  detail::AllocationPurpose purpose(
      ctx, "the " + method_name(options.method) + " build of " + std::to_string(boxes.size()) + " boxes");
  Primitives in = detail::box_primitives(ctx, boxes);
  timer.mark("boxes uploaded, centre bounds");
  return build_primitives(ctx, in, options, timer, stats, t0);
}

Bvh2 build(Context& ctx, const Mesh& mesh, const BuildOptions& options, BuildStats* stats) {
  check_options(options);
  auto t0 = std::chrono::steady_clock::now();
  if (options.method == Method::Auto) return build_planned(ctx, mesh, mesh, options, stats, t0);
  DeviceMesh device_mesh = detail::mesh_in_place(ctx, mesh);  // lives only as long as this build
  // The device may read the caller's memory until the queue drains: drained even when the build throws.
  struct Drain {
    Context& ctx;
    ~Drain() {
      try {
        ctx.finish();
      } catch (...) {
      }
    }
  } drain{ctx};
  if (stats) {
    stats->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (options.profile) stats->phases.emplace_back("upload", stats->build_ms);
  }
  return build(ctx, device_mesh, options, stats);
}

void warm_up(Context& ctx, const BuildOptions& options) {
  // A 64x64 grid of quads in the xz plane with a bump: big enough that every kernel runs on a full grid.
  Mesh m;
  const int g = 64;
  for (int z = 0; z <= g; ++z)
    for (int x = 0; x <= g; ++x) m.positions.insert(m.positions.end(), {float(x), float((x * z) % 7), float(z)});
  for (int z = 0; z < g; ++z)
    for (int x = 0; x < g; ++x) {
      std::uint32_t a = z * (g + 1) + x, b = a + 1, c = a + g + 1, d = c + 1;
      m.indices.insert(m.indices.end(), {a, b, c, b, d, c});
    }
  BuildOptions o = options;
  o.profile = false;
  build(ctx, m, o);
}

}  // namespace bvhkit
