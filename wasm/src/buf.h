// Shared by the kernels of wasm/src (each .cpp is its own standalone module; build.sh treats every header
// here as an input of every module).
#pragma once
#include <cstddef>
#include <cstdlib>

// An owning malloc'd array: the kernels report allocation failure as a status instead of aborting
// (no exceptions in these modules), so allocation is an explicit call that can fail.
template <class T>
struct Buf {
  T* p = nullptr;
  Buf() = default;
  Buf(const Buf&) = delete;
  Buf& operator=(const Buf&) = delete;
  ~Buf() { std::free(p); }
  bool alloc(size_t count) {
    std::free(p);
    p = static_cast<T*>(std::malloc(count ? count * sizeof(T) : 1));
    return p != nullptr;
  }
  bool calloc(size_t count) {
    std::free(p);
    p = static_cast<T*>(std::calloc(count ? count : 1, sizeof(T)));
    return p != nullptr;
  }
  T& operator[](size_t i) { return p[i]; }
  const T& operator[](size_t i) const { return p[i]; }
};
