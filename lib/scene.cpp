// glTF 2.0 loading through tinygltf: flattens the default scene to world-space triangles.
#include <tiny_gltf.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <glm/glm.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>

#include "bvhkit/error.hpp"
#include "bvhkit/scene.hpp"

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

namespace {

// Keeps image bytes undecoded: a BVH build or a path tracer using base colours needs no textures.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

struct Loader {
  const std::string& path;
  const tinygltf::Model& model;
  const LoadOptions& options;
  Scene scene;
  int default_material = -1;

  [[noreturn]] void fail(const std::string& what) const { throw Error(path + ": " + what); }

  // A pointer to element 0 of an accessor and its stride, with every byte it spans checked in range.
  const unsigned char* accessor_data(int index, int expect_type, std::size_t& stride, std::size_t& count,
                                     int& component, const std::string& what) const {
    if (index < 0 || index >= int(model.accessors.size())) fail(what + ": accessor " + std::to_string(index) + " does not exist");
    const auto& acc = model.accessors[index];
    if (acc.sparse.isSparse) fail(what + ": sparse accessors are not supported");
    if (acc.type != expect_type) fail(what + ": accessor " + std::to_string(index) + " has the wrong type");
    if (acc.bufferView < 0 || acc.bufferView >= int(model.bufferViews.size()))
      fail(what + ": accessor " + std::to_string(index) + " has no buffer view");
    const auto& view = model.bufferViews[acc.bufferView];
    if (view.buffer < 0 || view.buffer >= int(model.buffers.size())) fail(what + ": buffer view has no buffer");
    const auto& buf = model.buffers[view.buffer];
    component = acc.componentType;
    int csize = tinygltf::GetComponentSizeInBytes(acc.componentType);
    int ncomp = tinygltf::GetNumComponentsInType(acc.type);
    if (csize <= 0 || ncomp <= 0) fail(what + ": accessor " + std::to_string(index) + " has an invalid component type");
    std::size_t elem = std::size_t(csize) * ncomp;
    stride = view.byteStride ? view.byteStride : elem;
    count = acc.count;
    std::size_t begin = view.byteOffset + acc.byteOffset;
    std::size_t span = count ? (count - 1) * stride + elem : 0;
    if (acc.byteOffset + span > view.byteLength || view.byteOffset + view.byteLength > buf.data.size())
      fail(what + ": accessor " + std::to_string(index) + " reaches past the end of its buffer");
    return buf.data.data() + begin;
  }

  // Counts an attribute the job does not use (all but POSITION) without reading its data.
  void skip_attribute(const std::string& name, int index) {
    if (name == "POSITION") return;
    ++scene.skipped.attributes;
    if (index >= 0 && index < int(model.accessors.size())) {
      const auto& acc = model.accessors[index];
      int csize = tinygltf::GetComponentSizeInBytes(acc.componentType), ncomp = tinygltf::GetNumComponentsInType(acc.type);
      if (csize > 0 && ncomp > 0) scene.skipped.attribute_bytes += std::uint64_t(acc.count) * csize * ncomp;
    }
  }

  void add_primitive(const tinygltf::Primitive& prim, const glm::dmat4& m, const std::string& where) {
    int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
    if (mode > TINYGLTF_MODE_TRIANGLE_FAN) fail(where + ": unsupported primitive mode " + std::to_string(mode));
    if (mode < TINYGLTF_MODE_TRIANGLES) return;  // points and lines hold no triangles
    for (const auto& [name, index] : prim.attributes) skip_attribute(name, index);
    for (const auto& target : prim.targets)
      for (const auto& [name, index] : target) skip_attribute("", index);
    auto pos_it = prim.attributes.find("POSITION");
    if (pos_it == prim.attributes.end()) fail(where + ": primitive has no POSITION attribute");
    std::size_t stride, nv;
    int comp;
    const unsigned char* pos = accessor_data(pos_it->second, TINYGLTF_TYPE_VEC3, stride, nv, comp, where + " POSITION");
    if (comp != TINYGLTF_COMPONENT_TYPE_FLOAT) fail(where + ": POSITION must be float");

    auto& mesh = scene.mesh;
    std::size_t base = mesh.vertex_count();
    for (std::size_t i = 0; i < nv; ++i) {
      float p[3];
      std::memcpy(p, pos + i * stride, sizeof p);
      glm::dvec4 w = m * glm::dvec4(p[0], p[1], p[2], 1.0);
      for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(p[k]) || !std::isfinite(w[k]))
          fail(where + ": vertex " + std::to_string(i) + " has a non-finite position");
        mesh.positions.push_back(float(w[k]));
      }
    }

