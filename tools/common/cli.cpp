#include "cli.hpp"

#include <fstream>

#include "bvhkit/scene.hpp"

namespace bvhkit::cli {

std::string resolve_scene(const std::string& arg) {
  if (std::ifstream(arg)) return arg;
  std::string dir = scene_dir();
  for (const std::string& candidate : {dir + "/" + arg, dir + "/" + arg + ".glb"})
    if (std::ifstream(candidate)) return candidate;
  return arg;  // the loader names the missing file
}

}  // namespace bvhkit::cli
