#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

void prbvh_find_moves(Context& ctx, RawTree& t, std::uint32_t first, std::uint32_t stride, std::uint32_t candidates,
                      float min_gain, float temperature, std::uint32_t seed, std::uint32_t iteration,
                      Buffer<float>& gains, Buffer<std::uint32_t>& targets, Buffer<std::uint32_t>& tops) {
  launch(ctx, ctx.impl().kernel("builders/prbvh.cl", "find_moves"), candidates, 64, t.nodes, t.parents, t.root,
         t.node_count, first, stride, candidates, min_gain, temperature, seed, iteration, gains, targets, tops);
}

void prbvh(Context& ctx, const BuildOptions& options, RawTree& t, PhaseTimer& timer, BuildStats* stats) {
  const PrbvhOptions& o = options.prbvh;
  bottom_up(ctx, t, options, timer);  // the boxes the search needs
  t.leaves_in_order = false;          // moves take subtrees away from their neighbours
  auto& impl = ctx.impl();
  const char* src = "builders/prbvh.cl";
  BvhNode root = t.nodes.download_one(t.root.download_one(0));
  double root_area = 0;
  {
    double d[3];
    for (int k = 0; k < 3; ++k) d[k] = std::max(0.0, double(root.hi[k]) - double(root.lo[k]));
    root_area = 2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
  }
  if (!(root_area > 0) || !std::isfinite(root_area)) return;  // flat or degenerate: no area to lower
  const std::uint32_t n = t.node_count;
  if (t.leaves.size() < t.leaf_count) {  // binary raw trees number their leaves n-1 .. 2n-2
    t.leaves = Buffer<std::uint32_t>(ctx, t.leaf_count);
    launch(ctx, impl.kernel(src, "leaf_list"), t.leaf_count, 64, n - t.leaf_count, t.leaf_count, t.leaves);
  }
  const std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  Buffer<float> gains(ctx, n), sums(ctx, 2 * std::size_t(chunks));
  Buffer<std::uint32_t> targets(ctx, n), tops(ctx, n), applied(ctx, 1), arrivals(ctx, n);
  Buffer<std::uint64_t> locks(ctx, n);
  Buffer<std::uint32_t> owned(ctx, n);
  Buffer<BvhNode> best_nodes(ctx, n);
  Buffer<std::uint32_t> best_parents(ctx, n), best_root(ctx, 1);  // moves may change the root

  auto cost = [&] {  // the raw tree's SAH cost, relative to the root's area
    launch(ctx, impl.kernel(src, "area_sums"), chunks, 64, t.nodes, n, chunk, chunks, sums);
    std::vector<float> s = sums.download();
    double interior = 0, leaves = 0;
    for (std::uint32_t c = 0; c < chunks; ++c) interior += s[2 * c], leaves += s[2 * c + 1];
    return (options.cost.ct * interior + options.cost.ci * leaves) / root_area;
  };
  const double start = cost();
  if (stats) stats->optimizer_costs.clear();
  best_nodes.copy_from(t.nodes);
  best_parents.copy_from(t.parents);
  best_root.copy_from(t.root);
  double best = start, previous = start;
  const float min_gain = float(root_area * 1e-7);
  std::uint32_t stride = std::max(1u, o.stride), iterations = 0;
  auto& lock = impl.kernel(src, "lock_moves");
  auto& own = impl.kernel(src, "own_moves");
  auto& apply = impl.kernel(src, "apply_moves");
  auto& refit = impl.kernel(src, "refit");
  std::string stop = o.anneal ? "annealing schedule" : "iterations";
  for (; iterations < o.iterations; ++iterations) {
    std::uint32_t first = iterations % stride, candidates = (n - first + stride - 1) / stride;
    // Annealing: T(i) = max(0, -sin(2 pi i / f)) * Tmax * (I - i) / I, Tmax relative to the root's area.
    const double phase = -std::sin(2 * 3.14159265358979 * iterations / std::max(1u, o.frequency));
    const float temperature = o.anneal ? float(std::max(0.0, phase) * o.tmax * root_area *
                                               double(o.iterations - iterations) / o.iterations)
                                       : 0.0f;
    prbvh_find_moves(ctx, t, first, stride, candidates, min_gain, temperature, o.seed, iterations, gains, targets,
                     tops);
    locks.fill_zero();
    applied.fill_zero();
    launch(ctx, lock, candidates, 64, t.nodes, t.parents, first, stride, candidates, gains, targets, tops, locks);
    launch(ctx, own, candidates, 64, t.nodes, t.parents, first, stride, candidates, gains, targets, tops, locks, owned);
    launch(ctx, apply, candidates, 64, t.nodes, t.parents, t.root, first, stride, candidates, targets, owned, applied);
    arrivals.fill_zero();
    launch(ctx, refit, t.leaf_count, 64, t.nodes, t.parents, t.leaves, t.leaf_count, arrivals);
    const double now = cost();
    if (stats) stats->optimizer_costs.push_back(now);
    if (o.on_iteration) o.on_iteration(iterations + 1, now);
    if (now < best) {
      best = now;
      best_nodes.copy_from(t.nodes);
      best_parents.copy_from(t.parents);
      best_root.copy_from(t.root);
    }
    const bool moved = applied.download_one(0) != 0;
    // Faded: no move, or (with a workload) less trace time saved than the iteration took, or else a
    // relative drop below the threshold.
    const double took_ms = o.iteration_us_per_triangle * 1e-3 * double(n);  // the model, not the clock: deterministic
    const bool by_gain = o.workload_trace_ms > 0;
    const bool faded = !moved || (by_gain ? o.workload_trace_ms * (previous - now) / start < took_ms
                                          : (previous - now) < o.threshold * previous);
    previous = now;
    if (faded && !o.anneal) {  // annealing runs its whole schedule
      if (stride == 1) {
        ++iterations;
        stop = !moved ? "no moves" : by_gain ? "gain below cost" : "threshold";
        break;
      }
      stride /= 2;  // gains fade: look at more candidates per iteration
    }
  }
  if (previous > best) {  // the last iteration was not the best: take the best tree back
    t.nodes.copy_from(best_nodes);
    t.parents.copy_from(best_parents);
    t.root.copy_from(best_root);
  }
  t.bottom_up_done = false;  // sizes and leaf-collapse costs follow the new structure
  timer.mark("prbvh reinsertion");
  if (stats) {
    stats->optimizer_iterations = iterations;
    stats->optimizer_stop = stop;
    stats->cost_before_optimizer = start;
    stats->cost_after_optimizer = best;
  }
}

}  // namespace bvhkit::detail
