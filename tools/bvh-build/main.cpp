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


// The command line, parsed.
struct Args {
  std::string scene_arg, out_path, method_arg = "lbvh", device_spec;
  BuildOptions options;
  bool json = false, vs_embree = false, interleave = false, profile = false, refit_test = false;
  unsigned repeat = 1;
  bool repeat_given = false;
  std::uint32_t spp = 0;
};

Args parse_args(int argc, char** argv) {
  Args a;
  cli::Parser p("bvh-build SCENE [-m METHOD] [--leaf-size N] [--ct X --ci Y] [-o OUT.bvh] [--json] [--vs-embree]",
                "Builds a binary BVH of SCENE (a .gltf/.glb/.obj/.ply path, a name in the shared scene folder, grid:N\n"
                "for a procedural N x N grid of 2 N^2 triangles, or tile:NAME:K for K x K copies of a scene) on the\n"
                "OpenCL device and reports build time (mesh on the host to BVH on the device, compilation excluded), SAH\n"
                "cost, and the tree's shape. Exit codes: 0 success, 1 failure (bad input, invalid tree), 2 usage.");
  p.positional("SCENE", a.scene_arg);
  std::string methods_help = "build method (default lbvh):";
  for (const MethodInfo& m : method_info()) methods_help += "\n    " + m.name + std::string(8 - std::min<std::size_t>(7, m.name.size()), ' ') + m.summary;
  p.option("-m,--method", "METHOD", methods_help, [&](const std::string& v) {
    parse_method(v);  // an unknown name is a usage error, as an unknown --base is
    a.method_arg = v;
  });
  p.option("--leaf-size", "N", "maximum references per leaf, 1..64 (default 8)",
           [&](const std::string& v) { a.options.max_leaf_size = parse_uint32(v); });
  p.option("--ct", "X", "SAH traversal cost (default 3)", [&](const std::string& v) { a.options.cost.ct = parse_float(v); });
  p.option("--ci", "Y", "SAH intersection cost (default 2)", [&](const std::string& v) { a.options.cost.ci = parse_float(v); });
  // each method's own options, from the registration table
  for (const MethodInfo& m : method_info())
    for (const MethodOption& o : m.options) {
      const std::string help = m.name + ": " + o.help;
      if (o.arg.empty())
        p.action(o.names, help, [&a, set = o.set] { set(a.options, ""); });
      else
        p.option(o.names, o.arg, help, [&a, set = o.set](const std::string& v) { set(a.options, v); });
    }
  p.option("--spp", "N", "auto: plan for a path-traced render of each camera at 1024x768, N samples per pixel\n"
           "(bvh-trace --render's other defaults; instead of --rays)", [&](const std::string& v) { a.spp = parse_uint32(v); });
  p.option("-o,--output", "OUT.bvh", "write the BVH to a file", [&](const std::string& v) { a.out_path = v; });
  p.option("--repeat", "N", "build N times and report the median time (default 1; 5 with --vs-embree)", [&](const std::string& v) {
    a.repeat = std::max(1u, parse_uint32(v));
    a.repeat_given = true;
  });
  p.flag("--profile", "time each build phase (waits after each)", a.profile);
  p.flag("--vs-embree", "also time Embree's rtcCommitScene (low, medium, high) and score its rtcBuildBVH trees; both\n"
         "sides warm (one untimed build each first) and repeated (--repeat 5 unless given), each side's builds\n"
         "back to back", a.vs_embree);
  p.flag("--interleave", "--vs-embree: alternate our builds with Embree's instead, with a 50 ms pause before each\n"
         "(less exposed to drift in the machine's speed; on 2 cores both sides build slower so, ours more)",
         a.interleave);
  p.flag("--json", "print one JSON object instead of text", a.json);
  p.flag("--refit-test", "also refit the tree to the mesh twisted about its vertical axis: refit time (the moved\n"
         "vertices' upload included) and SAH cost against a rebuild's", a.refit_test);
  cli::device_options(p, a.device_spec);
  p.parse(argc, argv);
  a.options.method = parse_method(a.method_arg);
  a.options.profile = a.profile;
  if (a.interleave && !a.vs_embree) p.fail("--interleave needs --vs-embree");
  if (a.vs_embree && !a.repeat_given) a.repeat = 5;
  return a;
}

