// libFuzzer target: the glTF loader (JSON and binary) on arbitrary bytes must either load or throw Error.
#include <cstddef>
#include <cstdint>
#include <string>

#include "bvhkit/error.hpp"
#include "bvhkit/scene.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    bvhkit::Scene s = bvhkit::load_scene_from_memory(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    s.mesh.check();  // a loaded scene is always a consistent mesh
  } catch (const bvhkit::Error&) {
  }
  return 0;
}
