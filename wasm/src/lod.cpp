// Vantage LOD ingest kernels (standalone wasm, C ABI).
//
// All buffers are allocated by the JS side inside this module's memory with
// the exported malloc/free. Kernels that need scratch memory malloc exactly one
// buffer per call and free it before returning; memory may therefore grow
// during a call (JS must refresh its typed-array views afterwards).
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <cmath>

#define KEXPORT extern "C" __attribute__((visibility("default")))

static constexpr uint32_t KERNEL_VERSION = 1;

KEXPORT uint32_t kernel_version() { return KERNEL_VERSION; }

// ---------------------------------------------------------------- morton ---

static inline uint64_t spread21(uint64_t v) {
  v &= 0x1fffffULL;
  v = (v | (v << 32)) & 0x001f00000000ffffULL;
  v = (v | (v << 16)) & 0x001f0000ff0000ffULL;
  v = (v | (v << 8)) & 0x100f00f00f00f00fULL;
  v = (v | (v << 4)) & 0x10c30c30c30c30c3ULL;
  v = (v | (v << 2)) & 0x1249249249249249ULL;
  return v;
}

// (v - min) >> shift, clamped to [0, 2^21 - 1] (values below min map to 0,
// values beyond the 21-bit range saturate so the order stays monotonic).
static inline uint64_t quant21(int32_t v, int32_t mn, uint32_t shift) {
  int64_t d = (int64_t)v - (int64_t)mn;
  if (d < 0) d = 0;
  d >>= shift;
  if (d > 0x1fffff) d = 0x1fffff;
  return (uint64_t)d;
}

// 63-bit Morton code: bit 3i = x_i, 3i+1 = y_i, 3i+2 = z_i.
KEXPORT void morton_codes(const int32_t* x, const int32_t* y, const int32_t* z, uint32_t n,
                          int32_t minx, int32_t miny, int32_t minz, uint32_t shift, uint64_t* out) {
  if (shift > 63) shift = 63;
  for (uint32_t i = 0; i < n; ++i) {
    out[i] = spread21(quant21(x[i], minx, shift)) | (spread21(quant21(y[i], miny, shift)) << 1) |
             (spread21(quant21(z[i], minz, shift)) << 2);
  }
}

// ------------------------------------------------------------ radix sort ---

#ifndef RADIX_BITS_OVERRIDE
static constexpr uint32_t RADIX_BITS = 11;
#else
static constexpr uint32_t RADIX_BITS = RADIX_BITS_OVERRIDE;
#endif
static constexpr uint32_t RADIX_SIZE = 1u << RADIX_BITS;
static constexpr uint32_t RADIX_PASSES = (64 + RADIX_BITS - 1) / RADIX_BITS;  // 6

// Stable LSD radix sort of 64-bit keys. On return keys[] is sorted ascending and
// perm[i] is the original index of the i-th smallest key (ties keep input order).
// Passes whose digit is constant over all keys are skipped.
// Returns 0 on success, 1 if the scratch buffer could not be allocated.
KEXPORT uint32_t sort_by_key_u64(uint64_t* keys, uint32_t* perm, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) perm[i] = i;
  if (n < 2) return 0;

  static uint32_t hist[RADIX_PASSES][RADIX_SIZE];
  memset(hist, 0, sizeof(hist));
  for (uint32_t i = 0; i < n; ++i) {
    uint64_t k = keys[i];
    for (uint32_t p = 0; p < RADIX_PASSES; ++p) hist[p][(k >> (p * RADIX_BITS)) & (RADIX_SIZE - 1)]++;
  }

  // one scratch buffer: n keys followed by n indices
  void* scratch = malloc((size_t)n * (sizeof(uint64_t) + sizeof(uint32_t)));
  if (!scratch) return 1;
  uint64_t* ktmp = static_cast<uint64_t*>(scratch);
  uint32_t* ptmp = reinterpret_cast<uint32_t*>(ktmp + n);

  uint64_t* ksrc = keys;
  uint32_t* psrc = perm;
  uint64_t* kdst = ktmp;
  uint32_t* pdst = ptmp;
  uint32_t offs[RADIX_SIZE];
  for (uint32_t p = 0; p < RADIX_PASSES; ++p) {
    const uint32_t* h = hist[p];
    const uint32_t shift = p * RADIX_BITS;
    if (h[(ksrc[0] >> shift) & (RADIX_SIZE - 1)] == n) continue;  // constant digit
    uint32_t sum = 0;
    for (uint32_t b = 0; b < RADIX_SIZE; ++b) {
      offs[b] = sum;
      sum += h[b];
    }
    for (uint32_t i = 0; i < n; ++i) {
      uint64_t k = ksrc[i];
      uint32_t o = offs[(k >> shift) & (RADIX_SIZE - 1)]++;
      kdst[o] = k;
      pdst[o] = psrc[i];
    }
    uint64_t* kt = ksrc; ksrc = kdst; kdst = kt;
    uint32_t* pt = psrc; psrc = pdst; pdst = pt;
  }
  if (ksrc != keys) {
    memcpy(keys, ksrc, (size_t)n * sizeof(uint64_t));
    memcpy(perm, psrc, (size_t)n * sizeof(uint32_t));
  }
  free(scratch);
  return 0;
}

