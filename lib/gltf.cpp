// glTF 2.0 loading through tinygltf: flattens the default scene to world-space triangles.
#include <tiny_gltf.h>

#include <algorithm>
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
#include "scene_formats.hpp"

namespace bvhkit::detail {

namespace {

// Keeps image bytes undecoded: a BVH build or a path tracer using base colours needs no textures.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

// The glTF extensions a file may require: the ones implemented here and the ones that change nothing this
// loader reads (materials' shading, textures, whose images are never decoded). Any other is refused by name.
bool understood_extension(const std::string& e) {
  static const char* const known[] = {"KHR_mesh_quantization", "EXT_mesh_gpu_instancing", "KHR_lights_punctual",
                                      "KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp",
                                      "KHR_materials_variants"};
  for (const char* k : known)
    if (e == k) return true;
  return e.rfind("KHR_materials_", 0) == 0;
}

// An unknown required extension is refused by name. Checked even when tinygltf failed: it reads
// extensionsRequired before the accessors it then fails on (a Draco file's have no buffer view).
void check_required_extensions(const std::vector<std::string>& required, const std::string& name) {
  for (const std::string& e : required)
    if (!understood_extension(e))
      throw Error(name + ": the file requires the glTF extension " + e + ", which bvhkit does not implement (" +
                  (e == "KHR_draco_mesh_compression" || e.find("meshopt") != std::string::npos
                       ? "decompress it first, e.g. with gltf-transform"
                       : "the geometry cannot be read without it") +
                  ")");
}

struct Loader {
  const std::string& path;
  const tinygltf::Model& model;
  const LoadOptions& options;
  Scene scene;
  int default_material = -1;
  bool quantized = false;             // KHR_mesh_quantization is used: integer positions and offsets allowed
  std::vector<int> parent;            // every node's parent (-1 for none), for joints' global transforms

  [[noreturn]] void fail(const std::string& what) const { throw Error(path + ": " + what); }

  // The bytes of `count` elements of `elem` bytes from buffer view `index` at `offset`, `stride` apart (the
  // view's byteStride, else tightly packed; sparse data is always packed), every byte checked in range.
  const unsigned char* view_data(int index, std::size_t offset, std::size_t count, std::size_t elem, std::size_t& stride,
                                 const std::string& what, bool packed = false) const {
    if (index < 0 || index >= int(model.bufferViews.size())) fail(what + ": buffer view " + std::to_string(index) + " does not exist");
    const auto& view = model.bufferViews[index];
    if (view.buffer < 0 || view.buffer >= int(model.buffers.size())) fail(what + ": buffer view has no buffer");
    const auto& buf = model.buffers[view.buffer];
    stride = view.byteStride && !packed ? view.byteStride : elem;
    // Checked in this order so that no sum or product can wrap around (a file can give any count).
    const bool view_fits = view.byteOffset <= buf.data.size() && view.byteLength <= buf.data.size() - view.byteOffset;
    const bool elements_fit = count == 0 || (offset <= view.byteLength && elem <= view.byteLength - offset &&
                                             count - 1 <= (view.byteLength - offset - elem) / stride);
    if (!view_fits || !elements_fit) fail(what + " reaches past the end of its buffer");
    return buf.data.data() + view.byteOffset + offset;
  }

  // One component as a double: floats as they are, integers as they are or, normalised, mapped to [0, 1]
  // or [-1, 1] as the specification says.
  static double component(const unsigned char* e, int type, bool normalized) {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: { float v; std::memcpy(&v, e, 4); return v; }
      case TINYGLTF_COMPONENT_TYPE_BYTE: { std::int8_t v; std::memcpy(&v, e, 1); return normalized ? std::max(v / 127.0, -1.0) : v; }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? *e / 255.0 : *e;
      case TINYGLTF_COMPONENT_TYPE_SHORT: { std::int16_t v; std::memcpy(&v, e, 2); return normalized ? std::max(v / 32767.0, -1.0) : v; }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { std::uint16_t v; std::memcpy(&v, e, 2); return normalized ? v / 65535.0 : v; }
      default: { std::uint32_t v; std::memcpy(&v, e, 4); return v; }
    }
  }

