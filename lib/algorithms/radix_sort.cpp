#include <string>
#include <utility>

#include "../cl.hpp"
#include "algorithms.hpp"

namespace bvhkit::detail {

constexpr std::uint32_t radix_bits = 8;  // measured best on PoCL: 10 and 12 bits were 10-40 % slower

namespace {

// The passes over bits [first_bit, last_bit) of the keys, moving the values along (none: keys only).
void sort_passes(Context& ctx, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>* values, std::uint32_t n,
                 std::uint32_t first_bit, std::uint32_t last_bit) {
  if (n < 2 || first_bit >= last_bit) return;
  std::uint32_t chunks = chunk_count(n);
  std::uint32_t chunk = (n + chunks - 1) / chunks;
  std::uint32_t hist_size = chunks << radix_bits;
  Buffer<std::uint64_t> keys_tmp(ctx, n);
  Buffer<std::uint32_t> values_tmp(ctx, values ? n : 1), hist(ctx, hist_size);  // keys only: an unread dummy
  auto& impl = ctx.impl();
  const std::string defines = "-DRADIX_BITS=" + std::to_string(radix_bits) + (values ? "" : " -DKEYS_ONLY");
  auto& histogram = impl.kernel("algorithms/radix_sort.cl", "radix_histogram", defines);
  auto& scatter = impl.kernel("algorithms/radix_sort.cl", "radix_scatter", defines);
  Buffer<std::uint64_t>* kin = &keys;
  Buffer<std::uint64_t>* kout = &keys_tmp;
  Buffer<std::uint32_t>* vin = values ? values : &values_tmp;
  Buffer<std::uint32_t>* vout = &values_tmp;
  for (std::uint32_t shift = first_bit; shift < last_bit; shift += radix_bits) {
    launch(ctx, histogram, chunks, 1, *kin, n, shift, chunk, hist);
    exclusive_scan_async(ctx, hist, hist_size, hist);
    launch(ctx, scatter, chunks, 1, *kin, *vin, n, shift, chunk, hist, *kout, *vout);
    std::swap(kin, kout);
    std::swap(vin, vout);
  }
  if (kin != &keys) {
    std::swap(keys, keys_tmp);
    if (values) std::swap(*values, values_tmp);
  }
}

}  // namespace

void radix_sort(Context& ctx, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values, std::uint32_t n,
                std::uint32_t key_bits) {
  sort_passes(ctx, keys, &values, n, 0, key_bits);
}

void radix_sort_keys(Context& ctx, Buffer<std::uint64_t>& keys, std::uint32_t n, std::uint32_t first_bit,
                     std::uint32_t last_bit) {
  sort_passes(ctx, keys, nullptr, n, first_bit, last_bit);
}

}  // namespace bvhkit::detail
