// bvh-trace: traces the comparison's rays (camera, shadow, diffuse) or rays from a file through a BVH on
// the OpenCL device, optionally next to Embree on the same rays.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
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
  bool in_packets = false;  // the tracer chose packets for this set (TraceOptions::Packets)
  double embree_ms = 0, embree_robust_ms = 0;
  embree::Agreement vs_embree;
  double reorder_ms[3] = {0, 0, 0};  // --reorder-sweep: off, on, auto
  // --profile: the fastest time of each TraceOptions::Profile variant, and of a 64-ray set-up-only launch
  double profile_ms[4] = {0, 0, 0, 0}, launch_ms = 0;
  // --batches: (rays, ns per ray) of slices in order and of random samples
  std::vector<std::pair<std::size_t, double>> in_order, sampled;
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


const TraceOptions::Reorder reorder_modes[3] = {TraceOptions::Reorder::Off, TraceOptions::Reorder::On,
                                                TraceOptions::Reorder::Auto};
const char* reorder_names[3] = {"off", "on", "auto"};

double mrays(double n, double ms) { return ms > 0 ? n / ms / 1e3 : 0.0; }

// The command line, parsed and checked.
struct Args {
  std::string scene_arg, bvh_path, method_arg = "lbvh", camera_arg = "all";
  std::string image_path, rays_in, hits_out, reorder_arg, device_spec, packets_arg = "auto";
  std::vector<std::string> types;  // primary, shadow, diffuse
  std::uint32_t tree_width = 0;    // 0: not given (2, or Method::Auto's choice)
  std::uint32_t width = 0, height = 0;
  bool vs_embree = false, json = false, any_hit = false, sweep = false, render_mode = false, exr_float = false;
  bool reorder_sweep = false, profile = false, batches = false;
  unsigned repeat = 3;
  TraceOptions topt;
  RenderOptions ropt;
  bool wants(const char* type) const { return std::find(types.begin(), types.end(), type) != types.end(); }
};

void declare_options(cli::Parser& p, Args& a, std::string& size_arg, std::string& types_arg, std::string& layout_arg,
                     bool& unordered, bool& persistent) {
  p.positional("SCENE", a.scene_arg);
  p.option("--bvh", "FILE", "trace this .bvh file (built for SCENE) instead of building one", [&](const std::string& v) { a.bvh_path = v; });
  p.option("-m,--method", "METHOD", "build method when no --bvh is given (default lbvh; auto: chosen for the rays\n"
           "this command traces, collapsed to the chosen width and layout unless -b or --layout says otherwise)",
           [&](const std::string& v) {
             parse_method(v);  // an unknown name is a usage error
             a.method_arg = v;
           });
  p.option("--camera", "all|0|1|2", "which of the scene's cameras (default all)", [&](const std::string& v) { a.camera_arg = v; });
  p.option("--size", "WxH", "image size per camera (default 1024x768)", [&](const std::string& v) { size_arg = v; });
  p.option("--rays", "LIST", "ray types to trace, comma-separated (default primary,shadow,diffuse)", [&](const std::string& v) { types_arg = v; });
  p.option("--rays-in", "FILE", "trace the rays of this file instead", [&](const std::string& v) { a.rays_in = v; });
  p.flag("--any-hit", "with --rays-in: occlusion queries instead of closest hits", a.any_hit);
  p.option("--hits-out", "FILE", "with --rays-in: write one record per ray (float t, uint32 id, float u, float v)", [&](const std::string& v) { a.hits_out = v; });
  p.option("-o,--output", "OUT.exr|OUT.png", "write the shaded primary hits of the first camera: OpenEXR (linear), or PNG (sRGB) for .png", [&](const std::string& v) { a.image_path = v; });
  p.flag("--vs-embree", "trace the same rays with Embree (default flags, and RTC_SCENE_FLAG_ROBUST), compare", a.vs_embree);
  p.option("--repeat", "N", "trace each set N times, report the fastest (default 3)", [&](const std::string& v) { a.repeat = std::max(1u, parse_uint32(v)); });
  p.option("-b,--width", "2|4|8", "collapse the built BVH to this width first (optimal collapse; default 2)", [&](const std::string& v) { a.tree_width = parse_uint32(v); });
  p.option("--layout", "L", "traversal layout: auto (pairs for binary trees; wide, or compressed when the .bvh file\n"
           "says so, for wide ones), pairs, nodes, wide, compressed (8 wide)", [&](const std::string& v) { layout_arg = v; });
  p.option("--rays-per-item", "N", "rays per work-item traced in lockstep, 1..8 (default 2)", [&](const std::string& v) { a.topt.rays_per_item = parse_uint32(v); });
  p.option("--triangle-pack", "1|4|8", "leaf triangles per SIMD pack (default 4)", [&](const std::string& v) { a.topt.triangle_pack = parse_uint32(v); });
  p.option("--local-size", "N", "work-group size (default 32)", [&](const std::string& v) { a.topt.local_size = parse_uint32(v); });
  p.flag("--unordered", "visit the left child first instead of the nearer one", unordered);
  p.flag("--persistent", "finished rays' slots fetch the next ray from a global counter", persistent);
  p.option("--packets", "off|on|auto", "pairs and wide layouts: trace 8 neighbouring rays as one packet with one stack\n"
           "(auto: batches of 8192+ rays, not reordered, whose packets stay within about a leaf; default auto)",
           [&](const std::string& v) { a.packets_arg = v; });
  p.flag("--render", "path-trace the scene (wavefront, next-event estimation) and write -o OUT.exr (linear) or OUT.png (tone-mapped x/(1+x), sRGB)", a.render_mode);
  p.option("--spp", "N", "--render: samples per pixel (default 32)", [&](const std::string& v) { a.ropt.samples = parse_uint32(v); });
  p.option("--bounces", "N", "--render: path vertices with next-event estimation (default 8)", [&](const std::string& v) { a.ropt.bounces = parse_uint32(v); });
  p.option("--shadow-rays", "N", "--render: shadow rays per vertex (default 2)", [&](const std::string& v) { a.ropt.shadow_rays = parse_uint32(v); });
  p.flag("--roulette", "--render: Russian roulette (default off)", a.ropt.russian_roulette);
  p.option("--seed", "S", "--render: random seed (default 1)", [&](const std::string& v) { a.ropt.seed = parse_uint32(v); });
  p.flag("--exr-float", "--render: 32-bit float EXR channels (default half)", a.exr_float);
  p.option("--reorder", "off|on|auto", "sort rays by origin and end point before tracing (sort timed with the trace;\n"
           "auto: large incoherent batches in scenes of 250k+ triangles, see README; default off, auto with -m auto)", [&](const std::string& v) { a.reorder_arg = v; });
  p.flag("--reorder-sweep", "also trace every set with reordering off, on and auto, and report each", a.reorder_sweep);
  p.flag("--profile", "where the trace time goes: leaf tests, node tests, ray set-up, launch and the rest (stack,\n"
         "control, memory waits), from profiling variants of the kernel timed in turn", a.profile);
  p.flag("--batches", "per-ray cost of small batches: slices of 500, 2000, 20000 and 200000 rays of each set, in\n"
         "order (neighbouring rays) and sampled at random, against the largest batch (fastest of 10)", a.batches);
  p.flag("--sweep", "trace every traversal variant (widths 2, 4, 8 and every layout) on the same rays, compare speeds", a.sweep);
  p.flag("--json", "print one JSON object instead of text", a.json);
  cli::device_options(p, a.device_spec);
}