  // Elements of a sparse accessor with no buffer view, at most: 2^28 (268 M) vertices is 20 times the study's
  // largest scene, and a file's own bytes bound every other accessor.
  static constexpr std::size_t max_unbacked_count = std::size_t(1) << 28;

  // Accessor `index` as doubles, ncomp per element (its type checked against `type`, its component type
  // against `allowed`): a missing buffer view reads as zeros, sparse elements replace theirs.
  std::vector<double> read(int index, int type, std::initializer_list<int> allowed, const std::string& what) const {
    if (index < 0 || index >= int(model.accessors.size())) fail(what + ": accessor " + std::to_string(index) + " does not exist");
    const auto& acc = model.accessors[index];
    const std::string name = what + ": accessor " + std::to_string(index);
    if (acc.type != type) fail(name + " has the wrong type");
    if (std::find(allowed.begin(), allowed.end(), acc.componentType) == allowed.end())
      fail(name + " has component type " + std::to_string(acc.componentType) +
           (type == TINYGLTF_TYPE_VEC3 && !quantized ? " (integer positions need KHR_mesh_quantization)" : ""));
    const int csize = tinygltf::GetComponentSizeInBytes(acc.componentType), ncomp = tinygltf::GetNumComponentsInType(acc.type);
    const std::size_t elem = std::size_t(csize) * ncomp;
    // The count is checked before anything is allocated for it: against the bytes of its buffer view, or,
    // for a sparse accessor without one (zeros but for the sparse elements), against a fixed bound.
    const unsigned char* data = nullptr;
    std::size_t stride = 0;
    if (acc.bufferView >= 0) {
      data = view_data(acc.bufferView, acc.byteOffset, acc.count, elem, stride, name);
    } else if (!acc.sparse.isSparse) {
      fail(name + " has no buffer view");
    } else if (acc.count > max_unbacked_count) {
      fail(name + " has " + std::to_string(acc.count) + " elements and no buffer view (at most " +
           std::to_string(max_unbacked_count) + " are read)");
    }
    std::vector<double> out(acc.count * std::size_t(ncomp), 0.0);
    auto decode = [&](const unsigned char* e, std::size_t i) {
      for (int c = 0; c < ncomp; ++c) out[i * ncomp + c] = component(e + c * csize, acc.componentType, acc.normalized);
    };
    if (data)
      for (std::size_t i = 0; i < acc.count; ++i) decode(data + i * stride, i);
    if (acc.sparse.isSparse) {
      const auto& sp = acc.sparse;
      if (sp.count < 0 || std::size_t(sp.count) > acc.count) fail(name + ": sparse count out of range");
      int itype = sp.indices.componentType;
      if (itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
          itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
        fail(name + ": sparse indices must be unsigned byte, short or int");
      std::size_t istride, vstride, isize = std::size_t(tinygltf::GetComponentSizeInBytes(itype));
      const unsigned char* idx = view_data(sp.indices.bufferView, sp.indices.byteOffset, sp.count, isize, istride, name + " sparse indices", true);
      const unsigned char* val = view_data(sp.values.bufferView, sp.values.byteOffset, sp.count, elem, vstride, name + " sparse values", true);
      for (int k = 0; k < sp.count; ++k) {
        std::size_t i = std::size_t(component(idx + k * istride, itype, false));
        if (i >= acc.count) fail(name + ": sparse index " + std::to_string(i) + " out of range");
        decode(val + k * vstride, i);
      }
    }
    return out;
  }

  // Counts an attribute the job does not read, without reading its data.
  void skip_attribute(int index) {
    ++scene.skipped.attributes;
    if (index >= 0 && index < int(model.accessors.size())) {
      const auto& acc = model.accessors[index];
      int csize = tinygltf::GetComponentSizeInBytes(acc.componentType), ncomp = tinygltf::GetNumComponentsInType(acc.type);
      if (csize > 0 && ncomp > 0) scene.skipped.attribute_bytes += std::uint64_t(acc.count) * csize * ncomp;
    }
  }

  // The node's global transform from the root of its own tree (joints may lie outside the scene's).
  glm::dmat4 global_matrix(int node) const {
    glm::dmat4 m(1.0);
    for (int n = node, steps = 0; n >= 0; n = parent[n], ++steps) {
      if (steps > int(model.nodes.size())) fail("node " + std::to_string(node) + ": its parents form a cycle");
      m = local_matrix(model.nodes[n]) * m;
    }
    return m;
  }

  // The primitive's vertex positions: POSITION, plus each morph target's offsets at its weight.
  std::vector<double> positions(const tinygltf::Primitive& prim, const std::vector<double>& weights, const std::string& where) {
    static const std::initializer_list<int> floats = {TINYGLTF_COMPONENT_TYPE_FLOAT};
    static const std::initializer_list<int> any = {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                                                   TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                                                   TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT};
    auto pos_it = prim.attributes.find("POSITION");
    if (pos_it == prim.attributes.end()) fail(where + ": primitive has no POSITION attribute");
    std::vector<double> p = read(pos_it->second, TINYGLTF_TYPE_VEC3, quantized ? any : floats, where + " POSITION");
    for (std::size_t t = 0; t < prim.targets.size(); ++t) {
      auto it = prim.targets[t].find("POSITION");
      for (const auto& [name, index] : prim.targets[t])
        if (name != "POSITION") skip_attribute(index);
      if (it == prim.targets[t].end()) continue;
      double w = t < weights.size() ? weights[t] : 0.0;
      if (w == 0.0) {
        skip_attribute(it->second);
        continue;
      }
      std::vector<double> d = read(it->second, TINYGLTF_TYPE_VEC3, quantized ? any : floats, where + " target " + std::to_string(t));
      if (d.size() != p.size()) fail(where + ": morph target " + std::to_string(t) + " has another vertex count than POSITION");
      for (std::size_t i = 0; i < p.size(); ++i) p[i] += w * d[i];
    }
    return p;
  }

  // Skinned vertices at the joints' node transforms: sum of weight x joint global x inverse bind matrix.
  std::vector<glm::dvec3> skinned(const tinygltf::Primitive& prim, int skin_index, const std::vector<double>& p,
                                  const std::string& where) {
    if (skin_index >= int(model.skins.size())) fail(where + ": skin " + std::to_string(skin_index) + " does not exist");
    const auto& skin = model.skins[skin_index];
    std::vector<glm::dmat4> joint(skin.joints.size());
    std::vector<double> ibm;
    if (skin.inverseBindMatrices >= 0) {
      ibm = read(skin.inverseBindMatrices, TINYGLTF_TYPE_MAT4, {TINYGLTF_COMPONENT_TYPE_FLOAT}, where + " inverse bind matrices");
      if (ibm.size() < 16 * skin.joints.size()) fail(where + ": fewer inverse bind matrices than joints");
    }
    for (std::size_t j = 0; j < skin.joints.size(); ++j) {
      if (skin.joints[j] < 0 || skin.joints[j] >= int(model.nodes.size())) fail(where + ": joint node does not exist");
      joint[j] = global_matrix(skin.joints[j]) * (ibm.empty() ? glm::dmat4(1.0) : glm::make_mat4(ibm.data() + 16 * j));
    }
    auto j_it = prim.attributes.find("JOINTS_0"), w_it = prim.attributes.find("WEIGHTS_0");
    if (j_it == prim.attributes.end() || w_it == prim.attributes.end()) fail(where + ": a skinned primitive needs JOINTS_0 and WEIGHTS_0");
    std::vector<double> js = read(j_it->second, TINYGLTF_TYPE_VEC4, {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT}, where + " JOINTS_0");
    std::vector<double> ws = read(w_it->second, TINYGLTF_TYPE_VEC4, {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT}, where + " WEIGHTS_0");
    const std::size_t nv = p.size() / 3;
    if (js.size() != 4 * nv || ws.size() != 4 * nv) fail(where + ": JOINTS_0 and WEIGHTS_0 need one element per vertex");
    std::vector<glm::dvec3> out(nv, glm::dvec3(0.0));
    for (std::size_t i = 0; i < nv; ++i)
      for (int k = 0; k < 4; ++k) {
        double w = ws[4 * i + k];
        if (w == 0.0) continue;
        std::size_t j = std::size_t(js[4 * i + k]);
        if (j >= joint.size()) fail(where + ": vertex " + std::to_string(i) + " names joint " + std::to_string(j) + " of " + std::to_string(joint.size()));
        out[i] += w * glm::dvec3(joint[j] * glm::dvec4(p[3 * i], p[3 * i + 1], p[3 * i + 2], 1.0));
      }
    return out;
  }

  void add_primitive(const tinygltf::Primitive& prim, const glm::dmat4& m, const std::vector<double>& weights, int skin,
                     const std::string& where) {
    int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
    if (mode > TINYGLTF_MODE_TRIANGLE_FAN) fail(where + ": unsupported primitive mode " + std::to_string(mode));
    if (mode < TINYGLTF_MODE_TRIANGLES) return;  // points and lines hold no triangles
    for (const auto& [name, index] : prim.attributes)
      if (name != "POSITION" && !(skin >= 0 && (name == "JOINTS_0" || name == "WEIGHTS_0"))) skip_attribute(index);
    std::vector<double> p = positions(prim, weights, where);
    const std::size_t nv = p.size() / 3;
    std::vector<glm::dvec3> world(nv);
    if (skin >= 0) {
      world = skinned(prim, skin, p, where);  // the skinned node's own transform is ignored (specification)
    } else {
      for (std::size_t i = 0; i < nv; ++i) world[i] = glm::dvec3(m * glm::dvec4(p[3 * i], p[3 * i + 1], p[3 * i + 2], 1.0));
    }
    auto& mesh = scene.mesh;
    std::size_t base = mesh.vertex_count();
    for (std::size_t i = 0; i < nv; ++i)
      for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(world[i][k])) fail(where + ": vertex " + std::to_string(i) + " has a non-finite position");
        mesh.positions.push_back(float(world[i][k]));
      }

