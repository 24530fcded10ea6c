// Scenes: the format dispatch behind load_scene, the default views of files without cameras or lights, and
// the Mesh checks. The readers themselves are gltf.cpp, obj.cpp and ply.cpp.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>

#include "bvhkit/error.hpp"
#include "scene_formats.hpp"

#ifndef BVHKIT_DEFAULT_SCENE_DIR
#define BVHKIT_DEFAULT_SCENE_DIR "../shared/scenes"
#endif

namespace bvhkit {

std::string scene_dir() {
  const char* env = std::getenv("BVHKIT_SCENES");
  return env && *env ? env : BVHKIT_DEFAULT_SCENE_DIR;
}

void Mesh::check() const {
  if (positions.size() % 3) throw Error("mesh: positions hold " + std::to_string(positions.size()) + " floats, not a multiple of 3");
  if (indices.size() % 3) throw Error("mesh: indices hold " + std::to_string(indices.size()) + " values, not a multiple of 3");
  for (std::size_t i = 0; i < positions.size(); ++i)
    if (!std::isfinite(positions[i]))
      throw Error("mesh: vertex " + std::to_string(i / 3) + " has a non-finite coordinate");
  std::size_t nv = vertex_count();
  for (std::size_t i = 0; i < indices.size(); ++i)
    if (indices[i] >= nv)
      throw Error("mesh: triangle " + std::to_string(i / 3) + " has vertex index " + std::to_string(indices[i]) +
                  ", out of range for " + std::to_string(nv) + " vertices");
}

std::uint64_t Mesh::geometry_hash() const {
  std::uint64_t h = 1469598103934665603ull;
  for (std::uint32_t idx : indices) {
    const unsigned char* p = reinterpret_cast<const unsigned char*>(&positions[3 * std::size_t(idx)]);
    for (int b = 0; b < 12; ++b) h = (h ^ p[b]) * 1099511628211ull;
  }
  return h;
}

void detail::add_fan(std::vector<std::uint32_t>& indices, const std::uint32_t* polygon, std::size_t count) {
  for (std::size_t k = 1; k + 1 < count; ++k) indices.insert(indices.end(), {polygon[0], polygon[k], polygon[k + 1]});
}

void add_default_views(Scene& scene) {
  if (!scene.cameras.empty() && !scene.lights.empty()) return;
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  const auto& p = scene.mesh.positions;
  if (!scene.mesh.indices.empty()) {
    for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (std::uint32_t i : scene.mesh.indices)
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], double(p[3 * std::size_t(i) + k]));
        hi[k] = std::max(hi[k], double(p[3 * std::size_t(i) + k]));
      }
  }
  double c[3], r = 0;
  for (int k = 0; k < 3; ++k) {
    c[k] = 0.5 * (lo[k] + hi[k]);
    r += 0.25 * (hi[k] - lo[k]) * (hi[k] - lo[k]);
  }
  r = std::max(std::sqrt(r), 1e-3);  // the bounding sphere's radius
  const float yfov = 0.785398f;       // 45 degrees: the sphere fits at distance r / sin(yfov / 2)
  const double distance = r / std::sin(0.5 * yfov);
  auto at = [&](double x, double y, double z) {
    return std::array<float, 3>{float(c[0] + x), float(c[1] + y), float(c[2] + z)};
  };
  if (scene.cameras.empty()) {
    scene.default_cameras = true;
    const double d = distance, diag = distance / std::sqrt(3.0);
    struct View {
      const char* name;
      double dir[3], up[3];
    } views[] = {{"default front (+z)", {0, 0, 1}, {0, 1, 0}},
                 {"default diagonal (+x +y +z)", {diag / d, diag / d, diag / d}, {0, 1, 0}},
                 {"default top (+y)", {0, 1, 0}, {0, 0, -1}}};
    for (const View& v : views) {
      Camera cam;
      cam.name = v.name;
      cam.position = at(v.dir[0] * d, v.dir[1] * d, v.dir[2] * d);
      cam.forward = {float(-v.dir[0]), float(-v.dir[1]), float(-v.dir[2])};
      cam.up = {float(v.up[0]), float(v.up[1]), float(v.up[2])};
      cam.yfov = yfov;
      scene.cameras.push_back(cam);
    }
  }
  if (scene.lights.empty()) {
    scene.default_light = true;
    Light l;
    l.name = "default (above the bounding box)";
    l.position = at(0, 0.5 * (hi[1] - lo[1]) + r, 0);
    l.direction = {0, -1, 0};
    l.intensity = float(4 * 3.14159265 * r * r);  // lights the box's far side about as a unit light at distance 1
    scene.lights.push_back(l);
  }
}

namespace {
bool ends_with(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i]) return false;
  return true;
}
}  // namespace

Scene load_scene_from_memory(const std::string& bytes, const std::string& name, const std::string& base_dir,
                             const LoadOptions& options) {
  Scene scene;
  if (bytes.compare(0, 4, "glTF") == 0) scene = detail::load_gltf(bytes, name, base_dir, options);
  else if (bytes.compare(0, 4, "ply\n") == 0 || bytes.compare(0, 5, "ply\r\n") == 0) scene = detail::load_ply(bytes, name, options);
  else if (ends_with(name, ".obj")) scene = detail::load_obj(bytes, name, base_dir, options);
  else if (ends_with(name, ".ply")) throw Error(name + ": not a PLY file (it does not start with \"ply\")");
  else scene = detail::load_gltf(bytes, name, base_dir, options);
  if (options.default_views) add_default_views(scene);
  return scene;
}

Scene load_scene(const std::string& path, const LoadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open the file");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() >= (std::size_t(1) << 32)) throw Error(path + ": larger than 4 GiB, not supported");
  std::string dir = path.find('/') == std::string::npos ? "" : path.substr(0, path.rfind('/'));
  return load_scene_from_memory(bytes, path, dir, options);
}

}  // namespace bvhkit
