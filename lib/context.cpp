#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <set>
#include <sstream>
#include <vector>

#include "cl.hpp"
#include "kernel_sources.hpp"

namespace bvhkit {
namespace detail {

const char* cl_error_name(cl_int code) {
  switch (code) {
#define BVHKIT_CL_ERR(e) case e: return #e;
    BVHKIT_CL_ERR(CL_DEVICE_NOT_FOUND) BVHKIT_CL_ERR(CL_DEVICE_NOT_AVAILABLE)
    BVHKIT_CL_ERR(CL_COMPILER_NOT_AVAILABLE) BVHKIT_CL_ERR(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    BVHKIT_CL_ERR(CL_OUT_OF_RESOURCES) BVHKIT_CL_ERR(CL_OUT_OF_HOST_MEMORY)
    BVHKIT_CL_ERR(CL_PROFILING_INFO_NOT_AVAILABLE) BVHKIT_CL_ERR(CL_MEM_COPY_OVERLAP)
    BVHKIT_CL_ERR(CL_BUILD_PROGRAM_FAILURE) BVHKIT_CL_ERR(CL_MAP_FAILURE)
    BVHKIT_CL_ERR(CL_INVALID_VALUE) BVHKIT_CL_ERR(CL_INVALID_DEVICE_TYPE) BVHKIT_CL_ERR(CL_INVALID_PLATFORM)
    BVHKIT_CL_ERR(CL_INVALID_DEVICE) BVHKIT_CL_ERR(CL_INVALID_CONTEXT) BVHKIT_CL_ERR(CL_INVALID_QUEUE_PROPERTIES)
    BVHKIT_CL_ERR(CL_INVALID_COMMAND_QUEUE) BVHKIT_CL_ERR(CL_INVALID_HOST_PTR) BVHKIT_CL_ERR(CL_INVALID_MEM_OBJECT)
    BVHKIT_CL_ERR(CL_INVALID_BINARY) BVHKIT_CL_ERR(CL_INVALID_BUILD_OPTIONS) BVHKIT_CL_ERR(CL_INVALID_PROGRAM)
    BVHKIT_CL_ERR(CL_INVALID_PROGRAM_EXECUTABLE) BVHKIT_CL_ERR(CL_INVALID_KERNEL_NAME)
    BVHKIT_CL_ERR(CL_INVALID_KERNEL_DEFINITION) BVHKIT_CL_ERR(CL_INVALID_KERNEL) BVHKIT_CL_ERR(CL_INVALID_ARG_INDEX)
    BVHKIT_CL_ERR(CL_INVALID_ARG_VALUE) BVHKIT_CL_ERR(CL_INVALID_ARG_SIZE) BVHKIT_CL_ERR(CL_INVALID_KERNEL_ARGS)
    BVHKIT_CL_ERR(CL_INVALID_WORK_DIMENSION) BVHKIT_CL_ERR(CL_INVALID_WORK_GROUP_SIZE)
    BVHKIT_CL_ERR(CL_INVALID_WORK_ITEM_SIZE) BVHKIT_CL_ERR(CL_INVALID_GLOBAL_OFFSET)
    BVHKIT_CL_ERR(CL_INVALID_EVENT_WAIT_LIST) BVHKIT_CL_ERR(CL_INVALID_EVENT) BVHKIT_CL_ERR(CL_INVALID_OPERATION)
    BVHKIT_CL_ERR(CL_INVALID_BUFFER_SIZE) BVHKIT_CL_ERR(CL_INVALID_GLOBAL_WORK_SIZE)
    case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
#undef BVHKIT_CL_ERR
    default: return "CL_UNKNOWN_ERROR";
  }
}

void check(cl_int code, const char* call) {
  if (code != CL_SUCCESS)
    throw Error(std::string(call) + " failed: " + cl_error_name(code) + " (" + std::to_string(code) + ")");
}

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// String queries; a failed query is an Error naming it.
std::string platform_info(cl_platform_id p, cl_platform_info what) {
  std::size_t n = 0;
  check(clGetPlatformInfo(p, what, 0, nullptr, &n), "clGetPlatformInfo");
  std::string s(n, '\0');
  check(clGetPlatformInfo(p, what, n, s.data(), nullptr), "clGetPlatformInfo");
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

std::string device_info(cl_device_id d, cl_device_info what) {
  std::size_t n = 0;
  check(clGetDeviceInfo(d, what, 0, nullptr, &n), "clGetDeviceInfo");
  std::string s(n, '\0');
  check(clGetDeviceInfo(d, what, n, s.data(), nullptr), "clGetDeviceInfo");
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

std::string type_name(cl_device_type t) {
  std::string s;
  if (t & CL_DEVICE_TYPE_CPU) s += " CPU";
  if (t & CL_DEVICE_TYPE_GPU) s += " GPU";
  if (t & CL_DEVICE_TYPE_ACCELERATOR) s += " accelerator";
  return s.empty() ? "other" : s.substr(1);
}

template <class T>
T device_value(cl_device_id d, cl_device_info what, const char* name) {
  T v{};
  check(clGetDeviceInfo(d, what, sizeof v, &v, nullptr), (std::string("clGetDeviceInfo(") + name + ")").c_str());
  return v;
}

bool has_extension(const std::string& list, const std::string& ext) {
  std::istringstream in(list);
  for (std::string e; in >> e;)
    if (e == ext) return true;
  return false;
}

// The facts of one device (BVHKIT_HANDOFF, when set, overrides the handoff rule).
DeviceInfo describe(cl_platform_id p, cl_device_id d, std::string* extensions_out) {
  DeviceInfo info;
  info.platform = platform_info(p, CL_PLATFORM_NAME);
  info.name = device_info(d, CL_DEVICE_NAME);
  info.version = device_info(d, CL_DEVICE_VERSION);
  cl_device_type type = device_value<cl_device_type>(d, CL_DEVICE_TYPE, "CL_DEVICE_TYPE");
  info.type = type_name(type);
  info.global_memory = device_value<cl_ulong>(d, CL_DEVICE_GLOBAL_MEM_SIZE, "CL_DEVICE_GLOBAL_MEM_SIZE");
  info.max_allocation = device_value<cl_ulong>(d, CL_DEVICE_MAX_MEM_ALLOC_SIZE, "CL_DEVICE_MAX_MEM_ALLOC_SIZE");
  info.local_memory = device_value<cl_ulong>(d, CL_DEVICE_LOCAL_MEM_SIZE, "CL_DEVICE_LOCAL_MEM_SIZE");
  info.compute_units = device_value<cl_uint>(d, CL_DEVICE_MAX_COMPUTE_UNITS, "CL_DEVICE_MAX_COMPUTE_UNITS");
  info.max_work_group_size = device_value<std::size_t>(d, CL_DEVICE_MAX_WORK_GROUP_SIZE, "CL_DEVICE_MAX_WORK_GROUP_SIZE");
  std::string ext = device_info(d, CL_DEVICE_EXTENSIONS);
  info.fp64 = has_extension(ext, "cl_khr_fp64");
  info.int64_atomics = has_extension(ext, "cl_khr_int64_base_atomics") && has_extension(ext, "cl_khr_int64_extended_atomics");
  info.plain_cpu = type == CL_DEVICE_TYPE_CPU;
  info.atomic_handoff = !info.plain_cpu;
  if (const char* h = std::getenv("BVHKIT_HANDOFF")) {
    std::string v = h;
    if (v == "atomic") info.atomic_handoff = true;
    else if (v == "fenced") info.atomic_handoff = false;
    else if (!v.empty()) throw Error("BVHKIT_HANDOFF='" + v + "': use atomic or fenced");
  }
  info.selector = info.platform + "/" + info.name;
  if (extensions_out) *extensions_out = ext;
  return info;
}

std::vector<std::pair<cl_platform_id, cl_device_id>> all_devices() {
  std::vector<std::pair<cl_platform_id, cl_device_id>> out;
  cl_uint np = 0;
  if (clGetPlatformIDs(0, nullptr, &np) != CL_SUCCESS || np == 0) return out;
  std::vector<cl_platform_id> platforms(np);
  check(clGetPlatformIDs(np, platforms.data(), nullptr), "clGetPlatformIDs");
  for (cl_platform_id p : platforms) {
    cl_uint nd = 0;
    if (clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 0, nullptr, &nd) != CL_SUCCESS || nd == 0) continue;
    std::vector<cl_device_id> devices(nd);
    check(clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, nd, devices.data(), nullptr), "clGetDeviceIDs");
    for (cl_device_id d : devices) out.emplace_back(p, d);
  }
  return out;
}

const char* find_source(const std::string& name) {
  for (int i = 0; i < kernel_source_count; ++i)
    if (name == kernel_sources[i].name) return kernel_sources[i].text;
  return nullptr;
}

// Inlines `#include "x"` lines from the embedded sources (each file once), so a program is one string.
void expand(const std::string& name, std::set<std::string>& seen, std::string& out) {
  if (!seen.insert(name).second) return;
  const char* text = find_source(name);
  if (!text) throw Error("kernel source '" + name + "' is not embedded in the library");
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    auto pos = line.find("#include \"");
    if (pos != std::string::npos && line.find_first_not_of(" \t") == pos) {
      auto end = line.find('"', pos + 10);
      expand(line.substr(pos + 10, end - pos - 10), seen, out);
    } else {
      out += line;
      out += '\n';
    }
  }
}

}  // namespace
}  // namespace detail