// -------------------------------------------------------- grid subsample ---

static inline uint32_t cell_index(double v, double mn, double cs, uint32_t cells) {
  double f = std::floor((v - mn) / cs);
  if (!(f >= 0.0)) return 0;  // also catches NaN
  if (f >= (double)cells) return cells - 1;
  return (uint32_t)f;
}

// Potree-style "one point per cell" selection. The node box [min, min + cells*cell)
// is divided into cells^3 cells (cell edge cellx/celly/cellz per axis, equal for a
// cubic box); points outside the box are clamped into the border cells. In every
// occupied cell the point whose squared distance to the cell centre is smallest
// is selected (ties: the lowest index wins). selected[i] is set to 1/0.
// Returns the number of selected points, or UINT32_MAX on bad arguments /
// allocation failure.
//
// Scratch: a direct cell table (12 B per cell) when the grid is small relative
// to n, otherwise an open-addressing hash table keyed by cell id
// (20 B per slot, <= 2*min(n, cells^3) slots rounded up to a power of two).
KEXPORT uint32_t grid_subsample(const int32_t* x, const int32_t* y, const int32_t* z, uint32_t n,
                                double minx, double miny, double minz, double cellx, double celly,
                                double cellz, uint32_t cells, uint8_t* selected) {
  if (cells == 0 || cells > (1u << 20) || !(cellx > 0) || !(celly > 0) || !(cellz > 0)) return UINT32_MAX;
  if (n == 0) return 0;
  memset(selected, 0, n);
  const uint64_t ncell = (uint64_t)cells * cells * cells;
  const uint32_t EMPTY = UINT32_MAX;

  if (ncell <= (uint64_t)4 * n + 65536 && ncell <= (1ull << 26)) {
    // direct table: best index + best distance per cell
    void* scratch = malloc((size_t)ncell * (sizeof(uint32_t) + sizeof(double)));
    if (!scratch) return UINT32_MAX;
    double* bestD = static_cast<double*>(scratch);
    uint32_t* best = reinterpret_cast<uint32_t*>(bestD + ncell);
    memset(best, 0xff, (size_t)ncell * sizeof(uint32_t));
    for (uint32_t i = 0; i < n; ++i) {
      const double px = x[i], py = y[i], pz = z[i];
      const uint32_t ix = cell_index(px, minx, cellx, cells);
      const uint32_t iy = cell_index(py, miny, celly, cells);
      const uint32_t iz = cell_index(pz, minz, cellz, cells);
      const double dx = px - (minx + ((double)ix + 0.5) * cellx);
      const double dy = py - (miny + ((double)iy + 0.5) * celly);
      const double dz = pz - (minz + ((double)iz + 0.5) * cellz);
      const double d = dx * dx + dy * dy + dz * dz;
      const uint32_t c = (uint32_t)(((uint64_t)iz * cells + iy) * cells + ix);
      if (best[c] == EMPTY || d < bestD[c]) {
        best[c] = i;
        bestD[c] = d;
      }
    }
    uint32_t count = 0;
    for (uint64_t c = 0; c < ncell; ++c) {
      if (best[c] != EMPTY) {
        selected[best[c]] = 1;
        ++count;
      }
    }
    free(scratch);
    return count;
  }

  // hash table
  const uint64_t maxOcc = ncell < n ? ncell : n;
  uint32_t bits = 4;
  while ((1ull << bits) < 2 * maxOcc) ++bits;
  const uint64_t size = 1ull << bits;
  const uint64_t mask = size - 1;
  void* scratch = malloc((size_t)size * (sizeof(uint64_t) + sizeof(double) + sizeof(uint32_t)));
  if (!scratch) return UINT32_MAX;
  uint64_t* hkey = static_cast<uint64_t*>(scratch);
  double* hd = reinterpret_cast<double*>(hkey + size);
  uint32_t* hidx = reinterpret_cast<uint32_t*>(hd + size);
  memset(hidx, 0xff, (size_t)size * sizeof(uint32_t));
  uint32_t count = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const double px = x[i], py = y[i], pz = z[i];
    const uint32_t ix = cell_index(px, minx, cellx, cells);
    const uint32_t iy = cell_index(py, miny, celly, cells);
    const uint32_t iz = cell_index(pz, minz, cellz, cells);
    const double dx = px - (minx + ((double)ix + 0.5) * cellx);
    const double dy = py - (miny + ((double)iy + 0.5) * celly);
    const double dz = pz - (minz + ((double)iz + 0.5) * cellz);
    const double d = dx * dx + dy * dy + dz * dz;
    const uint64_t key = ((uint64_t)iz * cells + iy) * cells + ix;
    uint64_t h = (key * 0x9E3779B97F4A7C15ull) >> (64 - bits);
    for (;;) {
      if (hidx[h] == EMPTY) {
        hkey[h] = key;
        hidx[h] = i;
        hd[h] = d;
        ++count;
        break;
      }
      if (hkey[h] == key) {
        if (d < hd[h]) {
          hidx[h] = i;
          hd[h] = d;
        }
        break;
      }
      h = (h + 1) & mask;
    }
  }
  for (uint64_t s = 0; s < size; ++s)
    if (hidx[s] != EMPTY) selected[hidx[s]] = 1;
  free(scratch);
  return count;
}
