#pragma once
// Internal OpenCL plumbing: the Context's state, typed kernel launches, error checking.
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include <cstdint>
#include <map>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "bvhkit/context.hpp"
#include "bvhkit/error.hpp"
#include "bvhkit/mesh_buffer.hpp"

namespace bvhkit::detail {

const char* cl_error_name(cl_int code);
/// Throws Error("<call> failed: <CL_ERROR_NAME> (<code>)") when code is not CL_SUCCESS.
void check(cl_int code, const char* call);

/// A kernel with its argument count, so launches can check it (a wrong count is an error, not a crash).
struct Kernel {
  cl_kernel handle = nullptr;
  cl_uint arg_count = 0;
  std::size_t max_local = 0;  // CL_KERNEL_WORK_GROUP_SIZE
  std::string name;
};

}  // namespace bvhkit::detail

namespace bvhkit {

struct Context::Impl {
  cl_platform_id platform = nullptr;
  cl_device_id device = nullptr;
  DeviceInfo info;                 // asked once the device is chosen
  std::string extensions;          // CL_DEVICE_EXTENSIONS, for the programs' extension checks
  cl_context context = nullptr;
  cl_command_queue queue = nullptr;
  double compile_ms = 0;
  std::map<std::string, cl_program> programs;         // key: source name + "|" + defines
  std::map<std::string, detail::Kernel> kernels;      // key: program key + "|" + kernel name
  struct Pooled {
    cl_mem mem;
    std::size_t capacity;
  };
  std::vector<Pooled> pool;  // released buffers, oldest first
  std::size_t pool_bytes = 0;
  std::size_t pool_limit = 0, max_alloc = 0;  // from the device's memory sizes (learn_device)
  std::size_t in_use = 0, peak_in_use = 0;  // bytes of live buffers (pooled ones not counted)
  std::string purpose;                      // what is being allocated for, named in allocation errors

  Impl() = default;
  ~Impl();  // releases every OpenCL object this Context holds
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  /// A buffer of at least `bytes` (its capacity returned): a pooled one that fits without wasting more than
  /// half of it, else a new one.
  cl_mem acquire(std::size_t bytes, std::size_t& capacity);
  /// Takes a buffer back into the pool, releasing the oldest ones beyond the pool's limit.
  void release(cl_mem mem, std::size_t capacity);

  /// The kernel `kernel` of program `source` built with extra `defines` (e.g. "-DLEAF_SIZE=8"); the
  /// program is compiled on first use and kept for the Context's lifetime.
  detail::Kernel& kernel(const std::string& source, const std::string& kernel,
                         const std::string& defines = "");
  cl_program program(const std::string& source, const std::string& defines);
  /// The largest local size up to `wanted` that the device allows for kernel `k` (its
  /// CL_KERNEL_WORK_GROUP_SIZE), a power of two when `wanted` is one.
  std::size_t local_size(const detail::Kernel& k, std::size_t wanted) const;
  /// Fills info and extensions from the device (throws on a failed query).
  void learn_device();
};

namespace detail {

template <class T>
void set_arg(const Kernel& k, cl_uint i, const Buffer<T>& b) {
  cl_mem m = b.raw().handle();
  check(clSetKernelArg(k.handle, i, sizeof(cl_mem), &m), ("clSetKernelArg(" + k.name + ")").c_str());
}
inline void set_arg(const Kernel& k, cl_uint i, const RawBuffer& b) {
  cl_mem m = b.handle();
  check(clSetKernelArg(k.handle, i, sizeof(cl_mem), &m), ("clSetKernelArg(" + k.name + ")").c_str());
}
inline void set_arg(const Kernel& k, cl_uint i, const cl_float4& v) {
  check(clSetKernelArg(k.handle, i, sizeof(cl_float4), &v), ("clSetKernelArg(" + k.name + ")").c_str());
}
template <class T, class = std::enable_if_t<std::is_arithmetic_v<T>>>
void set_arg(const Kernel& k, cl_uint i, T v) {
  check(clSetKernelArg(k.handle, i, sizeof(T), &v), ("clSetKernelArg(" + k.name + ")").c_str());
}

inline std::size_t round_up(std::size_t n, std::size_t m) { return (n + m - 1) / m * m; }
inline std::uint32_t power_of_two_at_least(std::uint32_t v) {
  std::uint32_t p = 1;
  while (p < v) p <<= 1;
  return p;
}

/// Enqueues `k` over `global` work-items (padded up to a multiple of `local`; kernels check their
/// bound) with the given arguments; the count must match the kernel's parameter list.
template <class... Args>
void launch(Context& ctx, Kernel& k, std::size_t global, std::size_t local, const Args&... args) {
  if (sizeof...(Args) != k.arg_count)
    throw Error("kernel " + k.name + " takes " + std::to_string(k.arg_count) + " arguments, launch gave " +
                std::to_string(sizeof...(Args)));
  cl_uint i = 0;
  (set_arg(k, i++, args), ...);
  if (global == 0) return;
  local = ctx.impl().local_size(k, local);  // kernels that need an exact size ask local_size() first
  std::size_t g = round_up(global, local);
  check(clEnqueueNDRangeKernel(ctx.impl().queue, k.handle, 1, nullptr, &g, &local, 0, nullptr, nullptr),
        ("clEnqueueNDRangeKernel(" + k.name + ")").c_str());
}

/// Names what the buffers allocated while it lives are for, so that an allocation failure says so
/// ("... for the ploc build of 2368503 triangles"); nests.
class AllocationPurpose {
 public:
  AllocationPurpose(Context& ctx, std::string what) : impl_(ctx.impl()), previous_(std::move(impl_.purpose)) {
    impl_.purpose = std::move(what);
  }
  ~AllocationPurpose() { impl_.purpose = std::move(previous_); }
  AllocationPurpose(const AllocationPurpose&) = delete;
  AllocationPurpose& operator=(const AllocationPurpose&) = delete;

 private:
  Context::Impl& impl_;
  std::string previous_;
};

/// The mesh as a build reads it: on a plain CPU device in place (read-only buffers over the caller's memory,
/// no copy, not counted as device memory: as Embree's shared buffers), elsewhere uploaded. It must not
/// outlive `mesh`.
DeviceMesh mesh_in_place(Context& ctx, const Mesh& mesh);

/// A non-blocking read of a few bytes from a buffer into host memory that must outlive it; wait() blocks
/// until they have arrived (the destructor waits too), so the host can look at a result of work still
/// queued without draining the queue.
class AsyncRead {
 public:
  AsyncRead(Context& ctx, const RawBuffer& buffer, std::size_t offset, std::size_t bytes, void* dst) {
    check(clEnqueueReadBuffer(ctx.impl().queue, buffer.handle(), CL_FALSE, offset, bytes, dst, 0, nullptr, &event_),
          "clEnqueueReadBuffer");
  }
  AsyncRead(const AsyncRead&) = delete;
  AsyncRead& operator=(const AsyncRead&) = delete;
  ~AsyncRead() {
    if (event_) {
      clWaitForEvents(1, &event_);
      clReleaseEvent(event_);
    }
  }
  void wait() {
    cl_int code = clWaitForEvents(1, &event_);
    clReleaseEvent(event_);
    event_ = nullptr;
    check(code, "clWaitForEvents");
  }

 private:
  cl_event event_ = nullptr;
};

}  // namespace detail
}  // namespace bvhkit