Args parse_args(int argc, char** argv) {
  Args a;
  std::string size_arg = "1024x768", types_arg = "primary,shadow,diffuse", layout_arg = "auto";
  bool unordered = false, persistent = false;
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
  declare_options(p, a, size_arg, types_arg, layout_arg, unordered, persistent);
  p.parse(argc, argv);
  try {
    a.topt.layout = parse_layout(layout_arg);
  } catch (const Error& e) {
    p.fail(e.what());
  }
  if (a.tree_width != 0 && a.tree_width != 2 && a.tree_width != 4 && a.tree_width != 8) p.fail("--width must be 2, 4 or 8");
  if (a.reorder_arg.empty()) a.reorder_arg = a.method_arg == "auto" && a.bvh_path.empty() ? "auto" : "off";
  int m = 0;
  while (m < 3 && a.reorder_arg != reorder_names[m]) ++m;
  if (m == 3) p.fail("--reorder must be off, on or auto");
  a.topt.reorder = reorder_modes[m];
  a.topt.nearest_first = !unordered;
  a.topt.persistent = persistent;
  const char* packet_names[3] = {"off", "on", "auto"};
  const TraceOptions::Packets packet_modes[3] = {TraceOptions::Packets::Off, TraceOptions::Packets::On,
                                                 TraceOptions::Packets::Auto};
  int pm = 0;
  while (pm < 3 && a.packets_arg != packet_names[pm]) ++pm;
  if (pm == 3) p.fail("--packets must be off, on or auto");
  a.topt.packets = packet_modes[pm];
  if (std::sscanf(size_arg.c_str(), "%ux%u", &a.width, &a.height) != 2 || a.width == 0 || a.height == 0)
    p.fail("--size must be WxH, e.g. 1024x768");
  std::stringstream ss(types_arg);
  for (std::string t; std::getline(ss, t, ',');) {
    if (t != "primary" && t != "shadow" && t != "diffuse") p.fail("unknown ray type '" + t + "'");
    a.types.push_back(t);
  }
  if (a.render_mode && a.image_path.empty()) p.fail("--render needs -o OUT.exr or -o OUT.png");
  if (!a.hits_out.empty() && a.rays_in.empty()) p.fail("--hits-out needs --rays-in");
  return a;
}

