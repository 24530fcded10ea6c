#pragma once

namespace bvhkit {

struct HostBvh;

/// The SAH cost constants: ct per traversal step (interior node), ci per triangle test.
/// Defaults are the comparison's (ct = 3, ci = 2).
struct CostModel {
  float ct = 3.0f;
  float ci = 2.0f;
};

/// SAH cost normalised by the root's surface area:
/// c = (ct·Σ_interior A(N) + ci·Σ_leaves A(N)·|N|) / A(root), in double precision.
/// When the root box has zero area (all triangles on one line or point), every node counts with area 1.
/// An empty BVH costs 0.
double sah_cost(const HostBvh& bvh, const CostModel& model = {});

}  // namespace bvhkit