// The timed builds' figures: each build's time, the peak device memory, the fastest time of each phase,
// Embree's commit times per quality, and the last build's stats.
struct Timings {
  std::vector<double> times;
  std::size_t peak_bytes = 0;  // device memory live during a build (the mesh where it is copied to the device)
  std::vector<std::pair<std::string, double>> phases;  // the fastest of the repeats: robust to noisy machines
  std::vector<double> commit[3];
  BuildStats last;
  bool warmed = false;  // one untimed build of each side ran first
};

const embree::Quality qualities[] = {embree::Quality::Low, embree::Quality::Medium, embree::Quality::High};

// `repeat` builds of ours, then `repeat` of each Embree quality, each side back to back as a user who
// rebuilds sees it (and as bvh-report measures); with Embree, one untimed build of each side first, so
// that neither pays for fresh pages in its timing. --interleave alternates the two sides instead.
Bvh2 timed_builds(Context& ctx, const Mesh& mesh, const Args& a, embree::Device* embree_device, Timings& t) {
  // Interleaved, Embree's worker threads spin for a while after each commit and would slow whatever runs
  // next on the 2 cores: every timed build, ours and Embree's, then starts after a pause.
  auto settle = [&] {
    if (a.interleave) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  };
  auto embree_build = [&](int q) {  // one timed commit of quality q
    settle();
    t.commit[q].push_back(embree::commit_ms(*embree_device, mesh, qualities[q]));
  };
  if (embree_device) {
    cli::progress("warm-up builds (untimed)");
    build(ctx, mesh, a.options);
    for (auto q : qualities) embree::commit_ms(*embree_device, mesh, q);
    t.warmed = true;
  }
  Bvh2 bvh;
  for (unsigned r = 0; r < a.repeat; ++r) {
    if (a.repeat > 1 || embree_device) cli::progress("build " + std::to_string(r + 1) + " of " + std::to_string(a.repeat));
    BuildStats stats;
    settle();
    bvh = Bvh2{};  // the previous result's buffers are not part of this build's memory
    ctx.reset_peak_memory();
    std::size_t before = ctx.memory_use().in_use;
    bvh = build(ctx, mesh, a.options, &stats);
    t.peak_bytes = std::max(t.peak_bytes, ctx.memory_use().peak - before);
    t.times.push_back(stats.build_ms);
    t.phases.resize(stats.phases.size(), {"", INFINITY});
    for (std::size_t k = 0; k < stats.phases.size(); ++k)
      t.phases[k] = {stats.phases[k].first, std::min(t.phases[k].second, stats.phases[k].second)};
    t.last = std::move(stats);
    if (embree_device && a.interleave)
      for (int q = 0; q < 3; ++q) embree_build(q);
  }
  if (embree_device && !a.interleave) {
    cli::progress("Embree builds");
    for (int q = 0; q < 3; ++q)
      for (unsigned r = 0; r < a.repeat; ++r) embree_build(q);
  }
  return bvh;
}

// --refit-test: the tree refitted to the twisted mesh (median of at least 3) against a rebuild.
RefitTest refit_against_rebuild(Context& ctx, const HostBvh& host, const Mesh& mesh, const Args& a,
                                const ValidateOptions& validation) {
  cli::progress("refit test");
  const Mesh moved = twisted(mesh);
  std::vector<double> refits;
  Bvh2 refitted;
  for (unsigned r = 0; r < std::max(a.repeat, 3u); ++r) {
    refitted = Bvh2::from_host(ctx, host);
    ctx.finish();
    const double t0 = cli::now_ms();
    refit(ctx, refitted, moved);
    ctx.finish();
    refits.push_back(cli::now_ms() - t0);
  }
  RefitTest f;
  f.refit_ms = cli::median(refits);
  HostBvh after = refitted.to_host();
  f.valid = validate(after, moved, validation).ok;
  f.refit_cost = sah_cost(after, a.options.cost);
  BuildStats rebuilt;
  f.rebuilt_cost = sah_cost(build(ctx, moved, a.options, &rebuilt).to_host(), a.options.cost);
  f.rebuild_ms = rebuilt.build_ms;
  return f;
}

