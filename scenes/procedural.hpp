#pragma once
// Procedural meshes for tests and benchmarks: small, exactly known geometry and the edge cases real
// scenes lack (identical, flat, tiny, far from the origin).
#include <cstdint>

#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit::scenes {

/// A closed UV sphere of 2·slices·(stacks−1) triangles (watertight: neighbours share exact vertices).
Mesh sphere(std::uint32_t slices, std::uint32_t stacks, float cx = 0, float cy = 0, float cz = 0, float radius = 1);
/// An n×n grid of unit quads (2n² triangles) in the plane y = 0 from (x0, z0).
Mesh grid(std::uint32_t n, float x0 = 0, float z0 = 0);
/// `count` copies of the same triangle.
Mesh identical_triangles(std::uint32_t count);
/// `count` random triangles in the unit cube (each edge at most `size` long), from a fixed seed.
Mesh random_triangles(std::uint32_t count, float size, std::uint32_t seed = 1);
/// The bounding box of the mesh's vertices (lo > hi for an empty mesh).
void bounds(const Mesh& m, float lo[3], float hi[3]);
/// Each triangle's bounding box, in triangle order (the input of build(boxes) that gives build(mesh)'s tree).
std::vector<Aabb> triangle_aabbs(const Mesh& m);
/// Appends b to a.
void append(Mesh& a, const Mesh& b);
/// Scales every position by s, then translates by (dx, dy, dz).
void transform(Mesh& m, float s, float dx, float dy, float dz);
/// k x k copies of the scene on a grid in its ground plane (x and z, y up as in glTF), spaced by its
/// bounding box's extent: copy (i, j) moved by (i dx, 0, j dz), copies in order i then j, each with the
/// original's material ids; the cameras and lights stay the original's (they see copy (0, 0)). The shape
/// of the study's sponza_grid scenes (tile:crytek_sponza:3). Throws Error when k is 0 or the copies would
/// exceed 2^31 - 1 triangles or vertices.
Scene tile(const Scene& scene, std::uint32_t k);

/// The manifest of the shared scenes the tests and benchmarks use: file name and the triangle count
/// the loader must produce after flattening.
struct SharedScene {
  const char* file;
  std::size_t triangles;
};
extern const SharedScene shared_scenes[];
extern const int shared_scene_count;

}  // namespace bvhkit::scenes