using detail::check;

Context::Context() : Context(std::string()) {}

std::vector<DeviceInfo> list_devices() {
  std::vector<DeviceInfo> out;
  for (auto [p, d] : detail::all_devices()) out.push_back(detail::describe(p, d, nullptr));
  return out;
}

Context::Context(const std::string& spec) : impl_(std::make_unique<Impl>()) {
  const char* env = std::getenv("BVHKIT_DEVICE");
  const std::string selector = !spec.empty() ? spec : env ? env : "";
  cl_uint np = 0;
  cl_int rc = clGetPlatformIDs(0, nullptr, &np);
  if (rc != CL_SUCCESS || np == 0)
    throw Error("no OpenCL platform found (is pocl-opencl-icd installed?): clGetPlatformIDs returned " +
                std::string(detail::cl_error_name(rc)));
  std::string want_platform = detail::lower(selector), want_device;
  if (auto slash = want_platform.find('/'); slash != std::string::npos) {
    want_device = want_platform.substr(slash + 1);
    want_platform = want_platform.substr(0, slash);
  }
  std::string seen;
  bool found = false;
  for (auto [p, d] : detail::all_devices()) {
    DeviceInfo info = detail::describe(p, d, nullptr);
    seen += "\n  " + info.platform + " / " + info.name;
    const std::string platform = detail::lower(info.platform), name = detail::lower(info.name);
    bool match = selector.empty() ? platform.find("portable computing language") != std::string::npos && info.plain_cpu
                                  : platform.find(want_platform) != std::string::npos &&
                                        name.find(want_device) != std::string::npos;
    if (!found && (match || !impl_->device)) {  // the first match, else (the default rule) the first device
      impl_->platform = p;
      impl_->device = d;
      found = match;
    }
  }
  if (!found && !selector.empty()) throw Error("no OpenCL device matches '" + selector + "'; found:" + seen);
  if (!impl_->device) throw Error("no OpenCL device found");
  impl_->learn_device();
  cl_context_properties props[] = {CL_CONTEXT_PLATFORM, (cl_context_properties)impl_->platform, 0};
  impl_->context = clCreateContext(props, 1, &impl_->device, nullptr, nullptr, &rc);
  check(rc, "clCreateContext");
  impl_->queue = clCreateCommandQueue(impl_->context, impl_->device, 0, &rc);
  check(rc, "clCreateCommandQueue");
}

