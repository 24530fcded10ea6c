#include "reference.hpp"

#include <cmath>

#include "shared/clip.h"  // the kernels' own clipper

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <tuple>

namespace bvhkit::reference {

std::vector<Box> triangle_boxes(const Mesh& mesh) {
  std::vector<Box> out(mesh.triangle_count());
  for (std::size_t t = 0; t < out.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      float a = mesh.positions[3 * mesh.indices[3 * t] + k], b = mesh.positions[3 * mesh.indices[3 * t + 1] + k],
            c = mesh.positions[3 * mesh.indices[3 * t + 2] + k];
      out[t].lo[k] = std::min({a, b, c});
      out[t].hi[k] = std::max({a, b, c});
    }
  return out;
}

std::uint64_t morton_code(const float centre[3], const float lo[3], const float hi[3], bool cube_cells) {
  std::uint64_t q[3];
  float side = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  for (int k = 0; k < 3; ++k) {
    float extent = cube_cells ? side : hi[k] - lo[k];
    float inv = extent > 0 ? 1.0f / extent : 0.0f;
    float v = (centre[k] - lo[k]) * inv * 1048576.0f;
    v = std::min(std::max(v, 0.0f), 1048575.0f);
    q[k] = std::uint64_t(v);
  }
  std::uint64_t code = 0;
  for (int bit = 19; bit >= 0; --bit)
    for (int k = 0; k < 3; ++k) code = (code << 1) | ((q[k] >> bit) & 1);
  return code;
}

namespace {
// Box arithmetic as the kernels do it (shared/aabb.h): the area of an empty or inverted box is 0.
float box_area(const float lo[3], const float hi[3]) {
  float d[3];
  for (int k = 0; k < 3; ++k) d[k] = std::max(hi[k] - lo[k], 0.0f);
  return 2.0f * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
}
float area(const Box& b) { return box_area(b.lo, b.hi); }
Box empty_box() { return {{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}}; }
void grow(Box& b, const Box& x) {
  for (int k = 0; k < 3; ++k) {
    b.lo[k] = std::min(b.lo[k], x.lo[k]);
    b.hi[k] = std::max(b.hi[k], x.hi[k]);
  }
}
Box merged(Box a, const Box& b) {
  grow(a, b);
  return a;
}
}  // namespace

Collapsed collapse_leaves(const HostBvh& raw, std::uint32_t root, const std::vector<Box>& prim_boxes, float ct, float ci,
                          std::uint32_t max_leaf) {
  struct Result {
    Box box;
    std::vector<std::uint32_t> refs;  // every reference of the subtree
    float cost;
    bool may_be_leaf;
    std::vector<std::vector<std::uint32_t>> leaves;  // the leaves if the subtree is kept as chosen
  };
  std::function<Result(std::uint32_t)> visit = [&](std::uint32_t i) -> Result {
    const BvhNode& n = raw.nodes[i];
    Result r;
    if (is_leaf(n)) {
      r.box = empty_box();
      for (std::uint32_t j = n.left; j < n.left + leaf_count(n); ++j) {
        std::uint32_t t = raw.refs[j];
        r.refs.push_back(t);
        grow(r.box, prim_boxes[t]);
      }
      r.cost = ci * float(r.refs.size()) * area(r.box);
      r.may_be_leaf = r.refs.size() <= max_leaf;
      r.leaves = {r.refs};
      return r;
    }
    Result a = visit(n.left), b = visit(n.right);
    r.box = merged(a.box, b.box);
    r.refs = a.refs;
    r.refs.insert(r.refs.end(), b.refs.begin(), b.refs.end());
    float as_interior = ct * area(r.box) + a.cost + b.cost;
    float as_leaf = ci * float(r.refs.size()) * area(r.box);
    r.may_be_leaf = r.refs.size() <= max_leaf && as_leaf <= as_interior;
    r.cost = r.may_be_leaf ? as_leaf : as_interior;
    if (r.may_be_leaf) {
      r.leaves = {r.refs};
    } else {
      r.leaves = std::move(a.leaves);
      r.leaves.insert(r.leaves.end(), b.leaves.begin(), b.leaves.end());
    }
    return r;
  };
  Result top = visit(root);
  Collapsed c;
  c.root_cost = top.cost;
  for (auto& l : top.leaves) {
    std::sort(l.begin(), l.end());
    c.leaves.push_back(l);
  }
  std::sort(c.leaves.begin(), c.leaves.end());
  return c;
}

std::vector<std::vector<std::uint32_t>> leaf_sets(const HostBvh& bvh) {
  std::vector<std::vector<std::uint32_t>> out;
  for (const BvhNode& n : bvh.nodes)
    if (is_leaf(n)) {
      std::vector<std::uint32_t> l(bvh.refs.begin() + n.left, bvh.refs.begin() + n.left + leaf_count(n));
      std::sort(l.begin(), l.end());
      out.push_back(l);
    }
  std::sort(out.begin(), out.end());
  return out;
}

namespace {
struct Cluster {
  Box box;
  std::uint32_t node, rep;  // rep: the lowest leaf position in the cluster
};
using Children = std::vector<std::pair<std::uint32_t, std::uint32_t>>;

// One PLOC iteration over clusters in order: each finds its nearest neighbour within r positions (the
// merged box's float area compared on its bits less the low 10, then the offset, then the pair whose lower
// position is even: a strict order on pairs), and mutual pairs merge into the lower position.
void ploc_iteration(std::vector<Cluster>& clusters, std::uint32_t r, Children& children) {
  auto order = [&](std::uint32_t i, std::uint32_t j) {
    const Box &a = clusters[i].box, &b = clusters[j].box;
    float d[3];
    for (int k = 0; k < 3; ++k) d[k] = std::max(a.hi[k], b.hi[k]) - std::min(a.lo[k], b.lo[k]);
    float area = d[0] * d[1] + d[1] * d[2] + d[2] * d[0];
    std::uint32_t bits;
    std::memcpy(&bits, &area, 4);
    std::uint32_t low = std::min(i, j);
    return std::make_tuple(bits & ~0x3ffu, std::max(i, j) - low, low & 1u, low);
  };
  const std::uint32_t count = std::uint32_t(clusters.size());
  std::vector<std::uint32_t> nn(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    std::uint32_t best = i;
    for (std::uint32_t j = i > r ? i - r : 0; j <= std::min(count - 1, i + r); ++j)
      if (j != i && (best == i || order(i, j) < order(i, best))) best = j;
    nn[i] = best;
  }
  std::vector<Cluster> next;
  for (std::uint32_t i = 0; i < count; ++i) {
    std::uint32_t j = nn[i];
    bool mutual = nn[j] == i;
    if (!mutual) next.push_back(clusters[i]);
    if (!mutual || j < i) continue;
    // The new node is numbered by the higher cluster's rep (each leaf position but 0 is that once).
    std::uint32_t p = clusters[j].rep - 1;
    children[p] = {clusters[i].node, clusters[j].node};
    next.push_back({merged(clusters[i].box, clusters[j].box), p, clusters[i].rep});
  }
  clusters = std::move(next);
}

std::vector<Cluster> leaf_clusters(const std::vector<Box>& boxes) {
  std::vector<Cluster> clusters;
  const std::uint32_t n = std::uint32_t(boxes.size());
  for (std::uint32_t k = 0; k < n; ++k) clusters.push_back({boxes[k], n - 1 + k, k});
  return clusters;
}
}  // namespace

Children ploc(const std::vector<Box>& boxes, std::uint32_t radius, std::uint32_t max_radius) {
  const std::uint32_t n = std::uint32_t(boxes.size());
  std::vector<Cluster> clusters = leaf_clusters(boxes);
  Children children(n > 0 ? n - 1 : 0);
  while (clusters.size() > 1) {
    std::uint32_t r = radius;
    for (std::uint64_t c = clusters.size(); c * 4 <= n && r * 2 <= max_radius; c *= 4) r *= 2;
    ploc_iteration(clusters, r, children);
  }
  return children;
}

Children hploc(const std::vector<std::uint64_t>& keys, const std::vector<Box>& boxes, std::uint32_t radius,
               std::uint32_t max_clusters) {
  const std::uint32_t n = std::uint32_t(boxes.size());
  std::vector<Cluster> leaves = leaf_clusters(boxes);
  Children children(n > 0 ? n - 1 : 0);
  if (n == 0) return children;
  // The clusters a subtree hands up: its children's, merged below max_clusters (to one at the root).
  std::function<std::vector<Cluster>(std::uint32_t, std::uint32_t)> visit = [&](std::uint32_t first,
                                                                                std::uint32_t last) {
    if (first == last) return std::vector<Cluster>{leaves[first]};
    std::uint32_t split = radix_split(keys, first, last);
    std::vector<Cluster> list = visit(first, split), right = visit(split + 1, last);
    list.insert(list.end(), right.begin(), right.end());
    bool at_root = first == 0 && last == n - 1;
    while (list.size() > (at_root ? 1u : max_clusters)) ploc_iteration(list, radius, children);
    return list;
  };
  visit(0, n - 1);
  return children;
}

TopTree hlbvh_top(const std::vector<std::uint64_t>& keys, std::uint32_t top_bits,
                  const std::vector<std::uint32_t>& cluster_roots, const std::vector<Box>& cluster_boxes,
                  const std::vector<std::uint32_t>& cluster_sizes) {
  const std::uint32_t n = std::uint32_t(keys.size()), shift = 60 - top_bits;
  std::vector<std::uint32_t> top_nodes;  // radix-tree splits between clusters, in order
  std::vector<std::array<std::uint32_t, 3>> cells;
  for (std::uint32_t i = 0; i < n; ++i) {
    if (i + 1 < n && (keys[i] >> shift) != (keys[i + 1] >> shift)) top_nodes.push_back(i);
    if (i == 0 || (keys[i] >> shift) != (keys[i - 1] >> shift)) {
      std::array<std::uint32_t, 3> c = {0, 0, 0};
      for (std::uint32_t t = 0; t < top_bits; ++t) c[t % 3] = c[t % 3] << 1 | std::uint32_t((keys[i] >> (59 - t)) & 1);
      cells.push_back(c);
    }
  }
  TopTree out;
  std::vector<std::uint32_t> order(cells.size());
  for (std::uint32_t c = 0; c < order.size(); ++c) order[c] = c;
  // Returns the node of order[first, end).
  std::function<std::uint32_t(std::uint32_t, std::uint32_t)> split = [&](std::uint32_t first, std::uint32_t end) {
    if (end - first == 1) return cluster_roots[order[first]];
    float best_cost = INFINITY;
    std::uint32_t best_axis = 0, best_cell = 0;
    for (std::uint32_t axis = 0; axis < 3; ++axis)
      for (std::uint32_t cell = 0; cell + 1 < 32; ++cell) {
        Box lbox = empty_box(), rbox = empty_box();
        std::uint32_t lc = 0, rc = 0;
        for (std::uint32_t i = first; i < end; ++i) {
          std::uint32_t c = order[i];
          bool left = cells[c][axis] <= cell;
          (left ? lc : rc) += cluster_sizes[c];
          grow(left ? lbox : rbox, cluster_boxes[c]);
        }
        if (lc == 0 || rc == 0) continue;
        float cost = area(lbox) * float(lc) + area(rbox) * float(rc);
        if (cost < best_cost) {
          best_cost = cost;
          best_axis = axis;
          best_cell = cell;
        }
      }
    std::stable_partition(order.begin() + first, order.begin() + end,
                          [&](std::uint32_t c) { return cells[c][best_axis] <= best_cell; });
    std::uint32_t s = first;
    while (cells[order[s]][best_axis] <= best_cell) ++s;
    std::uint32_t node = top_nodes[s - 1];
    std::uint32_t left = split(first, s), right = split(s, end);
    out.nodes.push_back({node, left, right});
    return node;
  };
  out.root = split(0, std::uint32_t(cells.size()));
  return out;
}

namespace {
struct Cost {
  float cost;
  std::uint32_t may_be_leaf;
};
Cost interior_cost(float area, std::uint32_t size, float children, float ct, float ci, std::uint32_t max_leaf) {
  float as_interior = ct * area + children, as_leaf = ci * float(size) * area;
  bool leaf = size <= max_leaf && as_leaf <= as_interior;
  return {leaf ? as_leaf : as_interior, leaf ? 1u : 0u};
}
}  // namespace

void atrbvh_pass(RawTree& t, std::uint32_t gamma, std::uint32_t treelet, float ct, float ci, std::uint32_t max_leaf) {
  auto& nodes = t.nodes;
  auto area_of = [&](std::uint32_t i) { return box_area(nodes[i].lo, nodes[i].hi); };
  struct Cluster {
    std::uint32_t id, size;
    Box box;
    float cost;
  };
  auto restructure = [&](std::uint32_t root) {
    std::vector<std::uint32_t> leaves = {nodes[root].left, nodes[root].right}, interior = {root};
    while (leaves.size() < treelet) {
      int widest = -1;
      float widest_area = -1;
      for (std::size_t k = 0; k < leaves.size(); ++k)
        if (!is_leaf(nodes[leaves[k]]) && area_of(leaves[k]) > widest_area) {
          widest_area = area_of(leaves[k]);
          widest = int(k);
        }
      if (widest < 0) break;
      std::uint32_t x = leaves[widest];
      interior.push_back(x);
      leaves[widest] = nodes[x].left;
      leaves.push_back(nodes[x].right);
    }
    if (leaves.size() < 3) return;
    std::vector<Cluster> clusters;
    for (std::uint32_t l : leaves) {
      Cluster c{l, t.sizes[l], {}, t.costs[l]};
      std::memcpy(c.box.lo, nodes[l].lo, sizeof c.box.lo);
      std::memcpy(c.box.hi, nodes[l].hi, sizeof c.box.hi);
      clusters.push_back(c);
    }
    struct Made {
      std::uint32_t left, right, size, flag;
      Box box;
      float cost;
    };
    std::vector<Made> made(leaves.size() - 1);
    while (clusters.size() > 1) {
      std::size_t best_a = 0, best_b = 1;
      float best = INFINITY;
      for (std::size_t a = 0; a < clusters.size(); ++a)
        for (std::size_t b = a + 1; b < clusters.size(); ++b) {
          Box m = merged(clusters[a].box, clusters[b].box);
          if (box_area(m.lo, m.hi) < best) {
            best = box_area(m.lo, m.hi);
            best_a = a;
            best_b = b;
          }
        }
      std::size_t slot = clusters.size() - 2;  // the last merge makes the root, interior[0]
      const Cluster &a = clusters[best_a], &b = clusters[best_b];
      Made m{a.id, b.id, a.size + b.size, 0, merged(a.box, b.box), 0};
      Cost c = interior_cost(box_area(m.box.lo, m.box.hi), m.size, a.cost + b.cost, ct, ci, max_leaf);
      m.cost = c.cost;
      m.flag = c.may_be_leaf;
      made[slot] = m;
      clusters[best_a] = {interior[slot], m.size, m.box, m.cost};
      clusters[best_b] = clusters.back();  // the last cluster takes the second one's place
      clusters.pop_back();
    }
    if (!(made[0].cost < t.costs[root])) return;
    for (std::size_t slot = 0; slot < made.size(); ++slot) {
      std::uint32_t p = interior[slot];
      nodes[p].left = made[slot].left;
      nodes[p].right = made[slot].right;
      t.parents[made[slot].left] = p;
      t.parents[made[slot].right] = p;
      std::memcpy(nodes[p].lo, made[slot].box.lo, sizeof nodes[p].lo);
      std::memcpy(nodes[p].hi, made[slot].box.hi, sizeof nodes[p].hi);
      t.sizes[p] = made[slot].size;
      t.costs[p] = made[slot].cost;
      t.flags[p] = made[slot].flag;
    }
  };
  std::function<void(std::uint32_t)> visit = [&](std::uint32_t i) {
    BvhNode& n = nodes[i];
    if (is_leaf(n)) return;
    visit(n.left);
    visit(n.right);
    std::uint32_t a = nodes[i].left, b = nodes[i].right;
    for (int k = 0; k < 3; ++k) {
      nodes[i].lo[k] = std::min(nodes[a].lo[k], nodes[b].lo[k]);
      nodes[i].hi[k] = std::max(nodes[a].hi[k], nodes[b].hi[k]);
    }
    t.sizes[i] = t.sizes[a] + t.sizes[b];
    Cost c = interior_cost(area_of(i), t.sizes[i], t.costs[a] + t.costs[b], ct, ci, max_leaf);
    t.costs[i] = c.cost;
    t.flags[i] = c.may_be_leaf;
    if (t.sizes[i] >= gamma) restructure(i);
  };
  visit(t.root);
}

SahTree full_sweep_sah(const std::vector<Box>& boxes) {
  const std::uint32_t n = std::uint32_t(boxes.size());
  SahTree out;
  out.children.resize(n > 0 ? n - 1 : 0);
  std::array<std::vector<std::uint32_t>, 3> order;
  for (int a = 0; a < 3; ++a) {
    order[a].resize(n);
    for (std::uint32_t t = 0; t < n; ++t) order[a][t] = t;
    auto centre = [&](std::uint32_t t) { return 0.5f * (boxes[t].lo[a] + boxes[t].hi[a]) + 0.0f; };
    std::stable_sort(order[a].begin(), order[a].end(),
                     [&](std::uint32_t x, std::uint32_t y) { return centre(x) < centre(y); });
  }
  // The kernel's key: cost bits, imbalance |2m - s - e|, m above the middle, axis.
  auto key = [](float cost, std::uint32_t s, std::uint32_t e, std::uint32_t m, std::uint32_t axis) {
    std::uint32_t bits, twice = 2 * m, mid = s + e;
    std::memcpy(&bits, &cost, 4);
    std::uint64_t imbalance = twice > mid ? twice - mid : mid - twice;
    return std::uint64_t(bits) << 32 | imbalance << 3 | std::uint64_t(twice > mid) << 2 | axis;
  };
  std::vector<float> right(n + 1);
  std::vector<char> left(n, 0);
  std::function<std::uint32_t(std::uint32_t, std::uint32_t)> split = [&](std::uint32_t s, std::uint32_t e) {
    if (e - s == 1) return n - 1 + s;
    std::uint64_t best = ~std::uint64_t(0);
    for (std::uint32_t a = 0; a < 3; ++a) {
      Box acc = empty_box();
      for (std::uint32_t i = e; i-- > s;) {
        grow(acc, boxes[order[a][i]]);
        right[i] = area(acc);  // the union of [i, e)
      }
      acc = empty_box();
      for (std::uint32_t i = s; i + 1 < e; ++i) {
        grow(acc, boxes[order[a][i]]);
        std::uint32_t m = i + 1;
        float cost = area(acc) * float(m - s) + right[m] * float(e - m);
        best = std::min(best, key(cost, s, e, m, a));
      }
    }
    std::uint32_t axis = std::uint32_t(best & 3), imbalance = std::uint32_t(best >> 3) & 0x1fffffffu;
    std::uint32_t m = (s + e + ((best >> 2) & 1 ? imbalance : std::uint32_t(-std::int32_t(imbalance)))) / 2;
    for (std::uint32_t i = s; i < m; ++i) left[order[axis][i]] = 1;
    for (auto& o : order)
      std::stable_partition(o.begin() + s, o.begin() + e, [&](std::uint32_t t) { return left[t] != 0; });
    for (std::uint32_t i = s; i < m; ++i) left[order[0][i]] = 0;
    std::uint32_t node = m - 1;
    out.children[node] = {split(s, m), split(m, e)};
    return node;
  };
  if (n > 0) split(0, n);
  out.refs = order[0];
  return out;
}

SbvhTree sbvh(const Mesh& mesh, std::uint32_t bins, float alpha, std::uint32_t max_depth, float spatial_bias) {
  struct Ref {
    std::uint32_t tri;
    Box box;
  };
  const std::uint32_t n = std::uint32_t(mesh.triangle_count());
  std::vector<Box> tri_boxes = triangle_boxes(mesh);
  auto vertices = [&](std::uint32_t t, float v[9]) {
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) v[3 * i + k] = mesh.positions[3 * mesh.indices[3 * t + i] + k];
  };
  SbvhTree out;
  std::size_t references = n;
  Box all = empty_box();
  for (const Box& b : tri_boxes) grow(all, b);
  const float root_area = area(all);

