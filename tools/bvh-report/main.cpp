// bvh-report: the comparison on this machine: every builder on every scene (build time, SAH cost, trace
// speed per ray type, hit agreement with Embree), Embree's builds and traversal as reference rows on the
// same rays in the same process, written as index.md with tables and SVG plots plus CSV files.
#include <sys/utsname.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "../common/cli.hpp"
#include "../common/timing.hpp"
#include "../embree/embree_reference.hpp"
#include "../embree/embree_trace.hpp"
#include "bvhkit/bvhkit.hpp"
#include "procedural.hpp"
#include "plots.hpp"
#include "report.hpp"
#include "scaling.hpp"

using namespace bvhkit;
using report::fmt;
namespace fs = std::filesystem;

namespace {

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}
std::string cpu_name() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

struct RaySet {
  std::string type;
  std::vector<Ray> rays;
  bool any_hit;
  std::vector<Hit> reference;  // Embree robust, occluders named
  double embree_mrays = 0, embree_robust_mrays = 0;
};

struct TraceResult {
  std::string scene, method, layout, type, reorder = "off";
  std::size_t rays = 0;
  double ms = 0, mrays = 0;
  embree::Agreement agreement;
};

// The adaptive pipeline against the best fixed choice on one scene for one workload: from the run's cells,
// and head to head (see rematch).
struct AutoRow {
  std::string scene;
  double rays, enclosure;
  std::string choice, best;
  double auto_ms, best_ms;
  std::string rematch_best;
  double rematch_auto_ms, rematch_best_ms;
};

// The collapse to a wide layout ("bvh4", "bvh8", "cbvh8").
CollapseOptions collapse_options(const std::string& layout) {
  CollapseOptions co;
  co.width = layout == "bvh4" ? 4 : 8;
  co.compressed = layout == "cbvh8";
  return co;
}

// The auto check's head to head: this machine's slow spells last seconds, longer than one cell's
// measurement, so a cell can be lucky or unlucky by 10-25 %. Each contender is rebuilt, collapsed and
// traced in turn for `rounds` rounds, so that a slow spell falls on all of them alike; its build time is
// the median of the rounds (collapse included), its trace time the fastest (each set the faster of two
// runs). Sets each contender's build_ms, trace_ms and rays (all sets together).
void rematch(Context& ctx, const DeviceMesh& mesh, const std::vector<RaySet>& sets,
             std::vector<report::Cell>& contenders, unsigned rounds) {
  std::vector<std::vector<double>> builds(contenders.size());
  std::vector<double> traces(contenders.size(), INFINITY);
  for (unsigned r = 0; r < rounds; ++r)
    for (std::size_t i = 0; i < contenders.size(); ++i) {
      const report::Cell& c = contenders[i];
      BuildStats stats;
      Bvh2 bvh = build(ctx, mesh, report::parse_variant(c.method).options, &stats);
      double ms = stats.build_ms, trace = 0;
      std::unique_ptr<Tracer> tracer;
      if (c.layout == "bvh2") {
        tracer = std::make_unique<Tracer>(ctx, bvh, mesh);
      } else {
        CollapseStats cs;
        WideBvh wide = collapse(ctx, bvh, collapse_options(c.layout), &cs);
        ms += cs.ms;
        tracer = std::make_unique<Tracer>(ctx, wide, mesh);
      }
      for (const RaySet& s : sets) trace += cli::fastest_trace(ctx, *tracer, s.rays, s.any_hit ? Query::Any : Query::Closest, 2).ms;
      builds[i].push_back(ms);
      traces[i] = std::min(traces[i], trace);
    }
  for (std::size_t i = 0; i < contenders.size(); ++i) {
    contenders[i].build_ms = cli::median(builds[i]);
    contenders[i].trace_ms = traces[i];
    contenders[i].rays = 0;
    for (const RaySet& s : sets) contenders[i].rays += double(s.rays.size());
  }
}


// The command line, parsed and checked, --quick applied.
struct Args {
  std::string out_dir = "bvh-report", replot_dir, device_spec, command;
  std::vector<std::string> scene_names, layouts;
  std::vector<report::Variant> variants;
  bool quick = false, scaling = false;
  std::vector<std::uint32_t> tiles = {1, 2, 3, 5, 7};
  unsigned repeat = 3, width = 0, height = 0;
  double image_rays = 1e8;
  RenderOptions render_options;
};