Context::Context(_cl_context* context, _cl_command_queue* queue) : impl_(std::make_unique<Impl>()) {
  if (!context || !queue) throw Error("Context: a null cl_context or cl_command_queue");
  cl_command_queue_properties props = 0;
  check(clGetCommandQueueInfo(queue, CL_QUEUE_PROPERTIES, sizeof props, &props, nullptr), "clGetCommandQueueInfo");
  if (props & CL_QUEUE_OUT_OF_ORDER_EXEC_MODE_ENABLE)
    throw Error("Context: bvhkit needs an in-order command queue (its stages depend on each other)");
  check(clGetCommandQueueInfo(queue, CL_QUEUE_DEVICE, sizeof impl_->device, &impl_->device, nullptr), "clGetCommandQueueInfo");
  check(clGetDeviceInfo(impl_->device, CL_DEVICE_PLATFORM, sizeof impl_->platform, &impl_->platform, nullptr), "clGetDeviceInfo");
  impl_->learn_device();
  check(clRetainContext(context), "clRetainContext");
  impl_->context = context;
  check(clRetainCommandQueue(queue), "clRetainCommandQueue");
  impl_->queue = queue;
}

// The OpenCL objects are released by Impl, so that a constructor that throws half-way (the context made,
// the queue refused) leaks nothing: the finished members are destroyed even though ~Context never runs.
Context::Impl::~Impl() {
  if (queue) clFinish(queue);
  for (auto& b : pool) clReleaseMemObject(b.mem);
  for (auto& [key, k] : kernels) clReleaseKernel(k.handle);
  for (auto& [key, p] : programs) clReleaseProgram(p);
  if (queue) clReleaseCommandQueue(queue);
  if (context) clReleaseContext(context);
}

