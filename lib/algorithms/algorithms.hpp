#pragma once
// Parallel algorithms (scans, radix sort) shared by the builders, the collapse and the tracer (kernels/algorithms/).
#include <cstdint>

#include "bvhkit/context.hpp"

namespace bvhkit::detail {

/// How many contiguous chunks (one work-item each) to cut n elements into: enough to keep every core busy
/// and balanced, few enough that the per-chunk pass stays cheap.
std::uint32_t chunk_count(std::size_t n);

/// out[i] = in[0] + ... + in[i-1] for i < n; returns the total (one blocking read). in and out may alias.
std::uint32_t exclusive_scan(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n,
                             Buffer<std::uint32_t>& out);
/// The same for 64-bit values: two 32-bit counts packed as (high << 32 | low) are scanned at once as long
/// as the low counts' total fits 32 bits.
std::uint64_t exclusive_scan(Context& ctx, const Buffer<std::uint64_t>& in, std::uint32_t n, Buffer<std::uint64_t>& out);
/// The same without reading the total back (it stays on the device).
void exclusive_scan_async(Context& ctx, const Buffer<std::uint32_t>& in, std::uint32_t n, Buffer<std::uint32_t>& out);
void exclusive_scan_async(Context& ctx, const Buffer<std::uint64_t>& in, std::uint32_t n, Buffer<std::uint64_t>& out);

/// In place, for a few thousand values: values[i] = values[0] + ... + values[i-1] for i < count, and
/// values[count] = the total (the buffer holds count + 1), in one work-item on the device.
void exclusive_scan_small(Context& ctx, Buffer<std::uint32_t>& values, std::uint32_t count);

/// Stable sort of (keys, values) by the low `key_bits` bits of the keys, on the device. The result is in
/// keys/values; tmp buffers are allocated internally.
void radix_sort(Context& ctx, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values, std::uint32_t n,
                std::uint32_t key_bits);
/// Stable sort of keys alone by their bits [first_bit, last_bit) (the bits below first_bit ride along: a
/// caller packs its values there).
void radix_sort_keys(Context& ctx, Buffer<std::uint64_t>& keys, std::uint32_t n, std::uint32_t first_bit,
                     std::uint32_t last_bit);

}  // namespace bvhkit::detail
