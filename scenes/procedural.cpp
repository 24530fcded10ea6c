#include "procedural.hpp"

#include "bvhkit/error.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace bvhkit::scenes {

const SharedScene shared_scenes[] = {
    {"armadillo.glb", 86482},          {"crytek_sponza.glb", 263167},      {"dream_apartment.glb", 177934},
    {"flight_helmet.glb", 94722},      {"metal_rough_spheres.glb", 1040409}, {"reciprocating_saw.glb", 198470},
    {"sibenik.glb", 75284},            {"sponza_grid_3x3.glb", 2368503},   {"stanford_bunny.glb", 69451},
    {"stanford_dragon_100k.glb", 100000}, {"stanford_lucy_100k.glb", 100000},
};
const int shared_scene_count = int(sizeof(shared_scenes) / sizeof(shared_scenes[0]));

Mesh sphere(std::uint32_t slices, std::uint32_t stacks, float cx, float cy, float cz, float radius) {
  Mesh m;
  const double pi = 3.14159265358979323846;
  // Poles are single vertices, every ring shares its vertices with the next: no cracks by construction.
  m.positions.insert(m.positions.end(), {cx, cy + radius, cz});
  for (std::uint32_t s = 1; s < stacks; ++s) {
    double phi = pi * s / stacks;
    for (std::uint32_t k = 0; k < slices; ++k) {
      double theta = 2 * pi * k / slices;
      m.positions.insert(m.positions.end(), {float(cx + radius * std::sin(phi) * std::cos(theta)),
                                             float(cy + radius * std::cos(phi)),
                                             float(cz + radius * std::sin(phi) * std::sin(theta))});
    }
  }
  m.positions.insert(m.positions.end(), {cx, cy - radius, cz});
  std::uint32_t south = 1 + (stacks - 1) * slices;
  auto ring = [&](std::uint32_t s, std::uint32_t k) { return 1 + (s - 1) * slices + k % slices; };
  for (std::uint32_t k = 0; k < slices; ++k) m.indices.insert(m.indices.end(), {0, ring(1, k + 1), ring(1, k)});
  for (std::uint32_t s = 1; s + 1 < stacks; ++s)
    for (std::uint32_t k = 0; k < slices; ++k) {
      std::uint32_t a = ring(s, k), b = ring(s, k + 1), c = ring(s + 1, k), d = ring(s + 1, k + 1);
      m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
    }
  for (std::uint32_t k = 0; k < slices; ++k)
    m.indices.insert(m.indices.end(), {south, ring(stacks - 1, k), ring(stacks - 1, k + 1)});
  return m;
}

Mesh grid(std::uint32_t n, float x0, float z0) {
  Mesh m;
  for (std::uint32_t z = 0; z <= n; ++z)
    for (std::uint32_t x = 0; x <= n; ++x) m.positions.insert(m.positions.end(), {x0 + float(x), 0.0f, z0 + float(z)});
  for (std::uint32_t z = 0; z < n; ++z)
    for (std::uint32_t x = 0; x < n; ++x) {
      std::uint32_t a = z * (n + 1) + x, b = a + 1, c = a + n + 1, d = c + 1;
      m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
    }
  return m;
}

Mesh identical_triangles(std::uint32_t count) {
  Mesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  for (std::uint32_t i = 0; i < count; ++i) m.indices.insert(m.indices.end(), {0, 1, 2});
  return m;
}

Mesh random_triangles(std::uint32_t count, float size, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1), e(-size, size);
  Mesh m;
  for (std::uint32_t i = 0; i < count; ++i) {
    float c[3] = {u(rng), u(rng), u(rng)};
    for (int v = 0; v < 3; ++v)
      for (int k = 0; k < 3; ++k) m.positions.push_back(c[k] + e(rng));
    m.indices.insert(m.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
  }
  return m;
}

void bounds(const Mesh& m, float lo[3], float hi[3]) {
  for (int k = 0; k < 3; ++k) {
    lo[k] = INFINITY;
    hi[k] = -INFINITY;
  }
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], m.positions[i]);
    hi[i % 3] = std::max(hi[i % 3], m.positions[i]);
  }
}

std::vector<Aabb> triangle_aabbs(const Mesh& m) {
  std::vector<Aabb> boxes(m.triangle_count());
  for (std::size_t t = 0; t < boxes.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      boxes[t].lo[k] = INFINITY;
      boxes[t].hi[k] = -INFINITY;
      for (int v = 0; v < 3; ++v) {
        float p = m.positions[3 * std::size_t(m.indices[3 * t + v]) + k];
        boxes[t].lo[k] = std::min(boxes[t].lo[k], p);
        boxes[t].hi[k] = std::max(boxes[t].hi[k], p);
      }
    }
  return boxes;
}

void append(Mesh& a, const Mesh& b) {
  std::uint32_t base = std::uint32_t(a.vertex_count());
  a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
  for (std::uint32_t i : b.indices) a.indices.push_back(base + i);
}

void transform(Mesh& m, float s, float dx, float dy, float dz) {
  for (std::size_t i = 0; i < m.positions.size(); i += 3) {
    m.positions[i] = m.positions[i] * s + dx;
    m.positions[i + 1] = m.positions[i + 1] * s + dy;
    m.positions[i + 2] = m.positions[i + 2] * s + dz;
  }
}

Scene tile(const Scene& scene, std::uint32_t k) {
  const std::uint64_t copies = std::uint64_t(k) * k;
  if (k == 0) throw Error("tile: the copies per side must be at least 1");
  if (copies * scene.mesh.triangle_count() > 0x7fffffffu || copies * scene.mesh.vertex_count() > 0x7fffffffu)
    throw Error("tile: " + std::to_string(k) + " x " + std::to_string(k) + " copies of " +
                std::to_string(scene.mesh.triangle_count()) + " triangles exceed 2^31 - 1 triangles or vertices");
  float lo[3], hi[3];
  bounds(scene.mesh, lo, hi);
  const float dx = scene.mesh.positions.empty() ? 0 : hi[0] - lo[0], dz = scene.mesh.positions.empty() ? 0 : hi[2] - lo[2];
  Scene out = scene;
  out.mesh = Mesh{};
  out.material_ids.clear();
  out.mesh.positions.reserve(std::size_t(copies) * scene.mesh.positions.size());
  out.mesh.indices.reserve(std::size_t(copies) * scene.mesh.indices.size());
  for (std::uint32_t i = 0; i < k; ++i)
    for (std::uint32_t j = 0; j < k; ++j) {
      Mesh copy = scene.mesh;
      transform(copy, 1.0f, float(i) * dx, 0.0f, float(j) * dz);
      append(out.mesh, copy);
      out.material_ids.insert(out.material_ids.end(), scene.material_ids.begin(), scene.material_ids.end());
    }
  return out;
}

}  // namespace bvhkit::scenes