Args parse_args(int argc, char** argv) {
  Args a;
  std::string scenes_arg, methods_arg, layouts_arg, tiles_arg, size_arg = "512x384", render_size = "256x192";
  bool repeat_given = false;
  a.render_options.samples = 1;
  a.render_options.bounces = 4;
  a.render_options.shadow_rays = 1;
  cli::Parser p("bvh-report [--quick] [--scenes a,b,...] [--methods m,...] [--layouts l,...] [--size WxH] [--repeat N]\n"
                "                  [--out DIR]",
                "Runs every builder on every scene (default: all shared scenes and all methods) and writes DIR/index.md\n"
                "(tables and SVG plots), builds.csv, traces.csv, embree.csv and machine.txt. Build time: the mesh on\n"
                "the host to the BVH on the device, median of --repeat, kernel compilation excluded (a warm-up build\n"
                "per method runs first); trace time: rays and hits on the device, the fastest of --repeat; Embree\n"
                "(rtcCommitScene LOW/MEDIUM/HIGH, rtcIntersect1/rtcOccluded1 default and robust) on the same meshes\n"
                "and rays in the same process. Exit codes: 0 success, 1 failure (bad input, an invalid tree, or a hit\n"
                "that exact arithmetic shows wrong), 2 usage.");
  p.option("--scenes", "LIST", "comma-separated scene names or paths (default: every shared scene)",
           [&](const std::string& v) { scenes_arg = v; });
  p.option("--methods", "LIST", "comma-separated build methods (default: all)", [&](const std::string& v) { methods_arg = v; });
  p.option("--size", "WxH", "image size per camera for the ray workload (default 512x384)",
           [&](const std::string& v) { size_arg = v; });
  p.option("--repeat", "N", "builds and traces per measurement (default 3)",
           [&](const std::string& v) {
             a.repeat = std::max(1u, parse_uint32(v));
             repeat_given = true;
           });
  p.option("--image-rays", "N", "rays of the 'time to image' column (default 1e8)",
           [&](const std::string& v) { a.image_rays = parse_float(v); });
  p.option("--layouts", "LIST", "traversal layouts, comma-separated: bvh2, bvh4, bvh8 (wide, full precision), cbvh8\n"
           "(compressed 8-wide); wide ones are collapsed from each builder's tree (default: all four)",
           [&](const std::string& v) { layouts_arg = v; });
  p.option("--render", "WxH", "path tracer workload: camera 0 rendered at this size with each tree, reordering off and\n"
           "on (default 256x192; 0x0: none)", [&](const std::string& v) { render_size = v; });
  p.option("--spp", "N", "path tracer samples per pixel (default 1; bounces 4, 1 shadow ray per vertex)",
           [&](const std::string& v) { a.render_options.samples = parse_uint32(v); });
  p.option("--out", "DIR", "output folder (default bvh-report)", [&](const std::string& v) { a.out_dir = v; });
  p.flag("--quick", "two small scenes at 128x96, one repeat (for CI)", a.quick);
  p.flag("--scaling", "instead: build time and peak memory against triangles, every method (or --methods) and Embree\n"
         "LOW/MEDIUM/HIGH on the first --scenes scene (default crytek_sponza) tiled K x K for each --tiles K; writes\n"
         "scaling.csv, scaling.md, scaling_time.svg, scaling_memory.svg (--repeat default 1)", a.scaling);
  p.option("--tiles", "LIST", "--scaling: the K of each size, comma-separated, 1..64 (default 1,2,3,5,7)",
           [&](const std::string& v) { tiles_arg = v; });
  p.option("--replot", "DIR", "draw the SVG plots of an earlier report in DIR again from its CSV files, measuring nothing",
           [&](const std::string& v) { a.replot_dir = v; });
  cli::device_options(p, a.device_spec);
  p.parse(argc, argv);
  for (int i = 0; i < argc; ++i) a.command += (i ? " " : "") + std::string(argv[i]);
  if (!a.replot_dir.empty()) return a;
  if (a.scaling) {
    if (!tiles_arg.empty()) a.tiles.clear();
    for (const std::string& t : split_list(tiles_arg)) {
      std::uint32_t k = 0;
      try {
        k = parse_uint32(t);
      } catch (const Error&) {
      }
      if (k < 1 || k > 64) p.fail("--tiles: each K must be in 1..64, got '" + t + "'");
      a.tiles.push_back(k);
    }
    if (!repeat_given) a.repeat = 1;
  }
  if (std::sscanf(size_arg.c_str(), "%ux%u", &a.width, &a.height) != 2 || !a.width || !a.height)
    p.fail("bad --size '" + size_arg + "' (want WxH)");
  if (std::sscanf(render_size.c_str(), "%ux%u", &a.render_options.width, &a.render_options.height) != 2)
    p.fail("bad --render '" + render_size + "' (want WxH)");
  a.scene_names = split_list(scenes_arg);
  if (a.quick) {
    if (a.scene_names.empty()) a.scene_names = {"stanford_bunny", "sibenik"};
    a.width = 128;
    a.height = 96;
    a.repeat = 1;
    a.render_options.width = 64;
    a.render_options.height = 48;
  }
  if (a.scene_names.empty() && !a.scaling)
    for (int s = 0; s < scenes::shared_scene_count; ++s) a.scene_names.push_back(scenes::shared_scenes[s].file);
  a.layouts = split_list(layouts_arg);
  if (a.layouts.empty()) a.layouts = {"bvh2", "bvh4", "bvh8", "cbvh8"};
  for (const std::string& l : a.layouts)
    if (l != "bvh2" && l != "bvh4" && l != "bvh8" && l != "cbvh8") p.fail("unknown layout '" + l + "' (bvh2, bvh4, bvh8 or cbvh8)");
  if (std::find(a.layouts.begin(), a.layouts.end(), "bvh2") == a.layouts.end())
    a.layouts.insert(a.layouts.begin(), "bvh2");  // the baseline of the speed figures
  try {
    for (const std::string& m : split_list(methods_arg)) a.variants.push_back(report::parse_variant(m));
  } catch (const Error& e) {
    p.fail(e.what());
  }
  if (a.variants.empty() && a.scaling)
    for (Method m : all_methods()) a.variants.push_back(report::parse_variant(method_name(m)));
  if (a.variants.empty()) a.variants = report::all_variants();
  if (!a.scaling && std::none_of(a.variants.begin(), a.variants.end(), [](const report::Variant& v) { return v.name == "lbvh"; }))
    a.variants.insert(a.variants.begin(), report::parse_variant("lbvh"));  // the baseline of every normalised figure
  return a;
}