    std::vector<std::uint32_t> idx;
    if (prim.indices >= 0) {
      std::size_t istride, ni;
      const unsigned char* data = accessor_data(prim.indices, TINYGLTF_TYPE_SCALAR, istride, ni, comp, where + " indices");
      idx.resize(ni);
      for (std::size_t i = 0; i < ni; ++i) {
        const unsigned char* e = data + i * istride;
        switch (comp) {
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: idx[i] = *e; break;
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { std::uint16_t v; std::memcpy(&v, e, 2); idx[i] = v; break; }
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { std::uint32_t v; std::memcpy(&v, e, 4); idx[i] = v; break; }
          default: fail(where + ": indices must be unsigned byte, short or int");
        }
        if (idx[i] >= nv)
          fail(where + ": index " + std::to_string(idx[i]) + " out of range (" + std::to_string(nv) + " vertices)");
      }
    } else {
      idx.resize(nv);
      for (std::size_t i = 0; i < nv; ++i) idx[i] = std::uint32_t(i);
    }

    std::vector<std::uint32_t> tris;
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      if (idx.size() % 3) fail(where + ": triangle list with " + std::to_string(idx.size()) + " indices, not a multiple of 3");
      tris = std::move(idx);
    } else if (idx.size() >= 3) {
      for (std::size_t i = 0; i + 2 < idx.size(); ++i) {
        if (mode == TINYGLTF_MODE_TRIANGLE_STRIP)  // keep the winding of every other triangle
          tris.insert(tris.end(), {idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]});
        else
          tris.insert(tris.end(), {idx[i + 1], idx[i + 2], idx[0]});
      }
    }
    for (std::uint32_t i : tris) mesh.indices.push_back(std::uint32_t(base + i));
    if (options.materials) {
      int mat = prim.material;
      if (mat >= int(scene.materials.size())) fail(where + ": material " + std::to_string(mat) + " does not exist");
      if (mat < 0) {
        if (default_material < 0) {
          default_material = int(scene.materials.size());
          scene.materials.push_back(Material{"default"});
        }
        mat = default_material;
      }
      scene.material_ids.insert(scene.material_ids.end(), tris.size() / 3, std::uint32_t(mat));
    }
  }

  static glm::dmat4 local_matrix(const tinygltf::Node& n) {
    if (n.matrix.size() == 16) return glm::make_mat4(n.matrix.data());
    glm::dmat4 m(1.0);
    if (n.translation.size() == 3) m[3] = glm::dvec4(n.translation[0], n.translation[1], n.translation[2], 1.0);
    if (n.rotation.size() == 4)
      m = m * glm::mat4_cast(glm::dquat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
    if (n.scale.size() == 3) m = m * glm::scale(glm::dmat4(1.0), glm::dvec3(n.scale[0], n.scale[1], n.scale[2]));
    return m;
  }

  static std::array<float, 3> to3(const glm::dvec3& v) { return {float(v.x), float(v.y), float(v.z)}; }

  void visit(int index, const glm::dmat4& parent, std::vector<int>& stack) {
    if (index < 0 || index >= int(model.nodes.size())) fail("node " + std::to_string(index) + " does not exist");
    for (int s : stack)
      if (s == index) fail("node " + std::to_string(index) + " is its own ancestor (cycle in the node graph)");
    stack.push_back(index);
    const auto& node = model.nodes[index];
    glm::dmat4 m = parent * local_matrix(node);
    std::string where = "node " + std::to_string(index) + (node.name.empty() ? "" : " '" + node.name + "'");
    if (node.mesh >= 0) {
      if (node.mesh >= int(model.meshes.size())) fail(where + ": mesh " + std::to_string(node.mesh) + " does not exist");
      const auto& mesh = model.meshes[node.mesh];
      for (std::size_t p = 0; p < mesh.primitives.size(); ++p)
        add_primitive(mesh.primitives[p], m, where + " mesh " + std::to_string(node.mesh) + " primitive " + std::to_string(p));
    }
    glm::dvec3 origin(m[3]);
    glm::dvec3 forward = glm::normalize(glm::dvec3(m * glm::dvec4(0, 0, -1, 0)));
    if (node.camera >= 0 && node.camera < int(model.cameras.size())) {
      const auto& cam = model.cameras[node.camera];
      if (cam.type == "perspective") {
        Camera c;
        c.name = cam.name.empty() ? node.name : cam.name;
        c.position = to3(origin);
        c.forward = to3(forward);
        c.up = to3(glm::normalize(glm::dvec3(m * glm::dvec4(0, 1, 0, 0))));
        c.yfov = float(cam.perspective.yfov);
        c.aspect = float(cam.perspective.aspectRatio);
        scene.cameras.push_back(c);
      }
    }
    if (auto ext = node.extensions.find("KHR_lights_punctual"); ext != node.extensions.end() && ext->second.Has("light")) {
      int li = ext->second.Get("light").GetNumberAsInt();
      if (li < 0 || li >= int(model.lights.size())) fail(where + ": light " + std::to_string(li) + " does not exist");
      const auto& src = model.lights[li];
      Light l;
      l.name = src.name;
      l.type = src.type == "spot" ? Light::Type::Spot : src.type == "directional" ? Light::Type::Directional : Light::Type::Point;
      l.position = to3(origin);
      l.direction = to3(forward);
      if (src.color.size() == 3) l.color = {float(src.color[0]), float(src.color[1]), float(src.color[2])};
      l.intensity = float(src.intensity);
      scene.lights.push_back(l);
    }
    for (int child : node.children) visit(child, m, stack);
    stack.pop_back();
  }

  void load_materials() {
    for (const auto& src : model.materials) {
      Material m;
      m.name = src.name;
      const auto& bc = src.pbrMetallicRoughness.baseColorFactor;
      if (bc.size() >= 3) m.base_color = {float(bc[0]), float(bc[1]), float(bc[2])};
      double strength = 1.0;
      if (auto ext = src.extensions.find("KHR_materials_emissive_strength"); ext != src.extensions.end() &&
          ext->second.Has("emissiveStrength"))
        strength = ext->second.Get("emissiveStrength").GetNumberAsDouble();
      if (src.emissiveFactor.size() == 3)
        for (int k = 0; k < 3; ++k) m.emission[k] = float(src.emissiveFactor[k] * strength);
      scene.materials.push_back(m);
    }
  }

  void run() {
    if (options.materials) load_materials();
    else scene.skipped.materials = std::uint32_t(model.materials.size());
    scene.skipped.images = std::uint32_t(model.images.size());
    if (model.scenes.empty()) fail("the file has no scene");
    int s = model.defaultScene >= 0 ? model.defaultScene : 0;
    if (s >= int(model.scenes.size())) fail("default scene " + std::to_string(s) + " does not exist");
    std::vector<int> stack;
    for (int root : model.scenes[s].nodes) visit(root, glm::dmat4(1.0), stack);
  }
};

}  // namespace

Scene load_scene_from_memory(const std::string& bytes, const std::string& name, const std::string& base_dir,
                             const LoadOptions& options) {
  tinygltf::TinyGLTF gltf;
  gltf.SetImageLoader(skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  bool binary = bytes.size() >= 4 && bytes.compare(0, 4, "glTF") == 0;
  bool ok = binary ? gltf.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                               unsigned(bytes.size()), base_dir)
                   : gltf.LoadASCIIFromString(&model, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir);
  if (!ok) {
    while (!err.empty() && err.back() == '\n') err.pop_back();
    throw Error(name + ": not a valid glTF file: " + (err.empty() ? "unknown parse error" : err));
  }
  Loader loader{name, model, options, {}};
  loader.run();
  return std::move(loader.scene);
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