// The scene on the host and the device, its tree (binary, and wide ones collapsed on first use), and the
// tracer of the chosen variant.
struct Session {
  Context& ctx;
  std::string path;  // the scene as loaded
  Scene scene;
  DeviceMesh dmesh;
  Bvh2 bvh;                               // the binary tree, unless a wide .bvh file was given
  std::map<std::uint32_t, WideBvh> wide;  // by width
  std::string method;                     // what built the tree, for the report
  std::uint32_t tree_width = 0;
  bool binary_given = true;
  std::vector<Ray> file_rays;  // --rays-in, read early for Method::Auto

  Session(Context& c, std::string p, Scene s) : ctx(c), path(std::move(p)), scene(std::move(s)), dmesh(c, scene.mesh) {}
  const WideBvh& wide_tree(std::uint32_t w) {
    if (!wide.count(w)) {
      CollapseOptions co;
      co.width = w;
      wide[w] = collapse(ctx, bvh, co);
    }
    return wide.at(w);
  }
  Tracer make_tracer(std::uint32_t w, const TraceOptions& o) {
    return w == 2 ? Tracer(ctx, bvh, dmesh, o) : Tracer(ctx, wide_tree(w), dmesh, o);
  }
  /// The tree's tracer with these options but reordering mode `m` (reorder_modes).
  Tracer tracer_reordering(const TraceOptions& o, int m) {
    TraceOptions with = o;
    with.reorder = reorder_modes[m];
    return make_tracer(tree_width, with);
  }
};

std::vector<std::size_t> selected_cameras(const Session& s, const std::string& camera_arg) {
  if (s.scene.cameras.empty()) throw Error(s.path + ": the scene has no camera");
  std::vector<std::size_t> cams;
  if (camera_arg == "all")
    for (std::size_t c = 0; c < s.scene.cameras.size(); ++c) cams.push_back(c);
  else if (parse_uint32(camera_arg) < s.scene.cameras.size())
    cams.push_back(parse_uint32(camera_arg));
  else
    throw Error("camera " + camera_arg + " does not exist (the scene has " + std::to_string(s.scene.cameras.size()) + ")");
  return cams;
}

// Method::Auto's workload: the rays this command traces (repeats aside), and where they start.
void auto_workload(Session& s, const Args& a, BuildOptions& bo) {
  if (!a.rays_in.empty()) {
    s.file_rays = read_rays(a.rays_in);
    const std::size_t samples = std::min<std::size_t>(8, s.file_rays.size());
    for (std::size_t i = 0; i < samples; ++i) {
      const Ray& r = s.file_rays[i * s.file_rays.size() / samples];
      bo.auto_viewpoints.push_back({r.org[0], r.org[1], r.org[2]});
    }
    bo.auto_rays = double(s.file_rays.size());
  } else {
    const std::vector<std::size_t> cams = selected_cameras(s, a.camera_arg);
    for (std::size_t c : cams) bo.auto_viewpoints.push_back(s.scene.cameras[c].position);
    RenderOptions frame = a.ropt;
    frame.width = a.width;
    frame.height = a.height;
    bo.auto_rays = double(cams.size()) * (a.render_mode ? render_ray_budget(frame) : double(a.width) * a.height * double(a.types.size()));
  }
  bo.auto_rays = std::max(bo.auto_rays, 1.0);
}

// The tree: the --bvh file, or a build (Method::Auto also choosing the width and layout).
void make_tree(Session& s, const Args& a, TraceOptions& topt) {
  s.tree_width = a.tree_width;
  if (!a.bvh_path.empty()) {
    HostBvh host = load_bvh(a.bvh_path, &s.scene.mesh);
    s.method = host.params.method + " (" + a.bvh_path + (host.width > 2 ? ", " + std::to_string(host.width) + " wide" : "") + ")";
    s.tree_width = host.width;
    if (host.width == 2)
      s.bvh = Bvh2::from_host(s.ctx, host);
    else
      s.wide[host.width] = WideBvh::from_host(s.ctx, host);
  } else {
    BuildOptions bo;
    bo.method = parse_method(a.method_arg);
    s.method = method_name(bo.method);
    if (bo.method == Method::Auto) auto_workload(s, a, bo);
    BuildStats stats;
    s.bvh = build(s.ctx, s.dmesh, bo, &stats);
    if (bo.method == Method::Auto) {
      char rays[32];
      std::snprintf(rays, sizeof rays, "%.3g", bo.auto_rays);
      s.method = "auto: " + stats.auto_choice + " for " + rays + " rays";
      if (s.tree_width == 0) s.tree_width = stats.auto_width;
      if (topt.layout == TraceOptions::Layout::Auto && stats.auto_compressed && s.tree_width == 8)
        topt.layout = TraceOptions::Layout::Compressed;
      cli::progress(s.method + "\n" + stats.auto_explanation);
    }
  }
  if (s.tree_width == 0) s.tree_width = 2;
  s.binary_given = a.bvh_path.empty() || s.tree_width == 2;
  if (s.tree_width > 2 && s.binary_given) s.method += ", collapsed to " + std::to_string(s.tree_width) + " wide";
}