// --replot: the plots of an earlier report (a comparison, a --scaling run or both) drawn again from its
// CSV files.
int replot(const std::string& dir) {
  std::vector<std::string> scenes;
  if (fs::exists(fs::path(dir) / "builds.csv")) {
    std::vector<report::Cell> cells;
    std::vector<report::EmbreeBuild> embree_builds;
    report::read_report(dir, cells, embree_builds);
    for (const auto& c : cells)
      if (std::find(scenes.begin(), scenes.end(), c.scene) == scenes.end()) scenes.push_back(c.scene);
    for (const std::string& scene_id : scenes) {
      std::vector<report::Cell> sc;
      std::vector<report::EmbreeBuild> eb;
      for (const auto& c : cells)
        if (c.scene == scene_id) sc.push_back(c);
      for (const auto& e : embree_builds)
        if (e.scene == scene_id) eb.push_back(e);
      report::write_scene_plots(dir, scene_id, sc, eb);
    }
  }
  std::vector<report::ScalingRow> scaling = report::read_scaling(dir);
  if (!scaling.empty()) report::write_scaling_plots(dir, scaling);
  if (scenes.empty() && scaling.empty()) throw Error(dir + ": no builds.csv or scaling.csv to draw the plots from");
  std::printf("plots of %zu scenes%s drawn again in %s\n", scenes.size(), scaling.empty() ? "" : " and the scaling plots",
              dir.c_str());
  return cli::ok;
}

// Every measurement of the run.
struct Results {
  std::vector<report::Cell> cells;
  std::vector<TraceResult> traces;
  std::vector<report::EmbreeBuild> embree_builds;
  std::vector<std::pair<std::string, RaySet>> embree_traces;
  std::vector<std::string> scene_ids;
  std::vector<AutoRow> auto_rows;
  bool wrong = false, invalid = false;
};

// One scene as measured: its id, the mesh on the host and the device, and the ray workload.
struct SceneRun {
  std::string id;
  Scene scene;
  DeviceMesh dmesh;
  std::vector<RaySet> sets;
};

// The ray workload, from LBVH's hits (every tree gives the same hits: the traversal is exact): the
// cameras' primary rays, shadow rays to the first light and one diffuse bounce.
std::vector<RaySet> ray_workload(Context& ctx, const SceneRun& s, unsigned width, unsigned height) {
  Bvh2 lbvh = build(ctx, s.dmesh);
  Tracer tracer(ctx, lbvh, s.dmesh);
  std::vector<Ray> primary;
  for (const Camera& cam : s.scene.cameras) {
    auto r = camera_rays(cam, width, height);
    primary.insert(primary.end(), r.begin(), r.end());
  }
  std::vector<Hit> hits = tracer.trace(primary);
  std::vector<RaySet> sets;
  sets.push_back({"primary", primary, false, {}});
  if (!s.scene.lights.empty()) sets.push_back({"shadow", shadow_rays(primary, hits, s.scene.lights[0].position).rays, true, {}});
  sets.push_back({"diffuse", diffuse_rays(primary, hits, s.scene.mesh).rays, false, {}});
  return sets;
}

// Embree's builds (commit times and tree costs per quality) and traversal (default and robust rates, and
// the robust hits as the reference) on the scene.
void measure_embree(embree::Device& dev, SceneRun& s, unsigned repeat, Results& res) {
  cli::progress(s.id + ": Embree builds");
  for (auto q : {embree::Quality::Low, embree::Quality::Medium, embree::Quality::High}) {
    std::vector<double> t;
    for (unsigned r = 0; r < repeat; ++r) t.push_back(embree::commit_ms(dev, s.scene.mesh, q));
    HostBvh tree = embree::build_bvh(dev, s.scene.mesh, q, 8, CostModel{});
    res.embree_builds.push_back({s.id, embree::quality_name(q), cli::median(t), sah_cost(tree)});
  }
  cli::progress(s.id + ": Embree traversal");
  embree::Scene plain(dev, s.scene.mesh), robust(dev, s.scene.mesh, RTC_SCENE_FLAG_ROBUST);
  for (RaySet& set : s.sets) {
    embree::Timing e = embree::time_and_reference(plain, robust, set.rays, set.any_hit, repeat);
    set.reference = std::move(e.reference);
    set.embree_mrays = set.rays.size() / e.ms / 1e3;
    set.embree_robust_mrays = set.rays.size() / e.robust_ms / 1e3;
    res.embree_traces.push_back({s.id, set});
  }
}

