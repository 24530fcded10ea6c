#pragma once
// Refit: the same tree over moved vertices (animation, deformation), every box recomputed bottom-up on the
// device in one pass. Cheaper than a rebuild by far, and the tree stays valid; its quality decays as the
// geometry moves away from what it was built for, so rebuild when the SAH cost has grown too much.
#include "bvhkit/bvh.hpp"
#include "bvhkit/mesh_buffer.hpp"

namespace bvhkit {

/// Recomputes every box of `bvh` from `mesh` (the moved vertices of the mesh it was built for: the same
/// triangle count and indices): a leaf's box holds its triangles' vertices exactly, an interior node's is the
/// union of its children's. The topology and references stay as they are. SBVH's clipped parts become whole
/// triangle boxes (a part's clip planes are not kept), so its leaves may overlap more than after a build.
/// Tracers made before keep their own copy of the old boxes: make a new Tracer. Throws Error when the mesh's
/// triangle count is not the tree's, or it has an index out of range or a non-finite vertex (the boxes are
/// then undefined until a refit to a good mesh).
void refit(Context& ctx, Bvh2& bvh, const DeviceMesh& mesh);
void refit(Context& ctx, WideBvh& bvh, const DeviceMesh& mesh);
/// The same from a host mesh (uploaded first).
void refit(Context& ctx, Bvh2& bvh, const Mesh& mesh);
void refit(Context& ctx, WideBvh& bvh, const Mesh& mesh);
/// The same for a tree of build(boxes): every leaf's box the union of its boxes' (moved) boxes. Throws
/// Error when the count is not the tree's or a box is not finite or has lo > hi.
void refit(Context& ctx, Bvh2& bvh, const std::vector<Aabb>& boxes);
void refit(Context& ctx, WideBvh& bvh, const std::vector<Aabb>& boxes);

}  // namespace bvhkit
