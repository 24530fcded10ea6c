// The scene readers behind load_scene, one per format (gltf.cpp, obj.cpp, ply.cpp): each returns the
// file's triangles in world space in file order, with what the format holds of materials, cameras and
// lights. `name` names the file in errors; `base_dir` is where its external files are.
#pragma once
#include <string>

#include "bvhkit/scene.hpp"

namespace bvhkit::detail {

Scene load_gltf(const std::string& bytes, const std::string& name, const std::string& base_dir, const LoadOptions& options);
Scene load_obj(const std::string& text, const std::string& name, const std::string& base_dir, const LoadOptions& options);
Scene load_ply(const std::string& bytes, const std::string& name, const LoadOptions& options);

/// Splits a polygon of `count` vertex indices as a fan from its first vertex (file order), as OBJ and PLY
/// readers do: (v0, v1, v2), (v0, v2, v3), ...
void add_fan(std::vector<std::uint32_t>& indices, const std::uint32_t* polygon, std::size_t count);

}  // namespace bvhkit::detail
