#include "cli.hpp"

#include <unistd.h>

#include <fstream>

#include "bvhkit/context.hpp"
#include "bvhkit/error.hpp"
#include "bvhkit/scene.hpp"
#include "procedural.hpp"

namespace bvhkit::cli {

void device_options(Parser& p, std::string& spec) {
  p.option("--device", "SPEC", "OpenCL device: \"platform substring\" or \"platform/device\", case-insensitive\n"
           "(default $BVHKIT_DEVICE, else the PoCL CPU device; see --list-devices)", [&spec](const std::string& v) { spec = v; });
  p.action("--list-devices", "list the OpenCL devices with what bvhkit uses of them, and exit", [] {
    std::vector<DeviceInfo> devices = list_devices();
    if (devices.empty()) std::printf("no OpenCL device found (is pocl-opencl-icd installed?)\n");
    for (std::size_t i = 0; i < devices.size(); ++i) {
      const DeviceInfo& d = devices[i];
      std::printf("%zu  --device \"%s\"\n", i, d.selector.c_str());
      std::printf("   type %s, %s, %u compute units\n", d.type.c_str(), d.version.c_str(), d.compute_units);
      std::printf("   memory %.0f MiB (%.0f MiB per buffer), local memory %.0f KiB, work-groups up to %zu\n",
                  double(d.global_memory) / 1048576.0, double(d.max_allocation) / 1048576.0,
                  double(d.local_memory) / 1024.0, d.max_work_group_size);
      std::printf("   cl_khr_fp64 %s (tracing), 64-bit atomics %s (sah, sbvh, prbvh), handoffs %s\n",
                  d.fp64 ? "yes" : "NO", d.int64_atomics ? "yes" : "NO", d.atomic_handoff ? "atomic" : "fenced");
    }
    std::exit(ok);
  });
}

void progress(const std::string& what) {
  if (isatty(2)) std::fprintf(stderr, "%s\n", what.c_str());
}

std::string default_views_note(const Scene& scene) {
  std::string note;
  if (scene.default_cameras) note += "the file has no camera: 3 default views framing its bounding box";
  if (scene.default_light) note += std::string(note.empty() ? "the file" : ";") + " has no light: a default one above it";
  return note.empty() ? note : "views     " + note + " (README, Scene input)\n";
}

std::string resolve_scene(const std::string& arg) {
  if (std::ifstream(arg)) return arg;
  std::string dir = scene_dir();
  for (const std::string& candidate : {dir + "/" + arg, dir + "/" + arg + ".glb"})
    if (std::ifstream(candidate)) return candidate;
  return arg;  // the loader names the missing file
}

// A count in lo..hi (lo >= 1) written as text, or 0 when it is not one.
static std::uint32_t count_in(const std::string& text, std::uint32_t lo, std::uint32_t hi) {
  try {
    std::uint32_t v = parse_uint32(text);
    return v >= lo && v <= hi ? v : 0;
  } catch (const Error&) {
    return 0;
  }
}

Scene load_scene_arg(const std::string& arg, std::string& name, const LoadOptions& options) {
  if (arg.rfind("grid:", 0) == 0) {
    std::uint32_t n = count_in(arg.substr(5), 1, 30000);
    if (n == 0) throw Error("scene " + arg + ": the grid size must be in 1..30000");
    name = arg;
    Scene scene;
    scene.mesh = scenes::grid(n);
    if (options.default_views) add_default_views(scene);
    return scene;
  }
  if (arg.rfind("tile:", 0) == 0) {  // tile:NAME:K
    std::size_t colon = arg.rfind(':');
    std::uint32_t k = colon > 5 ? count_in(arg.substr(colon + 1), 1, 64) : 0;
    if (k == 0) throw Error("scene " + arg + ": want tile:NAME:K with K copies per side in 1..64");
    std::string inner;
    Scene base = load_scene_arg(arg.substr(5, colon - 5), inner, options);
    name = arg;
    return scenes::tile(base, k);
  }
  name = resolve_scene(arg);
  return load_scene(name, options);
}

}  // namespace bvhkit::cli