// One camera's render with one reordering mode, with its JSON record and text line; false when the image
// has non-finite pixels.
bool render_one(Session& s, const Args& a, Tracer& tracer, std::size_t c, int mode, const std::string& file, bool first_mode,
                Image& first, cli::Json& j) {
  RenderOptions o = a.ropt;
  o.width = a.width;
  o.height = a.height;
  const bool bar = isatty(2);
  o.on_progress = [&](double done) {
    if (!bar) return;
    int filled = int(done * 40);
    std::fprintf(stderr, "\rrendering camera %zu, reorder %s [%s%s] %3d%%", c, reorder_names[mode],
                 std::string(filled, '#').c_str(), std::string(40 - filled, '.').c_str(), int(done * 100));
    if (done >= 1) std::fprintf(stderr, "\n");
  };
  RenderStats st;
  Image image = render(s.ctx, tracer, s.dmesh, s.scene, s.scene.cameras[c], o, &st);
  std::size_t bad = 0;
  for (float v : image.rgb) bad += !std::isfinite(v);
  if (first_mode) {
    cli::write_image(file, image, true, a.exr_float);
    first = image;
  } else if (image.rgb != first.rgb) {
    throw Error("camera " + std::to_string(c) + ": reordering " + reorder_names[mode] + " changed the image");
  }
  j.begin_object().field("reorder", reorder_names[mode]).field("render_ms", st.render_ms);
  j.field("primary_rays", st.primary).field("secondary_rays", st.secondary).field("shadow_rays", st.shadow);
  j.field("primary_ms", st.primary_ms).field("secondary_ms", st.secondary_ms).field("shadow_ms", st.shadow_ms);
  j.field("primary_mrays_s", mrays(double(st.primary), st.primary_ms));
  j.field("secondary_mrays_s", mrays(double(st.secondary), st.secondary_ms));
  j.field("shadow_mrays_s", mrays(double(st.shadow), st.shadow_ms)).field("non_finite_pixels", bad).end_object();
  if (!a.json)
    std::printf("camera %zu  %s, reorder %s: %.0f ms; rays (count, trace ms, Mrays/s): primary %llu %.0f %.2f, "
                "secondary %llu %.0f %.2f, shadow %llu %.0f %.2f%s\n",
                c, file.c_str(), reorder_names[mode], st.render_ms, (unsigned long long)st.primary, st.primary_ms,
                mrays(double(st.primary), st.primary_ms), (unsigned long long)st.secondary, st.secondary_ms,
                mrays(double(st.secondary), st.secondary_ms), (unsigned long long)st.shadow, st.shadow_ms,
                mrays(double(st.shadow), st.shadow_ms), bad ? (", " + std::to_string(bad) + " NON-FINITE values").c_str() : "");
  return bad == 0;
}

// --render: each selected camera path-traced; with --reorder-sweep once per reordering mode (the images
// must be identical: reordering changes no hit), otherwise with the --reorder mode only.
int render_cameras(Session& s, const Args& a, const TraceOptions& topt, Tracer tracer) {
  std::vector<std::size_t> cams = selected_cameras(s, a.camera_arg);
  cli::Json j;
  j.begin_object().field("scene", s.path).field("method", s.method).field("width", s.tree_width);
  j.field("layout", layout_name(topt.layout)).field("reorder", a.reorder_arg).field("spp", a.ropt.samples);
  j.field("bounces", a.ropt.bounces).field("shadow_rays", a.ropt.shadow_rays).field("seed", a.ropt.seed);
  j.field("image", std::to_string(a.width) + "x" + std::to_string(a.height));
  j.field("default_cameras", s.scene.default_cameras).field("default_light", s.scene.default_light);
  j.key("cameras").begin_array();
  if (!a.json)
    std::printf("scene     %s (%zu triangles)\n%sBVH       %s, %s layout, %u wide, reorder %s\n", s.path.c_str(),
                s.scene.mesh.triangle_count(), cli::default_views_note(s.scene).c_str(), s.method.c_str(),
                layout_name(topt.layout), s.tree_width, a.reorder_arg.c_str());
  std::vector<int> modes;
  std::vector<Tracer> mode_tracers;
  for (int m = 0; m < 3; ++m) {
    if (a.reorder_sweep) {
      modes.push_back(m);
      mode_tracers.push_back(s.tracer_reordering(topt, m));
    } else if (topt.reorder == reorder_modes[m]) {
      modes.push_back(m);
    }
  }
  if (!a.reorder_sweep) mode_tracers.push_back(std::move(tracer));
  for (std::size_t c : cams) {
    std::string file = camera_file(a.image_path, c, cams.size());
    j.begin_object().field("camera", c).field("file", file).key("runs").begin_array();
    Image first;
    for (std::size_t mi = 0; mi < modes.size(); ++mi)
      if (!render_one(s, a, mode_tracers[mi], c, modes[mi], file, mi == 0, first, j)) return cli::failure;
    j.end_array().end_object();
  }
  j.end_array().end_object();
  if (a.json) std::printf("%s\n", j.str().c_str());
  return cli::ok;
}

