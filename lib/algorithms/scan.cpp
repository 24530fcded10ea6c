#include <algorithm>
#include <string>

#include "../cl.hpp"
#include "algorithms.hpp"

namespace bvhkit::detail {

std::uint32_t chunk_count(std::size_t n) {
  return std::uint32_t(std::clamp<std::size_t>(n / 4096, 1, 256));
}

template <class T>
static T scan(Context& ctx, const Buffer<T>& in, std::uint32_t n, Buffer<T>& out, bool read_total) {
  std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  Buffer<T> sums(ctx, chunks + 1);
  const std::string defines = sizeof(T) == 8 ? "-DSCAN_TYPE=ulong" : "";
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel("algorithms/scan.cl", "scan_chunk_sums", defines), chunks, 1, in, n, chunk, sums);
  launch(ctx, impl.kernel("algorithms/scan.cl", "scan_partials", defines), 1, 1, sums, chunks);
  launch(ctx, impl.kernel("algorithms/scan.cl", "scan_chunks", defines), chunks, 1, in, n, chunk, sums, out);
  return read_total ? sums.download_one(chunks) : T(0);
}

void exclusive_scan_async(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out) {
  scan(ctx, in, n, out, false);
}

void exclusive_scan_async(Context& ctx, const Buffer<std::uint64_t>& in, std::uint32_t n, Buffer<std::uint64_t>& out) {
  scan(ctx, in, n, out, false);
}

void exclusive_scan_small(Context& ctx, Buffer<std::uint32_t>& values, std::uint32_t count) {
  launch(ctx, ctx.impl().kernel("algorithms/scan.cl", "scan_partials"), 1, 1, values, count);
}

std::uint32_t exclusive_scan(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out) {
  return scan(ctx, in, n, out, true);
}

std::uint64_t exclusive_scan(Context& ctx, const Buffer<std::uint64_t>& in, std::uint32_t n, Buffer<std::uint64_t>& out) {
  return scan(ctx, in, n, out, true);
}

}  // namespace bvhkit::detail
