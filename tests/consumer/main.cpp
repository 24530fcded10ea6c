// Builds a BVH of a scene with the installed bvhkit, traces the first camera's rays and prints some hits.
#include <bvhkit/bvhkit.hpp>
#include <bvhkit/version.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer SCENE.glb\n");
    return 2;
  }
  try {
    bvhkit::Context ctx;
    bvhkit::Scene scene = bvhkit::load_scene(argv[1], bvhkit::LoadOptions{false});
    bvhkit::DeviceMesh mesh(ctx, scene.mesh);
    bvhkit::Bvh2 bvh = bvhkit::build(ctx, mesh);
    bvhkit::Tracer tracer(ctx, bvh, mesh);
    std::vector<bvhkit::Ray> rays = bvhkit::camera_rays(scene.cameras.at(0), 64, 48);
    std::vector<bvhkit::Hit> hits = tracer.trace(rays);
    std::size_t hit_count = 0;
    for (const bvhkit::Hit& h : hits) hit_count += h.id != BVHKIT_INVALID;
    std::printf("bvhkit %s on %s: %zu triangles, %zu of %zu rays hit\n", bvhkit::version_string,
                ctx.device_name().c_str(), scene.mesh.triangle_count(), hit_count, rays.size());
    for (std::size_t i = 0, shown = 0; i < hits.size() && shown < 4; ++i)
      if (hits[i].id != BVHKIT_INVALID && ++shown)
        std::printf("  ray %zu: t %.4f triangle %u u %.3f v %.3f\n", i, hits[i].t, hits[i].id, hits[i].u, hits[i].v);
    return hit_count > 0 ? 0 : 1;
  } catch (const bvhkit::Error& e) {
    std::fprintf(stderr, "consumer: %s\n", e.what());
    return 1;
  }
}