// The ray sets: the file's, or the cameras' primary rays and the shadow and diffuse rays from their hits.
std::vector<RaySet> make_ray_sets(Session& s, const Args& a, Tracer& tracer, std::vector<Ray>& primary) {
  std::vector<RaySet> sets;
  if (!a.rays_in.empty()) {
    sets.push_back({"file", s.file_rays.empty() ? read_rays(a.rays_in) : std::move(s.file_rays), a.any_hit});
    return sets;
  }
  for (std::size_t c : selected_cameras(s, a.camera_arg)) {
    auto r = camera_rays(s.scene.cameras[c], a.width, a.height);
    primary.insert(primary.end(), r.begin(), r.end());
  }
  std::vector<Hit> primary_hits = tracer.trace(primary);
  if (a.wants("primary")) sets.push_back({"primary", primary, false});
  if (a.wants("shadow")) {
    if (s.scene.lights.empty()) throw Error(s.path + ": the scene has no light for shadow rays");
    sets.push_back({"shadow", shadow_rays(primary, primary_hits, s.scene.lights[0].position).rays, true});
  }
  if (a.wants("diffuse")) sets.push_back({"diffuse", diffuse_rays(primary, primary_hits, s.scene.mesh).rays, false});
  return sets;
}

Query query_of(const RaySet& s) { return s.any_hit ? Query::Any : Query::Closest; }

// Traces the set `repeat` times on the device after a one-ray launch that generates the code; the fastest
// run counts (the machine is noisy) and its hits are kept.
double time_set(Context& ctx, Tracer& t, RaySet& s, unsigned repeat) {
  if (s.rays.empty()) return 0;
  t.trace(std::vector<Ray>(s.rays.begin(), s.rays.begin() + 1), query_of(s));
  cli::TimedTrace timed = cli::fastest_trace(ctx, t, s.rays, query_of(s), repeat);
  s.hits = std::move(timed.hits);
  return timed.ms;
}

// --reorder-sweep: the three modes interleaved, run by run, so the machine's drift hits all alike; a mode
// that changes a hit is an error.
void reorder_sweep(Session& s, const Args& a, const TraceOptions& topt, std::vector<RaySet>& sets) {
  std::vector<Tracer> tracers;
  for (int m = 0; m < 3; ++m) tracers.push_back(s.tracer_reordering(topt, m));
  for (auto& set : sets) {
    if (set.rays.empty()) continue;
    cli::progress("reorder off/on/auto: " + set.name);
    for (int m = 0; m < 3; ++m) set.reorder_ms[m] = INFINITY;
    for (unsigned r = 0; r < a.repeat; ++r)
      for (int m = 0; m < 3; ++m) {
        cli::TimedTrace timed = cli::fastest_trace(s.ctx, tracers[m], set.rays, query_of(set), 1);
        set.reorder_ms[m] = std::min(set.reorder_ms[m], timed.ms);
        for (std::size_t i = 0; i < set.hits.size() && i < timed.hits.size(); ++i)
          if (timed.hits[i].t != set.hits[i].t || (timed.hits[i].id == BVHKIT_INVALID) != (set.hits[i].id == BVHKIT_INVALID))
            throw Error("reordering changed the hit of ray " + std::to_string(i) + " (" + set.name + ")");
      }
  }
}

// --profile: the profiling variants interleaved, run by run, so the machine's drift hits all alike.
void profile_sets(Session& s, const Args& a, const TraceOptions& topt, std::vector<RaySet>& sets) {
  const TraceOptions::Profile variants[4] = {TraceOptions::Profile::Off, TraceOptions::Profile::RepeatLeaves,
                                             TraceOptions::Profile::RepeatNodes, TraceOptions::Profile::SetupOnly};
  std::vector<Tracer> tracers;
  for (auto v : variants) {
    TraceOptions o = topt;
    o.profile = v;
    o.packets = TraceOptions::Packets::Off;  // the profiling variants trace ray by ray, and so does their baseline
    tracers.push_back(s.make_tracer(s.tree_width, o));
  }
  for (auto& set : sets) {
    if (set.rays.empty()) continue;
    cli::progress("profile: " + set.name);
    std::vector<Ray> few(set.rays.begin(), set.rays.begin() + std::min<std::size_t>(64, set.rays.size()));
    for (double& ms : set.profile_ms) ms = INFINITY;
    set.launch_ms = INFINITY;
    for (unsigned r = 0; r < std::max(a.repeat, 3u); ++r) {
      for (int v = 0; v < 4; ++v)
        set.profile_ms[v] = std::min(set.profile_ms[v], cli::fastest_trace(s.ctx, tracers[v], set.rays, query_of(set), 1).ms);
      set.launch_ms = std::min(set.launch_ms, cli::fastest_trace(s.ctx, tracers[3], few, query_of(set), 1).ms);
    }
  }
}

