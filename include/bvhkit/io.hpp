#pragma once
#include <cstdint>
#include <string>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

/// Current version of the .bvh format (see lib/io.cpp for the layout).
constexpr std::uint32_t bvh_file_version = 1;

/// Writes a binary BVH with its build parameters and the identity of the mesh (triangle count and
/// Mesh::geometry_hash). Throws Error when the file cannot be written.
void save_bvh(const std::string& path, const HostBvh& bvh, const Mesh& mesh);

/// Reads a .bvh file, checking magic, version, layout, sizes, checksum and node/reference ranges; when
/// `mesh` is given, also that the file was built for that geometry. Throws Error naming the problem.
HostBvh load_bvh(const std::string& path, const Mesh* mesh = nullptr);

}  // namespace bvhkit
