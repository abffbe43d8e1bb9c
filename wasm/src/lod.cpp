// Vantage LOD ingest kernels (standalone wasm, C ABI): the octree of a build
// chunk, the gather of its records into columns, and their byte planes.
//
// All buffers are allocated by the JS side inside this module's memory with
// the exported malloc/free. Kernels that need scratch memory malloc exactly one
// buffer per call and free it before returning; memory may therefore grow
// during a call (JS must refresh its typed-array views afterwards).
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <cmath>
#include <algorithm>
#include <type_traits>

#define KEXPORT extern "C" __attribute__((visibility("default")))

static constexpr uint32_t KERNEL_VERSION = 2;

KEXPORT uint32_t kernel_version() { return KERNEL_VERSION; }

// --------------------------------------------------------- gather_fields ---

// Decodes the fields of the point records rec[pts[i]] (record length rl) into
// columns, and each column's min/max, in one pass per field. Replaces copying
// a node's records out of its build chunk and decoding them field by field in JS.
//
// spec: 4 u32 per field: [kind | range << 8, byte offset in the record,
// shift | mask << 8 (bit fields), byte offset of the column in out].
//   kind 1/2/4/8: copy that many bytes; 16: (byte >> shift) & mask as u8;
//   17: i8 widened to i16.
//   range: 0 none, 1 u8, 2 i8, 3 u16, 4 i16, 5 u32, 6 i32, 7 f32, 8 f64
//   (NaN is ignored, as JS comparisons do).
// ranges: 2 doubles per field, [min, max] of this call (±inf when n = 0).
enum : uint32_t { R_NONE, R_U8, R_I8, R_U16, R_I16, R_U32, R_I32, R_F32, R_F64 };

template <typename T>
static void gather_copy(const uint8_t* rec, uint32_t rl, const uint32_t* pts, uint32_t n, uint32_t off,
                        uint8_t* outb, double* range, bool withRange) {
  T* out = reinterpret_cast<T*>(outb);
  if (!withRange) {
    for (uint32_t i = 0; i < n; ++i) memcpy(&out[i], rec + (size_t)pts[i] * rl + off, sizeof(T));
    return;
  }
  T lo, hi;
  memcpy(&lo, rec + (size_t)pts[0] * rl + off, sizeof(T));
  hi = lo;
  for (uint32_t i = 0; i < n; ++i) {
    T v;
    memcpy(&v, rec + (size_t)pts[i] * rl + off, sizeof(T));
    out[i] = v;
    lo = v < lo ? v : lo;
    hi = v > hi ? v : hi;
  }
  range[0] = (double)lo;
  range[1] = (double)hi;
}

