// bvh-collapse: collapses a binary .bvh file to a 4- or 8-wide one with the SAH-optimal dynamic program.
#include <algorithm>
#include <cstdio>
#include <vector>

#include "../common/cli.hpp"
#include "../common/json.hpp"
#include "../common/timing.hpp"
#include "bvhkit/bvhkit.hpp"

using namespace bvhkit;

int main(int argc, char** argv) {
  std::string in_path, out_path, layout_arg = "wide", scene_arg;
  CollapseOptions options;
  bool json = false;
  unsigned repeat = 1;
  cli::Parser p("bvh-collapse IN.bvh -b 4|8 [--layout wide|compressed] [--leaf-size N] [-o OUT.bvh] [--json]",
                "Collapses the binary BVH of IN.bvh on the OpenCL device into a 4- or 8-wide BVH with the SAH-optimal\n"
                "dynamic program (Ylitie, Karras & Laine 2017) and reports the SAH cost before and after (raw, with\n"
                "the tree's ct and ci; reports normalise by LBVH of the same width), the nodes and the time.\n"
                "Exit codes: 0 success, 1 failure (bad file, invalid tree), 2 usage.");
  p.positional("IN.bvh", in_path);
  p.option("-b,--width", "4|8", "children per node (default 8)",
           [&](const std::string& v) { options.width = parse_uint32(v); });
  p.option("--layout", "wide|compressed", "traversal layout recorded in the output (compressed: 8 wide; default wide)",
           [&](const std::string& v) { layout_arg = v; });
  p.option("--leaf-size", "N", "most references per wide leaf, 1..32 (default: the binary tree's)",
           [&](const std::string& v) { options.max_leaf_size = parse_uint32(v); });
  bool round_to_width = false;
  p.flag("--round-leaf-cost", "count leaf triangles rounded up to a multiple of the width in the DP", round_to_width);
  p.option("--round-leaf-to", "N", "count leaf triangles rounded up to a multiple of N in the DP (4: the tracer's\n"
           "default triangle pack; default 1, no rounding)", [&](const std::string& v) { options.leaf_cost_multiple = parse_uint32(v); });
  p.option("--scene", "SCENE", "also validate the wide tree against this scene's mesh", [&](const std::string& v) { scene_arg = v; });
  p.option("--repeat", "N", "collapse N times and report the median time (default 1)",
           [&](const std::string& v) { repeat = std::max(1u, parse_uint32(v)); });
  p.option("-o,--output", "OUT.bvh", "write the wide BVH to a file", [&](const std::string& v) { out_path = v; });
  p.flag("--json", "print one JSON object instead of text", json);
  std::string device_spec;
  cli::device_options(p, device_spec);
  p.parse(argc, argv);
  if (layout_arg != "wide" && layout_arg != "compressed") p.fail("--layout must be wide or compressed");
  options.compressed = layout_arg == "compressed";
  if (options.width != 4 && options.width != 8) p.fail("--width must be 4 or 8");
  if (options.compressed && options.width != 8) p.fail("--layout compressed needs --width 8");
  if (round_to_width) options.leaf_cost_multiple = options.width;

  try {
    cli::progress("loading " + in_path);
    HostBvh binary = load_bvh(in_path);
    if (binary.width != 2) throw Error(in_path + ": already " + std::to_string(binary.width) + " wide");
    Context ctx(device_spec);
    Bvh2 device = Bvh2::from_host(ctx, binary);
    collapse(ctx, device, options);  // compiles the kernels: not timed
    std::vector<double> times;
    WideBvh wide;
    CollapseStats stats;
    for (unsigned r = 0; r < repeat; ++r) {
      cli::progress("collapsing (" + std::to_string(r + 1) + "/" + std::to_string(repeat) + ")");
      wide = collapse(ctx, device, options, &stats);
      times.push_back(stats.ms);
    }
    HostBvh out = wide.to_host();
    out.geometry_hash = binary.geometry_hash;
    std::string validation = "not checked (no --scene)";
    bool valid = true;
    if (!scene_arg.empty()) {
      std::string path;
      Scene scene = cli::load_scene_arg(scene_arg, path);
      ValidateOptions vo;
      vo.allow_duplicate_references = binary.refs.size() != binary.triangle_count;
      Validation v = validate(out, scene.mesh, vo);
      valid = v.ok;
      validation = v.ok ? "valid" : "INVALID: " + v.error;
    }
    if (!out_path.empty() && valid) save_bvh(out_path, out);
    BvhStats before = statistics(binary), after = statistics(out);
    double cost_before = sah_cost(binary, binary.params.cost), cost_after = sah_cost(out, out.params.cost);
    double ms = cli::median(times);
    if (json) {
      cli::Json j;
      j.begin_object();
      j.field("input", in_path).field("method", binary.params.method).field("width", options.width);
      j.field("layout", layout_arg).field("max_leaf_size", out.params.max_leaf_size);
      j.field("leaf_cost_multiple", options.leaf_cost_multiple).field("device", ctx.device_name());
      j.field("collapse_ms", ms).field("repeat", repeat).field("levels", stats.levels);
      j.field("sah_cost_binary", cost_before).field("sah_cost", cost_after).field("dp_cost", stats.dp_cost);
      j.field("nodes_binary", before.nodes).field("nodes", after.nodes).field("interior", after.interior);
      j.field("leaves", after.leaves).field("references", after.references).field("max_depth", after.max_depth);
      j.field("average_leaf_size", after.average_leaf_size).field("valid", validation);
      if (!out_path.empty()) j.field("output", out_path);
      j.end_object();
      std::printf("%s\n", j.str().c_str());
    } else {
      std::printf("input      %s (%s, %zu nodes, depth %u)\n", in_path.c_str(), binary.params.method.c_str(), before.nodes,
                  before.max_depth);
      std::printf("collapse   %u wide, layout %s, leaves of at most %u%s\n", options.width, layout_arg.c_str(),
                  out.params.max_leaf_size, options.leaf_cost_multiple > 1 ? (", leaf cost rounded to multiples of " + std::to_string(options.leaf_cost_multiple)).c_str() : "");
      std::printf("device     %s\n", ctx.device_name().c_str());
      std::printf("time       %.2f ms (median of %u; tree on the device to wide tree on the device, %u levels)\n", ms,
                  repeat, stats.levels);
      std::printf("SAH cost   %.2f binary -> %.2f wide (ct %.3g, ci %.3g)\n", cost_before, cost_after,
                  double(out.params.cost.ct), double(out.params.cost.ci));
      std::printf("nodes      %zu (%zu interior, %zu leaves, %.2f references per leaf), depth %u\n", after.nodes,
                  after.interior, after.leaves, after.average_leaf_size, after.max_depth);
      std::printf("validity   %s\n", validation.c_str());
      if (!out_path.empty() && valid) std::printf("written    %s\n", out_path.c_str());
    }
    return valid ? cli::ok : cli::failure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-collapse: %s\n", e.what());
    return cli::failure;
  }
}