  // Returns the node index of a subtree over refs.
  // budget: how many references this subtree may add by spatial splits (its share of n, in proportion to
  // its references, so the first subtrees built do not spend everything).
  std::function<std::uint32_t(std::vector<Ref>, std::uint32_t, double)> build = [&](std::vector<Ref> refs,
                                                                                    std::uint32_t depth, double budget) {
    const std::uint32_t count = std::uint32_t(refs.size());
    if (count == 1) {
      std::uint32_t node = std::uint32_t(out.raw.nodes.size());
      BvhNode leaf{};
      std::memcpy(leaf.lo, refs[0].box.lo, sizeof leaf.lo);
      std::memcpy(leaf.hi, refs[0].box.hi, sizeof leaf.hi);
      leaf.left = std::uint32_t(out.raw.refs.size());
      leaf.right = BVHKIT_LEAF_BIT | 1u;
      out.raw.refs.push_back(refs[0].tri);
      out.ref_boxes.push_back(refs[0].box);
      out.raw.nodes.push_back(leaf);
      return node;
    }
    Box node_box = empty_box();
    for (const Ref& r : refs) grow(node_box, r.box);
    // Object split: the full sweep, equal costs to the most balanced.
    float object_cost = INFINITY;
    std::uint32_t object_axis = 0, object_m = 1, best_imbalance = ~0u;
    Box object_left, object_right;
    std::array<std::vector<std::uint32_t>, 3> order;
    for (std::uint32_t a = 0; a < 3; ++a) {
      order[a].resize(count);
      for (std::uint32_t i = 0; i < count; ++i) order[a][i] = i;
      // by the triangle's centre, ties by triangle: a clipped part keeps its triangle's place (as on the device)
      auto centre = [&](std::uint32_t i) {
        const Box& b = tri_boxes[refs[i].tri];
        return std::make_pair(0.5f * (b.lo[a] + b.hi[a]) + 0.0f, refs[i].tri);
      };
      std::sort(order[a].begin(), order[a].end(), [&](std::uint32_t x, std::uint32_t y) { return centre(x) < centre(y); });
      std::vector<Box> right(count + 1, empty_box());
      for (std::uint32_t i = count; i-- > 0;) {
        right[i] = right[i + 1];
        grow(right[i], refs[order[a][i]].box);
      }
      Box left = empty_box();
      for (std::uint32_t m = 1; m < count; ++m) {
        grow(left, refs[order[a][m - 1]].box);
        float cost = area(left) * float(m) + area(right[m]) * float(count - m);
        std::uint32_t imbalance = std::uint32_t(std::abs(int(2 * m) - int(count)));
        if (cost < object_cost || (cost == object_cost && imbalance < best_imbalance)) {
          object_cost = cost;
          best_imbalance = imbalance;
          object_axis = a;
          object_m = m;
          object_left = left;
          object_right = right[m];
        }
      }
    }
    // Spatial splits, where the object split's children overlap.
    Box overlap;
    for (int k = 0; k < 3; ++k) {
      overlap.lo[k] = std::max(object_left.lo[k], object_right.lo[k]);
      overlap.hi[k] = std::min(object_left.hi[k], object_right.hi[k]);
    }
    bool overlapping = overlap.lo[0] <= overlap.hi[0] && overlap.lo[1] <= overlap.hi[1] && overlap.lo[2] <= overlap.hi[2];
    float spatial_cost = INFINITY, spatial_plane = 0;
    std::uint32_t spatial_axis = 0;
    Box spatial_left, spatial_right;
    std::uint32_t spatial_nl = 0, spatial_nr = 0;
    if (depth < max_depth && budget >= 1 && count > 8 && overlapping &&
        area(overlap) > alpha * root_area) {
      for (std::uint32_t a = 0; a < 3; ++a) {
        float lo = node_box.lo[a], extent = node_box.hi[a] - lo;
        if (!(extent > 0)) continue;
        float width = extent / float(bins);
        auto plane = [&](std::uint32_t b) { return b == bins ? node_box.hi[a] : lo + width * float(b); };
        auto bin_of = [&](float x) { return std::min(bins - 1, std::uint32_t(std::max(0.0f, (x - lo) / width))); };
        std::vector<Box> bin_box(bins, empty_box());
        std::vector<std::uint32_t> entries(bins, 0), exits(bins, 0);
        for (const Ref& r : refs) {
          std::uint32_t b0 = bin_of(r.box.lo[a]), b1 = bin_of(r.box.hi[a]);
          float v[9];
          vertices(r.tri, v);
          for (std::uint32_t b = b0; b <= b1; ++b) {
            Box part;
            if (clip_triangle(v, int(a), plane(b), plane(b + 1), r.box.lo, r.box.hi, part.lo, part.hi)) grow(bin_box[b], part);
          }
          ++entries[b0];
          ++exits[b1];
        }
        std::vector<Box> right(bins + 1, empty_box());
        std::vector<std::uint32_t> right_count(bins + 1, 0);
        for (std::uint32_t b = bins; b-- > 0;) {
          right[b] = right[b + 1];
          grow(right[b], bin_box[b]);
          right_count[b] = right_count[b + 1] + exits[b];
        }
        Box left = empty_box();
        std::uint32_t left_count = 0;
        for (std::uint32_t j = 1; j < bins; ++j) {
          grow(left, bin_box[j - 1]);
          left_count += entries[j - 1];
          if (left_count == 0 || right_count[j] == 0) continue;
          float cost = area(left) * float(left_count) + area(right[j]) * float(right_count[j]);
          if (cost < spatial_cost) {
            spatial_cost = cost;
            spatial_axis = a;
            spatial_plane = plane(j);
            spatial_left = left;
            spatial_right = right[j];
            spatial_nl = left_count;
            spatial_nr = right_count[j];
          }
        }
      }
    }
    std::vector<Ref> left_refs, right_refs;
    if (spatial_cost < object_cost * spatial_bias) {
      const std::uint32_t a = spatial_axis;
      const float p = spatial_plane;
      Box lbox = spatial_left, rbox = spatial_right;
      std::uint32_t nl = spatial_nl, nr = spatial_nr;
      for (const Ref& r : refs) {
        if (r.box.hi[a] <= p) {
          left_refs.push_back(r);
        } else if (r.box.lo[a] >= p) {
          right_refs.push_back(r);
        } else {  // straddles: split, or put it on one side only when that is cheaper
          Box l_all = lbox, r_all = rbox;
          grow(l_all, r.box);
          grow(r_all, r.box);
          float split = area(lbox) * float(nl) + area(rbox) * float(nr);
          float only_left = area(l_all) * float(nl) + area(rbox) * float(nr - 1);
          float only_right = area(lbox) * float(nl - 1) + area(r_all) * float(nr);
          float v[9];
          vertices(r.tri, v);
          Ref lpart{r.tri, {}}, rpart{r.tri, {}};
          bool has_l = clip_triangle(v, int(a), -INFINITY, p, r.box.lo, r.box.hi, lpart.box.lo, lpart.box.hi);
          bool has_r = clip_triangle(v, int(a), p, INFINITY, r.box.lo, r.box.hi, rpart.box.lo, rpart.box.hi);
          if (!has_r || (has_l && only_left < split && only_left <= only_right)) {
            left_refs.push_back(r);
            lbox = l_all;
            --nr;
          } else if (!has_l || only_right < split) {
            right_refs.push_back(r);
            rbox = r_all;
            --nl;
          } else {
            left_refs.push_back(lpart);
            right_refs.push_back(rpart);
          }
        }
      }
    }
    if (left_refs.empty() || right_refs.empty() || double(left_refs.size() + right_refs.size() - count) > budget) {
      left_refs.clear();
      right_refs.clear();
      for (std::uint32_t i = 0; i < count; ++i) (i < object_m ? left_refs : right_refs).push_back(refs[order[object_axis][i]]);
    } else {
      ++out.spatial_splits;
      references += left_refs.size() + right_refs.size() - count;
    }
    std::uint32_t node = std::uint32_t(out.raw.nodes.size());
    out.raw.nodes.push_back(BvhNode{});
    double left_budget = 0, right_budget = 0, remaining = budget - double(left_refs.size() + right_refs.size() - count);
    if (remaining > 0) {
      double total = double(left_refs.size() + right_refs.size());
      left_budget = remaining * double(left_refs.size()) / total;
      right_budget = remaining - left_budget;
    }
    std::uint32_t l = build(std::move(left_refs), depth + 1, left_budget);
    std::uint32_t r = build(std::move(right_refs), depth + 1, right_budget);
    BvhNode& nd = out.raw.nodes[node];
    std::memcpy(nd.lo, node_box.lo, sizeof nd.lo);
    std::memcpy(nd.hi, node_box.hi, sizeof nd.hi);
    nd.left = l;
    nd.right = r;
    return node;
  };
  std::vector<Ref> refs;
  for (std::uint32_t t = 0; t < n; ++t) refs.push_back({t, tri_boxes[t]});
  if (n > 0) out.root = build(std::move(refs), 0, double(n));
  out.raw.triangle_count = n;
  return out;
}