// What the report shows: the tree, its figures and the comparisons.
struct Report {
  std::string path;
  double load_ms = 0, compile_ms = 0, build_ms = 0, first_ms = 0, fastest_ms = 0, cost = 0;
  HostBvh host;
  Validation valid;
  BvhStats shape;
  RefitTest refit;
  std::vector<EmbreeRow> embree_rows;
};

void write_json(const Args& a, const Scene& scene, const Context& ctx, const Timings& t, const Report& r) {
  const BuildOptions& options = a.options;
  const BuildStats& st = t.last;
  cli::Json j;
  j.begin_object();
  j.field("method", method_name(options.method)).field("settings", method_settings(options)).field("scene", r.path).field("triangles", scene.mesh.triangle_count());
  j.field("references", r.host.refs.size()).field("build_ms", r.build_ms).field("first_build_ms", r.first_ms);
  j.field("fastest_build_ms", r.fastest_ms).field("warmed_up", t.warmed);
  if (a.vs_embree) j.field("embree_protocol", a.interleave ? "interleaved" : "back_to_back");
  if (options.method == Method::Auto)
    j.field("auto_choice", st.auto_choice).field("auto_width", st.auto_width)
        .field("auto_compressed", st.auto_compressed).field("auto_explanation", st.auto_explanation);
  if (st.references) j.field("spatial_splits", st.spatial_splits).field("spatial_axes_skipped", st.spatial_axes_skipped);
  if (!st.optimizer_stop.empty())
    j.field("optimizer_iterations", st.optimizer_iterations)
        .field("optimizer_iterations_not_run", options.prbvh.iterations - st.optimizer_iterations)
        .field("optimizer_stop", st.optimizer_stop)
        .field("raw_cost_before_optimizer", st.cost_before_optimizer)
        .field("raw_cost_after_optimizer", st.cost_after_optimizer);
  j.field("compile_ms", r.compile_ms).field("peak_device_bytes", t.peak_bytes);
  j.field("load_ms", r.load_ms).field("repeat", a.repeat).field("sah_cost", r.cost);
  j.key("load_skipped").begin_object();
  j.field("attributes", scene.skipped.attributes).field("attribute_bytes", scene.skipped.attribute_bytes);
  j.field("images", scene.skipped.images).field("materials", scene.skipped.materials);
  j.end_object();
  j.field("ct", double(options.cost.ct)).field("ci", double(options.cost.ci)).field("max_leaf_size", options.max_leaf_size);
  j.field("nodes", r.shape.nodes).field("leaves", r.shape.leaves).field("average_leaf_size", r.shape.average_leaf_size);
  j.field("max_depth", r.shape.max_depth).field("valid", r.valid.ok);
  if (a.refit_test)
    j.key("refit").begin_object().field("refit_ms", r.refit.refit_ms).field("rebuild_ms", r.refit.rebuild_ms)
        .field("sah_cost", r.refit.refit_cost).field("rebuilt_sah_cost", r.refit.rebuilt_cost)
        .field("valid", r.refit.valid).end_object();
  if (!r.valid.ok) j.field("validation_error", r.valid.error);
  j.field("device", ctx.device_name());
  if (a.profile) {
    j.key("phases").begin_object();
    for (auto& [name, ms] : t.phases) j.field(name, ms);
    j.end_object();
  }
  if (a.vs_embree) {
    j.key("embree").begin_object();
    for (auto& e : r.embree_rows) {
      j.key(e.quality).begin_object();
      j.field("commit_ms", e.commit_ms).field("sah_cost", e.sah_cost);
      j.field("build_time_ratio", r.build_ms / e.commit_ms).field("cost_ratio", r.cost / e.sah_cost);
      // the fastest of each side's repeats: less sensitive to a noisy machine than the medians
      j.field("fastest_commit_ms", e.fastest_commit_ms).field("fastest_time_ratio", r.fastest_ms / e.fastest_commit_ms);
      j.end_object();
    }
    j.end_object();
  }
  j.end_object();
  std::printf("%s\n", j.str().c_str());
}