// One ray set traced with a tracer: the fastest of `repeat` after a run for code generation, its hits
// judged against Embree's, recorded in the results.
TraceResult measure_trace(Context& ctx, const SceneRun& s, const report::Cell& cell, Tracer& t, const RaySet& set,
                          const char* reorder, unsigned repeat, Results& res) {
  Query q = set.any_hit ? Query::Any : Query::Closest;
  t.trace(set.rays, q);
  cli::TimedTrace timed = cli::fastest_trace(ctx, t, set.rays, q, repeat);
  TraceResult r{s.id, cell.method, cell.layout, set.type, reorder, set.rays.size(), timed.ms, set.rays.size() / timed.ms / 1e3, {}};
  r.agreement = embree::agree(s.scene.mesh, set.rays, timed.hits, set.reference, set.any_hit);
  res.wrong |= r.agreement.ours_wrong > 0;
  res.traces.push_back(r);
  return r;
}

// The path tracer's workload: the fastest of `repeat` renders of camera 0 (after one that generates code),
// in Mrays/s over every ray of the render.
double render_rate(Context& ctx, const SceneRun& s, Tracer& t, const RenderOptions& options, unsigned repeat) {
  double best = INFINITY, rays = 0;
  for (unsigned r = 0; r <= repeat; ++r) {
    RenderStats st;
    render(ctx, t, s.dmesh, s.scene, s.scene.cameras[0], options, &st);
    if (r > 0 && st.render_ms < best) best = st.render_ms;
    rays = double(st.primary + st.secondary + st.shadow);
  }
  return rays / best / 1e3;
}

// A built tree in one layout: collapsed (timed, median of `repeat`) unless binary, then every ray set
// traced with reordering off (and on for the secondary rays) and the path tracer's workload.
report::Cell measure_layout(Context& ctx, const SceneRun& s, const Args& a, const std::string& method, const Bvh2& bvh,
                            double build_ms, double cost, const std::string& layout, Results& res) {
  report::Cell cell{s.id, method, build_ms, cost, {}, 0, 0, layout, 0, {}};
  std::unique_ptr<Tracer> tracer, reordering;
  TraceOptions reorder_on;
  reorder_on.reorder = TraceOptions::Reorder::On;
  if (layout == "bvh2") {
    tracer = std::make_unique<Tracer>(ctx, bvh, s.dmesh);
    reordering = std::make_unique<Tracer>(ctx, bvh, s.dmesh, reorder_on);
  } else {
    const CollapseOptions co = collapse_options(layout);
    collapse(ctx, bvh, co);  // compiles on first use: not timed
    std::vector<double> ct;
    WideBvh wide;
    for (unsigned r = 0; r < a.repeat; ++r) {
      CollapseStats cs;
      wide = collapse(ctx, bvh, co, &cs);
      ct.push_back(cs.ms);
    }
    HostBvh host_wide = wide.to_host();
    res.invalid |= !validate(host_wide, s.scene.mesh, ValidateOptions{true}).ok;
    cell.cost = sah_cost(host_wide);
    cell.collapse_ms = cli::median(ct);
    cell.build_ms += cell.collapse_ms;
    tracer = std::make_unique<Tracer>(ctx, wide, s.dmesh);
    reordering = std::make_unique<Tracer>(ctx, wide, s.dmesh, reorder_on);
  }
  for (const RaySet& set : s.sets) {
    TraceResult off = measure_trace(ctx, s, cell, *tracer, set, "off", a.repeat, res);
    cell.mrays[set.type] = off.mrays;
    cell.rays += double(set.rays.size());
    cell.trace_ms += off.ms;
    if (set.type == "primary") continue;  // camera rays are coherent already: reordering is for the others
    cell.mrays_reordered[set.type] = measure_trace(ctx, s, cell, *reordering, set, "on", a.repeat, res).mrays;
  }
  if (a.render_options.width > 0 && a.render_options.height > 0) {
    cell.render_mrays = render_rate(ctx, s, *tracer, a.render_options, a.repeat);
    cell.render_mrays_reordered = render_rate(ctx, s, *reordering, a.render_options, a.repeat);
  }
  return cell;
}

