// The one registration point of the build methods: each row holds a method's name, its one-line summary,
// its settings string, its option checks, its raw-tree builder and the tools' options for it. all_methods,
// parse_method, method_name, method_settings, build()'s checks and dispatch, bvh-build's options and help
// and the scene tests all read this table. A new method is its host and kernel files, its options in
// build.hpp and one row here (and, for -m auto, its row in plan.cpp's fitted model).
#include <cmath>
#include <cstdio>

#include "../cl.hpp"
#include "bvhkit/parse.hpp"
#include "methods.hpp"
#include "raw_tree.hpp"

namespace bvhkit {

namespace {

std::string g(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
void in_range(unsigned v, unsigned lo, unsigned hi, const char* what) {
  if (v < lo || v > hi)
    throw Error(std::string("build: ") + what + " must be in " + std::to_string(lo) + ".." + std::to_string(hi) +
                ", got " + std::to_string(v));
}

detail::RawTree prbvh_tree(Context& ctx, detail::Primitives& in, const BuildOptions& o, detail::PhaseTimer& timer,
                           BuildStats* stats) {
  BuildOptions base = o;
  base.method = o.prbvh.base;
  detail::RawTree t = detail::method_row(base.method).raw_tree(ctx, in, base, timer, stats);
  detail::prbvh(ctx, o, t, timer, stats);
  return t;
}

std::vector<detail::MethodRow> make_table() {
  using O = BuildOptions;
  using S = const std::string&;
  std::vector<detail::MethodRow> t;
  t.push_back({Method::Lbvh, "lbvh", "Karras: Morton codes, radix sort, binary radix tree (fastest, lowest quality)",
               [](const O&) { return std::string(); }, nullptr,
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) {
                 detail::RawTree t = detail::lbvh(c, m, o, tm);
                 t.leaves_in_order = true;
                 return t;
               },
               {}});
  t.push_back({Method::Hlbvh, "hlbvh", "Garanzha et al.: LBVH below Morton-grid clusters, binned SAH above them",
               [](const O& o) { return "top_bits=" + std::to_string(o.hlbvh.top_bits); },
               [](const O& o) { in_range(o.hlbvh.top_bits, 6, 15, "hlbvh.top_bits"); },
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) { return detail::hlbvh(c, m, o, tm); },
               {{"--top-bits", "B", "Morton bits that make a cluster, 6..15 (default 15)", [](O& o, S v) { o.hlbvh.top_bits = parse_uint32(v); }}}});
  t.push_back({Method::Atrbvh, "atrbvh", "Domingues & Pedrini: the LBVH optimised by agglomerative treelet restructuring",
               [](const O& o) { return "treelet=" + std::to_string(o.atrbvh.treelet) + " iterations=" + std::to_string(o.atrbvh.iterations); },
               [](const O& o) { in_range(o.atrbvh.treelet, 3, 16, "atrbvh.treelet"); },
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) { return detail::atrbvh(c, m, o, tm); },
               {{"--treelet", "N", "leaves of a treelet, 3..16 (default 9)", [](O& o, S v) { o.atrbvh.treelet = parse_uint32(v); }},
                {"--iterations", "N", "restructuring passes (default 20; those past the scene's size are skipped)",
                 [](O& o, S v) { o.atrbvh.iterations = parse_uint32(v); }}}});
  t.push_back({Method::Ploc, "ploc", "Meister & Bittner: parallel locally-ordered clustering (PLOC++)",
               [](const O& o) {
                 return "radius=" + std::to_string(o.ploc.radius) + " adaptive=" + (o.ploc.adaptive ? "yes" : "no") +
                        " tail=" + std::to_string(o.ploc.tail);
               },
               [](const O& o) { in_range(o.ploc.radius, 1, 256, "ploc.radius"); },
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) { return detail::ploc(c, m, o, tm); },
               {{"--radius", "R", "neighbours searched on each side, 1..256 (default 8)", [](O& o, S v) { o.ploc.radius = parse_uint32(v); }},
                {"--fixed-radius", "", "keep the radius (default: double it each time the clusters quarter, up to 4x)",
                 [](O& o, S) { o.ploc.adaptive = false; }},
                {"--tail", "N", "merge the last N clusters in one work-group, 0 = never (default 4096)",
                 [](O& o, S v) { o.ploc.tail = parse_uint32(v); }}}});
  t.push_back({Method::Hploc, "hploc", "Benthin et al.: hierarchical PLOC in one bottom-up pass over the LBVH",
               [](const O& o) { return "radius=" + std::to_string(o.hploc.radius) + " max_clusters=" + std::to_string(o.hploc.max_clusters); },
               [](const O& o) {
                 in_range(o.hploc.radius, 1, 32, "hploc.radius");
                 in_range(o.hploc.max_clusters, 2, 32, "hploc.max_clusters");
               },
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) { return detail::hploc(c, m, o, tm); },
               {{"--hploc-radius", "R", "neighbours searched on each side in a cluster list, 1..32 (default 16)",
                 [](O& o, S v) { o.hploc.radius = parse_uint32(v); }},
                {"--max-clusters", "N", "clusters a subtree hands up, 2..32 (default 32)", [](O& o, S v) { o.hploc.max_clusters = parse_uint32(v); }}}});
  t.push_back({Method::Sah, "sah", "top-down full-sweep SAH, data-parallel per level",
               [](const O&) { return std::string(); }, nullptr,
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats*) { return detail::sah(c, m, o, tm); },
               {}});
  t.push_back({Method::Sbvh, "sbvh", "Stich et al.: the full-sweep SAH with spatial splits (references clipped)",
               [](const O& o) {
                 return "bins=" + std::to_string(o.sbvh.bins) + " bins_per_ref=" + std::to_string(o.sbvh.bins_per_reference) + " alpha=" + g(o.sbvh.alpha) + " max_depth=" + std::to_string(o.sbvh.max_depth) + " spatial_bias=" + g(o.sbvh.spatial_bias);
               },
               [](const O& o) {
                 in_range(o.sbvh.bins, 2, 256, "sbvh.bins");
                 in_range(o.sbvh.bins_per_reference, 0, 64, "sbvh.bins_per_reference");
                 if (!(o.sbvh.alpha >= 0) || !std::isfinite(o.sbvh.alpha)) throw Error("build: sbvh.alpha must be finite and not negative");
                 if (!(o.sbvh.spatial_bias >= 0.5f && o.sbvh.spatial_bias <= 2.0f))
                   throw Error("build: sbvh.spatial_bias must be in 0.5..2");
               },
               [](Context& c, detail::Primitives& m, const O& o, detail::PhaseTimer& tm, BuildStats* st) { return detail::sbvh(c, m, o, tm, st); },
               {{"--bins", "K", "spatial split bins per axis, 2..256 (default 128)", [](O& o, S v) { o.sbvh.bins = parse_uint32(v); }},
                {"--bins-per-ref", "N", "spatial split bins per reference of a node, at most --bins; 0 = always --bins (default 2)",
                 [](O& o, S v) { o.sbvh.bins_per_reference = parse_uint32(v); }},
                {"--alpha", "A", "try spatial splits where object children overlap by > A * root area (default 1e-5)",
                 [](O& o, S v) { o.sbvh.alpha = parse_float(v); }},
                {"--spatial-bias", "B", "take a spatial split whose cost is below B x the object split's, 0.5..2 (default 1.05)",
                 [](O& o, S v) { o.sbvh.spatial_bias = parse_float(v); }},
                {"--max-depth", "D", "spatial splits only above depth D, 0 = none (default 48)", [](O& o, S v) { o.sbvh.max_depth = parse_uint32(v); }},
                {"--subtree", "N", "nodes of at most N references build their whole subtree in one work-item (the same tree); 0 = on CPU devices triangles / (2 compute units) within 4096..65536, elsewhere never (default), 1 = never",
                 [](O& o, S v) { o.sbvh.subtree_size = parse_uint32(v); }}}});
  t.push_back({Method::Prbvh, "prbvh", "Meister & Bittner: insertion-based optimisation of any builder's tree",
               [](const O& o) {
                 BuildOptions base = o;
                 base.method = o.prbvh.base;
                 std::string inner = method_settings(base);
                 std::string threshold = o.prbvh.workload_trace_ms > 0 ? "workload_trace_ms=" + g(o.prbvh.workload_trace_ms)
                                                                        : "threshold=" + g(o.prbvh.threshold);
                 return "base=" + method_name(o.prbvh.base) + (inner.empty() ? "" : " (" + inner + ")") +
                        " iterations=" + std::to_string(o.prbvh.iterations) + " stride=" + std::to_string(o.prbvh.stride) + " " +
                        threshold +
                        (o.prbvh.anneal ? " anneal=yes tmax=" + std::to_string(o.prbvh.tmax) +
                                              " frequency=" + std::to_string(o.prbvh.frequency) + " seed=" + std::to_string(o.prbvh.seed)
                                        : "");
               },
               [](const O& o) {
                 if (o.prbvh.base == Method::Prbvh || o.prbvh.base == Method::Auto)
                   throw Error("build: prbvh.base must be a builder (not prbvh or auto)");
                 in_range(o.prbvh.stride, 1, 64, "prbvh.stride");
                 if (o.prbvh.anneal && (!(o.prbvh.tmax >= 0) || !std::isfinite(o.prbvh.tmax) || o.prbvh.frequency < 2 ||
                                        o.prbvh.iterations < 1))
                   throw Error("build: prbvh annealing needs tmax >= 0, frequency >= 2 and iterations >= 1");
                 if (!(o.prbvh.threshold >= 0) || !std::isfinite(o.prbvh.threshold))
                   throw Error("build: prbvh.threshold must be finite and not negative");
                 if (!(o.prbvh.workload_trace_ms >= 0) || !std::isfinite(o.prbvh.workload_trace_ms))
                   throw Error("build: prbvh.workload_trace_ms must be finite and not negative");
                 if (!(o.prbvh.iteration_us_per_triangle > 0) || !std::isfinite(o.prbvh.iteration_us_per_triangle))
                   throw Error("build: prbvh.iteration_us_per_triangle must be finite and positive");
               },
               prbvh_tree,
               {{"--base", "METHOD", "the builder whose tree is optimised (default lbvh)", [](O& o, S v) { o.prbvh.base = parse_method(v); }},
                {"--prbvh-iterations", "N", "iterations at most (default 200)", [](O& o, S v) { o.prbvh.iterations = parse_uint32(v); }},
                {"--stride", "M", "first candidate stride, halved as gains fade, 1..64 (default 16)", [](O& o, S v) { o.prbvh.stride = parse_uint32(v); }},
                {"--threshold", "X", "relative improvement under which gains count as faded (default 1e-3)",
                 [](O& o, S v) { o.prbvh.threshold = parse_float(v); }},
                {"--anneal", "", "simulated annealing (PRBVH^A), all --prbvh-iterations, the best tree kept", [](O& o, S) { o.prbvh.anneal = true; }},
                {"--tmax", "T", "--anneal: top temperature relative to the root's area (default 1e-3)", [](O& o, S v) { o.prbvh.tmax = parse_float(v); }},
                {"--freq", "F", "--anneal: iterations per temperature period (default 50)", [](O& o, S v) { o.prbvh.frequency = parse_uint32(v); }},
                {"--seed", "S", "--anneal: random seed (default 1)", [](O& o, S v) { o.prbvh.seed = parse_uint32(v); }}}});
  t.push_back({Method::Auto, "auto", "the adaptive pipeline: builder, optimiser, width and layout planned for the workload",
               [](const O& o) { return "rays=" + g(o.auto_rays) + " viewpoints=" + std::to_string(o.auto_viewpoints.size()); },
               [](const O& o) {
                 if (o.method == Method::Auto && (!(o.auto_rays > 0) || !std::isfinite(o.auto_rays)))
                   throw Error("build: auto_rays must be positive and finite");
               },
               nullptr,  // resolved by build() into a planned method
               {{"--rays", "N", "the rays the tree is for, which the choice weighs against build time (default 1e8)",
                 [](O& o, S v) { o.auto_rays = parse_float(v); }}}});
  return t;
}

}  // namespace

const std::vector<detail::MethodRow>& detail::method_table() {
  static const std::vector<MethodRow> table = make_table();
  return table;
}

const detail::MethodRow& detail::method_row(Method m) {
  for (const MethodRow& row : method_table())
    if (row.method == m) return row;
  throw Error("build: unknown method");
}

std::vector<Method> all_methods() {
  std::vector<Method> out;
  for (const auto& row : detail::method_table())
    if (row.method != Method::Auto) out.push_back(row.method);
  return out;
}

Method parse_method(const std::string& name) {
  std::string valid;
  for (const auto& row : detail::method_table()) {
    if (name == row.name) return row.method;
    valid += (valid.empty() ? "" : ", ") + std::string(row.name);
  }
  throw Error("unknown build method '" + name + "' (valid: " + valid + ")");
}

std::string method_name(Method m) {
  for (const auto& row : detail::method_table())
    if (row.method == m) return row.name;
  return "unknown";
}

std::string method_settings(const BuildOptions& o) { return detail::method_row(o.method).settings(o); }

std::vector<MethodInfo> method_info() {
  std::vector<MethodInfo> out;
  for (const auto& row : detail::method_table()) out.push_back({row.method, row.name, row.summary, row.options});
  return out;
}

}  // namespace bvhkit
