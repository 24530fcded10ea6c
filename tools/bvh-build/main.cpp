// bvh-build: builds a BVH of a scene, reports its time and quality, optionally next to Embree's builders.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <thread>

#include "../common/cli.hpp"
#include "../common/json.hpp"
#include "../common/timing.hpp"
#include "../embree/embree_reference.hpp"
#include "procedural.hpp"
#include "bvhkit/bvhkit.hpp"

using namespace bvhkit;

namespace {

struct EmbreeRow {
  std::string quality;
  double commit_ms, fastest_commit_ms, sah_cost;
};

// --refit-test's motion: the mesh twisted about the vertical axis through its centre, by up to 0.3 radians
// at the top (as an animated object bends), so every vertex but those at the bottom moves.
Mesh twisted(const Mesh& m) {
  float lo[3], hi[3];
  scenes::bounds(m, lo, hi);
  const double cx = 0.5 * (lo[0] + hi[0]), cz = 0.5 * (lo[2] + hi[2]), height = std::max(hi[1] - lo[1], 1e-30f);
  Mesh out = m;
  for (std::size_t v = 0; v < out.vertex_count(); ++v) {
    float* p = &out.positions[3 * v];
    double a = 0.3 * (p[1] - lo[1]) / height, x = p[0] - cx, z = p[2] - cz;
    p[0] = float(cx + std::cos(a) * x - std::sin(a) * z);
    p[2] = float(cz + std::sin(a) * x + std::cos(a) * z);
  }
  return out;
}

struct RefitTest {
  double refit_ms = 0, rebuild_ms = 0, refit_cost = 0, rebuilt_cost = 0;
  bool valid = false;
};

}  // namespace