Context::~Context() = default;

Context::MemoryUse Context::memory_use() const {
  return {impl_->in_use, impl_->peak_in_use, impl_->pool_bytes};
}
void Context::reset_peak_memory() { impl_->peak_in_use = impl_->in_use; }

std::string Context::device_name() const { return impl_->info.name; }
std::string Context::platform_name() const { return impl_->info.platform; }
const DeviceInfo& Context::device() const { return impl_->info; }

// The device's facts, asked once. The pool keeps up to a quarter of its memory (enough that repeated builds
// of a 2.4M-triangle scene reuse all their buffers: a fresh page costs more than the kernels that fill it),
// and larger buffers than it allows are refused before the driver is asked.
void Context::Impl::learn_device() {
  info = detail::describe(platform, device, &extensions);
  pool_limit = std::max<std::size_t>(std::size_t(info.global_memory / 4), std::size_t(256) << 20);
  max_alloc = std::size_t(info.max_allocation);
}

std::size_t Context::Impl::local_size(const detail::Kernel& k, std::size_t wanted) const {
  std::size_t limit = std::min(k.max_local, info.max_work_group_size), size = wanted;
  while (size > limit) size = size % 2 == 0 ? size / 2 : limit;
  return std::max<std::size_t>(size, 1);
}
double Context::compile_ms() const { return impl_->compile_ms; }
void Context::finish() { check(clFinish(impl_->queue), "clFinish"); }