// One variant on the scene: warm-up, `repeat` timed builds (median), validation, then each layout.
void measure_variant(Context& ctx, const SceneRun& s, const Args& a, const report::Variant& variant, Results& res) {
  cli::progress(s.id + ": " + variant.name);
  warm_up(ctx, variant.options);
  std::vector<double> t;
  Bvh2 bvh;
  for (unsigned r = 0; r < a.repeat; ++r) {
    bvh = Bvh2{};
    BuildStats stats;
    bvh = build(ctx, s.dmesh, variant.options, &stats);
    t.push_back(stats.build_ms);
  }
  HostBvh host = bvh.to_host();
  res.invalid |= !validate(host, s.scene.mesh, ValidateOptions{true}).ok;
  const double build_ms = cli::median(t), cost = sah_cost(host);
  for (const std::string& layout : a.layouts)
    res.cells.push_back(measure_layout(ctx, s, a, variant.name, bvh, build_ms, cost, layout, res));
}

// Auto's choice among `list` and the one with the least time to image for `rays`.
std::pair<const report::Cell*, const report::Cell*> chosen_and_best(const std::vector<report::Cell>& list, const Plan& plan,
                                                                    double rays) {
  std::pair<const report::Cell*, const report::Cell*> found{nullptr, nullptr};
  for (const report::Cell& c : list) {
    if (c.method == plan.choice().name && c.layout == plan.choice().layout()) found.first = &c;
    if (!found.second || report::time_to_image_ms(c, rays) < report::time_to_image_ms(*found.second, rays)) found.second = &c;
  }
  return found;
}

// Method::Auto's choice for three workloads, timed as time to image from this run's own cells (the
// planner's time added), against the best fixed method and layout; then head to head against the three
// best fixed pipelines of each workload, measured again in turn.
void auto_check(Context& ctx, const SceneRun& s, const Args& a, Results& res) {
  std::vector<std::array<float, 3>> viewpoints;  // the workload's rays start at the cameras
  for (const Camera& cam : s.scene.cameras) viewpoints.push_back(cam.position);
  const double workloads[] = {1e6, 3e7, 1e9};
  std::vector<Plan> plans;
  std::vector<report::Cell> contenders;  // measured again: method, layout and times only
  auto contend = [&](const std::string& method, const std::string& layout) {
    for (const report::Cell& c : contenders)
      if (c.method == method && c.layout == layout) return;
    report::Cell c;
    c.scene = s.id;
    c.method = method;
    c.layout = layout;
    contenders.push_back(c);
  };
  std::vector<report::Cell> own;
  for (const auto& c : res.cells)
    if (c.scene == s.id) own.push_back(c);
  for (double rays : workloads) {
    plans.push_back(plan_pipeline(s.scene.mesh, rays, viewpoints));
    contend(plans.back().choice().name, plans.back().choice().layout());
    std::sort(own.begin(), own.end(), [&](const report::Cell& x, const report::Cell& y) {
      return report::time_to_image_ms(x, rays) < report::time_to_image_ms(y, rays);
    });
    for (std::size_t k = 0; k < std::min<std::size_t>(3, own.size()); ++k) contend(own[k].method, own[k].layout);
  }
  cli::progress(s.id + ": auto check, " + std::to_string(contenders.size()) + " pipelines head to head");
  rematch(ctx, s.dmesh, s.sets, contenders, a.quick ? 1 : std::max(3u, a.repeat));
  for (std::size_t w = 0; w < plans.size(); ++w) {
    const double rays = workloads[w];
    const Plan& plan = plans[w];
    auto [chosen, best] = chosen_and_best(own, plan, rays);
    auto [mine, rival] = chosen_and_best(contenders, plan, rays);
    if (chosen && best && mine && rival)
      res.auto_rows.push_back({s.id, rays, plan.features.enclosure, report::label(*chosen), report::label(*best),
                               plan.plan_ms + report::time_to_image_ms(*chosen, rays), report::time_to_image_ms(*best, rays),
                               report::label(*rival), plan.plan_ms + report::time_to_image_ms(*mine, rays),
                               report::time_to_image_ms(*rival, rays)});
  }
}

