#include "cli.hpp"

#include <unistd.h>

#include <fstream>

#include "bvhkit/error.hpp"
#include "bvhkit/scene.hpp"
#include "procedural.hpp"

namespace bvhkit::cli {

void progress(const std::string& what) {
  if (isatty(2)) std::fprintf(stderr, "%s\n", what.c_str());
}

std::string resolve_scene(const std::string& arg) {
  if (std::ifstream(arg)) return arg;
  std::string dir = scene_dir();
  for (const std::string& candidate : {dir + "/" + arg, dir + "/" + arg + ".glb"})
    if (std::ifstream(candidate)) return candidate;
  return arg;  // the loader names the missing file
}

Scene load_scene_arg(const std::string& arg, std::string& name) {
  if (arg.rfind("grid:", 0) == 0) {
    unsigned long n = to_uint(arg.substr(5));
    if (n < 1 || n > 30000) throw Error("scene " + arg + ": the grid size must be in 1..30000");
    name = arg;
    Scene scene;
    scene.mesh = scenes::grid(std::uint32_t(n));
    return scene;
  }
  name = resolve_scene(arg);
  return load_scene(name, LoadOptions{false});
}

}  // namespace bvhkit::cli
