// Wavefront OBJ through tinyobjloader (Debian's libtinyobjloader-dev): positions and faces (v, v/vt, v//vn,
// v/vt/vn; negative indices relative to the vertices so far), polygons split as fans from their first
// vertex, faces in file order across groups and objects, and the .mtl materials' diffuse (Kd) and
// emitted (Ke) colours.
#include <tiny_obj_loader.h>

#include <cmath>
#include <sstream>

#include "bvhkit/error.hpp"
#include "scene_formats.hpp"

namespace bvhkit::detail {

Scene load_obj(const std::string& text, const std::string& name, const std::string& base_dir, const LoadOptions& options) {
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  std::istringstream in(text);
  tinyobj::MaterialFileReader mtl(base_dir.empty() ? "./" : base_dir + "/");
  // Not triangulated by the reader: its fans would be ours, but its "simple" method reorders some polygons.
  if (!tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in, &mtl, false)) {
    while (!err.empty() && err.back() == '\n') err.pop_back();
    throw Error(name + ": not a valid OBJ file: " + (err.empty() ? "unknown parse error" : err));
  }
  Scene scene;
  Mesh& mesh = scene.mesh;
  mesh.positions.assign(attrib.vertices.begin(), attrib.vertices.end());
  const std::size_t nv = mesh.vertex_count();
  std::uint32_t default_material = std::uint32_t(materials.size());
  bool default_used = false;
  if (options.materials)
    for (const auto& m : materials) {
      Material out;
      out.name = m.name;
      out.base_color = {float(m.diffuse[0]), float(m.diffuse[1]), float(m.diffuse[2])};
      out.emission = {float(m.emission[0]), float(m.emission[1]), float(m.emission[2])};
      scene.materials.push_back(out);
    }
  else
    scene.skipped.materials = std::uint32_t(materials.size());
  std::vector<std::uint32_t> polygon;
  for (const auto& shape : shapes) {
    std::size_t at = 0;
    for (std::size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f) {
      const std::size_t count = shape.mesh.num_face_vertices[f];
      polygon.clear();
      for (std::size_t k = 0; k < count; ++k) {
        int v = shape.mesh.indices[at + k].vertex_index;
        if (v < 0 || std::size_t(v) >= nv)
          throw Error(name + ": face " + std::to_string(f) + " of '" + shape.name + "' names vertex " + std::to_string(v + 1) +
                      " of " + std::to_string(nv));
        polygon.push_back(std::uint32_t(v));
      }
      at += count;
      const std::size_t before = mesh.indices.size();
      add_fan(mesh.indices, polygon.data(), polygon.size());
      if (options.materials) {
        int m = f < shape.mesh.material_ids.size() ? shape.mesh.material_ids[f] : -1;
        bool known = m >= 0 && std::size_t(m) < materials.size();
        default_used |= !known;
        scene.material_ids.insert(scene.material_ids.end(), (mesh.indices.size() - before) / 3,
                                  known ? std::uint32_t(m) : default_material);
      }
    }
  }
  if (default_used) scene.materials.push_back(Material{"default"});
  for (float x : mesh.positions)
    if (!std::isfinite(x)) throw Error(name + ": a vertex has a non-finite position");
  return scene;
}

}  // namespace bvhkit::detail
