// PRBVH's stages against plain host computations: every candidate's best reinsertion against a brute-force
// search that applies each possible move to a copy and measures the tree, and the optimisation loop's
// promises (never above the start, the best tree seen returned, the same tree every run).
#include <functional>

#include "../lib/builders/raw_tree.hpp"
#include "common.hpp"

using namespace bvhkit;

namespace {

struct HostRaw {
  std::vector<BvhNode> nodes;
  std::vector<std::uint32_t> parents;
  std::uint32_t root;
};

double area(const BvhNode& n) {
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = std::max(0.0, double(n.hi[k]) - double(n.lo[k]));
  return 2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
}

// Interior boxes recomputed from the leaves; returns the interior nodes' total area.
double refit_and_measure(HostRaw& t) {
  double total = 0;
  std::function<void(std::uint32_t)> fit = [&](std::uint32_t i) {
    BvhNode& n = t.nodes[i];
    if (is_leaf(n)) return;
    fit(n.left);
    fit(n.right);
    for (int k = 0; k < 3; ++k) {
      n.lo[k] = std::min(t.nodes[n.left].lo[k], t.nodes[n.right].lo[k]);
      n.hi[k] = std::max(t.nodes[n.left].hi[k], t.nodes[n.right].hi[k]);
    }
    total += area(n);
  };
  fit(t.root);
  return total;
}

bool inside(const HostRaw& t, std::uint32_t x, std::uint32_t subtree) {
  for (std::uint32_t a = x; a != BVHKIT_INVALID; a = t.parents[a])
    if (a == subtree) return true;
  return false;
}

// Moving n above x, as apply_moves does it (either may change the root).
HostRaw moved(HostRaw t, std::uint32_t n, std::uint32_t x) {
  std::uint32_t p = t.parents[n], s = t.nodes[p].left == n ? t.nodes[p].right : t.nodes[p].left, g = t.parents[p];
  if (g == BVHKIT_INVALID)
    t.root = s;
  else
    (t.nodes[g].left == p ? t.nodes[g].left : t.nodes[g].right) = s;
  t.parents[s] = g;
  std::uint32_t q = t.parents[x];
  if (q == BVHKIT_INVALID)
    t.root = p;
  else
    (t.nodes[q].left == x ? t.nodes[q].left : t.nodes[q].right) = p;
  t.parents[p] = q;
  t.nodes[p].left = x;
  t.nodes[p].right = n;
  t.parents[x] = p;
  return t;
}

detail::RawTree lbvh_raw(Context& ctx, const DeviceMesh& mesh, const BuildOptions& o) {
  detail::PhaseTimer timer(ctx, nullptr, false);
  detail::Primitives in = detail::triangle_primitives(ctx, mesh);
  return detail::lbvh(ctx, in, o, timer);
}

// Every candidate's move from find_moves against the brute force on the same tree; counts the best moves
// that take a child of the root elsewhere (root_child) and those that insert above the root (above_root).
void check_best_moves(Context& ctx, detail::RawTree& t, HostRaw host, const std::string& name,
                      std::size_t& root_child, std::size_t& above_root) {
  const double before = refit_and_measure(host), root_area = area(host.nodes[host.root]);
  const std::uint32_t n = t.node_count;
  Buffer<float> gains(ctx, n);
  Buffer<std::uint32_t> targets(ctx, n), tops(ctx, n);
  const float min_gain = float(root_area * 1e-7);
  detail::prbvh_find_moves(ctx, t, 0, 1, n, min_gain, 0.0f, 1, 0, gains, targets, tops);
  auto g = gains.download();
  auto x = targets.download();
  std::size_t improvable = 0;
  for (std::uint32_t c = 0; c < n; ++c) {
    SCOPED_TRACE(name + " node " + std::to_string(c));
    double best = 0;
    std::uint32_t p = host.parents[c], best_target = BVHKIT_INVALID;
    if (c != host.root)  // moves that change the root included
      for (std::uint32_t target = 0; target < n; ++target) {
        if (target == p || inside(host, target, c)) continue;
        HostRaw m = moved(host, c, target);
        if (double gain = before - refit_and_measure(m); gain > best) best = gain, best_target = target;
      }
    if (best <= min_gain) {
      EXPECT_EQ(x[c], BVHKIT_INVALID) << "a move where none gains";
      continue;
    }
    ++improvable;
    root_child += p == host.root;
    above_root += best_target == host.root;
    EXPECT_NEAR(g[c], best, 1e-4 * root_area) << "the search missed the best move";
    ASSERT_NE(x[c], BVHKIT_INVALID);
    HostRaw m = moved(host, c, x[c]);
    EXPECT_NEAR(before - refit_and_measure(m), g[c], 1e-4 * root_area) << "the gain is not the move's";
  }
  EXPECT_GT(improvable, 0u) << "a tree with no improving move: the test would be empty";
}

}  // namespace

