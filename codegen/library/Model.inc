// The model-independent members of a generated library's Model: construction
// (weights, arena, scratch), the tables of inputs and outputs, and threads.
// Included by the generated NAME.cpp inside `namespace NAME {`, after the
// model's constants, which it reads:
//   kWeightsFileBytes, kWeightsFingerprint, kEmbeddedWeights (nullptr without
//   --embed-weights), kInputs, kOutputs, kOutputMaxBytes, kNumDims, kDimNames,
//   kDimMin, kDimMax, kNumVariants, kVariantNames (CpuFeatures.inc, included
//   first); and ETAC_PROFILED (1 with --profile, then Profile.inc is included
//   first); ETAC_STREAM defined with --stream (Model::kRingBytes).
// run() is the model's own and is generated after it.

const char *dtype_name(DType t) {
  static const char *const names[] = {"f32", "f64", "f16", "bf16", "i8",  "i16", "i32",
                                      "i64", "u8",  "u16", "u32",  "u64", "bool"};
  int i = static_cast<int>(t);
  return i >= 0 && i < int(sizeof names / sizeof names[0]) ? names[i] : "?";
}

// The kernels' thread pool (etac/runtime/ThreadPool.h) is in use: every run
// holds it shared, and set_num_threads() exclusively when it resizes the pool.
static std::shared_mutex &poolLock() {
  static std::shared_mutex m;
  return m;
}

struct Model::Impl {
  // The kernels' temporaries come from per-thread slabs, not the heap
  // (runtime/include/etac/runtime/Scratch.h); process-wide, idempotent.
  // The slabs are sized here, for the largest legal input; the kernels'
  // thread pool, the runtime's (Halide's parallel loops run on it), is
  // started here too (a thread's creation allocates). First
  // of all, the kernel variant this CPU runs (CpuFeatures.inc): without one,
  // no Halide code runs at all and status() says what the CPU lacks.
  Impl() {
    std::string why;
    variant = choose_variant(why);
    if (variant < 0) {
      status = Status::error(why);
      return;
    }
    halide_set_custom_malloc(etac::rt::scratchAlloc);
    halide_set_custom_free(etac::rt::scratchFree);
    halide_set_error_handler(etac_halide_error);
    etac::rt::scratchAttach(kScratchBytesPerThread, etac::rt::defaultKernelThreads());
    etac::rt::setParallelFor(parallelFor);
    halide_set_custom_do_par_for(etac::rt::poolParallelFor);
    static std::once_flag once;
    std::call_once(once, [] { etac::rt::poolSetThreads(etac::rt::defaultKernelThreads()); });
  }
  // The runtime's steps (ILSA scoring) run their tasks on the kernels' pool.
  static void parallelFor(int tasks, etac::rt::ParallelTask task, void *closure) {
    struct Call {
      etac::rt::ParallelTask task;
      void *closure;
    } call{task, closure};
    etac::rt::poolParallelFor(
        nullptr,
        [](void *, int i, uint8_t *c) {
          const Call *call = reinterpret_cast<const Call *>(c);
          call->task(call->closure, i);
          return 0;
        },
        0, tasks, reinterpret_cast<uint8_t *>(&call));
  }
  ~Impl() {
    if (variant >= 0) etac::rt::scratchDetach();
  }

  Status status;
  int variant = -1;  // into kVariantNames: whose kernels run() calls
  char *arena = nullptr;
  const char *weights = nullptr;
  // weights.bin read into whole pages (runtime/.../Pages.h), if any.
  void *pages = nullptr;
  size_t pageBytes = 0;
#if ETAC_PROFILED
  ProfileData prof;  // --profile: time per step
#endif
#ifdef ETAC_STREAM
  char *ring = nullptr;  // --stream: the frames' encodings and the window (kRingBytes)
  int64_t pushed = 0;    // frames pushed since construction or reset()
#endif

  // The header, then every byte of the payload (runtime/.../Weights.h), read
  // once here so run() never sees bad weights.
  bool checkWeights(const char *w, uint64_t size) {
    std::string why = etac::rt::checkWeightsFile(reinterpret_cast<const unsigned char *>(w), size,
                                                 kWeightsFileBytes, kWeightsFingerprint);
    if (!why.empty()) return fail(why);
    weights = w;
    return true;
  }
  bool fail(const std::string &what) {
    status = Status::error("the weights file " + what);
    return false;
  }
  // The activations' arena (and the frame ring) in whole pages too: the
  // products' row panels stream through the L2 like the weights.
  bool allocateArena() {
    arena = static_cast<char *>(etac::rt::allocatePages(kArenaBytes));
    if (!arena) {
      status = Status::error("cannot allocate the arena (" + std::to_string(kArenaBytes) + " bytes)");
      return false;
    }
#ifdef ETAC_STREAM
    ring = static_cast<char *>(etac::rt::allocatePages(kRingBytes));
    if (!ring) {
      status = Status::error("cannot allocate the frame ring (" + std::to_string(kRingBytes) + " bytes)");
      return false;
    }
#endif
    return true;
  }
};

