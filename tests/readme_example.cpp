#include <bvhkit/bvhkit.hpp>
#include <cstdio>

int main() {
  bvhkit::Context ctx;  // the PoCL CPU device, or $BVHKIT_DEVICE
  bvhkit::Scene scene = bvhkit::load_scene(bvhkit::scene_dir() + "/stanford_bunny.glb");
  bvhkit::BuildOptions options;  // LBVH, leaves of at most 8, ct = 3, ci = 2
  bvhkit::Bvh2 bvh = bvhkit::build(ctx, scene.mesh, options);
  bvhkit::HostBvh host = bvh.to_host();
  bvhkit::Validation valid = bvhkit::validate(host, scene.mesh);
  std::printf("%zu nodes, SAH cost %.2f, %s\n", host.nodes.size(), bvhkit::sah_cost(host), valid ? "valid" : valid.error.c_str());
  return valid ? 0 : 1;
}