TEST(PrbvhStages, BestMovesMatchBruteForce) {
  Context& ctx = test::context();
  std::size_t root_child = 0, above_root = 0;
  for (std::uint32_t seed : {1u, 2u, 3u, 4u}) {
    Mesh mesh = scenes::random_triangles(24 + 8 * seed, 0.15f, seed);
    DeviceMesh dmesh(ctx, mesh);
    detail::RawTree t = lbvh_raw(ctx, dmesh, {});
    check_best_moves(ctx, t, {t.nodes.download(), t.parents.download(), t.root.download_one(0)},
                     "seed " + std::to_string(seed), root_child, above_root);
  }
  // Trees whose best moves change the root: one far triangle taken from under the root down into the
  // cluster (its way back is above the new root), and a leaf of the cluster put above the root (its way
  // back takes a child of the root elsewhere).
  Mesh mesh = scenes::random_triangles(40, 0.15f, 9);
  const std::uint32_t far = std::uint32_t(mesh.vertex_count());
  for (float v : {9.0f, 9.0f, 9.0f, 9.1f, 9.0f, 9.0f, 9.0f, 9.1f, 9.0f}) mesh.positions.push_back(v);
  for (std::uint32_t k = 0; k < 3; ++k) mesh.indices.push_back(far + k);
  DeviceMesh dmesh(ctx, mesh);
  detail::RawTree t = lbvh_raw(ctx, dmesh, {});
  HostRaw host{t.nodes.download(), t.parents.download(), t.root.download_one(0)};
  const std::uint32_t n = t.node_count, first_leaf = n - t.leaf_count;
  std::uint32_t far_leaf = BVHKIT_INVALID;
  for (std::uint32_t i = first_leaf; i < n; ++i)
    if (host.nodes[i].lo[0] > 5.0f) far_leaf = i;
  ASSERT_NE(far_leaf, BVHKIT_INVALID);
  std::uint32_t deep = first_leaf == far_leaf ? first_leaf + 1 : first_leaf;
  host = moved(host, far_leaf, deep);
  std::uint32_t cluster_leaf = deep + 1 == far_leaf ? deep + 2 : deep + 1;
  host = moved(host, cluster_leaf, host.root);
  refit_and_measure(host);
  t.nodes.upload(host.nodes);
  t.parents.upload(host.parents);
  t.root.upload(&host.root, 1);
  check_best_moves(ctx, t, host, "far triangle", root_child, above_root);
  EXPECT_GT(root_child, 0u) << "no best move takes a child of the root elsewhere: those moves go unchecked";
  EXPECT_GT(above_root, 0u) << "no best move inserts above the root: those moves go unchecked";
}

TEST(PrbvhStages, NeverAboveTheStartReturnsTheBestTreeAndRepeats) {
  Context& ctx = test::context();
  Mesh mesh = scenes::random_triangles(5000, 0.03f, 9);
  scenes::append(mesh, scenes::grid(20, 0.2f, 0.3f));
  DeviceMesh dmesh(ctx, mesh);
  BuildOptions o;
  o.method = Method::Prbvh;
  std::vector<BvhNode> first_run;
  for (int run = 0; run < 2; ++run) {
    detail::RawTree t = lbvh_raw(ctx, dmesh, o);
    BuildStats stats;
    detail::PhaseTimer timer(ctx, nullptr, false);
    detail::prbvh(ctx, o, t, timer, &stats);
    ASSERT_FALSE(stats.optimizer_costs.empty());
    EXPECT_LT(stats.cost_after_optimizer, stats.cost_before_optimizer);
    double lowest = stats.cost_before_optimizer;
    for (double c : stats.optimizer_costs) lowest = std::min(lowest, c);
    EXPECT_EQ(stats.cost_after_optimizer, lowest) << "not the best tree seen";
    // the returned tree really has that cost: (ct * interior areas + ci * leaf areas * counts) / root area
    HostRaw host{t.nodes.download(), t.parents.download(), t.root.download_one(0)};
    double interior = refit_and_measure(host), leaves = 0;
    for (const BvhNode& nd : host.nodes)
      if (is_leaf(nd)) leaves += area(nd) * leaf_count(nd);
    double cost = (o.cost.ct * interior + o.cost.ci * leaves) / area(host.nodes[host.root]);
    EXPECT_NEAR(cost, stats.cost_after_optimizer, 1e-4 * cost);
    if (run == 0) first_run = t.nodes.download();
    else
      EXPECT_EQ(0, std::memcmp(first_run.data(), t.nodes.download().data(), first_run.size() * sizeof(BvhNode)))
          << "the same input gave another tree";
  }
  // The whole build: valid, and lower than the LBVH it starts from.
  BuildStats stats;
  HostBvh optimised = build(ctx, mesh, o, &stats).to_host();
  EXPECT_TRUE(validate(optimised, mesh)) << validate(optimised, mesh).error;
  EXPECT_LT(sah_cost(optimised), sah_cost(test::build_host(mesh)));
  EXPECT_GT(stats.optimizer_iterations, 0u);
}

