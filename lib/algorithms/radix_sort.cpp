#include <string>
#include <utility>

#include "../cl.hpp"
#include "algorithms.hpp"

namespace bvhkit::detail {

constexpr std::uint32_t radix_bits = 8;  // measured best on PoCL: 10 and 12 bits were 10-40 % slower

void radix_sort(Context& ctx, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values, std::uint32_t n,
                std::uint32_t key_bits) {
  if (n < 2) return;
  std::uint32_t chunks = chunk_count(n);
  std::uint32_t chunk = (n + chunks - 1) / chunks;
  std::uint32_t hist_size = chunks << radix_bits;
  Buffer<std::uint64_t> keys_tmp(ctx, n);
  Buffer<std::uint32_t> values_tmp(ctx, n), hist(ctx, hist_size);
  auto& impl = ctx.impl();
  const std::string defines = "-DRADIX_BITS=" + std::to_string(radix_bits);
  auto& histogram = impl.kernel("algorithms/radix_sort.cl", "radix_histogram", defines);
  auto& scatter = impl.kernel("algorithms/radix_sort.cl", "radix_scatter", defines);
  Buffer<std::uint64_t>* kin = &keys;
  Buffer<std::uint64_t>* kout = &keys_tmp;
  Buffer<std::uint32_t>* vin = &values;
  Buffer<std::uint32_t>* vout = &values_tmp;
  for (std::uint32_t shift = 0; shift < key_bits; shift += radix_bits) {
    launch(ctx, histogram, chunks, 1, *kin, n, shift, chunk, hist);
    exclusive_scan_async(ctx, hist, hist_size, hist);
    launch(ctx, scatter, chunks, 1, *kin, *vin, n, shift, chunk, hist, *kout, *vout);
    std::swap(kin, kout);
    std::swap(vin, vout);
  }
  if (kin != &keys) {
    std::swap(keys, keys_tmp);
    std::swap(values, values_tmp);
  }
}

}  // namespace bvhkit::detail
