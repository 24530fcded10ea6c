#include "cli.hpp"

#include <unistd.h>

#include <fstream>

#include "bvhkit/scene.hpp"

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

}  // namespace bvhkit::cli
