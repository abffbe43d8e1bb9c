// Vantage kNN kernels (standalone wasm, C ABI) built on nanoflann.
//
// nanoflann contains `throw` statements (never reached here), which do not
// compile with -fno-exceptions; build with emscripten's default
// -fignore-exceptions instead (a throw would abort the module):
// wasm-build: exceptions=ignore
#include <cstdint>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>

#define KEXPORT extern "C" __attribute__((visibility("default")))

KEXPORT uint32_t kernel_version() { return 1; }

namespace {
struct Cloud {
  const float* pts;
  uint32_t n;
  inline size_t kdtree_get_point_count() const { return n; }
  inline float kdtree_get_pt(size_t idx, size_t dim) const { return pts[idx * 3 + dim]; }
  template <class BBOX>
  bool kdtree_get_bbox(BBOX&) const { return false; }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud, float>, Cloud, 3,
                                                 uint32_t>;
constexpr uint32_t MAX_K = 1024;
#ifndef SOR_LEAF_SIZE
#define SOR_LEAF_SIZE 16
#endif
}  // namespace

// PCL StatisticalOutlierRemoval, first step: for every point the mean Euclidean
// distance to its k nearest neighbours, excluding the point itself (by index).
// Uses min(k, n-1) neighbours; writes NaN when there are none (n <= 1 or k == 0).
// xyz is interleaved float32 [x0 y0 z0 x1 ...]. Returns 0 on success, 1 on bad k,
// 2 when the scratch buffer could not be allocated.
KEXPORT uint32_t sor_mean_distances(const float* xyz, uint32_t n, uint32_t k, float* out) {
  if (k > MAX_K) return 1;
  if (n <= 1 || k == 0) {
    for (uint32_t i = 0; i < n; ++i) out[i] = std::numeric_limits<float>::quiet_NaN();
    return 0;
  }
  const uint32_t kk = k < n - 1 ? k : n - 1;  // neighbours used
  const uint32_t q = kk + 1;                  // query size (includes self)
  Cloud cloud{xyz, n};
  Tree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(SOR_LEAF_SIZE));

  // Re-layout the points in the tree's leaf order (position j holds point
  // vAcc[j]) and make vAcc the identity: the tree stays exactly equivalent (its
  // nodes refer to positions in vAcc), but leaf scans now read contiguous
  // memory instead of one cache miss per point. Then visit the queries in the
  // same order, so consecutive queries touch the same nodes and points.
  // One scratch buffer: the reordered xyz followed by the original indices.
  void* scratch = malloc((size_t)n * (3 * sizeof(float) + sizeof(uint32_t)));
  if (!scratch) return 2;
  float* sorted = static_cast<float*>(scratch);
  uint32_t* orig = reinterpret_cast<uint32_t*>(sorted + (size_t)3 * n);
  auto& vacc = tree.vAcc;
  for (uint32_t j = 0; j < n; ++j) {
    const uint32_t i = vacc[j];
    orig[j] = i;
    sorted[3 * (size_t)j] = xyz[3 * (size_t)i];
    sorted[3 * (size_t)j + 1] = xyz[3 * (size_t)i + 1];
    sorted[3 * (size_t)j + 2] = xyz[3 * (size_t)i + 2];
    vacc[j] = j;
  }
  cloud.pts = sorted;  // the tree holds a reference to `cloud`

  uint32_t idx[MAX_K + 1];
  float d2[MAX_K + 1];
  const nanoflann::SearchParams params(32, 0.0f, true);
  for (uint32_t j = 0; j < n; ++j) {
    nanoflann::KNNResultSet<float, uint32_t, uint32_t> rs(q);
    rs.init(idx, d2);
    tree.findNeighbors(rs, sorted + (size_t)j * 3, params);
    const uint32_t found = rs.size();
    double sum = 0;
    uint32_t used = 0;
    for (uint32_t m = 0; m < found && used < kk; ++m) {
      if (idx[m] == j) continue;  // self (by index; duplicates count as neighbours)
      sum += std::sqrt((double)d2[m]);
      ++used;
    }
    out[orig[j]] = used ? (float)(sum / used) : std::numeric_limits<float>::quiet_NaN();
  }
  free(scratch);
  return 0;
}