TEST(PrbvhStages, AnyBaseAndBadOptions) {
  Mesh mesh = scenes::random_triangles(3000, 0.05f, 4);
  for (Method base : {Method::Ploc, Method::Sah, Method::Atrbvh}) {
    BuildOptions o;
    o.method = Method::Prbvh;
    o.prbvh.base = base;
    BuildOptions plain;
    plain.method = base;
    HostBvh optimised = test::build_host(mesh, o);
    EXPECT_TRUE(validate(optimised, mesh)) << method_name(base) << ": " << validate(optimised, mesh).error;
    EXPECT_LE(sah_cost(optimised), sah_cost(test::build_host(mesh, plain)) * 1.001) << method_name(base);
    EXPECT_NE(optimised.params.settings.find("base=" + method_name(base)), std::string::npos);
  }
  BuildOptions bad;
  bad.method = Method::Prbvh;
  bad.prbvh.base = Method::Prbvh;
  EXPECT_NE(test::error_of([&] { test::build_host(mesh, bad); }).find("prbvh.base"), std::string::npos);
  bad.prbvh.base = Method::Lbvh;
  bad.prbvh.stride = 0;
  EXPECT_NE(test::error_of([&] { test::build_host(mesh, bad); }).find("prbvh.stride"), std::string::npos);
}

TEST(PrbvhStages, GainAgainstCostStopsWhereIterationsCostMoreThanTheySave) {
  Mesh mesh = scenes::random_triangles(20000, 0.02f, 5);
  BuildOptions o;
  o.method = Method::Prbvh;
  BuildStats by_threshold, few, many;
  Context& ctx = test::context();
  HostBvh plain = build(ctx, mesh, o, &by_threshold).to_host();
  EXPECT_EQ(by_threshold.optimizer_stop, "threshold");
  // A workload too small to pay for any iteration: the search stops at the first fade at stride 1, long
  // before the threshold would; one too big for any iteration to cost more than it saves runs further.
  o.prbvh.workload_trace_ms = 1e-9;
  HostBvh cheap = build(ctx, mesh, o, &few).to_host();
  o.prbvh.workload_trace_ms = 1e12;
  HostBvh thorough = build(ctx, mesh, o, &many).to_host();
  EXPECT_EQ(few.optimizer_stop, "gain below cost");
  EXPECT_LT(few.optimizer_iterations, by_threshold.optimizer_iterations);
  EXPECT_GT(many.optimizer_iterations, by_threshold.optimizer_iterations);
  EXPECT_LE(many.cost_after_optimizer, by_threshold.cost_after_optimizer);
  EXPECT_LE(by_threshold.cost_after_optimizer, few.cost_after_optimizer);
  for (const HostBvh* b : {&plain, &cheap, &thorough}) EXPECT_TRUE(validate(*b, mesh)) << validate(*b, mesh).error;
  EXPECT_NE(thorough.params.settings.find("workload_trace_ms=1e+12"), std::string::npos) << thorough.params.settings;
  o.prbvh.workload_trace_ms = -1;
  EXPECT_NE(test::error_of([&] { test::build_host(mesh, o); }).find("workload_trace_ms"), std::string::npos);
}

TEST(PrbvhStages, AnnealingRepeatsWithItsSeedAndKeepsTheBest) {
  Mesh mesh = scenes::random_triangles(4000, 0.03f, 12);
  BuildOptions o;
  o.method = Method::Prbvh;
  o.prbvh.anneal = true;
  o.prbvh.iterations = 40;
  o.prbvh.frequency = 10;
  o.prbvh.tmax = 1e-2f;  // hot enough that some moves lose area
  BuildStats a_stats, b_stats, c_stats;
  HostBvh a = build(test::context(), mesh, o, &a_stats).to_host();
  HostBvh b = build(test::context(), mesh, o, &b_stats).to_host();
  o.prbvh.seed = 2;
  HostBvh c = build(test::context(), mesh, o, &c_stats).to_host();
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  EXPECT_EQ(0, std::memcmp(a.nodes.data(), b.nodes.data(), a.nodes.size() * sizeof(BvhNode))) << "same seed, other tree";
  EXPECT_EQ(a.refs, b.refs);
  EXPECT_NE(a_stats.optimizer_costs, c_stats.optimizer_costs) << "the seed changes nothing";
  EXPECT_EQ(a_stats.optimizer_iterations, 40u);  // annealing runs its whole schedule
  bool rose = false;
  for (std::size_t i = 1; i < a_stats.optimizer_costs.size(); ++i) rose |= a_stats.optimizer_costs[i] > a_stats.optimizer_costs[i - 1];
  EXPECT_TRUE(rose) << "no iteration accepted a loss: the temperature had no effect";
  double lowest = a_stats.cost_before_optimizer;
  for (double x : a_stats.optimizer_costs) lowest = std::min(lowest, x);
  EXPECT_EQ(a_stats.cost_after_optimizer, lowest);
  EXPECT_TRUE(validate(a, mesh)) << validate(a, mesh).error;
  EXPECT_NE(a.params.settings.find("anneal=yes"), std::string::npos) << a.params.settings;
}