// --batches: each set's per-ray cost in batches of 500 to 200000 rays (at most the set's size): a slice
// from the middle of the set (neighbouring rays, as coherent as the set) and a random sample (fixed seed).
void batch_costs(Session& s, Tracer& tracer, std::vector<RaySet>& sets) {
  std::mt19937 rng(1);
  for (auto& set : sets) {
    if (set.rays.empty()) continue;
    cli::progress("batches: " + set.name);
    for (std::size_t want : {500u, 2000u, 20000u, 200000u}) {
      const std::size_t n = std::min(want, set.rays.size());
      const std::size_t from = (set.rays.size() - n) / 2;
      std::vector<Ray> slice(set.rays.begin() + from, set.rays.begin() + from + n), sample;
      for (std::size_t i = 0; i < n; ++i) sample.push_back(set.rays[rng() % set.rays.size()]);
      set.in_order.push_back({n, 1e6 * cli::fastest_trace(s.ctx, tracer, slice, query_of(set), 10).ms / n});
      set.sampled.push_back({n, 1e6 * cli::fastest_trace(s.ctx, tracer, sample, query_of(set), 10).ms / n});
      if (n < want) break;
    }
  }
}

// --vs-embree: Embree's times (default flags and robust) on the same rays and the hits judged against its
// robust ones in exact arithmetic; true when a hit of ours is shown wrong.
bool compare_with_embree(const Session& s, const Args& a, std::vector<RaySet>& sets) {
  cli::progress("building the Embree scenes");
  embree::Device dev;
  embree::Scene plain(dev, s.scene.mesh), robust(dev, s.scene.mesh, RTC_SCENE_FLAG_ROBUST);
  bool wrong = false;
  for (auto& set : sets) {
    cli::progress("Embree: " + set.name);
    embree::Timing e = embree::time_and_reference(plain, robust, set.rays, set.any_hit, a.repeat);
    set.embree_ms = e.ms;
    set.embree_robust_ms = e.robust_ms;
    set.vs_embree = embree::agree(s.scene.mesh, set.rays, set.hits, e.reference, set.any_hit);
    wrong |= set.vs_embree.ours_wrong > 0;
  }
  return wrong;
}

// A traversal variant of --sweep and its time per ray set.
struct Variant {
  std::string name;
  std::uint32_t width;
  TraceOptions options;
  std::vector<double> ms;
};

// --sweep's variants: every width and layout the tree allows, the main layouts also with each ray count per
// work-item, persistence and local size, and the other triangle packs at the default settings.
std::vector<Variant> sweep_variants(const Session& s, const TraceOptions& topt) {
  struct Shape {
    std::uint32_t width;
    TraceOptions::Layout layout;
  };
  std::vector<Shape> shapes;
  for (Shape sh : {Shape{2, TraceOptions::Layout::Pairs}, Shape{2, TraceOptions::Layout::Nodes},
                   Shape{4, TraceOptions::Layout::Wide}, Shape{8, TraceOptions::Layout::Wide},
                   Shape{8, TraceOptions::Layout::Compressed}})
    if (s.binary_given || sh.width == s.tree_width) shapes.push_back(sh);
  std::vector<Variant> variants;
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
            o.packets = TraceOptions::Packets::Off;
            std::string name = std::to_string(shape.width) + "-wide " + layout_name(shape.layout) +
                               (ordered ? " nearest-first" : shape.width > 2 ? " slot-order" : " left-first") +
                               " rays/item " + std::to_string(rpi) + (persistent ? " persistent" : " fixed") + " local " +
                               std::to_string(ls);
            variants.push_back({name, shape.width, o, {}});
          }
  for (Shape shape : shapes)
    for (unsigned pack : {1u, 4u, 8u}) {
      if (pack == topt.triangle_pack || shape.layout == TraceOptions::Layout::Nodes) continue;
      TraceOptions o = topt;
      o.layout = shape.layout;
      o.triangle_pack = pack;
      o.packets = TraceOptions::Packets::Off;
      variants.push_back({std::to_string(shape.width) + "-wide " + layout_name(shape.layout) + " triangle pack " +
                              std::to_string(pack) + " (other options default)",
                          shape.width, o, {}});
    }
  for (Shape shape : shapes)
    if (shape.layout == TraceOptions::Layout::Wide || shape.layout == TraceOptions::Layout::Pairs) {
      TraceOptions o = topt;
      o.layout = shape.layout;
      o.packets = TraceOptions::Packets::On;
      variants.push_back({std::to_string(shape.width) + "-wide " + layout_name(shape.layout) +
                              " packets of 8 rays (other options default)",
                          shape.width, o, {}});
    }
  return variants;
}

void time_variants(Session& s, const Args& a, const std::vector<RaySet>& sets, std::vector<Variant>& variants) {
  for (auto& v : variants) {
    cli::progress("sweep: " + v.name);
    Tracer t = s.make_tracer(v.width, v.options);
    for (const auto& set : sets) {
      RaySet copy{set.name, set.rays, set.any_hit};
      v.ms.push_back(time_set(s.ctx, t, copy, a.repeat));
    }
  }
}