// The text report's lines on how the method went: PRBVH's optimizer, auto's choice, SBVH's references.
void print_method_lines(const BuildOptions& options, const BuildStats& st, const HostBvh& host) {
  if (!st.optimizer_stop.empty())
    std::printf("optimizer      %u iterations (stop: %s; %u of %u not run), raw-tree cost %.3f -> %.3f (before the leaf collapse)\n",
                st.optimizer_iterations, st.optimizer_stop.c_str(), options.prbvh.iterations - st.optimizer_iterations,
                options.prbvh.iterations, st.cost_before_optimizer, st.cost_after_optimizer);
  if (options.method == Method::Auto) {
    std::string then = st.auto_width == 2 ? "trace the binary tree"
                                          : "collapse to " + std::to_string(st.auto_width) + "-wide" +
                                                (st.auto_compressed ? " compressed" : "");
    std::printf("auto           %s, then %s\n%s", st.auto_choice.c_str(), then.c_str(), st.auto_explanation.c_str());
  }
  if (st.references)
    std::printf("references     %u (%u spatial splits, %.1f %% duplicates; %u node axes not binned: bound)\n", st.references,
                st.spatial_splits, 100.0 * (double(st.references) / double(host.triangle_count) - 1), st.spatial_axes_skipped);
}

void print_text(const Args& a, const Scene& scene, const Context& ctx, const Timings& t, const Report& r) {
  const BuildOptions& options = a.options;
  std::printf("scene          %s\n", r.path.c_str());
  std::printf("device         %s\n", ctx.device_name().c_str());
  std::string settings = method_settings(options);
  std::printf("method         %s (%sleaf size <= %u, ct %g, ci %g)\n", method_name(options.method).c_str(),
              settings.empty() ? "" : (settings + ", ").c_str(), options.max_leaf_size, options.cost.ct, options.cost.ci);
  std::printf("triangles      %zu\n", scene.mesh.triangle_count());
  std::printf("build time     %.2f ms (median of %u%s, first %.2f ms; compile %.0f ms excluded; load %.0f ms)\n", r.build_ms,
              a.repeat, t.warmed ? " after an untimed warm-up build" : "", r.first_ms, r.compile_ms, r.load_ms);
  std::printf("load skipped   %u vertex attributes (%.1f MB), %u images, %u materials: not decoded\n",
              scene.skipped.attributes, scene.skipped.attribute_bytes / 1e6, scene.skipped.images, scene.skipped.materials);
  print_method_lines(options, t.last, r.host);
  std::printf("SAH cost       %.3f\n", r.cost);
  std::printf("peak memory    %.1f MB of device buffers during the build (%s)\n", t.peak_bytes / 1e6,
              ctx.device().plain_cpu ? "the mesh read in place, not counted" : "mesh included");
  std::printf("nodes          %zu (%zu leaves, %.2f references per leaf, depth %u)\n", r.shape.nodes, r.shape.leaves,
              r.shape.average_leaf_size, r.shape.max_depth);
  std::printf("valid          %s\n", r.valid.ok ? "yes" : ("NO: " + r.valid.error).c_str());
  if (a.refit_test)
    std::printf("refit          %.2f ms to the twisted mesh (median, its upload included; a rebuild %.2f ms: %.1fx),\n"
                "               SAH cost %.3f (rebuilt %.3f), %s\n",
                r.refit.refit_ms, r.refit.rebuild_ms, r.refit.rebuild_ms / r.refit.refit_ms, r.refit.refit_cost,
                r.refit.rebuilt_cost, r.refit.valid ? "valid" : "NOT VALID");
  if (!t.phases.empty()) std::printf("phases (fastest of %u builds, waiting after each phase)\n", a.repeat);
  for (auto& [name, ms] : t.phases) std::printf("  %-44s %8.2f ms\n", name.c_str(), ms);
  if (a.vs_embree) {
    std::printf("\nEmbree 3: same machine, same run; each side warmed up by one untimed build, then %u builds\n"
                "%s (times: medians; bvhkit / Embree ratios, of the fastest builds in brackets)\n"
                "                                       time ratio  cost ratio\n", a.repeat,
                a.interleave ? "interleaved with ours, 50 ms pause before each" : "per side, back to back");
    for (auto& e : r.embree_rows)
      std::printf("  %-7s commit %8.2f ms  SAH %7.3f   %8.2f (%.2f)  %8.3f\n", e.quality.c_str(), e.commit_ms, e.sah_cost,
                  r.build_ms / e.commit_ms, r.fastest_ms / e.fastest_commit_ms, r.cost / e.sah_cost);
  }
  if (!a.out_path.empty()) std::printf("written        %s\n", a.out_path.c_str());
}