    std::vector<std::uint32_t> idx;
    if (prim.indices >= 0) {
      std::vector<double> v = read(prim.indices, TINYGLTF_TYPE_SCALAR,
                                   {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                                    TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT},
                                   where + " indices");
      idx.resize(v.size());
      for (std::size_t i = 0; i < v.size(); ++i) {
        if (v[i] >= double(nv)) fail(where + ": index " + std::to_string(std::uint64_t(v[i])) + " out of range (" + std::to_string(nv) + " vertices)");
        idx[i] = std::uint32_t(v[i]);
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

  // EXT_mesh_gpu_instancing: one matrix per instance (node x T R S), in instance order; else the node's.
  std::vector<glm::dmat4> instances(const tinygltf::Node& node, const glm::dmat4& m, const std::string& where) const {
    auto ext = node.extensions.find("EXT_mesh_gpu_instancing");
    if (ext == node.extensions.end() || !ext->second.Has("attributes")) return {m};
    const tinygltf::Value& attrs = ext->second.Get("attributes");
    static const std::initializer_list<int> floats = {TINYGLTF_COMPONENT_TYPE_FLOAT};
    static const std::initializer_list<int> rotations = {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                                                         TINYGLTF_COMPONENT_TYPE_SHORT};
    std::vector<double> t, r, s;
    std::size_t count = 0;
    auto take = [&](const char* name, int type, std::initializer_list<int> allowed, std::vector<double>& out, int n) {
      if (!attrs.Has(name)) return;
      out = read(attrs.Get(name).GetNumberAsInt(), type, allowed, where + " instance " + name);
      if (count && out.size() / n != count) fail(where + ": instance attributes of different counts");
      count = out.size() / n;
    };
    take("TRANSLATION", TINYGLTF_TYPE_VEC3, floats, t, 3);
    take("ROTATION", TINYGLTF_TYPE_VEC4, rotations, r, 4);
    take("SCALE", TINYGLTF_TYPE_VEC3, floats, s, 3);
    std::vector<glm::dmat4> out;
    for (std::size_t i = 0; i < count; ++i) {
      glm::dvec3 ti = t.empty() ? glm::dvec3(0.0) : glm::dvec3(t[3 * i], t[3 * i + 1], t[3 * i + 2]);
      glm::dquat ri = r.empty() ? glm::dquat(1, 0, 0, 0) : glm::dquat(r[4 * i + 3], r[4 * i], r[4 * i + 1], r[4 * i + 2]);
      glm::dvec3 si = s.empty() ? glm::dvec3(1.0) : glm::dvec3(s[3 * i], s[3 * i + 1], s[3 * i + 2]);
      out.push_back(m * trs(ti, ri, si));
    }
    return out;
  }

  // T * R * S with R normalised (files round their quaternions).
  static glm::dmat4 trs(const glm::dvec3& t, glm::dquat r, const glm::dvec3& s) {
    double n = glm::length(r);
    if (n > 0) r = r / n;
    return glm::translate(glm::dmat4(1.0), t) * glm::mat4_cast(r) * glm::scale(glm::dmat4(1.0), s);
  }

  static glm::dmat4 local_matrix(const tinygltf::Node& n) {
    if (n.matrix.size() == 16) return glm::make_mat4(n.matrix.data());
    glm::dvec3 t(0.0), s(1.0);
    glm::dquat r(1, 0, 0, 0);
    if (n.translation.size() == 3) t = glm::dvec3(n.translation[0], n.translation[1], n.translation[2]);
    if (n.rotation.size() == 4) r = glm::dquat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]);
    if (n.scale.size() == 3) s = glm::dvec3(n.scale[0], n.scale[1], n.scale[2]);
    return trs(t, r, s);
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
      const std::vector<double>& weights = node.weights.empty() ? mesh.weights : node.weights;
      for (const glm::dmat4& instance : instances(node, m, where))
        for (std::size_t p = 0; p < mesh.primitives.size(); ++p)
          add_primitive(mesh.primitives[p], instance, weights, node.skin,
                        where + " mesh " + std::to_string(node.mesh) + " primitive " + std::to_string(p));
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
    for (const std::string& e : model.extensionsUsed) quantized |= e == "KHR_mesh_quantization";
    parent.assign(model.nodes.size(), -1);
    for (std::size_t n = 0; n < model.nodes.size(); ++n)
      for (int c : model.nodes[n].children)
        if (c >= 0 && c < int(model.nodes.size())) parent[c] = int(n);
    if (model.scenes.empty()) fail("the file has no scene");
    int s = model.defaultScene >= 0 ? model.defaultScene : 0;
    if (s >= int(model.scenes.size())) fail("default scene " + std::to_string(s) + " does not exist");
    std::vector<int> stack;
    for (int root : model.scenes[s].nodes) visit(root, glm::dmat4(1.0), stack);
  }
};

}  // namespace

Scene load_gltf(const std::string& bytes, const std::string& name, const std::string& base_dir, const LoadOptions& options) {
  tinygltf::TinyGLTF gltf;
  gltf.SetImageLoader(skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  bool binary = bytes.size() >= 4 && bytes.compare(0, 4, "glTF") == 0;
  bool ok = binary ? gltf.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                               unsigned(bytes.size()), base_dir)
                   : gltf.LoadASCIIFromString(&model, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir);
  check_required_extensions(model.extensionsRequired, name);
  if (!ok) {
    while (!err.empty() && err.back() == '\n') err.pop_back();
    throw Error(name + ": not a valid glTF file: " + (err.empty() ? "unknown parse error" : err));
  }
  Loader loader{name, model, options, {}, -1, false, {}};
  loader.run();
  return std::move(loader.scene);
}

}  // namespace bvhkit::detail