// CSV files (every raw measurement) and machine.txt.
void write_csv(const Args& a, const Context& ctx, const Results& res) {
  const fs::path dir(a.out_dir);
  cli::FileOutput b((dir / "builds.csv").string()), t((dir / "traces.csv").string()), au((dir / "auto.csv").string()),
      e((dir / "embree.csv").string()), m((dir / "machine.txt").string());
  for (cli::FileOutput* f : {&b, &t, &au, &e}) f->precision(17);  // raw data: every digit a double holds
  b << "scene,method,layout,build_ms,collapse_ms,sah_cost,trace_ms_all_rays,rays,render_mrays_s,"
       "render_reordered_mrays_s\n";
  for (const auto& c : res.cells)
    b << c.scene << ',' << c.method << ',' << c.layout << ',' << c.build_ms << ',' << c.collapse_ms << ',' << c.cost << ','
      << c.trace_ms << ',' << c.rays << ',' << c.render_mrays << ',' << c.render_mrays_reordered << '\n';
  t << "scene,method,layout,ray_type,reorder,rays,trace_ms,mrays_s,mismatches,ours_wrong,embree_wrong,on_edge,"
       "max_rel_t_error\n";
  for (const auto& r : res.traces)
    t << r.scene << ',' << r.method << ',' << r.layout << ',' << r.type << ',' << r.reorder << ',' << r.rays << ',' << r.ms
      << ',' << r.mrays << ',' << r.agreement.mismatches() << ',' << r.agreement.ours_wrong << ','
      << r.agreement.reference_wrong << ',' << r.agreement.on_edge << ',' << r.agreement.max_rel_t << '\n';
  au << "scene,rays,enclosure,auto_choice,auto_time_to_image_ms,best_fixed,best_time_to_image_ms,"
        "head_to_head_auto_ms,head_to_head_best,head_to_head_best_ms\n";
  for (const auto& r : res.auto_rows)
    au << r.scene << ',' << r.rays << ',' << r.enclosure << ',' << r.choice << ',' << r.auto_ms << ',' << r.best << ','
       << r.best_ms << ',' << r.rematch_auto_ms << ',' << r.rematch_best << ',' << r.rematch_best_ms << '\n';
  e << "scene,kind,name,value\n";
  for (const auto& x : res.embree_builds)
    e << x.scene << ",build," << x.quality << "_commit_ms," << x.commit_ms << '\n'
      << x.scene << ",build," << x.quality << "_sah_cost," << x.cost << '\n';
  for (const auto& [scene, s] : res.embree_traces)
    e << scene << ",trace," << s.type << "_mrays_s," << s.embree_mrays << '\n'
      << scene << ",trace," << s.type << "_robust_mrays_s," << s.embree_robust_mrays << '\n';
  struct utsname u;
  uname(&u);
  const RenderOptions& ro = a.render_options;
  m << "cpu: " << cpu_name() << "\nkernel: " << u.sysname << ' ' << u.release << "\nopencl device: " << ctx.device_name()
    << "\nopencl platform: " << ctx.platform_name() << "\nembree: " << RTC_VERSION_MAJOR << '.' << RTC_VERSION_MINOR << '.'
    << RTC_VERSION_PATCH << "\nbvhkit: " << version_string << " (commit " << source_commit() << ")\nrepeat: " << a.repeat
    << "\nimage: " << a.width << 'x' << a.height << " per camera\npath tracer: camera 0 at " << ro.width << 'x' << ro.height
    << ", " << ro.samples << " spp, " << ro.bounces << " bounces, " << ro.shadow_rays << " shadow ray per vertex\n";
  for (cli::FileOutput* f : {&b, &t, &au, &e, &m}) f->commit();
}

double shadow_rate(const report::Cell& c) {
  auto it = c.mrays.find("shadow");
  return it == c.mrays.end() ? 0.0 : it->second;
}
double diffuse_rate(const report::Cell& c) {
  auto it = c.mrays.find("diffuse");
  return it == c.mrays.end() ? 0.0 : it->second;
}

// index.md's table of averages over the scenes.
void write_averages(std::ostream& md, const Args& a, const Results& res) {
  auto rel_cost = report::average_relative(res.cells, "lbvh", [](const report::Cell& c) { return c.cost; }, true);
  auto rel_time = report::average_relative(res.cells, "lbvh", [](const report::Cell& c) { return c.build_ms; });
  auto rel_shadow = report::average_relative(res.cells, "lbvh", shadow_rate);
  auto rel_diffuse = report::average_relative(res.cells, "lbvh", diffuse_rate);
  auto rel_render = report::average_relative(res.cells, "lbvh", [](const report::Cell& c) { return c.render_mrays; });
  std::vector<report::Cell> as_rays = res.cells;  // the render as one more ray type, for the reordering average
  for (auto& c : as_rays)
    if (c.render_mrays > 0) {
      c.mrays["render"] = c.render_mrays;
      c.mrays_reordered["render"] = c.render_mrays_reordered;
    }
  auto gain_render = report::average_reordering_gain(as_rays, "render");
  auto gain_shadow = report::average_reordering_gain(res.cells, "shadow");
  auto gain_diffuse = report::average_reordering_gain(res.cells, "diffuse");
  md << "## Averages over the scenes\n\nSAH cost normalised by LBVH of the same layout (branching factor), build"
        " time (the collapse included for wide layouts) and ray speeds by binary LBVH, on each scene; the effect of"
        " ray reordering as the speed with it over the speed without, same tree and rays.\n\n"
     << "| method | layout | relative SAH cost | relative build time | relative shadow-ray speed | relative "
        "diffuse-ray speed | reordering: shadow | reordering: diffuse | relative path-tracer speed | reordering: "
        "path tracer |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (const std::string& layout : a.layouts)
    for (const report::Variant& v : a.variants) {
      std::string n = report::label(report::Cell{"", v.name, 0, 0, {}, 0, 0, layout, 0, {}});
      md << "| " << v.name << " | " << layout << " | " << fmt("%.3f", rel_cost[n]) << " | " << fmt("%.2f", rel_time[n])
         << " | " << fmt("%.2f", rel_shadow[n]) << " | " << fmt("%.2f", rel_diffuse[n]) << " | "
         << fmt("%.2f", gain_shadow[n]) << " | " << fmt("%.2f", gain_diffuse[n]) << " | " << fmt("%.2f", rel_render[n])
         << " | " << fmt("%.2f", gain_render[n]) << " |\n";
    }
}