int run(Args& a) {
  a.options.prbvh.on_iteration = [](std::uint32_t i, double cost) {
    if (i % 10 == 0) cli::progress("prbvh iteration " + std::to_string(i) + ": raw-tree cost " + std::to_string(cost));
  };
  Report r;
  cli::progress("loading " + a.scene_arg);
  const double t_load = cli::now_ms();
  Scene scene = cli::load_scene_arg(a.scene_arg, r.path);
  r.load_ms = cli::now_ms() - t_load;
  for (const Camera& c : scene.cameras) a.options.auto_viewpoints.push_back(c.position);  // where the rays start
  if (a.spp > 0) {
    RenderOptions render;
    render.samples = a.spp;
    a.options.auto_rays = render_ray_budget(render) * double(std::max<std::size_t>(1, scene.cameras.size()));
  }
  Context ctx(a.device_spec);
  warm_up(ctx, a.options);
  r.compile_ms = ctx.compile_ms();
  std::unique_ptr<embree::Device> embree_device;
  if (a.vs_embree) embree_device = std::make_unique<embree::Device>();
  Timings t;
  Bvh2 bvh = timed_builds(ctx, scene.mesh, a, embree_device.get(), t);
  r.first_ms = t.times.front();
  r.build_ms = cli::median(t.times);
  r.fastest_ms = *std::min_element(t.times.begin(), t.times.end());
  r.host = bvh.to_host();
  ValidateOptions validation;
  validation.allow_duplicate_references = r.host.refs.size() != r.host.triangle_count;  // spatial splits
  r.valid = validate(r.host, scene.mesh, validation);
  r.cost = sah_cost(r.host, a.options.cost);
  r.shape = statistics(r.host);
  if (!a.out_path.empty() && r.valid.ok) save_bvh(a.out_path, r.host, scene.mesh);  // an invalid tree is never written
  if (a.refit_test) r.refit = refit_against_rebuild(ctx, r.host, scene.mesh, a, validation);
  for (int q = 0; a.vs_embree && q < 3; ++q) {
    HostBvh tree = embree::build_bvh(*embree_device, scene.mesh, qualities[q], a.options.max_leaf_size, a.options.cost);
    r.embree_rows.push_back({embree::quality_name(qualities[q]), cli::median(t.commit[q]),
                             *std::min_element(t.commit[q].begin(), t.commit[q].end()), sah_cost(tree, a.options.cost)});
  }
  if (a.json)
    write_json(a, scene, ctx, t, r);
  else
    print_text(a, scene, ctx, t, r);
  return r.valid.ok && (!a.refit_test || r.refit.valid) ? cli::ok : cli::failure;
}

}  // namespace

int main(int argc, char** argv) {
  Args args = parse_args(argc, argv);
  try {
    return run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-build: %s\n", e.what());
    return cli::failure;
  }
}