void write_json(const Session& s, const Args& a, const TraceOptions& topt, const Tracer& tracer,
                const std::vector<RaySet>& sets, const std::vector<Variant>& variants) {
  cli::Json j;
  j.begin_object();
  j.field("scene", s.path).field("method", s.method).field("triangles", s.scene.mesh.triangle_count());
  j.field("default_cameras", s.scene.default_cameras).field("default_light", s.scene.default_light);
  j.field("width", s.tree_width).field("layout", layout_name(topt.layout)).field("reorder", a.reorder_arg);
  j.field("device", s.ctx.device_name()).field("variant", describe(topt, s.tree_width)).field("repeat", a.repeat);
  j.field("reorder_batches_sorted", tracer.reorder_counts().sorted)
      .field("reorder_batches_kept_in_order", tracer.reorder_counts().kept_in_order);
  for (auto& set : sets) {
    j.key(set.name).begin_object();
    j.field("rays", set.rays.size()).field("any_hit", set.any_hit).field("trace_ms", set.trace_ms);
    j.field("packets", set.in_packets);
    j.field("mrays_s", mrays(set.rays.size(), set.trace_ms));
    if (a.reorder_sweep)
      for (int m = 0; m < 3; ++m)
        j.field(std::string("reorder_") + reorder_names[m] + "_mrays_s", mrays(set.rays.size(), set.reorder_ms[m]));
    if (a.profile) {
      Shares sh = profile_shares(set);
      j.key("profile").begin_object().field("trace_ms", set.profile_ms[0]).field("leaf_tests", sh.leaves);
      j.field("node_tests", sh.nodes).field("ray_setup", sh.setup).field("launch", sh.launch).field("rest", sh.rest);
      j.end_object();
    }
    if (a.batches) {
      j.key("batches").begin_array();
      for (std::size_t b = 0; b < set.in_order.size(); ++b)
        j.begin_object().field("rays", set.in_order[b].first).field("in_order_ns_per_ray", set.in_order[b].second)
            .field("sampled_ns_per_ray", set.sampled[b].second).end_object();
      j.end_array();
    }
    if (a.vs_embree) {
      j.field("embree_mrays_s", mrays(set.rays.size(), set.embree_ms));
      j.field("embree_robust_mrays_s", mrays(set.rays.size(), set.embree_robust_ms));
      j.field("ratio_vs_embree", set.embree_ms / set.trace_ms).field("ratio_vs_embree_robust", set.embree_robust_ms / set.trace_ms);
      j.field("mismatches", set.vs_embree.mismatches()).field("id_ties", set.vs_embree.ties);
      j.field("ours_wrong", set.vs_embree.ours_wrong).field("embree_wrong", set.vs_embree.reference_wrong);
      j.field("on_edge", set.vs_embree.on_edge);
      j.field("max_rel_t_error", set.vs_embree.max_rel_t).field("max_exact_rel_t_error", set.vs_embree.max_exact_rel_t);
    }
    j.end_object();
  }
  if (a.sweep) {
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
}

// The optional tables of the text report: reordering, profile, sweep.
void print_extra_tables(const Args& a, const std::vector<RaySet>& sets, const std::vector<Variant>& variants) {
  if (a.reorder_sweep) {
    std::printf("\nreordering (Mrays/s, the sort included)   off        on      auto   on/off\n");
    for (auto& s : sets)
      std::printf("  %-36s %9.2f %9.2f %9.2f %8.3f\n", s.name.c_str(), mrays(s.rays.size(), s.reorder_ms[0]),
                  mrays(s.rays.size(), s.reorder_ms[1]), mrays(s.rays.size(), s.reorder_ms[2]),
                  s.reorder_ms[1] > 0 ? s.reorder_ms[0] / s.reorder_ms[1] : 0.0);
  }
  if (a.profile) {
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
  if (a.batches) {
    std::printf("\nbatches (ns per ray; in brackets: against the largest batch)   in order          sampled\n");
    for (auto& set : sets)
      for (std::size_t b = 0; b < set.in_order.size(); ++b)
        std::printf("  %-8s %8zu rays %28.1f (%.2f) %10.1f (%.2f)\n", set.name.c_str(), set.in_order[b].first,
                    set.in_order[b].second, set.in_order[b].second / set.in_order.back().second, set.sampled[b].second,
                    set.sampled[b].second / set.sampled.back().second);
  }
  if (a.vs_embree)
    std::printf("(ratio = bvhkit speed / Embree speed, same rays, same run; Mrays/s of the fastest of %u runs;\n"
                " mismatches judged by exact arithmetic: ours wrong / Embree wrong / within float noise of an edge)\n",
                a.repeat);
  if (a.sweep) {
    std::printf("\nsweep (Mrays/s)%*s", 48, "");
    for (auto& s : sets) std::printf(" %9s", s.name.c_str());
    std::printf("\n");
    for (auto& v : variants) {
      std::printf("  %-60s", v.name.c_str());
      for (std::size_t k = 0; k < sets.size(); ++k) std::printf(" %9.2f", mrays(sets[k].rays.size(), v.ms[k]));
      std::printf("\n");
    }
  }
}

void print_text(const Session& s, const Args& a, const TraceOptions& topt, const Tracer& tracer,
                const std::vector<RaySet>& sets, const std::vector<Variant>& variants) {
  std::printf("scene     %s (%zu triangles)\n%sBVH       %s\nlayout    %s, %u wide\ndevice    %s\nvariant   %s\n",
              s.path.c_str(), s.scene.mesh.triangle_count(), cli::default_views_note(s.scene).c_str(), s.method.c_str(),
              layout_name(topt.layout), s.tree_width, s.ctx.device_name().c_str(), describe(topt, s.tree_width).c_str());
  if (topt.reorder != TraceOptions::Reorder::Off)
    std::printf("reorder   %s: %llu trace calls sorted, %llu kept in order (repeats counted)\n", a.reorder_arg.c_str(),
                (unsigned long long)tracer.reorder_counts().sorted, (unsigned long long)tracer.reorder_counts().kept_in_order);
  std::printf("\n%-8s %10s %10s %9s", "rays", "count", "trace ms", "Mrays/s");
  if (a.vs_embree)
    std::printf(" %9s %9s %8s %8s %10s %17s %6s %10s", "Embree", "robust", "ratio", "ratio-r", "mismatch",
                "ours/Embree/edge", "ties", "max rel t");
  std::printf(" %8s\n", "packets");
  for (auto& set : sets) {
    std::printf("%-8s %10zu %10.2f %9.2f", set.name.c_str(), set.rays.size(), set.trace_ms, mrays(set.rays.size(), set.trace_ms));
    if (a.vs_embree)
      std::printf(" %9.2f %9.2f %8.2f %8.2f %10zu %7zu/%4zu/%4zu %6zu %10.2g", mrays(set.rays.size(), set.embree_ms),
                  mrays(set.rays.size(), set.embree_robust_ms), set.embree_ms / set.trace_ms,
                  set.embree_robust_ms / set.trace_ms, set.vs_embree.mismatches(), set.vs_embree.ours_wrong,
                  set.vs_embree.reference_wrong, set.vs_embree.on_edge, set.vs_embree.ties, set.vs_embree.max_rel_t);
    std::printf(" %8s\n", set.in_packets ? "yes" : "no");
  }
  print_extra_tables(a, sets, variants);
  if (!a.image_path.empty()) std::printf("written   %s\n", a.image_path.c_str());
}

// Everything after parsing: load, build, trace and report; the exit code.
int run(const Args& a) {
  std::string path;
  cli::progress("loading " + a.scene_arg);
  Scene scene = cli::load_scene_arg(a.scene_arg, path, LoadOptions{!a.image_path.empty() || a.render_mode});
  Context ctx(a.device_spec);
  Session s(ctx, path, std::move(scene));
  TraceOptions topt = a.topt;
  make_tree(s, a, topt);
  Tracer tracer = s.make_tracer(s.tree_width, topt);
  topt = tracer.options();  // the layout Auto resolved
  if (a.render_mode) return render_cameras(s, a, topt, std::move(tracer));
  std::vector<Ray> primary;
  std::vector<RaySet> sets = make_ray_sets(s, a, tracer, primary);
  for (auto& set : sets) {
    cli::progress("tracing " + std::to_string(set.rays.size()) + " " + set.name + " rays");
    std::uint64_t packet_calls = tracer.packet_counts().in_packets;
    set.trace_ms = time_set(ctx, tracer, set, a.repeat);
    set.in_packets = tracer.packet_counts().in_packets > packet_calls;
  }
  if (a.reorder_sweep) reorder_sweep(s, a, topt, sets);
  if (a.profile) profile_sets(s, a, topt, sets);
  if (a.batches) batch_costs(s, tracer, sets);
  const bool wrong = a.vs_embree && compare_with_embree(s, a, sets);
  std::vector<Variant> variants;
  if (a.sweep) {
    variants = sweep_variants(s, topt);
    time_variants(s, a, sets, variants);
  }
  if (!a.image_path.empty() && !primary.empty()) {
    std::vector<Hit> first(sets[0].name == "primary" ? sets[0].hits : tracer.trace(primary));
    cli::write_image(a.image_path, shade_hits(primary, first, s.scene, a.width, a.height), false);
  }
  if (!a.hits_out.empty()) write_hits(a.hits_out, sets[0].hits);
  if (a.json)
    write_json(s, a, topt, tracer, sets, variants);
  else
    print_text(s, a, topt, tracer, sets, variants);
  return wrong ? cli::failure : cli::ok;
}

}  // namespace

int main(int argc, char** argv) {
  Args args = parse_args(argc, argv);
  try {
    return run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bvh-trace: %s\n", e.what());
    return cli::failure;
  }
}