int main(int argc, char** argv) {
  std::string scene_arg, out_path, method_arg = "lbvh";
  BuildOptions options;
  bool json = false, vs_embree = false, profile = false, refit_test = false;
  unsigned repeat = 1;
  cli::Parser p("bvh-build SCENE [-m METHOD] [--leaf-size N] [--ct X --ci Y] [-o OUT.bvh] [--json] [--vs-embree]",
                "Builds a binary BVH of SCENE (a .gltf/.glb path, a name in the shared scene folder, or grid:N for a\n"
                "procedural N x N grid of 2 N^2 triangles) on the OpenCL\n"
                "device and reports build time (mesh on the host to BVH on the device, compilation excluded), SAH\n"
                "cost, and the tree's shape. Exit codes: 0 success, 1 failure (bad input, invalid tree), 2 usage.");
  p.positional("SCENE", scene_arg);
  std::string methods_help = "build method (default lbvh):";
  for (const MethodInfo& m : method_info()) methods_help += "\n    " + m.name + std::string(8 - std::min<std::size_t>(7, m.name.size()), ' ') + m.summary;
  p.option("-m,--method", "METHOD", methods_help, [&](const std::string& v) {
    parse_method(v);  // an unknown name is a usage error, as an unknown --base is
    method_arg = v;
  });
  p.option("--leaf-size", "N", "maximum references per leaf, 1..64 (default 8)",
           [&](const std::string& v) { options.max_leaf_size = parse_uint32(v); });
  p.option("--ct", "X", "SAH traversal cost (default 3)", [&](const std::string& v) { options.cost.ct = parse_float(v); });
  p.option("--ci", "Y", "SAH intersection cost (default 2)", [&](const std::string& v) { options.cost.ci = parse_float(v); });
  // each method's own options, from the registration table
  for (const MethodInfo& m : method_info())
    for (const MethodOption& o : m.options) {
      const std::string help = m.name + ": " + o.help;
      if (o.arg.empty())
        p.action(o.names, help, [&options, set = o.set] { set(options, ""); });
      else
        p.option(o.names, o.arg, help, [&options, set = o.set](const std::string& v) { set(options, v); });
    }
  std::uint32_t spp = 0;
  p.option("--spp", "N", "auto: plan for a path-traced render of each camera at 1024x768, N samples per pixel\n"
           "(bvh-trace --render's other defaults; instead of --rays)", [&](const std::string& v) { spp = parse_uint32(v); });
  p.option("-o,--output", "OUT.bvh", "write the BVH to a file", [&](const std::string& v) { out_path = v; });
  p.option("--repeat", "N", "build N times and report the median time (default 1)",
           [&](const std::string& v) { repeat = std::max(1u, parse_uint32(v)); });
  p.flag("--profile", "time each build phase (waits after each)", profile);
  p.flag("--vs-embree", "also time Embree's rtcCommitScene (low, medium, high) and score its rtcBuildBVH trees", vs_embree);
  p.flag("--json", "print one JSON object instead of text", json);
  p.flag("--refit-test", "also refit the tree to the mesh twisted about its vertical axis: refit time (the moved\n"
         "vertices' upload included) and SAH cost against a rebuild's", refit_test);
  std::string device_spec;
  cli::device_options(p, device_spec);
  p.parse(argc, argv);

  try {
    options.method = parse_method(method_arg);
    options.prbvh.on_iteration = [](std::uint32_t i, double cost) {
      if (i % 10 == 0) cli::progress("prbvh iteration " + std::to_string(i) + ": raw-tree cost " + std::to_string(cost));
    };
    options.profile = profile;
    std::string path;
    cli::progress("loading " + scene_arg);
    const double t_load = cli::now_ms();
    Scene scene = cli::load_scene_arg(scene_arg, path);
    const double load_ms = cli::now_ms() - t_load;
    for (const Camera& c : scene.cameras) options.auto_viewpoints.push_back(c.position);  // where the rays start
    if (spp > 0) {
      RenderOptions render;
      render.samples = spp;
      options.auto_rays = render_ray_budget(render) * double(std::max<std::size_t>(1, scene.cameras.size()));
    }

    Context ctx(device_spec);
    warm_up(ctx, options);
    double compile_ms = ctx.compile_ms();
    std::vector<double> times;
    std::size_t peak_bytes = 0;  // device memory live during a build (the mesh on the device included)
    std::vector<std::pair<std::string, double>> phases;  // the fastest of the repeats: robust to noisy machines
    const embree::Quality qualities[] = {embree::Quality::Low, embree::Quality::Medium, embree::Quality::High};
    std::vector<double> commit[3];
    std::unique_ptr<embree::Device> embree_device;
    if (vs_embree) embree_device = std::make_unique<embree::Device>();
    Bvh2 bvh;
    BuildStats optimizer;  // the last build's optimizer figures
    // With Embree in the same process, its worker threads spin for a while after each commit and would
    // slow whatever runs next on the 2 cores: every timed build, ours and Embree's, starts after a pause.
    auto settle = [&] {
      if (vs_embree) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    };
    for (unsigned r = 0; r < repeat; ++r) {
      if (repeat > 1 || vs_embree) cli::progress("build " + std::to_string(r + 1) + " of " + std::to_string(repeat));
      BuildStats stats;
      settle();
      bvh = Bvh2{};  // the previous result's buffers are not part of this build's memory
      ctx.reset_peak_memory();
      std::size_t before = ctx.memory_use().in_use;
      bvh = build(ctx, scene.mesh, options, &stats);
      peak_bytes = std::max(peak_bytes, ctx.memory_use().peak - before);
      times.push_back(stats.build_ms);
      optimizer = stats;
      phases.resize(stats.phases.size(), {"", INFINITY});
      for (std::size_t k = 0; k < stats.phases.size(); ++k)
        phases[k] = {stats.phases[k].first, std::min(phases[k].second, stats.phases[k].second)};
      // Embree's builds interleaved with ours, so drift in the machine's speed affects both alike.
      for (int q = 0; vs_embree && q < 3; ++q) {
        settle();
        commit[q].push_back(embree::commit_ms(*embree_device, scene.mesh, qualities[q]));
      }
    }
    double first_ms = times.front();
    double build_ms = cli::median(times);
    double fastest_ms = *std::min_element(times.begin(), times.end());
    HostBvh host = bvh.to_host();
    ValidateOptions validation;
    validation.allow_duplicate_references = host.refs.size() != host.triangle_count;  // spatial splits
    Validation valid = validate(host, scene.mesh, validation);
    double cost = sah_cost(host, options.cost);
    BvhStats shape = statistics(host);
    if (!out_path.empty() && valid.ok) save_bvh(out_path, host, scene.mesh);  // an invalid tree is never written

    RefitTest refit_figures;
    if (refit_test) {
      cli::progress("refit test");
      const Mesh moved = twisted(scene.mesh);
      std::vector<double> refits;
      Bvh2 refitted;
      for (unsigned r = 0; r < std::max(repeat, 3u); ++r) {
        refitted = Bvh2::from_host(ctx, host);
        ctx.finish();
        const double t0 = cli::now_ms();
        refit(ctx, refitted, moved);
        ctx.finish();
        refits.push_back(cli::now_ms() - t0);
      }
      refit_figures.refit_ms = cli::median(refits);
      HostBvh after = refitted.to_host();
      refit_figures.valid = validate(after, moved, validation).ok;
      refit_figures.refit_cost = sah_cost(after, options.cost);
      BuildStats rebuilt;
      refit_figures.rebuilt_cost = sah_cost(build(ctx, moved, options, &rebuilt).to_host(), options.cost);
      refit_figures.rebuild_ms = rebuilt.build_ms;
    }

    std::vector<EmbreeRow> embree_rows;
    for (int q = 0; vs_embree && q < 3; ++q) {
      HostBvh tree = embree::build_bvh(*embree_device, scene.mesh, qualities[q], options.max_leaf_size, options.cost);
      embree_rows.push_back({embree::quality_name(qualities[q]), cli::median(commit[q]),
                             *std::min_element(commit[q].begin(), commit[q].end()), sah_cost(tree, options.cost)});
    }

    if (json) {
      cli::Json j;
      j.begin_object();
      j.field("method", method_name(options.method)).field("settings", method_settings(options)).field("scene", path).field("triangles", scene.mesh.triangle_count());
      j.field("references", host.refs.size()).field("build_ms", build_ms).field("first_build_ms", first_ms);
      j.field("fastest_build_ms", fastest_ms);
      if (options.method == Method::Auto)
        j.field("auto_choice", optimizer.auto_choice).field("auto_width", optimizer.auto_width)
            .field("auto_compressed", optimizer.auto_compressed).field("auto_explanation", optimizer.auto_explanation);
      if (optimizer.references)
        j.field("spatial_splits", optimizer.spatial_splits).field("spatial_axes_skipped", optimizer.spatial_axes_skipped);
      if (!optimizer.optimizer_stop.empty())
        j.field("optimizer_iterations", optimizer.optimizer_iterations)
            .field("optimizer_iterations_not_run", options.prbvh.iterations - optimizer.optimizer_iterations)
            .field("optimizer_stop", optimizer.optimizer_stop)
            .field("raw_cost_before_optimizer", optimizer.cost_before_optimizer)
            .field("raw_cost_after_optimizer", optimizer.cost_after_optimizer);
      j.field("compile_ms", compile_ms).field("peak_device_bytes", peak_bytes);
      j.field("load_ms", load_ms).field("repeat", repeat).field("sah_cost", cost);
      j.key("load_skipped").begin_object();
      j.field("attributes", scene.skipped.attributes).field("attribute_bytes", scene.skipped.attribute_bytes);
      j.field("images", scene.skipped.images).field("materials", scene.skipped.materials);
      j.end_object();
      j.field("ct", double(options.cost.ct)).field("ci", double(options.cost.ci)).field("max_leaf_size", options.max_leaf_size);
      j.field("nodes", shape.nodes).field("leaves", shape.leaves).field("average_leaf_size", shape.average_leaf_size);
      j.field("max_depth", shape.max_depth).field("valid", valid.ok);
      if (refit_test)
        j.key("refit").begin_object().field("refit_ms", refit_figures.refit_ms).field("rebuild_ms", refit_figures.rebuild_ms)
            .field("sah_cost", refit_figures.refit_cost).field("rebuilt_sah_cost", refit_figures.rebuilt_cost)
            .field("valid", refit_figures.valid).end_object();
      if (!valid.ok) j.field("validation_error", valid.error);
      j.field("device", ctx.device_name());
      if (profile) {
        j.key("phases").begin_object();
        for (auto& [name, ms] : phases) j.field(name, ms);
        j.end_object();
      }
      if (vs_embree) {
        j.key("embree").begin_object();
        for (auto& e : embree_rows) {
          j.key(e.quality).begin_object();
          j.field("commit_ms", e.commit_ms).field("sah_cost", e.sah_cost);
          j.field("build_time_ratio", build_ms / e.commit_ms).field("cost_ratio", cost / e.sah_cost);
          // the fastest of each side's repeats: less sensitive to a noisy machine than the medians
          j.field("fastest_commit_ms", e.fastest_commit_ms).field("fastest_time_ratio", fastest_ms / e.fastest_commit_ms);
          j.end_object();
        }
        j.end_object();
      }
      j.end_object();
      std::printf("%s\n", j.str().c_str());
    } else {
      std::printf("scene          %s\n", path.c_str());
      std::printf("device         %s\n", ctx.device_name().c_str());
      std::string settings = method_settings(options);
      std::printf("method         %s (%sleaf size <= %u, ct %g, ci %g)\n", method_name(options.method).c_str(),
                  settings.empty() ? "" : (settings + ", ").c_str(), options.max_leaf_size, options.cost.ct, options.cost.ci);
      std::printf("triangles      %zu\n", scene.mesh.triangle_count());
      std::printf("build time     %.2f ms (median of %u, first %.2f ms; compile %.0f ms excluded; load %.0f ms)\n",
                  build_ms, repeat, first_ms, compile_ms, load_ms);
      std::printf("load skipped   %u vertex attributes (%.1f MB), %u images, %u materials: not decoded\n",
                  scene.skipped.attributes, scene.skipped.attribute_bytes / 1e6, scene.skipped.images,
                  scene.skipped.materials);
      if (!optimizer.optimizer_stop.empty())
        std::printf("optimizer      %u iterations (stop: %s; %u of %u not run), raw-tree cost %.3f -> %.3f (before the leaf collapse)\n",
                    optimizer.optimizer_iterations, optimizer.optimizer_stop.c_str(),
                    options.prbvh.iterations - optimizer.optimizer_iterations, options.prbvh.iterations,
                    optimizer.cost_before_optimizer, optimizer.cost_after_optimizer);
      if (options.method == Method::Auto) {
        std::string then = optimizer.auto_width == 2 ? "trace the binary tree"
                                                     : "collapse to " + std::to_string(optimizer.auto_width) + "-wide" +
                                                           (optimizer.auto_compressed ? " compressed" : "");
        std::printf("auto           %s, then %s\n%s", optimizer.auto_choice.c_str(), then.c_str(),
                    optimizer.auto_explanation.c_str());
      }
      if (optimizer.references)
        std::printf("references     %u (%u spatial splits, %.1f %% duplicates; %u node axes not binned: bound)\n",
                    optimizer.references, optimizer.spatial_splits,
                    100.0 * (double(optimizer.references) / double(host.triangle_count) - 1), optimizer.spatial_axes_skipped);
      std::printf("SAH cost       %.3f\n", cost);
      std::printf("peak memory    %.1f MB of device buffers during the build (mesh included)\n", peak_bytes / 1e6);
      std::printf("nodes          %zu (%zu leaves, %.2f references per leaf, depth %u)\n", shape.nodes, shape.leaves,
                  shape.average_leaf_size, shape.max_depth);
      std::printf("valid          %s\n", valid.ok ? "yes" : ("NO: " + valid.error).c_str());
      if (refit_test)
        std::printf("refit          %.2f ms to the twisted mesh (median, its upload included; a rebuild %.2f ms: %.1fx),\n"
                    "               SAH cost %.3f (rebuilt %.3f), %s\n",
                    refit_figures.refit_ms, refit_figures.rebuild_ms, refit_figures.rebuild_ms / refit_figures.refit_ms,
                    refit_figures.refit_cost, refit_figures.rebuilt_cost, refit_figures.valid ? "valid" : "NOT VALID");
      if (!phases.empty()) std::printf("phases (fastest of %u builds, waiting after each phase)\n", repeat);
      for (auto& [name, ms] : phases) std::printf("  %-44s %8.2f ms\n", name.c_str(), ms);
      if (vs_embree) {
        std::printf("\nEmbree 3 (same machine, same run)      time ratio  cost ratio (bvhkit / Embree; times are\n"
                    "medians, fastest-of-repeats time ratio in brackets)\n");
        for (auto& e : embree_rows)
          std::printf("  %-7s commit %8.2f ms  SAH %7.3f   %8.2f (%.2f)  %8.3f\n", e.quality.c_str(), e.commit_ms,
                      e.sah_cost, build_ms / e.commit_ms, fastest_ms / e.fastest_commit_ms, cost / e.sah_cost);
      }
      if (!out_path.empty()) std::printf("written        %s\n", out_path.c_str());
    }
    return valid.ok && (!refit_test || refit_figures.valid) ? cli::ok : cli::failure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-build: %s\n", e.what());
    return cli::failure;
  }
}
