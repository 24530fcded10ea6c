#include <algorithm>

#include "../cl.hpp"
#include "primitives.hpp"

namespace bvhkit::detail {

std::uint32_t chunk_count(std::size_t n) {
  return std::uint32_t(std::clamp<std::size_t>(n / 4096, 1, 256));
}

static void scan(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out,
                 Buffer<std::uint32_t>& sums, std::uint32_t chunks) {
  std::uint32_t chunk = (n + chunks - 1) / chunks;
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel("primitives/scan.cl", "scan_chunk_sums"), chunks, 1, in, n, chunk, sums);
  launch(ctx, impl.kernel("primitives/scan.cl", "scan_partials"), 1, 1, sums, chunks);
  launch(ctx, impl.kernel("primitives/scan.cl", "scan_chunks"), chunks, 1, in, n, chunk, sums, out);
}

void exclusive_scan_async(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out) {
  std::uint32_t chunks = chunk_count(n);
  Buffer<std::uint32_t> sums(ctx, chunks + 1);
  scan(ctx, in, n, out, sums, chunks);
}

std::uint32_t exclusive_scan(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out) {
  std::uint32_t chunks = chunk_count(n);
  Buffer<std::uint32_t> sums(ctx, chunks + 1);
  scan(ctx, in, n, out, sums, chunks);
  return sums.download_one(chunks);
}

}  // namespace bvhkit::detail