double collapsed_cost(const SbvhTree& tree) {
  HostBvh by_position = tree.raw;  // leaf boxes by reference position, as the device's boxes_by_reference
  for (std::uint32_t p = 0; p < by_position.refs.size(); ++p) by_position.refs[p] = p;
  Collapsed c = collapse_leaves(by_position, tree.root, tree.ref_boxes, 3, 2, 8);
  const BvhNode& r = tree.raw.nodes[tree.root];
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = double(r.hi[k]) - double(r.lo[k]);
  return c.root_cost / (2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]));
}

namespace {
float node_area(const BvhNode& n) { return box_area(n.lo, n.hi); }

struct CollapseDp {
  const HostBvh& bvh;
  std::uint32_t width, max_leaf;
  std::uint32_t multiple;
  float inv_root = 1;
  bool flat = false;
  std::vector<std::vector<float>> cost;  // cost[node][j - 1]
  std::vector<std::uint32_t> size;

  float area(std::uint32_t i) const { return flat ? 1.0f : node_area(bvh.nodes[i]) * inv_root; }
  float leaf(std::uint32_t i) const {
    if (size[i] > max_leaf) return INFINITY;
    std::uint32_t counted = (size[i] + multiple - 1) / multiple * multiple;
    return bvh.params.cost.ci * area(i) * float(counted);
  }
  float split(std::uint32_t l, std::uint32_t r, std::uint32_t j) const {
    float best = INFINITY;
    for (std::uint32_t i = 1; i < j; ++i) best = std::min(best, cost[l][i - 1] + cost[r][j - i - 1]);
    return best;
  }
  void solve(std::uint32_t i) {
    const BvhNode& n = bvh.nodes[i];
    cost[i].assign(width, 0);
    if (is_leaf(n)) {
      size[i] = leaf_count(n);
      cost[i].assign(width, leaf(i));
      return;
    }
    solve(n.left);
    solve(n.right);
    size[i] = size[n.left] + size[n.right];
    float interior = bvh.params.cost.ct * area(i) + split(n.left, n.right, width);
    float row = std::min(leaf(i), interior);
    cost[i][0] = row;
    for (std::uint32_t j = 2; j <= width; ++j) cost[i][j - 1] = row = std::min(row, split(n.left, n.right, j));
  }
};
}  // namespace

