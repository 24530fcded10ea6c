#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

// OpenCL's opaque handle types (cl_mem, cl_context, cl_command_queue), so this header needs no OpenCL include.
struct _cl_mem;
struct _cl_context;
struct _cl_command_queue;

namespace bvhkit {

class Context;

/// An OpenCL device as bvhkit sees it: what it asks of every device (queried, never assumed).
struct DeviceInfo {
  std::string platform, name;
  std::string type;     ///< "CPU", "GPU", "accelerator" or a list of them ("CPU GPU accelerator" for Oclgrind)
  std::string version;  ///< CL_DEVICE_VERSION, e.g. "OpenCL 1.2 PoCL ..."
  std::uint64_t global_memory = 0, max_allocation = 0, local_memory = 0;  ///< bytes
  std::uint32_t compute_units = 0;
  std::size_t max_work_group_size = 0;
  bool fp64 = false;           ///< cl_khr_fp64: the exact triangle test's double path (tracing needs it)
  bool int64_atomics = false;  ///< cl_khr_int64_base_atomics + _extended_atomics (SAH, SBVH, PRBVH need them)
  /// Words one work-item hands to another inside a launch go through atomics: on every device but a plain
  /// CPU (coherent caches, where fences suffice). BVHKIT_HANDOFF=atomic|fenced overrides it.
  bool atomic_handoff = false;
  bool plain_cpu = false;  ///< CL_DEVICE_TYPE is exactly CPU (not a simulator claiming every type, as Oclgrind)
  std::string selector;  ///< a BVHKIT_DEVICE / --device value that selects this device ("platform/device")
};

/// Every OpenCL device of every platform, in the order Context's selectors search them.
std::vector<DeviceInfo> list_devices();

/// An OpenCL device buffer of `bytes` bytes, given back when it goes out of scope (move-only). Its memory
/// comes from the Context's pool of released buffers when one fits, since touching fresh memory costs
/// more than most kernels. It keeps a pointer to its Context: the Context must outlive it.
class RawBuffer {
 public:
  RawBuffer() = default;
  RawBuffer(Context& ctx, std::size_t bytes);
  /// Interop: uses the caller's buffer `mem` (of at least `bytes` bytes, in ctx's OpenCL context), retained
  /// while this object lives and never pooled.
  static RawBuffer wrap(Context& ctx, _cl_mem* mem, std::size_t bytes);
  RawBuffer(RawBuffer&& o) noexcept;
  RawBuffer& operator=(RawBuffer&& o) noexcept;
  RawBuffer(const RawBuffer&) = delete;
  RawBuffer& operator=(const RawBuffer&) = delete;
  ~RawBuffer();

  /// The OpenCL buffer (cl_mem), for interop with the caller's kernels.
  _cl_mem* handle() const { return mem_; }
  /// The size asked for (the pooled allocation behind it may be larger).
  std::size_t bytes() const { return bytes_; }
  Context* context() const { return ctx_; }
  /// Blocking copies between host memory and the buffer; Error when the range leaves the buffer.
  void write(const void* src, std::size_t bytes, std::size_t offset = 0);
  void read(void* dst, std::size_t bytes, std::size_t offset = 0) const;
  /// Sets every 32-bit word to `word` (the size must be a multiple of 4).
  void fill(std::uint32_t word);
  /// Copies min(bytes(), other.bytes()) bytes from `other` on the device.
  void copy_from(const RawBuffer& other);

 private:
  Context* ctx_ = nullptr;
  _cl_mem* mem_ = nullptr;
  std::size_t bytes_ = 0, capacity_ = 0;
  bool pooled_ = true;
};

[[noreturn]] void throw_buffer_size_error(const char* what, std::size_t count, std::size_t capacity);

/// A typed device array of `size()` elements of T (T must have the same layout on host and device).
template <class T>
class Buffer {
 public:
  Buffer() = default;
  Buffer(Context& ctx, std::size_t count) : raw_(ctx, count * sizeof(T)), count_(count) {}
  Buffer(Context& ctx, const std::vector<T>& host) : Buffer(ctx, host.size()) { upload(host); }
  /// Interop: `count` elements of the caller's OpenCL buffer (see RawBuffer::wrap).
  static Buffer wrap(Context& ctx, _cl_mem* mem, std::size_t count) {
    Buffer b;
    b.raw_ = RawBuffer::wrap(ctx, mem, count * sizeof(T));
    b.count_ = count;
    return b;
  }

  /// Number of elements.
  std::size_t size() const { return count_; }
  const RawBuffer& raw() const { return raw_; }
  /// Copies host elements to the start of the buffer (blocking); Error when they do not fit.
  void upload(const std::vector<T>& host) { upload(host.data(), host.size()); }
  void upload(const T* src, std::size_t count) {
    if (count > count_) throw_size("upload", count);
    if (count) raw_.write(src, count * sizeof(T));
  }
  /// The whole buffer on the host (blocking).
  std::vector<T> download() const {
    std::vector<T> host(count_);
    if (count_) raw_.read(host.data(), count_ * sizeof(T));
    return host;
  }
  /// Element i on the host (blocking).
  T download_one(std::size_t i) const {
    T v;
    raw_.read(&v, sizeof(T), i * sizeof(T));
    return v;
  }
  /// Sets every byte to 0 (queued).
  void fill_zero() { raw_.fill(0); }
  /// Copies min(size(), other.size()) elements on the device (queued).
  void copy_from(const Buffer& other) { raw_.copy_from(other.raw_); }
  /// Sets every 32-bit word of the buffer to `word`.
  void fill_words(std::uint32_t word) { raw_.fill(word); }

 private:
  [[noreturn]] void throw_size(const char* what, std::size_t count) const;
  RawBuffer raw_;
  std::size_t count_ = 0;
};

/// Owns the OpenCL device, context and in-order queue, and the compiled programs (each built once per
/// Context from kernel sources embedded in the library). Not thread-safe: use one Context per thread.
class Context {
 public:
  /// Chooses the device named by the environment variable BVHKIT_DEVICE ("platform substring" or
  /// "platform substring/device substring", case-insensitive), else the first PoCL CPU device, else the
  /// first device found. Throws Error when there is none.
  Context();
  /// Chooses the device by the same kind of selector as BVHKIT_DEVICE; "" does what Context() does.
  explicit Context(const std::string& selector);
  /// Interop: works in the caller's OpenCL context on its in-order queue (both retained while the Context
  /// lives), so buffers can be shared with the caller's own kernels. Throws Error for an out-of-order queue.
  Context(_cl_context* context, _cl_command_queue* queue);
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  /// Names of the chosen OpenCL device and its platform.
  std::string device_name() const;
  std::string platform_name() const;
  /// The chosen device's facts (asked once, when the Context is made).
  const DeviceInfo& device() const;
  /// Milliseconds spent in clBuildProgram by this Context so far.
  double compile_ms() const;
  /// Waits for all work queued on this context.
  void finish();

  /// Device memory of this Context's buffers: in use by live buffers, the most in use since the last
  /// reset_peak_memory() (or since the Context was made), and held in the pool of released buffers.
  struct MemoryUse {
    std::size_t in_use = 0, peak = 0, pooled = 0;
  };
  MemoryUse memory_use() const;
  void reset_peak_memory();

  /// The OpenCL state, for the library's own use (its definition is internal: lib/cl.hpp).
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

template <class T>
void Buffer<T>::throw_size(const char* what, std::size_t count) const {
  throw_buffer_size_error(what, count, count_);
}

}  // namespace bvhkit
