// Entry point of every builder: checks options, runs the method's raw-tree builder and the leaf collapse.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "../cl.hpp"
#include "raw_tree.hpp"
#include "bvhkit/plan.hpp"

namespace bvhkit {

std::vector<Method> all_methods() {
  return {Method::Lbvh, Method::Hlbvh, Method::Atrbvh, Method::Ploc, Method::Hploc, Method::Sah, Method::Sbvh, Method::Prbvh};
}

Method parse_method(const std::string& name) {
  if (name == "auto") return Method::Auto;
  std::string valid;
  for (Method m : all_methods()) {
    if (name == method_name(m)) return m;
    valid += (valid.empty() ? "" : ", ") + method_name(m);
  }
  throw Error("unknown build method '" + name + "' (valid: " + valid + ")");
}

std::string method_name(Method m) {
  switch (m) {
    case Method::Lbvh: return "lbvh";
    case Method::Hlbvh: return "hlbvh";
    case Method::Atrbvh: return "atrbvh";
    case Method::Ploc: return "ploc";
    case Method::Hploc: return "hploc";
    case Method::Sah: return "sah";
    case Method::Sbvh: return "sbvh";
    case Method::Prbvh: return "prbvh";
    case Method::Auto: return "auto";
  }
  return "unknown";
}

std::string method_settings(const BuildOptions& o) {
  switch (o.method) {
    case Method::Lbvh:
    case Method::Sah: return "";
    case Method::Auto: {
      char rays[32];
      std::snprintf(rays, sizeof rays, "%g", o.auto_rays);
      return std::string("rays=") + rays + " viewpoints=" + std::to_string(o.auto_viewpoints.size());
    }
    case Method::Hlbvh: return "top_bits=" + std::to_string(o.hlbvh.top_bits);
    case Method::Atrbvh:
      return "treelet=" + std::to_string(o.atrbvh.treelet) + " iterations=" + std::to_string(o.atrbvh.iterations);
    case Method::Ploc:
      return "radius=" + std::to_string(o.ploc.radius) + " adaptive=" + (o.ploc.adaptive ? "yes" : "no") +
             " tail=" + std::to_string(o.ploc.tail);
    case Method::Hploc:
      return "radius=" + std::to_string(o.hploc.radius) + " max_clusters=" + std::to_string(o.hploc.max_clusters);
    case Method::Sbvh: {
      char alpha[32];
      std::snprintf(alpha, sizeof alpha, "%g", double(o.sbvh.alpha));
      return "bins=" + std::to_string(o.sbvh.bins) + " alpha=" + alpha + " max_depth=" + std::to_string(o.sbvh.max_depth);
    }
    case Method::Prbvh: {
      BuildOptions base = o;
      base.method = o.prbvh.base;
      std::string inner = method_settings(base);
      char threshold[64];
      if (o.prbvh.workload_trace_ms > 0)
        std::snprintf(threshold, sizeof threshold, "workload_trace_ms=%g", o.prbvh.workload_trace_ms);
      else
        std::snprintf(threshold, sizeof threshold, "threshold=%g", double(o.prbvh.threshold));
      return "base=" + method_name(o.prbvh.base) + (inner.empty() ? "" : " (" + inner + ")") +
             " iterations=" + std::to_string(o.prbvh.iterations) + " stride=" + std::to_string(o.prbvh.stride) +
             " " + threshold +
             (o.prbvh.anneal ? " anneal=yes tmax=" + std::to_string(o.prbvh.tmax) +
                                   " frequency=" + std::to_string(o.prbvh.frequency) + " seed=" + std::to_string(o.prbvh.seed)
                             : "");
    }
  }
  return "";
}

static void check_options(const BuildOptions& o) {
  if (o.max_leaf_size < 1 || o.max_leaf_size > 64)
    throw Error("build: max_leaf_size must be in 1..64, got " + std::to_string(o.max_leaf_size));
  if (!(o.cost.ct > 0) || !(o.cost.ci > 0) || !std::isfinite(o.cost.ct) || !std::isfinite(o.cost.ci))
    throw Error("build: cost constants ct and ci must be finite and positive");
  if (o.hlbvh.top_bits < 6 || o.hlbvh.top_bits > 15)
    throw Error("build: hlbvh.top_bits must be in 6..15, got " + std::to_string(o.hlbvh.top_bits));
  if (o.atrbvh.treelet < 3 || o.atrbvh.treelet > 16)
    throw Error("build: atrbvh.treelet must be in 3..16, got " + std::to_string(o.atrbvh.treelet));
  if (o.ploc.radius < 1 || o.ploc.radius > 256)
    throw Error("build: ploc.radius must be in 1..256, got " + std::to_string(o.ploc.radius));
  if (o.hploc.radius < 1 || o.hploc.radius > 32)
    throw Error("build: hploc.radius must be in 1..32, got " + std::to_string(o.hploc.radius));
  if (o.prbvh.base == Method::Prbvh || o.prbvh.base == Method::Auto)
    throw Error("build: prbvh.base must be a builder (not prbvh or auto)");
  if (o.method == Method::Auto && (!(o.auto_rays > 0) || !std::isfinite(o.auto_rays)))
    throw Error("build: auto_rays must be positive and finite");
  if (o.prbvh.stride < 1 || o.prbvh.stride > 64)
    throw Error("build: prbvh.stride must be in 1..64, got " + std::to_string(o.prbvh.stride));
  if (o.prbvh.anneal && (!(o.prbvh.tmax >= 0) || !std::isfinite(o.prbvh.tmax) || o.prbvh.frequency < 2 ||
                         o.prbvh.iterations < 1))
    throw Error("build: prbvh annealing needs tmax >= 0, frequency >= 2 and iterations >= 1");
  if (!(o.prbvh.threshold >= 0) || !std::isfinite(o.prbvh.threshold))
    throw Error("build: prbvh.threshold must be finite and not negative");
  if (!(o.prbvh.workload_trace_ms >= 0) || !std::isfinite(o.prbvh.workload_trace_ms))
    throw Error("build: prbvh.workload_trace_ms must be finite and not negative");
  if (!(o.prbvh.iteration_us_per_triangle > 0) || !std::isfinite(o.prbvh.iteration_us_per_triangle))
    throw Error("build: prbvh.iteration_us_per_triangle must be finite and positive");
  if (o.sbvh.bins < 2 || o.sbvh.bins > 256)
    throw Error("build: sbvh.bins must be in 2..256, got " + std::to_string(o.sbvh.bins));
  if (!(o.sbvh.alpha >= 0) || !std::isfinite(o.sbvh.alpha)) throw Error("build: sbvh.alpha must be finite and not negative");
  if (o.hploc.max_clusters < 2 || o.hploc.max_clusters > 32)
    throw Error("build: hploc.max_clusters must be in 2..32, got " + std::to_string(o.hploc.max_clusters));
}

// The method's binary tree before the shared leaf collapse.
static detail::RawTree raw_tree(Context& ctx, const DeviceMesh& mesh, const BuildOptions& o, detail::PhaseTimer& timer,
                                BuildStats* stats) {
  switch (o.method) {
    case Method::Lbvh: return detail::lbvh(ctx, mesh, o, timer);
    case Method::Hlbvh: return detail::hlbvh(ctx, mesh, o, timer);
    case Method::Atrbvh: return detail::atrbvh(ctx, mesh, o, timer);
    case Method::Ploc: return detail::ploc(ctx, mesh, o, timer);
    case Method::Hploc: return detail::hploc(ctx, mesh, o, timer);
    case Method::Sah: return detail::sah(ctx, mesh, o, timer);
    case Method::Sbvh: return detail::sbvh(ctx, mesh, o, timer, stats);
    case Method::Prbvh: {
      BuildOptions base = o;
      base.method = o.prbvh.base;
      detail::RawTree t = raw_tree(ctx, mesh, base, timer, stats);
      detail::prbvh(ctx, o, t, timer, stats);
      return t;
    }
    case Method::Auto: break;  // resolved by build() before this
  }
  throw Error("build: unknown method");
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
  Bvh2 bvh;
  if (mesh.triangle_count == 0) {
    bvh.nodes = Buffer<BvhNode>(ctx, 0);
    bvh.refs = Buffer<std::uint32_t>(ctx, 0);
  } else {
    detail::RawTree raw = raw_tree(ctx, mesh, options, timer, stats);
    bvh = detail::collapse_leaves(ctx, raw, mesh.triangle_count, options, timer);
    detail::throw_input_errors(raw.input_errors);
  }
  ctx.finish();
  bvh.triangle_count = mesh.triangle_count;
  bvh.params = BuildParams{method_name(options.method), method_settings(options), options.max_leaf_size, options.cost};
  if (stats) stats->build_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return bvh;
}

Bvh2 build(Context& ctx, const Mesh& mesh, const BuildOptions& options, BuildStats* stats) {
  check_options(options);
  auto t0 = std::chrono::steady_clock::now();
  if (options.method == Method::Auto) return build_planned(ctx, mesh, mesh, options, stats, t0);
  DeviceMesh device_mesh(ctx, mesh);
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
