#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

/// Current version of the .bvh format (see lib/io.cpp for the layout).
/// Version 2 adds the method's settings after its name; version 1 files (no settings) still load.
constexpr std::uint32_t bvh_file_version = 2;

/// Every file the library and the tools write is replaced atomically: written to a temporary file in the
/// same folder, flushed to disk and checked, then renamed over `path`. A failed write throws Error naming
/// the file and the reason, and leaves an earlier file at `path` as it was, with no temporary file behind.
void replace_file(const std::string& path, const std::string& bytes);
/// The same for writers that need a file name (e.g. OpenEXR's): `write` writes the temporary file it is
/// given (and throws on failure).
void replace_file_with(const std::string& path, const std::function<void(const std::string& temporary)>& write);

/// Writes a BVH (binary or wide) with its build parameters and the identity of the mesh (triangle count and
/// Mesh::geometry_hash), atomically (replace_file). Throws Error when the file cannot be written.
void save_bvh(const std::string& path, const HostBvh& bvh, const Mesh& mesh);
/// The same without the mesh, from bvh.geometry_hash (a tree loaded from a file and transformed, e.g. by
/// bvh-collapse). Throws Error when the hash is unknown (0).
void save_bvh(const std::string& path, const HostBvh& bvh);

/// Reads a .bvh file, checking magic, version, layout, sizes, checksum and node/reference ranges; when
/// `mesh` is given, also that the file was built for that geometry. Throws Error naming the problem.
HostBvh load_bvh(const std::string& path, const Mesh* mesh = nullptr);
/// The same from the file's bytes in memory; `name` is used in error messages.
HostBvh parse_bvh(const std::string& bytes, const std::string& name, const Mesh* mesh = nullptr);

/// Ray files: 32-byte little-endian records (float ox, oy, oz, tmin, dx, dy, dz, tmax). Throws Error when
/// the file cannot be read or is not a whole number of records.
std::vector<Ray> read_rays(const std::string& path);
std::vector<Ray> parse_rays(const std::string& bytes, const std::string& name);
void write_rays(const std::string& path, const std::vector<Ray>& rays);
/// Hit files: one 16-byte record per ray (float t, uint32 id, float u, float v).
void write_hits(const std::string& path, const std::vector<Hit>& hits);

}  // namespace bvhkit
