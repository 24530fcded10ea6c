// Device primitives against the standard library: exclusive scan and the stable radix sort.
#include <algorithm>
#include <numeric>
#include <random>

#include "../lib/algorithms/algorithms.hpp"
#include "common.hpp"

using namespace bvhkit;

class Scan : public ::testing::TestWithParam<std::uint32_t> {};

TEST_P(Scan, MatchesStdExclusiveScan) {
  std::uint32_t n = GetParam();
  std::mt19937 rng(n);
  std::vector<std::uint32_t> in(n);
  for (auto& v : in) v = rng() % 100;
  Buffer<std::uint32_t> d_in(test::context(), in), d_out(test::context(), n);
  std::uint32_t total = detail::exclusive_scan(test::context(), d_in, n, d_out);
  std::vector<std::uint32_t> expect(n);
  std::exclusive_scan(in.begin(), in.end(), expect.begin(), 0u);
  EXPECT_EQ(d_out.download(), expect);
  EXPECT_EQ(total, std::accumulate(in.begin(), in.end(), 0u));
}
INSTANTIATE_TEST_SUITE_P(Sizes, Scan, ::testing::Values(1u, 2u, 7u, 4095u, 4096u, 4097u, 100000u, 1000003u));

TEST(Scan, TwoPackedCountsInOne64BitScan) {
  const std::uint32_t n = 300001;
  std::mt19937 rng(3);
  std::vector<std::uint64_t> in(n);
  std::uint64_t lo = 0, hi = 0;
  for (auto& v : in) {
    std::uint64_t a = rng() % 2, b = rng() % 9;
    v = b << 32 | a;
  }
  Buffer<std::uint64_t> d_in(test::context(), in), d_out(test::context(), n);
  std::uint64_t total = detail::exclusive_scan(test::context(), d_in, n, d_out);
  auto out = d_out.download();
  for (std::uint32_t i = 0; i < n; ++i) {
    ASSERT_EQ(out[i], hi << 32 | lo) << "at " << i;
    lo += in[i] & 0xFFFFFFFFu;
    hi += in[i] >> 32;
  }
  EXPECT_EQ(total, hi << 32 | lo);
}

TEST(Scan, InPlace) {
  std::vector<std::uint32_t> in(50000, 1);
  Buffer<std::uint32_t> d(test::context(), in);
  EXPECT_EQ(detail::exclusive_scan(test::context(), d, 50000, d), 50000u);
  auto out = d.download();
  for (std::uint32_t i = 0; i < 50000; ++i) ASSERT_EQ(out[i], i);
}

TEST(Scan, SmallInPlaceWithTotal) {
  for (std::uint32_t count : {0u, 1u, 7u, 5000u}) {
    std::vector<std::uint32_t> in(count + 1, 99);  // the last slot receives the total
    for (std::uint32_t i = 0; i < count; ++i) in[i] = (i * 2654435761u) % 513;
    Buffer<std::uint32_t> d(test::context(), in);
    detail::exclusive_scan_small(test::context(), d, count);
    auto out = d.download();
    std::uint32_t sum = 0;
    for (std::uint32_t i = 0; i < count; ++i) {
      ASSERT_EQ(out[i], sum) << "at " << i;
      sum += in[i];
    }
    EXPECT_EQ(out[count], sum);
  }
}

struct SortCase {
  std::uint32_t n;
  std::uint64_t key_mask;  // small masks give many duplicate keys
};
class RadixSort : public ::testing::TestWithParam<SortCase> {};

TEST_P(RadixSort, MatchesStdStableSort) {
  auto [n, mask] = GetParam();
  std::mt19937_64 rng(n ^ mask);
  std::vector<std::uint64_t> keys(n);
  std::vector<std::uint32_t> values(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    keys[i] = rng() & mask;
    values[i] = i;
  }
  Buffer<std::uint64_t> dk(test::context(), keys);
  Buffer<std::uint32_t> dv(test::context(), values);
  detail::radix_sort(test::context(), dk, dv, n, 60);
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return keys[a] < keys[b]; });
  auto got_keys = dk.download();
  auto got_values = dv.download();
  for (std::uint32_t i = 0; i < n; ++i) {
    ASSERT_EQ(got_values[i], order[i]) << "at " << i;
    ASSERT_EQ(got_keys[i], keys[order[i]]) << "at " << i;
  }
}
INSTANTIATE_TEST_SUITE_P(Keys, RadixSort,
                         ::testing::Values(SortCase{1, ~0ull >> 4}, SortCase{2, ~0ull >> 4}, SortCase{1000, ~0ull >> 4},
                                           SortCase{100000, ~0ull >> 4}, SortCase{100000, 0xF},
                                           SortCase{300001, 0xF000000000000ull}, SortCase{50000, 0}));