Model::Model(const std::string &weights_path) : impl_(new Impl) {
  if (!impl_->status) return;
  int fd = open(weights_path.c_str(), O_RDONLY);
  struct stat st;
  if (fd < 0 || fstat(fd, &st) != 0) {
    impl_->status = Status::error(weights_path + ": cannot open the weights file");
    if (fd >= 0) close(fd);
    return;
  }
  size_t size = static_cast<size_t>(st.st_size);
  if (size < 64) {  // shorter than the header
    close(fd);
    impl_->checkWeights("", size);
    impl_->status.message = weights_path + ": " + impl_->status.message;
    return;
  }
  // Read into this Model's own pages, not mapped from the page cache, whose
  // 4 KiB pages would place the panels in the L2 by chance (Pages.h).
  char *m = static_cast<char *>(etac::rt::allocatePages(size));
  if (!m) {
    close(fd);
    impl_->status =
        Status::error(weights_path + ": cannot allocate " + std::to_string(size) + " bytes for the weights");
    return;
  }
  impl_->pages = m;
  impl_->pageBytes = size;
  for (size_t done = 0; done < size;) {
    ssize_t got = pread(fd, m + done, size - done, static_cast<off_t>(done));
    if (got <= 0) {
      close(fd);
      impl_->status = Status::error(weights_path + ": cannot read the weights file");
      return;
    }
    done += static_cast<size_t>(got);
  }
  close(fd);
  if (!impl_->checkWeights(m, size)) {
    impl_->status.message = weights_path + ": " + impl_->status.message;
    return;
  }
  impl_->allocateArena();
}

Model::Model() : impl_(new Impl) {
  if (!impl_->status) return;
  if (!kEmbeddedWeights) {
    impl_->status = Status::error(
        "this library has no embedded weights (compile with --embed-weights); construct the model from "
        "weights.bin");
    return;
  }
  if (impl_->checkWeights(static_cast<const char *>(kEmbeddedWeights), kWeightsFileBytes))
    impl_->allocateArena();
}

Model::~Model() {
  etac::rt::freePages(impl_->pages, impl_->pageBytes);
  etac::rt::freePages(impl_->arena, kArenaBytes);
#ifdef ETAC_STREAM
  etac::rt::freePages(impl_->ring, kRingBytes);
#endif
  delete impl_;
}

const Status &Model::status() const {
  return impl_->status;
}

namespace {
const TensorInfo kNoTensor = {"", DType::f32, -1, ""};
}  // namespace

const TensorInfo &Model::input_info(int i) {
  return i >= 0 && i < kNumInputs ? kInputs[i] : kNoTensor;
}
const TensorInfo &Model::output_info(int i) {
  return i >= 0 && i < kNumOutputs ? kOutputs[i] : kNoTensor;
}
size_t Model::output_max_bytes(int j) {
  return j >= 0 && j < kNumOutputs ? kOutputMaxBytes[j] : 0;
}
int Model::input_index(const char *name) {
  for (int i = 0; name && i < kNumInputs; ++i)
    if (std::strcmp(kInputs[i].name, name) == 0) return i;
  return -1;
}
int Model::output_index(const char *name) {
  for (int i = 0; name && i < kNumOutputs; ++i)
    if (std::strcmp(kOutputs[i].name, name) == 0) return i;
  return -1;
}

int Model::num_dynamic_dims() {
  return kNumDims;
}
const char *Model::dynamic_dim_name(int i) {
  return i >= 0 && i < kNumDims ? kDimNames[i] : nullptr;
}
int64_t Model::dynamic_dim_max(int i) {
  return i >= 0 && i < kNumDims ? kDimMax[i] : -1;
}
int64_t Model::dynamic_dim_min(int i) {
  return i >= 0 && i < kNumDims ? kDimMin[i] : -1;
}

const char *Model::variant() const {
  return impl_->variant >= 0 ? kVariantNames[impl_->variant] : "";
}
const char *Model::variant_name(int i) {
  return i >= 0 && i < kNumVariants ? kVariantNames[i] : nullptr;
}

// Model::set_num_threads and the C API's NAME_set_num_threads. The pool is
// resized once no run is in flight (each holds poolLock() shared): its
// workers start or are joined here, as at construction (a thread's creation
// allocates, and run() does not). The pool is the process's: another
// library's kernels running meanwhile would not be waited for.
static void setKernelThreads(int n) {
  const int want = n > 0 ? n : etac::rt::defaultKernelThreads();
  {
    std::unique_lock<std::shared_mutex> lock(poolLock());
    etac::rt::poolSetThreads(want);
  }
  etac::rt::scratchThreads(want);
}
void Model::set_num_threads(int n) {
  setKernelThreads(n);
}

#if ETAC_PROFILED
std::string Model::profile_report(int top) const {
  return profileReport(impl_->prof, top);
}
void Model::reset_profile() {
  impl_->prof = ProfileData();
}
#else
std::string Model::profile_report(int) const {
  return "";
}
void Model::reset_profile() {}
#endif