// index.md's table of the adaptive pipeline against the best fixed choices.
void write_auto_table(std::ostream& md, const Args& a, const Results& res) {
  if (res.auto_rows.empty()) return;
  std::size_t within = 0, within_head_to_head = 0;
  for (const auto& r : res.auto_rows) {
    within += r.auto_ms <= 1.1 * r.best_ms;
    within_head_to_head += r.rematch_auto_ms <= 1.1 * r.rematch_best_ms;
  }
  md << "\n## The adaptive pipeline (-m auto)\n\nFor each workload, auto's choice (plan.hpp's model, from cheap "
        "measurements of the scene and its cameras) timed as time to image = its build time + the planner's time + "
        "rays / its measured rate, against the best fixed method and layout of this run's cells (within 10 %: "
     << within << " of " << res.auto_rows.size()
     << "); and head to head: auto's choice and the three best fixed pipelines of each workload rebuilt and "
        "retraced in turn, "
     << (a.quick ? 1u : std::max(3u, a.repeat))
     << " rounds (build time the median, trace time the fastest), so that the machine's slow spells fall on all "
        "alike (within 10 %: "
     << within_head_to_head << " of " << res.auto_rows.size()
     << ").\n\n| scene | enclosure | rays | auto's choice | time to image (s) | best fixed | its time to image (s) | "
        "auto / best | head to head: best | auto / best |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : res.auto_rows)
    md << "| " << r.scene << " | " << fmt("%.3g", r.enclosure) << " | " << fmt("%g", r.rays) << " | " << r.choice << " | "
       << fmt("%.2f", r.auto_ms / 1e3) << " | " << r.best << " | " << fmt("%.2f", r.best_ms / 1e3) << " | "
       << fmt("%.3f", r.auto_ms / r.best_ms) << " | " << r.rematch_best << " | "
       << fmt("%.3f", r.rematch_auto_ms / r.rematch_best_ms) << " |\n";
}

// One row of a scene's table: a cell's figures, its hits' agreement with Embree and its Pareto fronts.
void write_cell_row(std::ostream& md, const report::Cell& c, const Results& res, double medium_ms, double image_rays,
                    const std::vector<std::string>& front, const std::vector<std::string>& trace_front) {
  std::size_t mism = 0, ours = 0;
  double max_rel_t = 0;
  for (const auto& r : res.traces)
    if (r.scene == c.scene && r.method == c.method && r.layout == c.layout && r.reorder == "off") {
      mism += r.agreement.mismatches();
      ours += r.agreement.ours_wrong;
      max_rel_t = std::max(max_rel_t, r.agreement.max_rel_t);
    }
  auto rate = [&](const char* t, const std::map<std::string, double>& of) {
    auto it = of.find(t);
    return it == of.end() ? std::string("-") : fmt("%.2f", it->second);
  };
  auto on = [](const std::vector<std::string>& f, const std::string& label) {
    return std::find(f.begin(), f.end(), label) != f.end() ? "yes" : "";
  };
  md << "| " << report::label(c) << " | " << fmt("%.1f", c.build_ms) << " | "
     << (medium_ms > 0 ? fmt("%.2f", c.build_ms / medium_ms) : "-") << " | " << fmt("%.2f", c.cost) << " | "
     << rate("primary", c.mrays) << " | " << rate("shadow", c.mrays) << " | " << rate("diffuse", c.mrays) << " | "
     << rate("shadow", c.mrays_reordered) << ", " << rate("diffuse", c.mrays_reordered) << " | "
     << (c.render_mrays > 0 ? fmt("%.2f", c.render_mrays) + ", " + fmt("%.2f", c.render_mrays_reordered) : "-") << " | "
     << fmt("%.2f", report::time_to_image_ms(c, image_rays) / 1e3) << " | " << mism << " (" << ours << ") | "
     << fmt("%.2g", max_rel_t) << " | " << on(front, report::label(c)) << " | " << on(trace_front, report::label(c)) << " |\n";
}