cl_program Context::Impl::program(const std::string& source, const std::string& defines) {
  std::string key = source + "|" + defines;
  if (auto it = programs.find(key); it != programs.end()) return it->second;
  std::set<std::string> seen;
  std::string text;
  detail::expand(source, seen, text);
  const char* str = text.c_str();
  cl_int rc;
  cl_program p = clCreateProgramWithSource(context, 1, &str, nullptr, &rc);
  check(rc, "clCreateProgramWithSource");
  // The one set of build options: OpenCL C 1.2, strict IEEE arithmetic (the watertight and conservative
  // tests rely on it), plus the per-variant defines the caller asks for.
  // Each `#pragma OPENCL EXTENSION X : enable` of the program is a need: a device without X is an error
  // that names it, before the compiler is asked.
  for (std::size_t at = text.find("#pragma OPENCL EXTENSION "); at != std::string::npos;
       at = text.find("#pragma OPENCL EXTENSION ", at + 1)) {
    std::size_t begin = at + 25, end = text.find_first_of(" :\n", begin);
    std::string ext = text.substr(begin, end - begin);
    if (!detail::has_extension(extensions, ext))
      throw Error("kernel " + source + " needs the OpenCL extension " + ext + ", which the device '" + info.name +
                  "' (" + info.platform + ") does not have");
  }
  // Every program also learns the device's handoff rule (shared/handoff.h) and whether it is a plain CPU.
  std::string options = "-cl-std=CL1.2 -DBVHKIT_ATOMIC_HANDOFF=" + std::string(info.atomic_handoff ? "1" : "0") +
                        " -DBVHKIT_CPU_DEVICE=" + (info.plain_cpu ? "1 " : "0 ") + defines;
  auto t0 = std::chrono::steady_clock::now();
  rc = clBuildProgram(p, 1, &device, options.c_str(), nullptr, nullptr);
  compile_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (rc != CL_SUCCESS) {
    std::size_t n = 0;
    clGetProgramBuildInfo(p, device, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
    std::string log(n, '\0');
    clGetProgramBuildInfo(p, device, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
    clReleaseProgram(p);
    throw Error("clBuildProgram(" + source + (defines.empty() ? "" : " " + defines) +
                ") failed: " + detail::cl_error_name(rc) + "\n" + log);
  }
  programs[key] = p;
  return p;
}

detail::Kernel& Context::Impl::kernel(const std::string& source, const std::string& name,
                                      const std::string& defines) {
  std::string key = source + "|" + defines + "|" + name;
  if (auto it = kernels.find(key); it != kernels.end()) return it->second;
  cl_program p = program(source, defines);
  cl_int rc;
  detail::Kernel k;
  k.handle = clCreateKernel(p, name.c_str(), &rc);
  check(rc, ("clCreateKernel(" + name + ")").c_str());
  check(clGetKernelInfo(k.handle, CL_KERNEL_NUM_ARGS, sizeof(cl_uint), &k.arg_count, nullptr),
        "clGetKernelInfo");
  check(clGetKernelWorkGroupInfo(k.handle, device, CL_KERNEL_WORK_GROUP_SIZE, sizeof k.max_local, &k.max_local,
                                 nullptr),
        ("clGetKernelWorkGroupInfo(" + name + ", CL_KERNEL_WORK_GROUP_SIZE)").c_str());
  k.name = name;
  return kernels[key] = k;
}

// ---- buffers ----

void throw_buffer_size_error(const char* what, std::size_t count, std::size_t capacity) {
  throw Error(std::string("Buffer::") + what + ": " + std::to_string(count) + " elements do not fit a buffer of " +
              std::to_string(capacity));
}

// Large buffers are made a little larger than asked, to the next of eight steps per power of two (at most
// 12.5 % more), so that a later request for slightly more still fits the pooled buffer: SBVH's levels ask
// for 113, 114, 115 ... MB as references multiply, and each request just above the pooled ones used to
// take fresh pages (1.5 M page faults, a third of the CPU time of a sponza_grid_3x3 build in the kernel).
static std::size_t size_class(std::size_t bytes) {
  if (bytes < (std::size_t(1) << 20)) return bytes;
  std::size_t step = std::size_t(1) << (63 - __builtin_clzll(bytes) - 3);
  return (bytes + step - 1) / step * step;
}

cl_mem Context::Impl::acquire(std::size_t bytes, std::size_t& capacity) {
  std::size_t best = pool.size();
  for (std::size_t i = 0; i < pool.size(); ++i)
    if (pool[i].capacity >= bytes && pool[i].capacity <= 2 * bytes + 65536 &&
        (best == pool.size() || pool[i].capacity < pool[best].capacity))
      best = i;
  cl_mem m = nullptr;
  if (best < pool.size()) {
    m = pool[best].mem;
    capacity = pool[best].capacity;
    pool_bytes -= capacity;
    pool.erase(pool.begin() + std::ptrdiff_t(best));
  } else {
    capacity = size_class(std::max<std::size_t>(bytes, 64));  // a zero-sized OpenCL buffer is invalid
    cl_int rc = CL_INVALID_BUFFER_SIZE;
    if (max_alloc == 0 || capacity <= max_alloc) m = clCreateBuffer(context, CL_MEM_READ_WRITE, capacity, nullptr, &rc);
    if (rc != CL_SUCCESS)
      throw Error("device allocation of " + std::to_string(bytes) + " bytes" +
                  (purpose.empty() ? std::string() : " for " + purpose) + " failed: " + detail::cl_error_name(rc) +
                  " (the device allows " + std::to_string(max_alloc) + " bytes per buffer; " +
                  std::to_string(in_use) + " bytes are in use)");
  }
  in_use += capacity;
  peak_in_use = std::max(peak_in_use, in_use);
  return m;
}

void Context::Impl::release(cl_mem mem, std::size_t capacity) {
  in_use -= capacity;
  pool.push_back({mem, capacity});
  pool_bytes += capacity;
  while (pool_bytes > pool_limit) {
    clReleaseMemObject(pool.front().mem);
    pool_bytes -= pool.front().capacity;
    pool.erase(pool.begin());
  }
}

RawBuffer::RawBuffer(Context& ctx, std::size_t bytes) : ctx_(&ctx), bytes_(bytes) {
  mem_ = ctx.impl().acquire(bytes, capacity_);
}
RawBuffer RawBuffer::wrap(Context& ctx, _cl_mem* mem, std::size_t bytes) {
  std::size_t size = 0;
  check(clGetMemObjectInfo(mem, CL_MEM_SIZE, sizeof size, &size, nullptr), "clGetMemObjectInfo");
  if (size < bytes) throw_buffer_size_error("wrap", bytes, size);
  check(clRetainMemObject(mem), "clRetainMemObject");
  RawBuffer b;
  b.ctx_ = &ctx;
  b.mem_ = mem;
  b.bytes_ = bytes;
  b.capacity_ = size;
  b.pooled_ = false;
  return b;
}
RawBuffer::RawBuffer(RawBuffer&& o) noexcept
    : ctx_(o.ctx_), mem_(o.mem_), bytes_(o.bytes_), capacity_(o.capacity_), pooled_(o.pooled_) {
  o.mem_ = nullptr;
  o.bytes_ = o.capacity_ = 0;
}
RawBuffer& RawBuffer::operator=(RawBuffer&& o) noexcept {
  if (this != &o) {
    this->~RawBuffer();
    ctx_ = o.ctx_;
    mem_ = o.mem_;
    bytes_ = o.bytes_;
    capacity_ = o.capacity_;
    pooled_ = o.pooled_;
    o.mem_ = nullptr;
    o.bytes_ = o.capacity_ = 0;
  }
  return *this;
}
RawBuffer::~RawBuffer() {
  if (!mem_) return;
  if (pooled_)
    ctx_->impl().release(mem_, capacity_);
  else
    clReleaseMemObject(mem_);
  mem_ = nullptr;
}
void RawBuffer::write(const void* src, std::size_t bytes, std::size_t offset) {
  if (offset + bytes > bytes_) throw_buffer_size_error("write", offset + bytes, bytes_);
  check(clEnqueueWriteBuffer(ctx_->impl().queue, mem_, CL_TRUE, offset, bytes, src, 0, nullptr, nullptr),
        "clEnqueueWriteBuffer");
}
void RawBuffer::read(void* dst, std::size_t bytes, std::size_t offset) const {
  if (offset + bytes > bytes_) throw_buffer_size_error("read", offset + bytes, bytes_);
  check(clEnqueueReadBuffer(ctx_->impl().queue, mem_, CL_TRUE, offset, bytes, dst, 0, nullptr, nullptr),
        "clEnqueueReadBuffer");
}
void RawBuffer::copy_from(const RawBuffer& other) {
  std::size_t n = std::min(bytes_, other.bytes_);
  if (n)
    check(clEnqueueCopyBuffer(ctx_->impl().queue, other.mem_, mem_, 0, 0, n, 0, nullptr, nullptr), "clEnqueueCopyBuffer");
}

void RawBuffer::fill(std::uint32_t word) {
  if (!bytes_) return;
  if (bytes_ % 4) throw Error("RawBuffer::fill: " + std::to_string(bytes_) + " bytes is not a whole number of words");
  check(clEnqueueFillBuffer(ctx_->impl().queue, mem_, &word, 4, 0, bytes_, 0, nullptr, nullptr), "clEnqueueFillBuffer");
}

}  // namespace bvhkit