float collapse_dp_cost(const HostBvh& binary, std::uint32_t width, std::uint32_t max_leaf, std::uint32_t leaf_cost_multiple) {
  CollapseDp dp{binary, width, max_leaf, leaf_cost_multiple};
  float a = node_area(binary.nodes[0]);
  dp.flat = !(a > 0.0f) || !std::isfinite(a);
  dp.inv_root = dp.flat ? 1.0f : 1.0f / a;
  dp.cost.resize(binary.nodes.size());
  dp.size.resize(binary.nodes.size());
  dp.solve(0);
  const BvhNode& root = binary.nodes[0];
  if (is_leaf(root) || dp.leaf(0) <= dp.cost[0][0]) return dp.leaf(0);
  return binary.params.cost.ct * dp.area(0) + dp.split(root.left, root.right, width);
}

double exhaustive_collapse_cost(const HostBvh& binary, std::uint32_t width, std::uint32_t max_leaf) {
  const auto& nodes = binary.nodes;
  double root_area = node_area(nodes[0]);
  auto area = [&](std::uint32_t i) { return root_area > 0 ? double(node_area(nodes[i])) / root_area : 1.0; };
  std::vector<std::uint32_t> size(nodes.size());
  std::function<std::uint32_t(std::uint32_t)> count = [&](std::uint32_t i) {
    return size[i] = is_leaf(nodes[i]) ? leaf_count(nodes[i]) : count(nodes[i].left) + count(nodes[i].right);
  };
  count(0);
  // cuts(i): every set of at most `width` nodes of i's subtree (i included) that separates i from its leaves
  std::vector<std::vector<std::vector<std::uint32_t>>> cut_memo(nodes.size());
  std::vector<double> best_memo(nodes.size(), -1.0);
  std::function<std::vector<std::vector<std::uint32_t>>(std::uint32_t)> cuts = [&](std::uint32_t i) {
    if (!cut_memo[i].empty()) return cut_memo[i];
    std::vector<std::vector<std::uint32_t>> out{{i}};
    if (is_leaf(nodes[i])) return cut_memo[i] = out;
    for (auto& a : cuts(nodes[i].left))
      for (auto& b : cuts(nodes[i].right))
        if (a.size() + b.size() <= width) {
          out.push_back(a);
          out.back().insert(out.back().end(), b.begin(), b.end());
        }
    return cut_memo[i] = out;
  };
  std::function<double(std::uint32_t)> best = [&](std::uint32_t i) {  // i as one wide child
    if (best_memo[i] >= 0) return best_memo[i];
    double leaf = size[i] <= max_leaf ? double(binary.params.cost.ci) * area(i) * size[i] : INFINITY;
    if (is_leaf(nodes[i])) return best_memo[i] = leaf;
    double interior = INFINITY;
    for (auto& a : cuts(nodes[i].left))
      for (auto& b : cuts(nodes[i].right)) {
        if (a.size() + b.size() > width) continue;
        double c = double(binary.params.cost.ct) * area(i);
        for (auto x : a) c += best(x);
        for (auto x : b) c += best(x);
        interior = std::min(interior, c);
      }
    return best_memo[i] = std::min(leaf, interior);
  };
  return best(0);
}

