// Linked into a shared library by the build: fails to link unless bvhkit is position-independent code.
#include "bvhkit/bvhkit.hpp"

extern "C" std::size_t bvhkit_shared_check_triangles(const char* path) { return bvhkit::load_scene(path).mesh.triangle_count(); }
