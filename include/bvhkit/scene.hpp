#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace bvhkit {

/// Triangles in world space: 3 floats per vertex, 3 vertex indices per triangle.
struct Mesh {
  std::vector<float> positions;
  std::vector<std::uint32_t> indices;

  std::size_t triangle_count() const { return indices.size() / 3; }
  std::size_t vertex_count() const { return positions.size() / 3; }
  /// Throws Error naming the first problem: a non-finite position, an index out of range, or sizes
  /// that are not multiples of 3.
  void check() const;
  /// FNV-1a hash over the positions of every triangle's three vertices in order (identifies the geometry
  /// a .bvh file was built for, independently of vertex sharing).
  std::uint64_t geometry_hash() const;
};

struct Material {
  std::string name;
  std::array<float, 3> base_color{0.8f, 0.8f, 0.8f};
  std::array<float, 3> emission{0, 0, 0};  ///< emissiveFactor × KHR_materials_emissive_strength
};

struct Camera {
  std::string name;
  std::array<float, 3> position{0, 0, 0};
  std::array<float, 3> forward{0, 0, -1};
  std::array<float, 3> up{0, 1, 0};
  float yfov = 0.785398f;  ///< vertical field of view in radians
  float aspect = 0;        ///< 0 when the file gives none (use the image's)
};

struct Light {
  enum class Type { Point, Spot, Directional } type = Type::Point;
  std::string name;
  std::array<float, 3> position{0, 0, 0};
  std::array<float, 3> direction{0, 0, -1};
  std::array<float, 3> color{1, 1, 1};
  float intensity = 1;
};

/// What the loader read past without decoding: the job uses positions, indices and, when asked, materials.
struct LoadSkips {
  /// Vertex attributes of drawn triangle primitives other than POSITION (normals, texture coordinates,
  /// tangents, colours, skinning, morph targets), each primitive instance counted, and their bytes.
  std::uint32_t attributes = 0;
  std::uint64_t attribute_bytes = 0;
  std::uint32_t images = 0;     ///< images (never decoded)
  std::uint32_t materials = 0;  ///< materials not read (LoadOptions::materials off)
};

/// A scene flattened to world space. OBJ and PLY: faces in file order, polygons split as fans from their
/// first vertex. glTF, as the glTF 2.0 specification poses it: node matrix, else T * R * S
/// with the rotation normalised; morph targets at their default weights (the node's over the mesh's);
/// skinned meshes posed by their joints' node transforms; sparse accessors, KHR_mesh_quantization's
/// integer and normalised positions, EXT_mesh_gpu_instancing. Triangle ids follow the flattening order:
/// the default scene's root nodes in order, each node's triangles before its children's (depth first):
/// with EXT_mesh_gpu_instancing, every primitive of instance 0, then of instance 1, ...; within a
/// primitive, index order (strips and fans as the specification unrolls them).
struct Scene {
  Mesh mesh;
  std::vector<std::uint32_t> material_ids;  ///< per triangle; empty when materials were not loaded
  std::vector<Material> materials;
  std::vector<Camera> cameras;
  std::vector<Light> lights;
  LoadSkips skipped;  ///< what loading it did not decode
  /// The file had no camera (no light): the loader added its defaults (LoadOptions::default_views).
  bool default_cameras = false, default_light = false;
};

struct LoadOptions {
  bool materials = true;  ///< per-triangle material ids and the material table (a BVH build needs neither)
  /// A file without cameras gets three, framing the bounding sphere with a 45-degree field of view: from
  /// +z, from the (+x, +y, +z) diagonal and from +y (up -z), y up as in glTF; a file without lights gets a
  /// point light above the bounding box's centre, the sphere's radius higher than its top.
  bool default_views = true;
};

/// Loads a scene: glTF 2.0 (.gltf with external or embedded buffers, or .glb), Wavefront OBJ (.obj, with
/// its .mtl materials' diffuse colours) or PLY (ascii, binary little or big endian). Images are never decoded.
/// Throws Error naming the file and the problem for anything malformed or unsupported; a required extension
/// bvhkit does not implement (KHR_draco_mesh_compression, EXT_meshopt_compression, ...) is named.
Scene load_scene(const std::string& path, const LoadOptions& options = {});
/// The same from bytes in memory: binary glTF when they start with "glTF", PLY when they start with "ply",
/// OBJ when `name` ends in .obj, else glTF JSON; external files (buffers, .mtl) are looked up in `base_dir`.
/// `name` is used in error messages.
Scene load_scene_from_memory(const std::string& bytes, const std::string& name, const std::string& base_dir = "",
                             const LoadOptions& options = {});

/// Adds the default cameras and light (LoadOptions::default_views) where the scene has none, and sets
/// Scene::default_cameras / default_light; load_scene calls it for files, tools for procedural scenes.
void add_default_views(Scene& scene);

/// The folder of the shared scenes: $BVHKIT_SCENES if set, else the folder configured at build time.
std::string scene_dir();

}  // namespace bvhkit