HostBvh greedy_collapse(const HostBvh& binary, std::uint32_t width) {
  HostBvh out;
  out.width = width;
  out.refs = binary.refs;
  out.triangle_count = binary.triangle_count;
  out.params = binary.params;
  out.nodes.push_back(binary.nodes[0]);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> queue{{0, 0}};  // (binary node, wide node)
  for (std::size_t q = 0; q < queue.size(); ++q) {
    auto [b, w] = queue[q];
    if (is_leaf(binary.nodes[b])) continue;
    std::vector<std::uint32_t> children{binary.nodes[b].left, binary.nodes[b].right};
    while (children.size() < width) {
      int open = -1;
      for (std::size_t c = 0; c < children.size(); ++c)
        if (!is_leaf(binary.nodes[children[c]]) &&
            (open < 0 || node_area(binary.nodes[children[c]]) > node_area(binary.nodes[children[open]])))
          open = int(c);
      if (open < 0) break;
      std::uint32_t opened = children[open];
      children[open] = binary.nodes[opened].left;
      children.push_back(binary.nodes[opened].right);
    }
    out.nodes[w].left = std::uint32_t(out.nodes.size());
    out.nodes[w].right = std::uint32_t(children.size());
    for (auto c : children) {
      queue.push_back({c, std::uint32_t(out.nodes.size())});
      out.nodes.push_back(binary.nodes[c]);
    }
  }
  return out;
}

}  // namespace bvhkit::reference