template <typename F>
static void float_range(const uint8_t* colb, uint32_t n, double* range) {
  const F* c = reinterpret_cast<const F*>(colb);
  double lo = INFINITY, hi = -INFINITY;
  for (uint32_t i = 0; i < n; ++i) {
    const double v = c[i];
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  range[0] = lo;
  range[1] = hi;
}

KEXPORT void gather_fields(const uint8_t* rec, uint32_t rl, const uint32_t* pts, uint32_t n, const uint32_t* spec,
                           uint32_t nfields, uint8_t* out, double* ranges) {
  for (uint32_t f = 0; f < nfields; ++f) {
    const uint32_t kind = spec[4 * f] & 255, rt = spec[4 * f] >> 8, off = spec[4 * f + 1];
    const uint32_t shift = spec[4 * f + 2] & 255, mask = (spec[4 * f + 2] >> 8) & 255;
    uint8_t* col = out + spec[4 * f + 3];
    double* range = ranges + 2 * f;
    range[0] = INFINITY;
    range[1] = -INFINITY;
    if (n == 0) continue;
    const bool ints = rt != R_NONE && rt != R_F32 && rt != R_F64;
    switch (kind) {
      case 1:
        if (rt == R_I8) gather_copy<int8_t>(rec, rl, pts, n, off, col, range, true);
        else gather_copy<uint8_t>(rec, rl, pts, n, off, col, range, ints);
        break;
      case 2:
        if (rt == R_I16) gather_copy<int16_t>(rec, rl, pts, n, off, col, range, true);
        else gather_copy<uint16_t>(rec, rl, pts, n, off, col, range, ints);
        break;
      case 4:
        if (rt == R_I32) gather_copy<int32_t>(rec, rl, pts, n, off, col, range, true);
        else gather_copy<uint32_t>(rec, rl, pts, n, off, col, range, ints);
        if (rt == R_F32) float_range<float>(col, n, range);
        break;
      case 8:
        gather_copy<uint64_t>(rec, rl, pts, n, off, col, range, false);
        if (rt == R_F64) float_range<double>(col, n, range);
        break;
      case 16: {
        uint8_t lo = 255, hi = 0;
        for (uint32_t i = 0; i < n; ++i) {
          const uint8_t v = (rec[(size_t)pts[i] * rl + off] >> shift) & mask;
          col[i] = v;
          lo = v < lo ? v : lo;
          hi = v > hi ? v : hi;
        }
        if (rt != R_NONE) { range[0] = lo; range[1] = hi; }
        break;
      }
      case 17: {
        int16_t* o = reinterpret_cast<int16_t*>(col);
        int16_t lo = 127, hi = -128;
        for (uint32_t i = 0; i < n; ++i) {
          const int16_t v = (int8_t)rec[(size_t)pts[i] * rl + off];
          o[i] = v;
          lo = v < lo ? v : lo;
          hi = v > hi ? v : hi;
        }
        if (rt != R_NONE) { range[0] = lo; range[1] = hi; }
        break;
      }
      default:
        break;
    }
  }
}

// ------------------------------------------------------------ build_tree ---

// The octree of one build chunk (packages/lod/src/build.ts buildTree, same nodes,
// same order): a stable counting sort by octant per level, then bottom-up
// grid sampling into the inner nodes (Potree-style additive refinement).
//
// Coordinates are read from the point records (int32 X/Y/Z at bytes 0/4/8)
// minus the subtree origin. A node is split while depth < maxDepth, its side
// has bits left and it holds more than maxLeaf points (maxLeaf < 0: always).
//
// Result block (release with build_tree_free), u32 words:
//   [0] node count m, [1] address of the node table, [2] address of points
//   table: 8 u32 per node in output order (children before parents):
//     parent (table index, 0xffffffff for the root), octant, depth, side bits,
//     child mask, leaf, first point, point count
//   points: the input indices each node holds, each node's ascending.
// Returns 0, 1 (bad arguments), 2 (out of memory).

namespace {

struct TWork {
  uint32_t parent;
  uint32_t oct, depth;
  int32_t bits;
  uint32_t start, end;
  uint32_t childMask;
  uint32_t buf;
  uint32_t nchild;
  uint32_t child[8];
  uint32_t counts[8];
  uint32_t heldAt, heldLen;  // held positions (into perm), in `held`
  uint32_t outIndex;
};

// Best point per grid cell (-1: none). Its distance is recomputed when compared: a 4-byte cell keeps
// the 128^3 grid at 8 MB instead of 24-32 MB with the distance stored beside it.
int32_t* g_cells = nullptr;
uint64_t g_cellCount = 0;

template <typename T>
struct Vec {
  T* p = nullptr;
  size_t n = 0, cap = 0;
  ~Vec() { free(p); }
  bool reserve(size_t c) {
    if (c <= cap) return true;
    size_t nc = cap ? cap * 2 : 64;
    while (nc < c) nc *= 2;
    T* q = static_cast<T*>(realloc(p, nc * sizeof(T)));
    if (!q) return false;
    p = q;
    cap = nc;
    return true;
  }
  bool push(const T& v) {
    if (!reserve(n + 1)) return false;
    p[n++] = v;
    return true;
  }
};

}  // namespace

KEXPORT uint32_t build_tree(const uint8_t* rec, uint32_t rl, uint32_t n, int32_t ox, int32_t oy, int32_t oz,
                            int32_t sideBits, uint32_t gridSize, int32_t maxLeaf, uint32_t maxDepth,
                            uint32_t* result) {
  *result = 0;
  if (gridSize == 0 || (gridSize & (gridSize - 1)) || gridSize > 1024 || rl < 12) return 1;
  uint32_t gBits = 0;
  while ((1u << gBits) < gridSize) gBits++;

  // Two sets of coordinate/permutation/octant arrays (ping-pong scatter).
  const size_t nn = n ? n : 1;
  int32_t* xyz = static_cast<int32_t*>(malloc(nn * 6 * sizeof(int32_t)));
  uint32_t* pp = static_cast<uint32_t*>(malloc(nn * 2 * sizeof(uint32_t)));
  uint8_t* po = static_cast<uint8_t*>(malloc(nn * 2));
  uint32_t* taken = static_cast<uint32_t*>(calloc(nn, sizeof(uint32_t)));
  if (!xyz || !pp || !po || !taken) { free(xyz); free(pp); free(po); free(taken); return 2; }
  int32_t* px[2] = {xyz, xyz + nn};
  int32_t* py[2] = {xyz + 2 * nn, xyz + 3 * nn};
  int32_t* pz[2] = {xyz + 4 * nn, xyz + 5 * nn};
  uint32_t* pq[2] = {pp, pp + nn};
  uint8_t* pov[2] = {po, po + nn};
  for (uint32_t i = 0; i < n; ++i) {
    int32_t v[3];
    memcpy(v, rec + (size_t)i * rl, 12);
    px[0][i] = v[0] - ox;
    py[0][i] = v[1] - oy;
    pz[0][i] = v[2] - oz;
    pq[0][i] = i;
  }

  Vec<TWork> work;
  Vec<uint32_t> stack, leaves, post, held;
  uint32_t status = 0;
  auto fail = [&]() { status = 2; };
  {
    TWork root{};
    root.parent = 0xffffffffu;
    root.bits = sideBits;
    root.start = 0;
    root.end = n;
    if (root.bits > 0) {
      const int b = root.bits - 1;
      for (uint32_t i = 0; i < n; ++i) {
        const uint32_t o = (((px[0][i] >> b) & 1) << 2) | (((py[0][i] >> b) & 1) << 1) | ((pz[0][i] >> b) & 1);
        pov[0][i] = (uint8_t)o;
        root.counts[o]++;
      }
    }
    if (!work.push(root) || !stack.push(0)) fail();
  }
  while (!status && stack.n) {
    const uint32_t wi = stack.p[--stack.n];
    TWork w = work.p[wi];
    const int64_t cnt = (int64_t)w.end - w.start;
    if (w.bits <= 0 || !(w.depth < maxDepth && cnt > maxLeaf)) {
      if (!leaves.push(wi)) fail();
      continue;
    }
    const int b = w.bits - 1, nb = b - 1;
    uint32_t offs[8], starts[8], next[64] = {0};
    uint32_t acc = w.start;
    for (int o = 0; o < 8; ++o) { offs[o] = acc; starts[o] = acc; acc += w.counts[o]; }
    const uint32_t f = w.buf, t = 1 - w.buf;
    const int32_t *sx = px[f], *sy = py[f], *sz = pz[f];
    const uint32_t* sp = pq[f];
    const uint8_t* so = pov[f];
    int32_t *dx = px[t], *dy = py[t], *dz = pz[t];
    uint32_t* dp = pq[t];
    uint8_t* dO = pov[t];
    if (nb < 0) {
      for (uint32_t i = w.start; i < w.end; ++i) {
        const uint32_t d = offs[so[i]]++;
        dx[d] = sx[i]; dy[d] = sy[i]; dz[d] = sz[i]; dp[d] = sp[i];
      }
    } else {
      for (uint32_t i = w.start; i < w.end; ++i) {
        const uint32_t o = so[i];
        const uint32_t d = offs[o]++;
        const int32_t xi = sx[i], yi = sy[i], zi = sz[i];
        dx[d] = xi; dy[d] = yi; dz[d] = zi; dp[d] = sp[i];
        const uint32_t o2 = (((xi >> nb) & 1) << 2) | (((yi >> nb) & 1) << 1) | ((zi >> nb) & 1);
        dO[d] = (uint8_t)o2;
        next[(o << 3) | o2]++;
      }
    }
    for (uint32_t o = 0; o < 8 && !status; ++o) {
      if (!w.counts[o]) continue;
      TWork c{};
      c.parent = wi;
      c.oct = o;
      c.depth = w.depth + 1;
      c.bits = b;
      c.start = starts[o];
      c.end = starts[o] + w.counts[o];
      c.buf = t;
      memcpy(c.counts, next + o * 8, sizeof(c.counts));
      const uint32_t ci = (uint32_t)work.n;
      if (!work.push(c) || !stack.push(ci)) { fail(); break; }
      TWork& pw = work.p[wi];
      pw.child[pw.nchild++] = ci;
      pw.childMask |= 1u << o;
    }
  }
  // Every leaf's range into the first set, where the sampling reads positions.
  for (size_t l = 0; l < leaves.n && !status; ++l) {
    const TWork& w = work.p[leaves.p[l]];
    if (w.buf == 0) continue;
    const size_t len = w.end - w.start;
    memcpy(px[0] + w.start, px[1] + w.start, len * 4);
    memcpy(py[0] + w.start, py[1] + w.start, len * 4);
    memcpy(pz[0] + w.start, pz[1] + w.start, len * 4);
    memcpy(pq[0] + w.start, pq[1] + w.start, len * 4);
  }
  const int32_t *x = px[0], *y = py[0], *z = pz[0];
  const uint32_t* perm = pq[0];

  // Children before parents: reverse of a pre-order walk that visits the last child first.
  if (!status) {
    Vec<uint32_t> order;
    if (!order.push(0)) fail();
    while (!status && order.n) {
      const uint32_t wi = order.p[--order.n];
      if (!post.push(wi)) { fail(); break; }
      const TWork& w = work.p[wi];
      for (uint32_t c = 0; c < w.nchild; ++c) if (!order.push(w.child[c])) { fail(); break; }
    }
    for (size_t a = 0, b2 = post.n ? post.n - 1 : 0; a < b2; ++a, --b2) { const uint32_t tmp = post.p[a]; post.p[a] = post.p[b2]; post.p[b2] = tmp; }
  }

  const uint64_t ncell = (uint64_t)gridSize * gridSize * gridSize;
  if (!status && g_cellCount != ncell) {
    free(g_cells);
    g_cells = static_cast<int32_t*>(malloc(ncell * sizeof(int32_t)));
    g_cellCount = g_cells ? ncell : 0;
    if (!g_cells) fail();
    else memset(g_cells, 0xff, ncell * sizeof(int32_t));
  }
  // Held lists: leaves hold their whole range; inner nodes their sample.
  if (!status && !held.reserve(n + 8)) fail();
  Vec<uint32_t> touched;
  uint32_t serial = 0;
  for (size_t q = 0; q < post.n && !status; ++q) {
    TWork& w = work.p[post.p[q]];
    if (!w.nchild) {
      w.heldAt = (uint32_t)held.n;
      w.heldLen = w.end - w.start;
      if (!held.reserve(held.n + w.heldLen)) { fail(); break; }
      for (uint32_t i = 0; i < w.heldLen; ++i) held.p[held.n++] = w.start + i;
      continue;
    }
    serial++;
    const int32_t cellBits = w.bits - (int32_t)gBits > 0 ? w.bits - (int32_t)gBits : 0;
    const double cs = (double)((uint64_t)1 << cellBits);
    const double centre = cellBits > 0 ? cs / 2 - 0.5 : 0;
    const uint32_t mask = w.bits >= 32 ? 0xffffffffu : (1u << w.bits) - 1;
    touched.n = 0;
    for (uint32_t c = 0; c < w.nchild && !status; ++c) {
      const TWork& cw = work.p[w.child[c]];
      if (!touched.reserve(touched.n + cw.heldLen)) { fail(); break; }
      const uint32_t* h = held.p + cw.heldAt;
      for (uint32_t k = 0; k < cw.heldLen; ++k) {
        const uint32_t i = h[k];
        const uint32_t lx = (uint32_t)x[i] & mask, ly = (uint32_t)y[i] & mask, lz = (uint32_t)z[i] & mask;
        const uint32_t cx = lx >> cellBits, cy = ly >> cellBits, cz = lz >> cellBits;
        const uint32_t cell = (((cx << gBits) | cy) << gBits) | cz;
        const int32_t cur = g_cells[cell];
        if (cur < 0) { g_cells[cell] = (int32_t)i; touched.p[touched.n++] = cell; continue; }
        const double ox0 = (double)cx * cs + centre, oy0 = (double)cy * cs + centre, oz0 = (double)cz * cs + centre;
        const double ddx = (double)lx - ox0, ddy = (double)ly - oy0, ddz = (double)lz - oz0;
        const double d = ddx * ddx + ddy * ddy + ddz * ddz;
        const double bx = (double)((uint32_t)x[cur] & mask) - ox0, by = (double)((uint32_t)y[cur] & mask) - oy0,
                     bz = (double)((uint32_t)z[cur] & mask) - oz0;
        if (d < bx * bx + by * by + bz * bz) g_cells[cell] = (int32_t)i;
      }
    }
    if (status) break;
    // The sample goes to the end of `held` (children's lists only shrink in place).
    if (!held.reserve(held.n + touched.n)) { fail(); break; }
    w.heldAt = (uint32_t)held.n;
    w.heldLen = (uint32_t)touched.n;
    for (size_t t2 = 0; t2 < touched.n; ++t2) {
      int32_t& e = g_cells[touched.p[t2]];
      const uint32_t i = (uint32_t)e;
      held.p[held.n++] = i;
      taken[i] = serial;
      e = -1;
    }
    for (uint32_t c = 0; c < w.nchild; ++c) {
      TWork& cw = work.p[w.child[c]];
      uint32_t* h = held.p + cw.heldAt;
      uint32_t k2 = 0;
      for (uint32_t k = 0; k < cw.heldLen; ++k) if (taken[h[k]] != serial) h[k2++] = h[k];
      cw.heldLen = k2;
    }
  }

  uint32_t* block = nullptr;
  if (!status) {
    const size_t m = post.n;
    block = static_cast<uint32_t*>(malloc((3 + 8 * m + nn) * sizeof(uint32_t)));
    if (!block) fail();
    else {
      uint32_t* table = block + 3;
      uint32_t* pts = table + 8 * m;
      block[0] = (uint32_t)m;
      block[1] = (uint32_t)(uintptr_t)table;
      block[2] = (uint32_t)(uintptr_t)pts;
      for (size_t q = 0; q < m; ++q) work.p[post.p[q]].outIndex = (uint32_t)q;
      uint32_t at = 0;
      for (size_t q = 0; q < m; ++q) {
        const TWork& w = work.p[post.p[q]];
        uint32_t* row = table + 8 * q;
        row[0] = w.parent == 0xffffffffu ? 0xffffffffu : work.p[w.parent].outIndex;
        row[1] = w.oct; row[2] = w.depth; row[3] = (uint32_t)w.bits; row[4] = w.childMask; row[5] = w.nchild ? 0 : 1;
        row[6] = at; row[7] = w.heldLen;
        bool ordered = true;
        const uint32_t* h = held.p + w.heldAt;
        for (uint32_t k = 0; k < w.heldLen; ++k) {
          pts[at + k] = perm[h[k]];
          if (k && pts[at + k] < pts[at + k - 1]) ordered = false;
        }
        // Input order keeps acquisition order for the payload format's deltas (samples come in cell order).
        if (!ordered) std::sort(pts + at, pts + at + w.heldLen);
        at += w.heldLen;
      }
    }
  }
  free(xyz); free(pp); free(po); free(taken);
  if (status) { free(block); return status; }
  *result = (uint32_t)(uintptr_t)block;
  return 0;
}

KEXPORT void build_tree_free(uint32_t result) { free(reinterpret_cast<void*>((uintptr_t)result)); }

// ---------------------------------------------------------- encode_planes ---

// One column of a node payload as the vpc2 payload format stores it (packages/codec: encodeNodePlanes, same bytes):
// the values (elements of `size` bytes), minus `ref` when given (wrapping), coded by `transform`
// (0 raw, 1 delta + zigzag, 2 64-bit delta + zigzag), split into byte planes. Written to dst: one
// byte for each plane whose bytes are all equal, then the other planes in plane order. When every
// plane of the values themselves is constant they are stored raw, without ref (bit 8 of the result).
// Returns the constant-plane mask (| 256 for that case); tmp needs n * size bytes.

template <typename T>
static inline T zigzag_delta(T v, T prev) {
  using S = typename std::make_signed<T>::type;
  const S d = (S)(T)(v - prev);
  return (T)(((T)d << 1) ^ (T)(d >> (sizeof(T) * 8 - 1)));
}

template <typename T>
static uint32_t encode_planes_t(const uint8_t* src, const uint8_t* ref, uint32_t n, uint32_t transform, uint8_t* dst, uint8_t* tmp) {
  constexpr uint32_t size = sizeof(T);
  constexpr uint32_t full = (1u << size) - 1;
  const T* a = reinterpret_cast<const T*>(src);
  // Every plane of the raw values constant?
  {
    T acc = 0;
    const T a0 = a[0];
    for (uint32_t i = 1; i < n; ++i) acc |= a[i] ^ a0;
    if (acc == 0) {
      memcpy(dst, &a0, size);
      return full | 256;
    }
  }
  const T* e = a;
  if (ref || transform != 0) {
    T* o = reinterpret_cast<T*>(tmp);
    const T* r = reinterpret_cast<const T*>(ref);
    T prev = 0;
    for (uint32_t i = 0; i < n; ++i) {
      const T v = r ? (T)(a[i] - r[i]) : a[i];
      o[i] = transform ? zigzag_delta<T>(v, prev) : v;
      prev = v;
    }
    e = o;
  }
  T acc = 0;
  const T e0 = e[0];
  for (uint32_t i = 1; i < n; ++i) acc |= e[i] ^ e0;
  uint32_t mask = 0;
  for (uint32_t b = 0; b < size; ++b) if (!((acc >> (8 * b)) & 255)) mask |= 1u << b;
  uint8_t* p = dst;
  for (uint32_t b = 0; b < size; ++b) if (mask & (1u << b)) *p++ = (uint8_t)(e0 >> (8 * b));
  for (uint32_t b = 0; b < size; ++b) {
    if (mask & (1u << b)) continue;
    for (uint32_t i = 0; i < n; ++i) p[i] = (uint8_t)(e[i] >> (8 * b));
    p += n;
  }
  return mask;
}

KEXPORT uint32_t encode_planes(const uint8_t* src, const uint8_t* ref, uint32_t n, uint32_t size, uint32_t transform,
                               uint8_t* dst, uint8_t* tmp) {
  if (n == 0) { memset(dst, 0, size); return ((1u << size) - 1) | 256; }
  switch (size) {
    case 1: return encode_planes_t<uint8_t>(src, ref, n, transform, dst, tmp);
    case 2: return encode_planes_t<uint16_t>(src, ref, n, transform, dst, tmp);
    case 4: return encode_planes_t<uint32_t>(src, ref, n, transform, dst, tmp);
    default: return encode_planes_t<uint64_t>(src, ref, n, transform, dst, tmp);
  }
}
