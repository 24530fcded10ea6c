// bvh-trace: traces the comparison's rays (camera, shadow, diffuse) or rays from a file through a BVH on
// the OpenCL device, optionally next to Embree on the same rays.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <sstream>

#include "../common/cli.hpp"
#include "../common/json.hpp"
#include "../common/timing.hpp"
#include "bvhkit/bvhkit.hpp"
#include "embree_trace.hpp"
#include "image.hpp"

using namespace bvhkit;

namespace {

struct RaySet {
  std::string name;
  std::vector<Ray> rays;
  bool any_hit;
  std::vector<Hit> hits;
  double trace_ms = 0;
  double embree_ms = 0, embree_robust_ms = 0;
  embree::Agreement vs_embree;
  double reorder_ms[3] = {0, 0, 0};  // --reorder-sweep: off, on, auto
  // --profile: the fastest time of each TraceOptions::Profile variant, and of a 64-ray set-up-only launch
  double profile_ms[4] = {0, 0, 0, 0}, launch_ms = 0;
};

// Where the time of a trace goes, from the profiling variants' times (see TraceOptions::Profile): the time
// a repeated part adds is that part's share; set-up and launch are a run without traversal.
struct Shares {
  double leaves, nodes, setup, launch, rest;
};
Shares profile_shares(const RaySet& s) {
  double t = s.profile_ms[0];
  Shares sh;
  sh.leaves = (s.profile_ms[1] - t) / t;
  sh.nodes = (s.profile_ms[2] - t) / t;
  sh.launch = std::min(s.launch_ms, s.profile_ms[3]) / t;
  sh.setup = s.profile_ms[3] / t - sh.launch;
  sh.rest = 1 - sh.leaves - sh.nodes - sh.setup - sh.launch;
  return sh;
}

// The primary hits shaded by the cosine between ray and surface normal times the base colour (grey
// without materials): a quick look at what was traced.
Image shade_hits(const std::vector<Ray>& rays, const std::vector<Hit>& hits, const Scene& scene, std::uint32_t width,
                 std::uint32_t height) {
  Image image;
  image.width = width;
  image.height = height;
  image.rgb.assign(3 * std::size_t(width) * height, 0.0f);
  for (std::size_t i = 0; i < std::size_t(width) * height && i < hits.size(); ++i) {
    const Hit& h = hits[i];
    if (h.id == BVHKIT_INVALID) continue;
    const float* v[3];
    for (int k = 0; k < 3; ++k) v[k] = &scene.mesh.positions[3 * std::size_t(scene.mesh.indices[3 * std::size_t(h.id) + k])];
    float e1[3], e2[3], n[3];
    for (int k = 0; k < 3; ++k) e1[k] = v[1][k] - v[0][k], e2[k] = v[2][k] - v[0][k];
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    float ln = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const float* d = rays[i].dir;
    float ld = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    float shade = ln > 0 ? std::fabs(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / (ln * ld) : 0;
    std::array<float, 3> base{0.8f, 0.8f, 0.8f};
    if (!scene.material_ids.empty()) base = scene.materials[scene.material_ids[h.id]].base_color;
    for (int k = 0; k < 3; ++k) image.rgb[3 * i + k] = base[k] * shade;
  }
  return image;
}

// OUT.exr (or .png) for one camera; OUT_cam<k>.exr for each of several.
std::string camera_file(const std::string& path, std::size_t camera, std::size_t cameras) {
  if (cameras == 1) return path;
  std::size_t dot = path.rfind('.');
  std::string stem = dot == std::string::npos ? path : path.substr(0, dot);
  std::string ext = dot == std::string::npos ? ".exr" : path.substr(dot);
  return stem + "_cam" + std::to_string(camera) + ext;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_arg, bvh_path, method_arg = "lbvh", camera_arg = "all", size_arg = "1024x768";
  std::string types_arg = "primary,shadow,diffuse", image_path, rays_in, hits_out, layout_arg = "auto";
  std::uint32_t tree_width = 0;  // 0: not given (2, or Method::Auto's choice)
  bool vs_embree = false, json = false, any_hit = false, sweep = false, unordered = false, persistent = false;
  unsigned repeat = 3;
  TraceOptions topt;
  cli::Parser p(
      "bvh-trace SCENE [--bvh FILE.bvh | -m METHOD [-b 2|4|8]] [--layout L] [--camera all|0|1|2] [--size WxH]\n"
      "                 [--rays primary,shadow,diffuse] [--vs-embree] [--json] [-o OUT.exr|OUT.png]\n"
      "                 [--rays-in FILE [--any-hit] [--hits-out FILE]] [--sweep]",
      "Traces rays through a BVH of SCENE on the OpenCL device (binary, or collapsed to 4 or 8 wide, in any traversal\n"
      "layout): the scene cameras' primary rays, shadow rays\n"
      "from their hits to the scene's first light, and cosine-distributed diffuse rays from their hits; or the\n"
      "rays of a file (little-endian float32 records ox oy oz tmin dx dy dz tmax). Reports per ray type the\n"
      "count, the trace time (rays and hits on the device; the fastest of --repeat runs) and Mrays/s.\n"
      "Exit codes: 0 success, 1 failure (bad input; with --vs-embree, a hit that exact arithmetic shows wrong), 2 usage.");
  p.positional("SCENE", scene_arg);
  p.option("--bvh", "FILE", "trace this .bvh file (built for SCENE) instead of building one", [&](const std::string& v) { bvh_path = v; });
  p.option("-m,--method", "METHOD", "build method when no --bvh is given (default lbvh; auto: chosen for the rays\n"
           "this command traces, collapsed to the chosen width and layout unless -b or --layout says otherwise)",
           [&](const std::string& v) {
             parse_method(v);  // an unknown name is a usage error
             method_arg = v;
           });
  p.option("--camera", "all|0|1|2", "which of the scene's cameras (default all)", [&](const std::string& v) { camera_arg = v; });
  p.option("--size", "WxH", "image size per camera (default 1024x768)", [&](const std::string& v) { size_arg = v; });
  p.option("--rays", "LIST", "ray types to trace, comma-separated (default primary,shadow,diffuse)", [&](const std::string& v) { types_arg = v; });
  p.option("--rays-in", "FILE", "trace the rays of this file instead", [&](const std::string& v) { rays_in = v; });
  p.flag("--any-hit", "with --rays-in: occlusion queries instead of closest hits", any_hit);
  p.option("--hits-out", "FILE", "with --rays-in: write one record per ray (float t, uint32 id, float u, float v)", [&](const std::string& v) { hits_out = v; });
  p.option("-o,--output", "OUT.exr|OUT.png", "write the shaded primary hits of the first camera: OpenEXR (linear), or PNG (sRGB) for .png", [&](const std::string& v) { image_path = v; });
  p.flag("--vs-embree", "trace the same rays with Embree (default flags, and RTC_SCENE_FLAG_ROBUST), compare", vs_embree);
  p.option("--repeat", "N", "trace each set N times, report the fastest (default 3)", [&](const std::string& v) { repeat = std::max(1u, parse_uint32(v)); });
  p.option("-b,--width", "2|4|8", "collapse the built BVH to this width first (optimal collapse; default 2)", [&](const std::string& v) { tree_width = parse_uint32(v); });
  p.option("--layout", "L", "traversal layout: auto (pairs for binary trees; wide, or compressed when the .bvh file\n"
           "says so, for wide ones), pairs, nodes, wide, compressed (8 wide)", [&](const std::string& v) { layout_arg = v; });
  p.option("--rays-per-item", "N", "rays per work-item traced in lockstep, 1..8 (default 2)", [&](const std::string& v) { topt.rays_per_item = parse_uint32(v); });
  p.option("--triangle-pack", "1|4|8", "leaf triangles per SIMD pack (default 4)", [&](const std::string& v) { topt.triangle_pack = parse_uint32(v); });
  p.option("--local-size", "N", "work-group size (default 32)", [&](const std::string& v) { topt.local_size = parse_uint32(v); });
  p.flag("--unordered", "visit the left child first instead of the nearer one", unordered);
  p.flag("--persistent", "finished rays' slots fetch the next ray from a global counter", persistent);
  bool render_mode = false, exr_float = false;
  RenderOptions ropt;
  p.flag("--render", "path-trace the scene (wavefront, next-event estimation) and write -o OUT.exr (linear) or OUT.png (tone-mapped x/(1+x), sRGB)", render_mode);
  p.option("--spp", "N", "--render: samples per pixel (default 32)", [&](const std::string& v) { ropt.samples = parse_uint32(v); });
  p.option("--bounces", "N", "--render: path vertices with next-event estimation (default 8)", [&](const std::string& v) { ropt.bounces = parse_uint32(v); });
  p.option("--shadow-rays", "N", "--render: shadow rays per vertex (default 2)", [&](const std::string& v) { ropt.shadow_rays = parse_uint32(v); });
  p.flag("--roulette", "--render: Russian roulette (default off)", ropt.russian_roulette);
  p.option("--seed", "S", "--render: random seed (default 1)", [&](const std::string& v) { ropt.seed = parse_uint32(v); });
  p.flag("--exr-float", "--render: 32-bit float EXR channels (default half)", exr_float);
  std::string reorder_arg;  // empty: off, or auto with -m auto
  bool reorder_sweep = false;
  p.option("--reorder", "off|on|auto", "sort rays by origin and end point before tracing (sort timed with the trace;\n"
           "auto: large incoherent batches in scenes of 250k+ triangles, see README; default off, auto with -m auto)", [&](const std::string& v) { reorder_arg = v; });
  p.flag("--reorder-sweep", "also trace every set with reordering off, on and auto, and report each", reorder_sweep);
  bool profile = false;
  p.flag("--profile", "where the trace time goes: leaf tests, node tests, ray set-up, launch and the rest (stack,\n"
         "control, memory waits), from profiling variants of the kernel timed in turn", profile);
  p.flag("--sweep", "trace every traversal variant (widths 2, 4, 8 and every layout) on the same rays, compare speeds", sweep);
  p.flag("--json", "print one JSON object instead of text", json);
  std::string device_spec;
  cli::device_options(p, device_spec);
  p.parse(argc, argv);
  try {
    topt.layout = parse_layout(layout_arg);
  } catch (const Error& e) {
    p.fail(e.what());
  }
  if (tree_width != 0 && tree_width != 2 && tree_width != 4 && tree_width != 8) p.fail("--width must be 2, 4 or 8");
  const TraceOptions::Reorder reorder_modes[3] = {TraceOptions::Reorder::Off, TraceOptions::Reorder::On,
                                                  TraceOptions::Reorder::Auto};
  const char* reorder_names[3] = {"off", "on", "auto"};
  {
    int m = 0;
    if (reorder_arg.empty()) reorder_arg = method_arg == "auto" && bvh_path.empty() ? "auto" : "off";
    while (m < 3 && reorder_arg != reorder_names[m]) ++m;
    if (m == 3) p.fail("--reorder must be off, on or auto");
    topt.reorder = reorder_modes[m];
  }
  topt.nearest_first = !unordered;
  topt.persistent = persistent;
  std::uint32_t width = 0, height = 0;
  if (std::sscanf(size_arg.c_str(), "%ux%u", &width, &height) != 2 || width == 0 || height == 0)
    p.fail("--size must be WxH, e.g. 1024x768");

  try {
    std::string path;
    cli::progress("loading " + scene_arg);
    Scene scene = cli::load_scene_arg(scene_arg, path, LoadOptions{!image_path.empty() || render_mode});
    Context ctx(device_spec);
    DeviceMesh dmesh(ctx, scene.mesh);
    auto selected_cameras = [&] {
      if (scene.cameras.empty()) throw Error(path + ": the scene has no camera");
      std::vector<std::size_t> cams;
      if (camera_arg == "all")
        for (std::size_t c = 0; c < scene.cameras.size(); ++c) cams.push_back(c);
      else if (parse_uint32(camera_arg) < scene.cameras.size())
        cams.push_back(parse_uint32(camera_arg));
      else
        throw Error("camera " + camera_arg + " does not exist (the scene has " + std::to_string(scene.cameras.size()) +
                    ")");
      return cams;
    };
    std::vector<Ray> file_rays;  // --rays-in, read early for Method::Auto
    Bvh2 bvh;                           // the binary tree, unless a wide .bvh file was given
    std::map<std::uint32_t, WideBvh> wide;  // by width
    std::string method;
    if (!bvh_path.empty()) {
      HostBvh host = load_bvh(bvh_path, &scene.mesh);
      method = host.params.method + " (" + bvh_path + (host.width > 2 ? ", " + std::to_string(host.width) + " wide" : "") + ")";
      tree_width = host.width;
      if (host.width == 2)
        bvh = Bvh2::from_host(ctx, host);
      else
        wide[host.width] = WideBvh::from_host(ctx, host);
    } else {
      BuildOptions bo;
      bo.method = parse_method(method_arg);
      method = method_name(bo.method);
      if (bo.method == Method::Auto) {  // the workload: the rays this command traces (repeats aside), and where they start
        if (!rays_in.empty()) {
          file_rays = read_rays(rays_in);
          for (std::size_t i = 0; i < std::min<std::size_t>(8, file_rays.size()); ++i) {
            const Ray& r = file_rays[i * file_rays.size() / std::min<std::size_t>(8, file_rays.size())];
            bo.auto_viewpoints.push_back({r.org[0], r.org[1], r.org[2]});
          }
          bo.auto_rays = double(file_rays.size());
        } else {
          const std::vector<std::size_t> cams = selected_cameras();
          for (std::size_t c : cams) bo.auto_viewpoints.push_back(scene.cameras[c].position);
          RenderOptions frame = ropt;
          frame.width = width;
          frame.height = height;
          bo.auto_rays = double(cams.size()) *
                         (render_mode ? render_ray_budget(frame)
                                      : double(width) * height * double(std::count(types_arg.begin(), types_arg.end(), ',') + 1));
        }
        bo.auto_rays = std::max(bo.auto_rays, 1.0);
      }
      BuildStats stats;
      bvh = build(ctx, dmesh, bo, &stats);
      if (bo.method == Method::Auto) {
        char rays[32];
        std::snprintf(rays, sizeof rays, "%.3g", bo.auto_rays);
        method = "auto: " + stats.auto_choice + " for " + rays + " rays";
        if (tree_width == 0) tree_width = stats.auto_width;
        if (topt.layout == TraceOptions::Layout::Auto && stats.auto_compressed && tree_width == 8)
          topt.layout = TraceOptions::Layout::Compressed;
        cli::progress(method + "\n" + stats.auto_explanation);
      }
    }
    if (tree_width == 0) tree_width = 2;
    bool binary_given = bvh_path.empty() || tree_width == 2;
    auto wide_tree = [&](std::uint32_t w) -> const WideBvh& {  // collapsed on first use
      if (!wide.count(w)) {
        CollapseOptions co;
        co.width = w;
        wide[w] = collapse(ctx, bvh, co);
      }
      return wide.at(w);
    };
    auto make_tracer = [&](std::uint32_t w, const TraceOptions& o) {
      return w == 2 ? Tracer(ctx, bvh, dmesh, o) : Tracer(ctx, wide_tree(w), dmesh, o);
    };
    if (tree_width > 2) {
      method += binary_given ? ", collapsed to " + std::to_string(tree_width) + " wide" : "";
    }

    // The ray sets.
    std::vector<RaySet> sets;
    std::vector<Ray> primary;
    std::vector<std::string> types;
    {
      std::stringstream ss(types_arg);
      for (std::string t; std::getline(ss, t, ',');) {
        if (t != "primary" && t != "shadow" && t != "diffuse") p.fail("unknown ray type '" + t + "'");
        types.push_back(t);
      }
    }
    auto wants = [&](const char* t) { return std::find(types.begin(), types.end(), t) != types.end(); };
    Tracer tracer = make_tracer(tree_width, topt);
    topt = tracer.options();  // the layout Auto resolved
    auto tracer_reordering = [&](int mode) {  // the same tracer with another reordering mode
      TraceOptions o = topt;
      o.reorder = reorder_modes[mode];
      return make_tracer(tree_width, o);
    };
    auto mrays = [](double n, double ms) { return ms > 0 ? n / ms / 1e3 : 0.0; };
    if (render_mode) {
      if (image_path.empty()) p.fail("--render needs -o OUT.exr or -o OUT.png");
      ropt.width = width;
      ropt.height = height;
      std::vector<std::size_t> cams = selected_cameras();
      bool bar = isatty(2);
      cli::Json j;
      j.begin_object().field("scene", path).field("method", method).field("width", tree_width);
      j.field("layout", layout_name(topt.layout)).field("reorder", reorder_arg).field("spp", ropt.samples);
      j.field("bounces", ropt.bounces).field("shadow_rays", ropt.shadow_rays).field("seed", ropt.seed);
      j.field("image", std::to_string(width) + "x" + std::to_string(height)).key("cameras").begin_array();
      j.field("default_cameras", scene.default_cameras).field("default_light", scene.default_light);
      if (!json)
        std::printf("scene     %s (%zu triangles)\n%sBVH       %s, %s layout, %u wide, reorder %s\n", path.c_str(),
                    scene.mesh.triangle_count(), cli::default_views_note(scene).c_str(), method.c_str(),
                    layout_name(topt.layout), tree_width, reorder_arg.c_str());
      // With --reorder-sweep each camera renders with reordering off, on and auto (the images must be
      // identical: reordering changes no hit); otherwise with the --reorder mode only.
      std::vector<int> modes;
      std::vector<Tracer> mode_tracers;
      if (reorder_sweep) {
        for (int m = 0; m < 3; ++m) modes.push_back(m), mode_tracers.push_back(tracer_reordering(m));
      } else {
        for (int m = 0; m < 3; ++m)
          if (topt.reorder == reorder_modes[m]) modes.push_back(m);
        mode_tracers.push_back(std::move(tracer));
      }
      for (std::size_t c : cams) {
        std::string file = camera_file(image_path, c, cams.size());
        j.begin_object().field("camera", c).field("file", file).key("runs").begin_array();
        Image first;
        for (std::size_t mi = 0; mi < modes.size(); ++mi) {
          RenderOptions o = ropt;
          o.on_progress = [&](double done) {
            if (!bar) return;
            int filled = int(done * 40);
            std::fprintf(stderr, "\rrendering camera %zu, reorder %s [%s%s] %3d%%", c, reorder_names[modes[mi]],
                         std::string(filled, '#').c_str(), std::string(40 - filled, '.').c_str(), int(done * 100));
            if (done >= 1) std::fprintf(stderr, "\n");
          };
          RenderStats st;
          Image image = render(ctx, mode_tracers[mi], dmesh, scene, scene.cameras[c], o, &st);
          std::size_t bad = 0;
          for (float v : image.rgb) bad += !std::isfinite(v);
          if (mi == 0) {
            cli::write_image(file, image, true, exr_float);
            first = image;
          } else if (image.rgb != first.rgb) {
            throw Error("camera " + std::to_string(c) + ": reordering " + reorder_names[modes[mi]] +
                        " changed the image");
          }
          j.begin_object().field("reorder", reorder_names[modes[mi]]).field("render_ms", st.render_ms);
          j.field("primary_rays", st.primary).field("secondary_rays", st.secondary).field("shadow_rays", st.shadow);
          j.field("primary_ms", st.primary_ms).field("secondary_ms", st.secondary_ms).field("shadow_ms", st.shadow_ms);
          j.field("primary_mrays_s", mrays(double(st.primary), st.primary_ms));
          j.field("secondary_mrays_s", mrays(double(st.secondary), st.secondary_ms));
          j.field("shadow_mrays_s", mrays(double(st.shadow), st.shadow_ms)).field("non_finite_pixels", bad).end_object();
          if (!json)
            std::printf("camera %zu  %s, reorder %s: %.0f ms; rays (count, trace ms, Mrays/s): primary %llu %.0f %.2f, "
                        "secondary %llu %.0f %.2f, shadow %llu %.0f %.2f%s\n",
                        c, file.c_str(), reorder_names[modes[mi]], st.render_ms, (unsigned long long)st.primary,
                        st.primary_ms, mrays(double(st.primary), st.primary_ms), (unsigned long long)st.secondary,
                        st.secondary_ms, mrays(double(st.secondary), st.secondary_ms), (unsigned long long)st.shadow,
                        st.shadow_ms, mrays(double(st.shadow), st.shadow_ms),
                        bad ? (", " + std::to_string(bad) + " NON-FINITE values").c_str() : "");
          if (bad) return cli::failure;
        }
        j.end_array().end_object();
      }
      j.end_array().end_object();
      if (json) std::printf("%s\n", j.str().c_str());
      return cli::ok;
    }
    if (!rays_in.empty()) {
      sets.push_back({"file", file_rays.empty() ? read_rays(rays_in) : std::move(file_rays), any_hit});
    } else {
      for (std::size_t c : selected_cameras()) {
        auto r = camera_rays(scene.cameras[c], width, height);
        primary.insert(primary.end(), r.begin(), r.end());
      }
      std::vector<Hit> primary_hits = tracer.trace(primary);
      if (wants("primary")) sets.push_back({"primary", primary, false});
      if (wants("shadow")) {
        if (scene.lights.empty()) throw Error(path + ": the scene has no light for shadow rays");
        sets.push_back({"shadow", shadow_rays(primary, primary_hits, scene.lights[0].position).rays, true});
      }
      if (wants("diffuse")) sets.push_back({"diffuse", diffuse_rays(primary, primary_hits, scene.mesh).rays, false});
    }

    // Traces each set `repeat` times on the device; the fastest run counts (the machine is noisy).
    auto time_device = [&](Tracer& t, RaySet& s) {
      cli::TimedTrace timed = cli::fastest_trace(ctx, t, s.rays, s.any_hit ? Query::Any : Query::Closest, repeat);
      s.hits = std::move(timed.hits);
      return timed.ms;
    };
    for (auto& s : sets) {
      cli::progress("tracing " + std::to_string(s.rays.size()) + " " + s.name + " rays");
      if (!s.rays.empty()) tracer.trace(std::vector<Ray>(s.rays.begin(), s.rays.begin() + 1), s.any_hit ? Query::Any : Query::Closest);  // compile
      s.trace_ms = s.rays.empty() ? 0 : time_device(tracer, s);
    }
    if (reorder_sweep) {  // the three modes interleaved, run by run, so the machine's drift hits all alike
      std::vector<Tracer> tracers;
      for (int m = 0; m < 3; ++m) tracers.push_back(tracer_reordering(m));
      for (auto& s : sets) {
        if (s.rays.empty()) continue;
        cli::progress("reorder off/on/auto: " + s.name);
        for (int m = 0; m < 3; ++m) s.reorder_ms[m] = INFINITY;
        for (unsigned r = 0; r < repeat; ++r)
          for (int m = 0; m < 3; ++m) {
            RaySet copy{s.name, s.rays, s.any_hit};
            cli::TimedTrace timed =
                cli::fastest_trace(ctx, tracers[m], copy.rays, s.any_hit ? Query::Any : Query::Closest, 1);
            s.reorder_ms[m] = std::min(s.reorder_ms[m], timed.ms);
            for (std::size_t i = 0; i < s.hits.size() && i < timed.hits.size(); ++i)
              if (timed.hits[i].t != s.hits[i].t ||
                  (timed.hits[i].id == BVHKIT_INVALID) != (s.hits[i].id == BVHKIT_INVALID))
                throw Error("reordering changed the hit of ray " + std::to_string(i) + " (" + s.name + ")");
          }
      }
    }
    if (profile) {  // the variants interleaved, run by run, so the machine's drift hits all alike
      const TraceOptions::Profile variants[4] = {TraceOptions::Profile::Off, TraceOptions::Profile::RepeatLeaves,
                                                 TraceOptions::Profile::RepeatNodes, TraceOptions::Profile::SetupOnly};
      std::vector<Tracer> tracers;
      for (auto v : variants) {
        TraceOptions o = topt;
        o.profile = v;
        tracers.push_back(make_tracer(tree_width, o));
      }
      for (auto& s : sets) {
        if (s.rays.empty()) continue;
        cli::progress("profile: " + s.name);
        Query q = s.any_hit ? Query::Any : Query::Closest;
        std::vector<Ray> few(s.rays.begin(), s.rays.begin() + std::min<std::size_t>(64, s.rays.size()));
        for (double& ms : s.profile_ms) ms = INFINITY;
        s.launch_ms = INFINITY;
        for (unsigned r = 0; r < std::max(repeat, 3u); ++r) {
          for (int v = 0; v < 4; ++v) {
            RaySet copy{s.name, s.rays, s.any_hit};
            s.profile_ms[v] = std::min(s.profile_ms[v], cli::fastest_trace(ctx, tracers[v], copy.rays, q, 1).ms);
          }
          s.launch_ms = std::min(s.launch_ms, cli::fastest_trace(ctx, tracers[3], few, q, 1).ms);
        }
      }
    }
    bool disagree = false;
    if (vs_embree) {
      cli::progress("building the Embree scenes");
      embree::Device dev;
      embree::Scene plain(dev, scene.mesh), robust(dev, scene.mesh, RTC_SCENE_FLAG_ROBUST);
      for (auto& s : sets) {
        cli::progress("Embree: " + s.name);
        embree::Timing e = embree::time_and_reference(plain, robust, s.rays, s.any_hit, repeat);
        s.embree_ms = e.ms;
        s.embree_robust_ms = e.robust_ms;
        s.vs_embree = embree::agree(scene.mesh, s.rays, s.hits, e.reference, s.any_hit);
        disagree |= s.vs_embree.ours_wrong > 0;
      }
    }

    struct Variant {
      std::string name;
      std::uint32_t width;
      TraceOptions options;
      std::vector<double> ms;
    };
    std::vector<Variant> variants;
    if (sweep) {
      struct Shape {
        std::uint32_t width;
        TraceOptions::Layout layout;
      };
      std::vector<Shape> shapes;
      for (Shape s : {Shape{2, TraceOptions::Layout::Pairs}, Shape{2, TraceOptions::Layout::Nodes},
                      Shape{4, TraceOptions::Layout::Wide}, Shape{8, TraceOptions::Layout::Wide},
                      Shape{8, TraceOptions::Layout::Compressed}})
        if (binary_given || s.width == tree_width) shapes.push_back(s);
      for (Shape shape : shapes)
        for (bool ordered : {true, false})
          for (unsigned rpi : {1u, 2u, 4u, 8u})
            for (bool persistent : {true, false})
              for (unsigned ls : {8u, 32u, 128u}) {
                bool main_layout = shape.layout != TraceOptions::Layout::Nodes;
                if ((!ordered || !main_layout) && (rpi != 4 || !persistent || ls != 32)) continue;
                if (!persistent && ls != 32) continue;
                if (shape.width > 2 && ls != 32) continue;
                TraceOptions o = topt;
                o.layout = shape.layout;
                o.nearest_first = ordered;
                o.rays_per_item = rpi;
                o.persistent = persistent;
                o.local_size = ls;
                std::string name = std::to_string(shape.width) + "-wide " + layout_name(shape.layout) +
                                   (ordered ? " nearest-first" : shape.width > 2 ? " slot-order" : " left-first") +
                                   " rays/item " + std::to_string(rpi) + (persistent ? " persistent" : " fixed") +
                                   " local " + std::to_string(ls);
                variants.push_back({name, shape.width, o, {}});
              }
      for (Shape shape : shapes)  // the other triangle packs at the default settings
        for (unsigned pack : {1u, 4u, 8u}) {
          if (pack == topt.triangle_pack || shape.layout == TraceOptions::Layout::Nodes) continue;
          TraceOptions o = topt;
          o.layout = shape.layout;
          o.triangle_pack = pack;
          variants.push_back({std::to_string(shape.width) + "-wide " + layout_name(shape.layout) + " triangle pack " +
                                  std::to_string(pack) + " (other options default)",
                              shape.width, o, {}});
        }
      for (auto& v : variants) {
        cli::progress("sweep: " + v.name);
        Tracer t = make_tracer(v.width, v.options);
        for (auto& s : sets) {
          RaySet copy{s.name, s.rays, s.any_hit};
          if (!s.rays.empty()) t.trace(std::vector<Ray>(s.rays.begin(), s.rays.begin() + 1), s.any_hit ? Query::Any : Query::Closest);
          v.ms.push_back(s.rays.empty() ? 0 : time_device(t, copy));
        }
      }
    }

    if (!image_path.empty() && !primary.empty()) {
      std::vector<Hit> first(sets[0].name == "primary" ? sets[0].hits : tracer.trace(primary));
      cli::write_image(image_path, shade_hits(primary, first, scene, width, height), false);
    }
    if (!hits_out.empty()) {
      if (rays_in.empty()) p.fail("--hits-out needs --rays-in");
      write_hits(hits_out, sets[0].hits);
    }

    if (json) {
      cli::Json j;
      j.begin_object();
      j.field("scene", path).field("method", method).field("triangles", scene.mesh.triangle_count());
      j.field("default_cameras", scene.default_cameras).field("default_light", scene.default_light);
      j.field("width", tree_width).field("layout", layout_name(topt.layout)).field("reorder", reorder_arg);
      j.field("device", ctx.device_name()).field("variant", describe(topt, tree_width)).field("repeat", repeat);
      j.field("reorder_batches_sorted", tracer.reorder_counts().sorted)
          .field("reorder_batches_kept_in_order", tracer.reorder_counts().kept_in_order);
      for (auto& s : sets) {
        j.key(s.name).begin_object();
        j.field("rays", s.rays.size()).field("any_hit", s.any_hit).field("trace_ms", s.trace_ms);
        j.field("mrays_s", mrays(s.rays.size(), s.trace_ms));
        if (reorder_sweep)
          for (int m = 0; m < 3; ++m)
            j.field(std::string("reorder_") + reorder_names[m] + "_mrays_s", mrays(s.rays.size(), s.reorder_ms[m]));
        if (profile) {
          Shares sh = profile_shares(s);
          j.key("profile").begin_object().field("trace_ms", s.profile_ms[0]).field("leaf_tests", sh.leaves);
          j.field("node_tests", sh.nodes).field("ray_setup", sh.setup).field("launch", sh.launch).field("rest", sh.rest);
          j.end_object();
        }
        if (vs_embree) {
          j.field("embree_mrays_s", mrays(s.rays.size(), s.embree_ms));
          j.field("embree_robust_mrays_s", mrays(s.rays.size(), s.embree_robust_ms));
          j.field("ratio_vs_embree", s.embree_ms / s.trace_ms).field("ratio_vs_embree_robust", s.embree_robust_ms / s.trace_ms);
          j.field("mismatches", s.vs_embree.mismatches()).field("id_ties", s.vs_embree.ties);
          j.field("ours_wrong", s.vs_embree.ours_wrong).field("embree_wrong", s.vs_embree.reference_wrong);
          j.field("on_edge", s.vs_embree.on_edge);
          j.field("max_rel_t_error", s.vs_embree.max_rel_t).field("max_exact_rel_t_error", s.vs_embree.max_exact_rel_t);
        }
        j.end_object();
      }
      if (sweep) {
        j.key("sweep").begin_array();
        for (auto& v : variants) {
          j.begin_object().field("variant", v.name);
          for (std::size_t k = 0; k < sets.size(); ++k) j.field(sets[k].name + "_mrays_s", mrays(sets[k].rays.size(), v.ms[k]));
          j.end_object();
        }
        j.end_array();
      }
      j.end_object();
      std::printf("%s\n", j.str().c_str());
    } else {
      std::printf("scene     %s (%zu triangles)\n%sBVH       %s\nlayout    %s, %u wide\ndevice    %s\nvariant   %s\n",
                  path.c_str(), scene.mesh.triangle_count(), cli::default_views_note(scene).c_str(), method.c_str(),
                  layout_name(topt.layout), tree_width,
                  ctx.device_name().c_str(), describe(topt, tree_width).c_str());
      if (topt.reorder != TraceOptions::Reorder::Off)
        std::printf("reorder   %s: %llu trace calls sorted, %llu kept in order (repeats counted)\n", reorder_arg.c_str(),
                    (unsigned long long)tracer.reorder_counts().sorted,
                    (unsigned long long)tracer.reorder_counts().kept_in_order);
      std::printf("\n%-8s %10s %10s %9s", "rays", "count", "trace ms", "Mrays/s");
      if (vs_embree)
        std::printf(" %9s %9s %8s %8s %10s %17s %6s %10s", "Embree", "robust", "ratio", "ratio-r", "mismatch",
                    "ours/Embree/edge", "ties", "max rel t");
      std::printf("\n");
      for (auto& s : sets) {
        std::printf("%-8s %10zu %10.2f %9.2f", s.name.c_str(), s.rays.size(), s.trace_ms, mrays(s.rays.size(), s.trace_ms));
        if (vs_embree)
          std::printf(" %9.2f %9.2f %8.2f %8.2f %10zu %7zu/%4zu/%4zu %6zu %10.2g", mrays(s.rays.size(), s.embree_ms),
                      mrays(s.rays.size(), s.embree_robust_ms), s.embree_ms / s.trace_ms, s.embree_robust_ms / s.trace_ms,
                      s.vs_embree.mismatches(), s.vs_embree.ours_wrong, s.vs_embree.reference_wrong, s.vs_embree.on_edge,
                      s.vs_embree.ties, s.vs_embree.max_rel_t);
        std::printf("\n");
      }
      if (reorder_sweep) {
        std::printf("\nreordering (Mrays/s, the sort included)   off        on      auto   on/off\n");
        for (auto& s : sets)
          std::printf("  %-36s %9.2f %9.2f %9.2f %8.3f\n", s.name.c_str(), mrays(s.rays.size(), s.reorder_ms[0]),
                      mrays(s.rays.size(), s.reorder_ms[1]), mrays(s.rays.size(), s.reorder_ms[2]),
                      s.reorder_ms[1] > 0 ? s.reorder_ms[0] / s.reorder_ms[1] : 0.0);
      }
      if (profile) {
        std::printf("\nprofile (share of the trace time)  trace ms  leaf tests  node tests  ray set-up  launch    rest\n");
        for (auto& s : sets) {
          if (s.rays.empty()) continue;
          Shares sh = profile_shares(s);
          std::printf("  %-30s %10.2f %10.0f%% %10.0f%% %10.0f%% %6.0f%% %6.0f%%\n", s.name.c_str(), s.profile_ms[0],
                      100 * sh.leaves, 100 * sh.nodes, 100 * sh.setup, 100 * sh.launch, 100 * sh.rest);
        }
        std::printf("(leaf and node tests: the time their repetition adds, on data already in cache, so memory waits\n"
                    " count in the rest, with the stack and control)\n");
      }
      if (vs_embree)
        std::printf("(ratio = bvhkit speed / Embree speed, same rays, same run; Mrays/s of the fastest of %u runs;\n"
                    " mismatches judged by exact arithmetic: ours wrong / Embree wrong / within float noise of an edge)\n",
                    repeat);
      if (sweep) {
        std::printf("\nsweep (Mrays/s)%*s", 48, "");
        for (auto& s : sets) std::printf(" %9s", s.name.c_str());
        std::printf("\n");
        for (auto& v : variants) {
          std::printf("  %-60s", v.name.c_str());
          for (std::size_t k = 0; k < sets.size(); ++k) std::printf(" %9.2f", mrays(sets[k].rays.size(), v.ms[k]));
          std::printf("\n");
        }
      }
      if (!image_path.empty()) std::printf("written   %s\n", image_path.c_str());
    }
    return disagree ? cli::failure : cli::ok;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-trace: %s\n", e.what());
    return cli::failure;
  }
}