// index.md's section of one scene: its table, Embree's rows and rates, and its plots (written too).
void write_scene_section(std::ostream& md, const Args& a, const Results& res, const std::string& scene_id) {
  std::vector<report::Cell> sc;
  for (const auto& c : res.cells)
    if (c.scene == scene_id) sc.push_back(c);
  std::vector<report::EmbreeBuild> eb;
  for (const auto& e : res.embree_builds)
    if (e.scene == scene_id) eb.push_back(e);
  double medium_ms = 0;
  for (const auto& e : eb)
    if (e.quality == "medium") medium_ms = e.commit_ms;
  std::vector<std::string> front;  // build time against cost: within each layout (costs of different
  for (const std::string& layout : a.layouts) {  // branching factors are not comparable)
    std::vector<report::Cell> same;
    for (const auto& c : sc)
      if (c.layout == layout) same.push_back(c);
    for (const std::string& f : report::pareto_front(same)) front.push_back(f);
  }
  auto trace_front = report::pareto_front(sc, [](const report::Cell& c) { return c.trace_ms; });
  md << "\n## " << scene_id << "\n\n| method | build ms | / Embree MEDIUM | SAH cost | primary | shadow | diffuse "
     << "(Mrays/s) | shadow, diffuse reordered | path tracer, reordered | time to image, " << fmt("%g", a.image_rays)
     << " rays (s) | hits Embree disagrees with (ours wrong) | largest relative t error | Pareto (build time, cost) | "
        "Pareto (build time, trace time) |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& c : sc) write_cell_row(md, c, res, medium_ms, a.image_rays, front, trace_front);
  for (const auto& e : eb)
    md << "| embree " << e.quality << " | " << fmt("%.1f", e.commit_ms) << " | "
       << (medium_ms > 0 ? fmt("%.2f", e.commit_ms / medium_ms) : "-") << " | " << fmt("%.2f", e.cost)
       << " | | | | | | | | | | |\n";
  for (const auto& [s_id, s] : res.embree_traces)
    if (s_id == scene_id)
      md << "\nEmbree " << s.type << " rays: " << fmt("%.2f", s.embree_mrays) << " Mrays/s (robust "
         << fmt("%.2f", s.embree_robust_mrays) << ").";
  report::write_scene_plots(a.out_dir, scene_id, sc, eb);
  md << "\n\n![" << scene_id << "](cost_vs_build_time_" << scene_id << ".svg)\n";
  md << "\n![" << scene_id << " speed](speed_" << scene_id << ".svg)\n\n![" << scene_id << " reordering](reordering_"
     << scene_id << ".svg)\n";
}

// index.md: the comparison's tables, per-scene tables and plots.
void write_index(const Args& a, const Results& res, double minutes) {
  cli::FileOutput md((fs::path(a.out_dir) / "index.md").string());
  md << "# bvh-report\n\nCommand: `" << a.command << "` (" << fmt("%.0f", minutes)
     << " minutes).\n\nMachine and versions: see machine.txt. Build time: mesh on the host to BVH on the device,"
        " median of " << a.repeat << ", kernel compilation excluded. Trace time: the fastest of " << a.repeat
     << ", rays and hits on the device (with reordering: the sort, gather and scatter included). Embree in the"
        " same process on the same meshes and rays. The ray workload is the path tracer's first bounce: primary"
        " rays of every camera, shadow rays to the light and one diffuse bounce from their hits. prbvh_a is"
        " PRBVH^A (annealing), prbvh_s PRBVH_S (on SBVH), prbvh_s_a PRBVH_S^A.\n\n";
  write_averages(md, a, res);
  write_auto_table(md, a, res);
  for (const std::string& scene_id : res.scene_ids) write_scene_section(md, a, res, scene_id);
  md.commit();
}

int scaling(const Args& a) {
  report::ScalingOptions o;
  if (!a.scene_names.empty()) o.scene = a.scene_names.front();
  o.tiles = a.tiles;
  o.variants = a.variants;
  o.repeat = a.repeat;
  o.out_dir = a.out_dir;
  o.device_spec = a.device_spec;
  o.command = a.command;
  return report::run_scaling(o) ? cli::ok : cli::failure;
}

int run(const Args& a) {
  if (!a.replot_dir.empty()) return replot(a.replot_dir);
  if (a.scaling) return scaling(a);
  fs::create_directories(a.out_dir);
  const double started_ms = cli::now_ms();
  Context ctx(a.device_spec);
  embree::Device dev;
  Results res;
  for (const std::string& name : a.scene_names) {
    std::string path;
    Scene scene = cli::load_scene_arg(name, path);
    if (scene.cameras.empty()) throw Error(path + ": the scene has no camera for the ray workload");
    SceneRun s{fs::path(path).stem().string(), std::move(scene), {}, {}};
    s.dmesh = DeviceMesh(ctx, s.scene.mesh);
    res.scene_ids.push_back(s.id);
    s.sets = ray_workload(ctx, s, a.width, a.height);
    measure_embree(dev, s, a.repeat, res);
    for (const report::Variant& variant : a.variants) measure_variant(ctx, s, a, variant, res);
    auto_check(ctx, s, a, res);
  }
  write_csv(a, ctx, res);
  write_index(a, res, (cli::now_ms() - started_ms) / 60e3);
  std::printf("report written to %s/index.md (%zu builds, %zu traces)\n", a.out_dir.c_str(), res.cells.size(),
              res.traces.size());
  if (res.invalid) std::fprintf(stderr, "bvh-report: a tree failed validation\n");
  if (res.wrong) std::fprintf(stderr, "bvh-report: exact arithmetic shows one of our hits wrong\n");
  return res.invalid || res.wrong ? cli::failure : cli::ok;
}

}  // namespace

int main(int argc, char** argv) {
  Args args = parse_args(argc, argv);
  try {
    return run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-report: %s\n", e.what());
    return cli::failure;
  }
}
