// Vantage panorama point rasterizer (standalone wasm, C ABI), the hot loop of @vantage/panorama.
//
// The projection rules are those of packages/panorama/src/projection.ts (one home: read its header for
// the frame, the three projections and the ODS tangent rule); this file computes the same numbers per
// point, analytically, in float: equirect, cube (3×2 faces) and ODS (two equirect eyes, top = left).
//
// Protocol (one frame at a time per instance; a worker owns an instance):
//   raster_begin(...)          the view, the rows to render, style of the splats, EDL
//   raster_scratch(n)          a reusable growing area for n points: xyz float32 ×3n, then RGBA8 ×n
//   raster_draw(...)           splats the n points of the scratch area (depth test: nearest, then lower id)
//   raster_finish()            EDL and the region's outputs; raster_out(0|1|2) = colour RGB8, depth f32, id u32
//   raster_project(...)        (tests) the kernel's own fractional pixel coordinates of points
//
// Speed (node --import tsx on scratch scripts, one thread, min of 8-10 runs, on this 2-core machine
// while other sessions loaded it to 8-10, so the spread between runs of the same build was up to 2x):
// 3 M points into the left eye (2360×1600) of a 2360×3200 ODS panorama, size 1, round splats, 300
// batches of 10 k, begin + copy in + draw: LOD-like nodes (100×100 points on a patch, spacing ≈ one
// pixel at its distance, patches anywhere in a 1 km box) 160-250 ms; points uniform in the 1 km box
// batched by distance (spacing = the batch's distance · pixelAngle: no locality inside a batch, the
// cache's worst case) 220-380 ms. EDL over that eye (3.8 MP; raster_finish with EDL minus without,
// which writes the same outputs): 19-33 ms, typically 21. Before the SIMD paths: draw 250-300 ms, EDL 140 ms.
//
// Depth test: a pixel keeps the smallest 64-bit key (float32 depth bits << 32 | id). Positive float bit
// patterns order like the floats, so one integer compare is "nearer wins, equal depth: lower id wins",
// and the result does not depend on the draw order (which is what makes region splits bit-identical).
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <type_traits>
#ifdef __wasm__
// wasm SIMD, in the functions marked SIMD_FN only (build.sh builds every kernel without -msimd128 for
// browsers without it; raster.wasm runs on the server's Node, which has it). The SIMD lanes compute
// exactly the scalar code's float operations in the same order, so a point's pixel and a pixel's
// shade do not depend on which path took them (the scalar path does the tails and the native build).
#include <wasm_simd128.h>
#define SIMD_FN __attribute__((target("simd128"))) inline
#endif

#define KEXPORT extern "C" __attribute__((visibility("default")))

KEXPORT uint32_t kernel_version() { return 1; }

namespace {

constexpr uint32_t OK = 0, ERR_ARGS = 1, ERR_OOM = 2;
constexpr float PI_F = 3.14159265358979f;
constexpr float HALF_PI_F = 1.57079632679490f;
constexpr float QUARTER_PI_F = 0.785398163397448f;
constexpr float INV_PI_F = 0.318309886183791f;
constexpr float INV_2PI_F = 0.159154943091895f;
constexpr uint64_t EMPTY = ~uint64_t(0);
constexpr float INF_F = __builtin_inff();
// Largest splat diameter a frame may ask for (px): bounds the work per point (and keeps every pixel
// coordinate far inside int32).
constexpr double MAX_SPLAT = 256;

// atan2 in float with Cephes atanf's polynomial (|t| <= tan(pi/8) after the octant reduction
// atan(a) = pi/4 + atan((a-1)/(a+1)) for a > tan(pi/8)); one division, no table, no branch that SIMD
// lanes could not take (vatan2 below is the same operations). Measured against double atan2 over 10^8
// random directions of lengths e^±6 (this file compiled natively with g++ -O2, x86-64 baseline: no
// FMA contraction, like wasm): max error 2.7e-7 rad = 3.5e-4 px at 8192 px width (7.7e-4 rad per px),
// i.e. float rounding of the result; the other error sources are the float32 inputs themselves.
inline float fast_atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
  if (mx == 0.0f) return 0.0f;
  const bool red = mn > 0.414213562373095f * mx;
  const float t = (red ? mn - mx : mn) / (red ? mn + mx : mx);
  const float z = t * t;
  float r = ((((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f) * z) * t + t;
  r += red ? QUARTER_PI_F : 0.0f;
  if (ay > ax) r = HALF_PI_F - r;
  if (x < 0.0f) r = PI_F - r;
  return y < 0.0f ? -r : r;
}

// log2 for EDL: exponent bits + 2·atanh series of the mantissa in [sqrt(1/2), sqrt(2)). Measured (as
// above, 10^7 depths e^±30): max absolute error 2.0e-6, the float rounding of log2 values up to 43;
// EDL's gain (×300/8) turns 1e-4 of log depth into 0.4 % of shade, so this is far below a colour step.
inline float fast_log2(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  int e = int((b >> 23) & 0xff) - 127;
  b = (b & 0x007fffffu) | 0x3f800000u;
  float m;
  std::memcpy(&m, &b, 4);
  if (m > 1.41421356f) { m *= 0.5f; e += 1; }
  const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
  const float ln = 2.0f * s * (1.0f + s2 * (0.333333333f + s2 * (0.2f + s2 * (0.142857143f + s2 * 0.111111111f))));
  return float(e) + ln * 1.44269504088896f;
}

template <class T>
struct Grow {
  T* p = nullptr;
  size_t cap = 0;
  bool ensure(size_t n) {
    if (n <= cap) return true;
    std::free(p);
    p = static_cast<T*>(std::malloc(n * sizeof(T)));
    cap = p ? n : 0;
    return p != nullptr;
  }
};

enum Proj { EQUIRECT = 0, CUBE = 1, ODS = 2 };

struct Frame {
  int proj = EQUIRECT, W = 0, H = 0;
  double px = 0, py = 0, pz = 0;  // the position (real coordinates)
  float u0 = 0;                   // x/W of maths angle 0: frac(0.25 - heading/360 + 0.5)
  float fx = 0, fy = 1, rx = 1, ry = 0;  // heading axes (cube)
  float r = 0;                    // eye radius (ods)
  int y0 = 0, y1 = 0, ry0 = 0, ry1 = 0;  // region rows; rendered rows (region + the margin EDL reads)
  int eyeH = 0, F = 0;
  float pixelAngle = 1;
  bool round = true;
  float size = 1, maxSplat = 32;
  bool edl = false;
  float strength = 1, radius = 1.4f;
  uint8_t bg[3] = {0, 0, 0};
  bool begun = false;
};

Frame fr;
// Per rendered pixel: the winning key only (8 bytes); its point's colour is looked up by id when the frame
// is finished (colById). Key and colour side by side (16 bytes) halved the cache lines of separate arrays,
// but a splat pixel then still wrote 16 bytes of a 60 MB buffer per ODS eye; keys alone are 30 MB, and a
// pixel a nearer point overwrites costs no colour write. Measured (one ODS eye of the demo store, 4 M
// points, size 1, EDL, CPU s, min of 5, load 2): draw 0.275 → 0.25, finish 0.064 → 0.067.
struct Px {
  uint64_t key;
};
Grow<Px> pix;
// RGBA8 by point id (ids are unique in a frame: the batch's idBase + i + 1); kept between frames, grown by
// doubling with its contents (realloc).
struct ColourById {
  uint32_t* p = nullptr;
  size_t cap = 0;
  bool ensure(size_t n) {
    if (n <= cap) return true;
    size_t c = cap ? cap : 1024;
    while (c < n) c *= 2;
    void* q = std::realloc(p, c * 4);
    if (!q) return false;
    p = static_cast<uint32_t*>(q), cap = c;
    return true;
  }
} colById;

inline uint32_t colourOf(uint64_t key) {
  const uint32_t id = uint32_t(key);
  return id < colById.cap ? colById.p[id] : 0u;
}
Grow<float> logd;     // EDL: log depth of the rendered rows
Grow<uint8_t> scratch, outColor;
Grow<float> outDepth;
Grow<uint32_t> outId;

inline float depthOf(uint64_t key) {
  const uint32_t b = uint32_t(key >> 32);
  float d;
  std::memcpy(&d, &b, 4);
  return d;
}

inline uint64_t keyOf(float depth, uint32_t id) {
  uint32_t b;
  std::memcpy(&b, &depth, 4);
  return (uint64_t(b) << 32) | id;
}

inline void plot(int i, int j, uint64_t key, uint32_t col) {
  const size_t k = size_t(j - fr.ry0) * size_t(fr.W) + size_t(i);
  Px& p = pix.p[k];
  if (key < p.key) p.key = key;
}

// One splat centred at (x, y) (fractional pixels of an eye, of the whole image for equirect and cube), half
// extents hwx, hwy (>= 0.5), clipped to rows [rowLo, rowHi) and, without wrap, to columns [colLo, colHi);
// with wrap, columns are taken modulo W. A pixel is covered when its centre is inside the splat (round: the
// ellipse), and the pixel containing the point always is (so a 1-px splat is exactly that pixel). Rows are
// plotted at row + rowOff: the right ODS eye is splatted in its own rows (y + eyeH in float would round
// differently from y, and IPD 0 would not give identical eyes).
__attribute__((noinline)) void splatBox(float x, float y, float hwx, float hwy, uint64_t key, uint32_t col, int rowLo, int rowHi, int colLo, int colHi, bool wrap,
                                        int i0, int i1, int j0, int j1, int rowOff);

inline int wrapColumn(int i) { return i < 0 ? i + fr.W : i >= fr.W ? i - fr.W : i; }

inline void splat(float x, float y, float hwx, float hwy, uint64_t key, uint32_t col, int rowLo, int rowHi, int colLo, int colHi, bool wrap, int rowOff = 0) {
  int j0 = int(std::floor(y - hwy + 0.5f)), j1 = int(std::floor(y + hwy - 0.5f));
  int i0 = int(std::floor(x - hwx + 0.5f));
  const int i1 = int(std::floor(x + hwx - 0.5f));
  if (i0 == i1 && j0 == j1) {  // the common case: one pixel (the one containing the point)
    if (j0 < rowLo || j0 >= rowHi) return;
    if (wrap) i0 = wrapColumn(i0);
    else if (i0 < colLo || i0 >= colHi) return;
    plot(i0, j0 + rowOff, key, col);
    return;
  }
  if (i1 - i0 <= 2 && j1 - j0 <= 2 && (wrap || (i0 >= colLo && i1 < colHi))) {
    // Splats up to 3 × 3 pixels (diameters up to 2-3 px: 70-85 % of the points of a 4 M-point ODS eye of
    // the demo store): the centre test per pixel, no square root, no call. Measured (that eye, size 1, round,
    // EDL, min of 5 runs, machine load 4.4): draw 0.35 → 0.28-0.30 CPU s.
    const int cx = int(std::floor(x)), cy = int(std::floor(y));
    const float ihx2 = 1.0f / (hwx * hwx), ihy2 = 1.0f / (hwy * hwy);
    if (j0 < rowLo) j0 = rowLo;
    if (j1 >= rowHi) j1 = rowHi - 1;
    for (int j = j0; j <= j1; j++) {
      const float dy = float(j) + 0.5f - y, ry = dy * dy * ihy2;
      for (int i = i0; i <= i1; i++) {
        const float dx = float(i) + 0.5f - x;
        if (!fr.round || dx * dx * ihx2 + ry <= 1.0f || (i == cx && j == cy)) plot(wrap ? wrapColumn(i) : i, j + rowOff, key, col);
      }
    }
    return;
  }
  splatBox(x, y, hwx, hwy, key, col, rowLo, rowHi, colLo, colHi, wrap, i0, i1, j0, j1, rowOff);
}

void splatBox(float x, float y, float hwx, float hwy, uint64_t key, uint32_t col, int rowLo, int rowHi, int colLo, int colHi, bool wrap,
              int i0, int i1, int j0, int j1, int rowOff) {
  if (j0 < rowLo) j0 = rowLo;
  if (j1 >= rowHi) j1 = rowHi - 1;
  if (j0 > j1) return;
  const int W = fr.W;
  if (!wrap) {
    if (i0 < colLo) i0 = colLo;
    if (i1 >= colHi) i1 = colHi - 1;
    if (i0 > i1) return;
  }
  const int cx = int(std::floor(x)), cy = int(std::floor(y));
  const float ihy2 = 1.0f / (hwy * hwy);
  for (int j = j0; j <= j1; j++) {
    int a = i0, b = i1;
    if (fr.round) {
      const float dy = float(j) + 0.5f - y;
      const float rem = 1.0f - dy * dy * ihy2;
      if (rem < 0.0f) {
        a = 1, b = 0;
      } else {
        const float ext = hwx * std::sqrt(rem);
        const int ra = int(std::ceil(x - ext - 0.5f)), rb = int(std::floor(x + ext - 0.5f));
        if (ra > a) a = ra;
        if (rb < b) b = rb;
      }
      if (j == cy && (cx < a || cx > b)) {  // the containing pixel, when the ellipse test missed its centre
        int c = cx;
        if (wrap) c = c < 0 ? c + W : c >= W ? c - W : c;
        if (wrap || (c >= colLo && c < colHi)) plot(c, j + rowOff, key, col);
      }
    }
    if (a > b) continue;
    if (wrap && b - a + 1 >= W) a = 0, b = W - 1;  // a row around the whole image (near the poles)
    if (!wrap) {
      for (int i = a; i <= b; i++) plot(i, j + rowOff, key, col);
    } else if (a >= 0 && b < W) {
      for (int i = a; i <= b; i++) plot(i, j + rowOff, key, col);
    } else {
      for (int i = a; i <= b; i++) plot(i < 0 ? i + W : i >= W ? i - W : i, j + rowOff, key, col);
    }
  }
}

inline float clampSplat(float d) { return d < 1.0f ? 1.0f : d > fr.maxSplat ? fr.maxSplat : d; }

// Pixel column of a maths angle (radians).
inline float columnOf(float alpha) {
  float u = fr.u0 - alpha * INV_2PI_F;
  u -= std::floor(u);
  float x = u * float(fr.W);
  return x >= float(fr.W) ? x - float(fr.W) : x;
}

// Row of an elevation in an eye of rows [top, top + eyeH).
inline float rowOf(float el, int top) {
  float y = (0.5f - el * INV_PI_F) * float(fr.eyeH);
  if (y >= float(fr.eyeH)) y = float(fr.eyeH) - 1e-3f;
  if (y < 0.0f) y = 0.0f;
  return y + float(top);
}

struct Batch {
  const float* pos;
  const uint32_t* col;
  uint32_t n;
  float ox, oy, oz;  // the batch origin relative to the view position
  float K;           // splat diameter (px) · depth
  uint32_t idBase;
  const float* Kp;   // per point K (a batch with spacing codes), else nullptr: K for every point
};


#ifdef __wasm__
// fast_atan2, 4 lanes (the same operations).
SIMD_FN v128_t vatan2(v128_t y, v128_t x) {
  const v128_t ax = wasm_f32x4_abs(x), ay = wasm_f32x4_abs(y), zero = wasm_f32x4_splat(0.0f);
  const v128_t xg = wasm_f32x4_gt(ax, ay);
  const v128_t mx = wasm_v128_bitselect(ax, ay, xg), mn = wasm_v128_bitselect(ay, ax, xg);
  const v128_t red = wasm_f32x4_gt(mn, wasm_f32x4_mul(wasm_f32x4_splat(0.414213562373095f), mx));
  const v128_t t = wasm_f32x4_div(wasm_v128_bitselect(wasm_f32x4_sub(mn, mx), mn, red), wasm_v128_bitselect(wasm_f32x4_add(mn, mx), mx, red));
  const v128_t z = wasm_f32x4_mul(t, t);
  v128_t r = wasm_f32x4_sub(wasm_f32x4_mul(wasm_f32x4_splat(8.05374449538e-2f), z), wasm_f32x4_splat(1.38776856032e-1f));
  r = wasm_f32x4_add(wasm_f32x4_mul(r, z), wasm_f32x4_splat(1.99777106478e-1f));
  r = wasm_f32x4_sub(wasm_f32x4_mul(r, z), wasm_f32x4_splat(3.33329491539e-1f));
  r = wasm_f32x4_add(wasm_f32x4_mul(wasm_f32x4_mul(r, z), t), t);
  r = wasm_f32x4_add(r, wasm_v128_and(red, wasm_f32x4_splat(QUARTER_PI_F)));
  r = wasm_v128_bitselect(wasm_f32x4_sub(wasm_f32x4_splat(HALF_PI_F), r), r, wasm_f32x4_gt(ay, ax));
  r = wasm_v128_bitselect(wasm_f32x4_sub(wasm_f32x4_splat(PI_F), r), r, wasm_f32x4_lt(x, zero));
  r = wasm_v128_bitselect(wasm_f32x4_neg(r), r, wasm_f32x4_lt(y, zero));
  return wasm_v128_andnot(r, wasm_f32x4_eq(mx, zero));
}

SIMD_FN v128_t vcolumnOf(v128_t alpha) {
  const v128_t Wf = wasm_f32x4_splat(float(fr.W));
  v128_t u = wasm_f32x4_sub(wasm_f32x4_splat(fr.u0), wasm_f32x4_mul(alpha, wasm_f32x4_splat(INV_2PI_F)));
  u = wasm_f32x4_sub(u, wasm_f32x4_floor(u));
  const v128_t x = wasm_f32x4_mul(u, Wf);
  return wasm_v128_bitselect(wasm_f32x4_sub(x, Wf), x, wasm_f32x4_ge(x, Wf));
}

SIMD_FN v128_t vrowOf(v128_t el) {
  const v128_t eh = wasm_f32x4_splat(float(fr.eyeH));
  v128_t y = wasm_f32x4_mul(wasm_f32x4_sub(wasm_f32x4_splat(0.5f), wasm_f32x4_mul(el, wasm_f32x4_splat(INV_PI_F))), eh);
  y = wasm_v128_bitselect(wasm_f32x4_splat(float(fr.eyeH) - 1e-3f), y, wasm_f32x4_ge(y, eh));
  return wasm_v128_andnot(y, wasm_f32x4_lt(y, wasm_f32x4_splat(0.0f)));  // y < 0 → 0
}

SIMD_FN v128_t vclampSplat(v128_t d) {
  const v128_t one = wasm_f32x4_splat(1.0f), mx = wasm_f32x4_splat(fr.maxSplat);
  return wasm_v128_bitselect(one, wasm_v128_bitselect(mx, d, wasm_f32x4_gt(d, mx)), wasm_f32x4_lt(d, one));
}

// x, y, z of points i..i+3 (interleaved) as three vectors, plus the batch offset.
SIMD_FN void load3(const Batch& b, uint32_t i, v128_t& X, v128_t& Y, v128_t& Z) {
  const v128_t a = wasm_v128_load(b.pos + 3 * i), c = wasm_v128_load(b.pos + 3 * i + 4), d = wasm_v128_load(b.pos + 3 * i + 8);
  X = wasm_i32x4_shuffle(wasm_i32x4_shuffle(a, c, 0, 3, 6, 5), d, 0, 1, 2, 5);
  Y = wasm_i32x4_shuffle(wasm_i32x4_shuffle(a, c, 1, 4, 7, 0), d, 0, 1, 2, 6);
  Z = wasm_i32x4_shuffle(wasm_i32x4_shuffle(a, c, 2, 5, 0, 0), d, 0, 1, 4, 7);
  X = wasm_f32x4_add(X, wasm_f32x4_splat(b.ox));
  Y = wasm_f32x4_add(Y, wasm_f32x4_splat(b.oy));
  Z = wasm_f32x4_add(Z, wasm_f32x4_splat(b.oz));
}

// The projection of 4 points at a time, the splats per lane; returns where the scalar loop goes on.
// Measured (3 M points, one ODS eye): the projection was 60 % of the draw before.
__attribute__((target("simd128"))) uint32_t drawOds4(const Batch& b, bool left, bool right, int lLo, int lHi, int rLo, int rHi) {
  const float r = fr.r;
  const int eh = fr.eyeH;
  const v128_t R = wasm_f32x4_splat(r), R2 = wasm_f32x4_splat(r * r), K = wasm_f32x4_splat(b.K), half = wasm_f32x4_splat(0.5f);
  const v128_t W2 = wasm_f32x4_splat(0.5f * float(fr.W));
  // Row bands of each eye in eye-row coordinates (the scalar tests below, as vectors).
  const v128_t lLo4 = wasm_f32x4_splat(float(lLo)), lHi4 = wasm_f32x4_splat(float(lHi));
  const v128_t rLo4 = wasm_f32x4_splat(float(rLo - eh)), rHi4 = wasm_f32x4_splat(float(rHi - eh));
  alignas(16) float xl[4], xr[4], yy[4], dd[4], hh[4], hx[4];
  alignas(16) uint32_t ok[4];
  uint32_t i = 0;
  for (; i + 4 <= b.n; i += 4) {
    const v128_t cols = wasm_v128_load(b.col + i);
    const v128_t visible = wasm_i32x4_ne(wasm_u32x4_shr(cols, 24), wasm_i32x4_splat(0));
    if (!wasm_v128_any_true(visible)) continue;
    v128_t X, Y, Z;
    load3(b, i, X, Y, Z);
    const v128_t d2 = wasm_f32x4_add(wasm_f32x4_mul(X, X), wasm_f32x4_mul(Y, Y));
    const v128_t valid = wasm_v128_and(visible, wasm_f32x4_gt(d2, R2));
    if (!wasm_v128_any_true(valid)) continue;
    const v128_t t2 = wasm_f32x4_sub(d2, R2), t = wasm_f32x4_sqrt(t2);
    const v128_t dep = wasm_f32x4_sqrt(wasm_f32x4_add(t2, wasm_f32x4_mul(Z, Z)));
    const v128_t ok4 = wasm_v128_and(valid, wasm_f32x4_lt(dep, wasm_f32x4_splat(INF_F)));
    const v128_t hw = wasm_f32x4_mul(half, vclampSplat(wasm_f32x4_div(b.Kp ? wasm_v128_load(b.Kp + i) : K, dep)));
    const v128_t row = vrowOf(vatan2(Z, t));
    // A band of rows (a worker's share): no azimuth for 4 points whose splats all miss it.
    const v128_t top = wasm_f32x4_add(wasm_f32x4_add(row, hw), half), bottom = wasm_f32x4_sub(wasm_f32x4_sub(row, hw), half);
    const bool inL = left && wasm_v128_any_true(wasm_v128_and(ok4, wasm_v128_and(wasm_f32x4_ge(top, lLo4), wasm_f32x4_le(bottom, lHi4))));
    const bool inR = right && wasm_v128_any_true(wasm_v128_and(ok4, wasm_v128_and(wasm_f32x4_ge(top, rLo4), wasm_f32x4_le(bottom, rHi4))));
    if (!inL && !inR) continue;
    const v128_t hwx = wasm_f32x4_pmin(wasm_f32x4_div(wasm_f32x4_mul(hw, dep), t), W2);
    if (inL) wasm_v128_store(xl, vcolumnOf(vatan2(wasm_f32x4_sub(wasm_f32x4_mul(Y, t), wasm_f32x4_mul(X, R)), wasm_f32x4_add(wasm_f32x4_mul(X, t), wasm_f32x4_mul(Y, R)))));
    if (inR) wasm_v128_store(xr, vcolumnOf(vatan2(wasm_f32x4_add(wasm_f32x4_mul(Y, t), wasm_f32x4_mul(X, R)), wasm_f32x4_sub(wasm_f32x4_mul(X, t), wasm_f32x4_mul(Y, R)))));
    wasm_v128_store(yy, row), wasm_v128_store(dd, dep), wasm_v128_store(hh, hw), wasm_v128_store(hx, hwx), wasm_v128_store(ok, ok4);
    for (int k = 0; k < 4; k++) {
      if (!ok[k]) continue;
      const float rw = yy[k], w = hh[k];
      const uint64_t key = keyOf(dd[k], b.idBase + i + k + 1);
      const uint32_t c = b.col[i + k];
      if (inL && rw + w + 0.5f >= float(lLo) && rw - w - 0.5f <= float(lHi)) splat(xl[k], rw, hx[k], w, key, c, lLo, lHi, 0, fr.W, true);
      if (inR && rw + w + 0.5f >= float(rLo - eh) && rw - w - 0.5f <= float(rHi - eh))
        splat(xr[k], rw, hx[k], w, key, c, rLo - eh, rHi - eh, 0, fr.W, true, eh);
    }
  }
  return i;
}

__attribute__((target("simd128"))) uint32_t drawEquirect4(const Batch& b) {
  const int rowLo = fr.ry0, rowHi = fr.ry1;
  const v128_t K = wasm_f32x4_splat(b.K), half = wasm_f32x4_splat(0.5f), zero = wasm_f32x4_splat(0.0f);
  const v128_t W2 = wasm_f32x4_splat(0.5f * float(fr.W));
  const v128_t lo4 = wasm_f32x4_splat(float(rowLo)), hi4 = wasm_f32x4_splat(float(rowHi));
  alignas(16) float xx[4], yy[4], dd[4], hh[4], hx[4];
  alignas(16) uint32_t ok[4];
  uint32_t i = 0;
  for (; i + 4 <= b.n; i += 4) {
    const v128_t cols = wasm_v128_load(b.col + i);
    const v128_t visible = wasm_i32x4_ne(wasm_u32x4_shr(cols, 24), wasm_i32x4_splat(0));
    if (!wasm_v128_any_true(visible)) continue;
    v128_t X, Y, Z;
    load3(b, i, X, Y, Z);
    const v128_t d2 = wasm_f32x4_add(wasm_f32x4_mul(X, X), wasm_f32x4_mul(Y, Y));
    const v128_t dep = wasm_f32x4_sqrt(wasm_f32x4_add(d2, wasm_f32x4_mul(Z, Z)));
    const v128_t valid = wasm_v128_and(visible, wasm_v128_and(wasm_f32x4_gt(dep, zero), wasm_f32x4_lt(dep, wasm_f32x4_splat(INF_F))));
    if (!wasm_v128_any_true(valid)) continue;
    const v128_t h = wasm_f32x4_sqrt(d2);
    const v128_t hw = wasm_f32x4_mul(half, vclampSplat(wasm_f32x4_div(b.Kp ? wasm_v128_load(b.Kp + i) : K, dep)));
    const v128_t row = vrowOf(vatan2(Z, h));
    const v128_t top = wasm_f32x4_add(wasm_f32x4_add(row, hw), half), bottom = wasm_f32x4_sub(wasm_f32x4_sub(row, hw), half);
    if (!wasm_v128_any_true(wasm_v128_and(valid, wasm_v128_and(wasm_f32x4_ge(top, lo4), wasm_f32x4_le(bottom, hi4))))) continue;
    v128_t hwx = wasm_v128_bitselect(wasm_f32x4_div(wasm_f32x4_mul(hw, dep), h), W2, wasm_f32x4_gt(h, zero));
    hwx = wasm_f32x4_pmin(hwx, W2);
    wasm_v128_store(xx, vcolumnOf(vatan2(Y, X)));
    wasm_v128_store(yy, row), wasm_v128_store(dd, dep), wasm_v128_store(hh, hw), wasm_v128_store(hx, hwx), wasm_v128_store(ok, valid);
    for (int k = 0; k < 4; k++) {
      if (!ok[k]) continue;
      const float rw = yy[k], w = hh[k];
      if (rw + w + 0.5f < float(rowLo) || rw - w - 0.5f > float(rowHi)) continue;
      splat(xx[k], rw, hx[k], w, keyOf(dd[k], b.idBase + i + k + 1), b.col[i + k], rowLo, rowHi, 0, fr.W, true);
    }
  }
  return i;
}
#endif

void drawEquirect(const Batch& b) {
  const float W2 = 0.5f * float(fr.W);
  const int rowLo = fr.ry0, rowHi = fr.ry1;
  uint32_t i0 = 0;
#ifdef __wasm__
  i0 = drawEquirect4(b);
#endif
  for (uint32_t i = i0; i < b.n; i++) {
    const uint32_t c = b.col[i];
    if ((c >> 24) == 0) continue;
    const float x = b.pos[3 * i] + b.ox, y = b.pos[3 * i + 1] + b.oy, z = b.pos[3 * i + 2] + b.oz;
    const float d2 = x * x + y * y;
    const float dep = std::sqrt(d2 + z * z);
    if (!(dep > 0.0f && dep < INF_F)) continue;  // at the position, or not finite (would trap in int conversions)
    const float h = std::sqrt(d2);
    const float hw = 0.5f * clampSplat((b.Kp ? b.Kp[i] : b.K) / dep);
    const float row = rowOf(fast_atan2(z, h), 0);
    if (row + hw + 0.5f < float(rowLo) || row - hw - 0.5f > float(rowHi)) continue;
    float hwx = h > 0.0f ? hw * dep / h : W2;
    if (hwx > W2) hwx = W2;
    splat(columnOf(fast_atan2(y, x)), row, hwx, hw, keyOf(dep, b.idBase + i + 1), c, rowLo, rowHi, 0, fr.W, true);
  }
}

void drawOds(const Batch& b) {
  const float W2 = 0.5f * float(fr.W), r = fr.r, r2 = r * r;
  const int eh = fr.eyeH;
  // Rows of each eye this call renders.
  const int lLo = fr.ry0, lHi = fr.ry1 < eh ? fr.ry1 : eh;
  const int rLo = fr.ry0 > eh ? fr.ry0 : eh, rHi = fr.ry1;
  const bool left = lLo < lHi, right = rLo < rHi;
  uint32_t i0 = 0;
#ifdef __wasm__
  i0 = drawOds4(b, left, right, lLo, lHi, rLo, rHi);
#endif
  for (uint32_t i = i0; i < b.n; i++) {
    const uint32_t c = b.col[i];
    if ((c >> 24) == 0) continue;
    const float x = b.pos[3 * i] + b.ox, y = b.pos[3 * i + 1] + b.oy, z = b.pos[3 * i + 2] + b.oz;
    const float d2 = x * x + y * y;
    if (!(d2 > r2)) continue;
    const float t2 = d2 - r2, t = std::sqrt(t2);
    const float dep = std::sqrt(t2 + z * z);
    if (!(dep < INF_F)) continue;
    const float hw = 0.5f * clampSplat((b.Kp ? b.Kp[i] : b.K) / dep);
    const float row = rowOf(fast_atan2(z, t), 0);  // row within an eye
    float hwx = hw * dep / t;
    if (hwx > W2) hwx = W2;
    const uint64_t key = keyOf(dep, b.idBase + i + 1);
    // The tangent rays: P.xy turned by ∓γ (cos γ = t/d, sin γ = r/d; atan2 ignores the common 1/d).
    if (left && row + hw + 0.5f >= float(lLo) && row - hw - 0.5f <= float(lHi))
      splat(columnOf(fast_atan2(y * t - x * r, x * t + y * r)), row, hwx, hw, key, c, lLo, lHi, 0, fr.W, true);
    if (right && row + hw + 0.5f >= float(rLo - eh) && row - hw - 0.5f <= float(rHi - eh))
      splat(columnOf(fast_atan2(y * t + x * r, x * t - y * r)), row, hwx, hw, key, c, rLo - eh, rHi - eh, 0, fr.W, true, eh);
  }
}

// Cube face of a direction: (X, Y, Z) in the face's (right, up, look) axes, the face index
// (front, right, back, left, up, down; ties: the first).
inline int cubeFace(float x, float y, float z, float& X, float& Y, float& Z) {
  const float Lf = x * fr.fx + y * fr.fy, Lr = x * fr.rx + y * fr.ry, Lu = z;
  int f = 0;
  float best = Lf;
  if (Lr > best) best = Lr, f = 1;
  if (-Lf > best) best = -Lf, f = 2;
  if (-Lr > best) best = -Lr, f = 3;
  if (Lu > best) best = Lu, f = 4;
  if (-Lu > best) best = -Lu, f = 5;
  switch (f) {
    case 0: X = Lr, Y = Lu; break;
    case 1: X = -Lf, Y = Lu; break;
    case 2: X = -Lr, Y = Lu; break;
    case 3: X = Lf, Y = Lu; break;
    case 4: X = Lr, Y = -Lf; break;
    default: X = Lr, Y = Lf; break;
  }
  Z = best;
  return f;
}

constexpr int FACE_COL[6] = {0, 1, 2, 0, 1, 2}, FACE_ROW[6] = {0, 0, 0, 1, 1, 1};

inline bool cubeHit(float x, float y, float z, float& fx, float& fy, float& Z, int& f) {
  float X, Y;
  f = cubeFace(x, y, z, X, Y, Z);
  if (!(Z > 0.0f)) return false;
  const float F = float(fr.F), iz = 1.0f / Z;
  fx = (X * iz + 1.0f) * 0.5f * F;
  fy = (1.0f - Y * iz) * 0.5f * F;
  const float lim = F - 1e-3f;
  fx = fx < 0.0f ? 0.0f : fx > lim ? lim : fx;
  fy = fy < 0.0f ? 0.0f : fy > lim ? lim : fy;
  fx += float(FACE_COL[f] * fr.F);
  fy += float(FACE_ROW[f] * fr.F);
  return true;
}

void drawCube(const Batch& b) {
  const int F = fr.F;
  for (uint32_t i = 0; i < b.n; i++) {
    const uint32_t c = b.col[i];
    if ((c >> 24) == 0) continue;
    const float x = b.pos[3 * i] + b.ox, y = b.pos[3 * i + 1] + b.oy, z = b.pos[3 * i + 2] + b.oz;
    const float dep = std::sqrt(x * x + y * y + z * z);
    if (!(dep < INF_F)) continue;  // not finite
    float px, py, Z;
    int f;
    if (!cubeHit(x, y, z, px, py, Z, f)) continue;
    const int top = FACE_ROW[f] * F;
    const int rowLo = fr.ry0 > top ? fr.ry0 : top, rowHi = fr.ry1 < top + F ? fr.ry1 : top + F;
    if (rowLo >= rowHi) continue;
    // Perspective face: a splat covers the same world size at any place of the face when measured
    // against the depth along the face's look axis (what GL point sizes do).
    const float hw = 0.5f * clampSplat((b.Kp ? b.Kp[i] : b.K) / Z);
    if (py + hw + 0.5f < float(rowLo) || py - hw - 0.5f > float(rowHi)) continue;
    const int left = FACE_COL[f] * F;
    splat(px, py, hw, hw, keyOf(dep, b.idBase + i + 1), c, rowLo, rowHi, left, left + F, false);
  }
}

// EDL neighbour offsets: the shader samples at the pixel centre + (cos a, sin a)·radius·texel for
// a = i·0.785398, nearest filtering: pixel x + floor(0.5 + cos a · radius). (GL's v axis points up,
// ours down; the 8 directions are symmetric, so the set is the same.)
int edlDx[8], edlDy[8], edlMargin = 0;

void edlOffsets() {
  edlMargin = 0;
  for (int i = 0; i < 8; i++) {
    const double a = double(i) * 0.785398;
    edlDx[i] = int(std::floor(0.5 + std::cos(a) * double(fr.radius)));
    edlDy[i] = int(std::floor(0.5 + std::sin(a) * double(fr.radius)));
    const int m = std::abs(edlDy[i]);
    if (m > edlMargin) edlMargin = m;
  }
}

// exp(v) for v <= 0 (EDL shade): 2^(v·log2 e) by exponent bits and the degree-5 Taylor polynomial of
// 2^f on [0, 1). Measured (as above): max relative error 8.7e-5, 0.02 of a colour step at 255.
inline float fast_exp_neg(float v) {
  float t = v * 1.44269504088896f;
  if (t < -126.0f) return 0.0f;
  const float fl = std::floor(t), f = t - fl;
  const float p = 1.0f + f * (0.693147182f + f * (0.240226507f + f * (0.0555041087f + f * (0.00961812911f + f * 0.00133335581f))));
  const uint32_t bits = uint32_t(int32_t(fl) + 127) << 23;
  float sc;
  std::memcpy(&sc, &bits, 4);
  return p * sc;
}

inline void shadeOut(uint8_t* o, const uint8_t* rgb, float shade) {
  o[0] = uint8_t(float(rgb[0]) * shade + 0.5f);
  o[1] = uint8_t(float(rgb[1]) * shade + 0.5f);
  o[2] = uint8_t(float(rgb[2]) * shade + 0.5f);
}

// Log depth of an empty pixel in the EDL pass: larger than any depth's, so that for a drawn centre
// max(0, c − n) is 0 for it without a test (the shader skips empty neighbours; same result).
constexpr float EMPTY_LOG = 1e30f;


#ifdef __wasm__
// EDL 4 pixels at a time (see SIMD_FN).

SIMD_FN v128_t vlog2(v128_t v) {
  const v128_t b = v;
  v128_t e = wasm_i32x4_sub(wasm_v128_and(wasm_u32x4_shr(b, 23), wasm_i32x4_splat(0xff)), wasm_i32x4_splat(127));
  v128_t m = wasm_v128_or(wasm_v128_and(b, wasm_i32x4_splat(0x007fffff)), wasm_i32x4_splat(0x3f800000));
  const v128_t adj = wasm_f32x4_gt(m, wasm_f32x4_splat(1.41421356f));
  m = wasm_v128_bitselect(wasm_f32x4_mul(m, wasm_f32x4_splat(0.5f)), m, adj);
  e = wasm_i32x4_sub(e, adj);  // adj lanes are −1
  const v128_t one = wasm_f32x4_splat(1.0f);
  const v128_t s = wasm_f32x4_div(wasm_f32x4_sub(m, one), wasm_f32x4_add(m, one)), s2 = wasm_f32x4_mul(s, s);
  v128_t p = wasm_f32x4_add(wasm_f32x4_splat(0.142857143f), wasm_f32x4_mul(s2, wasm_f32x4_splat(0.111111111f)));
  p = wasm_f32x4_add(wasm_f32x4_splat(0.2f), wasm_f32x4_mul(s2, p));
  p = wasm_f32x4_add(wasm_f32x4_splat(0.333333333f), wasm_f32x4_mul(s2, p));
  p = wasm_f32x4_add(one, wasm_f32x4_mul(s2, p));
  const v128_t ln = wasm_f32x4_mul(wasm_f32x4_mul(wasm_f32x4_splat(2.0f), s), p);
  return wasm_f32x4_add(wasm_f32x4_convert_i32x4(e), wasm_f32x4_mul(ln, wasm_f32x4_splat(1.44269504088896f)));
}

SIMD_FN v128_t vexp_neg(v128_t v) {
  const v128_t t0 = wasm_f32x4_mul(v, wasm_f32x4_splat(1.44269504088896f));
  const v128_t under = wasm_f32x4_lt(t0, wasm_f32x4_splat(-126.0f));
  const v128_t t = wasm_f32x4_pmax(t0, wasm_f32x4_splat(-126.0f));
  const v128_t fl = wasm_f32x4_floor(t), f = wasm_f32x4_sub(t, fl);
  v128_t p = wasm_f32x4_add(wasm_f32x4_splat(0.00961812911f), wasm_f32x4_mul(f, wasm_f32x4_splat(0.00133335581f)));
  p = wasm_f32x4_add(wasm_f32x4_splat(0.0555041087f), wasm_f32x4_mul(f, p));
  p = wasm_f32x4_add(wasm_f32x4_splat(0.240226507f), wasm_f32x4_mul(f, p));
  p = wasm_f32x4_add(wasm_f32x4_splat(0.693147182f), wasm_f32x4_mul(f, p));
  p = wasm_f32x4_add(wasm_f32x4_splat(1.0f), wasm_f32x4_mul(f, p));
  const v128_t sc = wasm_i32x4_shl(wasm_i32x4_add(wasm_i32x4_trunc_sat_f32x4(fl), wasm_i32x4_splat(127)), 23);
  return wasm_v128_andnot(wasm_f32x4_mul(p, sc), under);
}

// Lanes of 4 consecutive pixels: key high words (depth bits), key low words (ids).
SIMD_FN void keys4(const Px* p, v128_t& hi, v128_t& lo) {
  const v128_t a = wasm_v128_load(p), b = wasm_v128_load(p + 2);
  lo = wasm_i32x4_shuffle(a, b, 0, 2, 4, 6);
  hi = wasm_i32x4_shuffle(a, b, 1, 3, 5, 7);
}

__attribute__((target("simd128"))) size_t logRun4(const Px* src, float* dst, size_t n) {
  size_t k = 0;
  const v128_t emptyHi = wasm_i32x4_splat(-1), floor4 = wasm_f32x4_splat(1e-4f), emptyLog = wasm_f32x4_splat(EMPTY_LOG);
  for (; k + 4 <= n; k += 4) {
    v128_t hi, lo;
    keys4(src + k, hi, lo);
    const v128_t l = wasm_f32x4_pmax(vlog2(hi), floor4);  // = l < 1e-4 ? 1e-4 : l
    wasm_v128_store(dst + k, wasm_v128_bitselect(emptyLog, l, wasm_i32x4_eq(hi, emptyHi)));
  }
  return k;
}

struct EdlRow {
  const float* crow;
  const float* const* nrow;
  const Px* prow;
  uint8_t* color;
  float* depth;
  uint32_t* id;
  float gain;
  const uint8_t* bg;
};

// Inner pixels [a, b) of a row, 4 at a time; returns where the scalar loop goes on.
__attribute__((target("simd128"))) int edlRun4(const EdlRow& r, int a, int b) {
  const v128_t zero = wasm_f32x4_splat(0.0f), hundred = wasm_f32x4_splat(100.0f), emptyLog = wasm_f32x4_splat(EMPTY_LOG);
  const v128_t gain = wasm_f32x4_splat(r.gain), half = wasm_f32x4_splat(0.5f), ff = wasm_i32x4_splat(0xff);
  const v128_t bg = wasm_i32x4_splat(int32_t(uint32_t(r.bg[0]) | uint32_t(r.bg[1]) << 8 | uint32_t(r.bg[2]) << 16));
  const float* n[8];
  for (int i = 0; i < 8; i++) n[i] = r.nrow[i] + edlDx[i];
  int x = a;
  for (; x + 4 <= b; x += 4) {
    const v128_t c = wasm_v128_load(r.crow + x);
    v128_t sumA = zero, sumB = zero;
    for (int i = 0; i < 8; i++) {
      const v128_t v = wasm_v128_load(n[i] + x);
      sumA = wasm_f32x4_add(sumA, wasm_v128_and(wasm_f32x4_sub(c, v), wasm_f32x4_gt(wasm_f32x4_sub(c, v), zero)));
      sumB = wasm_f32x4_add(sumB, wasm_v128_and(hundred, wasm_f32x4_ne(v, emptyLog)));
    }
    const v128_t empty = wasm_f32x4_eq(c, emptyLog);
    const v128_t sum = wasm_v128_bitselect(sumB, sumA, empty);
    const v128_t shade = vexp_neg(wasm_f32x4_mul(wasm_f32x4_neg(sum), gain));
    v128_t hi, lo;
    keys4(r.prow + x, hi, lo);
    const Px* q = r.prow + x;
    const v128_t col = wasm_i32x4_make(int32_t(colourOf(q[0].key)), int32_t(colourOf(q[1].key)), int32_t(colourOf(q[2].key)), int32_t(colourOf(q[3].key)));
    const v128_t rgb = wasm_v128_bitselect(bg, col, empty);
    const v128_t cr = wasm_i32x4_trunc_sat_f32x4(wasm_f32x4_add(wasm_f32x4_mul(wasm_f32x4_convert_i32x4(wasm_v128_and(rgb, ff)), shade), half));
    const v128_t cg = wasm_i32x4_trunc_sat_f32x4(wasm_f32x4_add(wasm_f32x4_mul(wasm_f32x4_convert_i32x4(wasm_v128_and(wasm_u32x4_shr(rgb, 8), ff)), shade), half));
    const v128_t cb = wasm_i32x4_trunc_sat_f32x4(wasm_f32x4_add(wasm_f32x4_mul(wasm_f32x4_convert_i32x4(wasm_v128_and(wasm_u32x4_shr(rgb, 16), ff)), shade), half));
    const v128_t packed = wasm_v128_or(cr, wasm_v128_or(wasm_i32x4_shl(cg, 8), wasm_i32x4_shl(cb, 16)));
    const v128_t bytes = wasm_i8x16_shuffle(packed, packed, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 0, 0, 0, 0);
    uint8_t* o = r.color + 3 * x;
    wasm_v128_store64_lane(o, bytes, 0);
    wasm_v128_store32_lane(o + 8, bytes, 2);
    wasm_v128_store(r.depth + x, wasm_v128_andnot(hi, empty));
    wasm_v128_store(r.id + x, wasm_v128_andnot(lo, empty));
  }
  return x;
}
#endif

uint32_t edlFinish() {
  const int W = fr.W;
  // Log depth (the shader's logDepth: max(log2(depth), 1e-4); empty: EMPTY_LOG) of the rows in reach,
  // in a ring of 2·margin + 1 rows filled just ahead of the row being shaded: the rows it reads stay in
  // the cache, and the pixels are read from memory once (3.8 MP, loaded machine: finish with EDL
  // 38 ms against 39-52 ms with a full-size log buffer, and 15 MB less).
  const int R = 2 * edlMargin + 1;
  if (!logd.ensure(size_t(W) * size_t(R))) return ERR_OOM;
  auto ringRow = [&](int yy) { return logd.p + size_t((yy - fr.ry0) % R) * W; };
  int next = fr.ry0;  // the next rendered row without its log depth
  auto fillTo = [&](int last) {
    for (; next <= last; next++) {
      const Px* src = pix.p + size_t(next - fr.ry0) * W;
      float* dst = ringRow(next);
      size_t k = 0;
#ifdef __wasm__
      k = logRun4(src, dst, size_t(W));
#endif
      for (; k < size_t(W); k++) {
        const uint64_t key = src[k].key;
        const float l = fast_log2(depthOf(key));
        dst[k] = key == EMPTY ? EMPTY_LOG : l > 1e-4f ? l : 1e-4f;
      }
    }
  };
  // Neighbour columns per offset for the border columns: wrap (equirect, ods) or clamp inside the
  // cube face. Columns [mx, W − mx) of an equirect row (of a face: its interior) read x + dx directly.
  static Grow<int32_t> ncol;
  if (!ncol.ensure(size_t(W) * 8)) return ERR_OOM;
  int mx = 0;
  for (int i = 0; i < 8; i++) {
    if (std::abs(edlDx[i]) > mx) mx = std::abs(edlDx[i]);
    int32_t* nc = ncol.p + size_t(i) * W;
    for (int x = 0; x < W; x++) {
      int v = x + edlDx[i];
      if (fr.proj == CUBE) {
        const int lo = x / fr.F * fr.F, hi = lo + fr.F - 1;
        v = v < lo ? lo : v > hi ? hi : v;
      } else {
        v = ((v % W) + W) % W;
      }
      nc[x] = v;
    }
  }
  const int cell = fr.proj == CUBE ? fr.F : W;  // columns of one face / the whole row
  // Rows clamp inside the image (equirect), the eye (ods) or the face row (cube): never across.
  const int band = fr.proj == ODS ? fr.eyeH : fr.proj == CUBE ? fr.F : fr.H;
  const float gain = 300.0f * fr.strength / 8.0f;
  uint8_t bg[3] = {fr.bg[0], fr.bg[1], fr.bg[2]};
  for (int y = fr.y0; y < fr.y1; y++) {
    // Rows in reach of y are within [y − margin, y + margin] ∩ rendered rows: the ring holds them.
    fillTo(y + edlMargin < fr.ry1 - 1 ? y + edlMargin : fr.ry1 - 1);
    const int lo = y / band * band, hi = lo + band - 1;
    const float* nrow[8];
    for (int i = 0; i < 8; i++) {
      int v = y + edlDy[i];
      v = v < lo ? lo : v > hi ? hi : v;
      nrow[i] = ringRow(v);
    }
    const float* crow = ringRow(y);
    const size_t ob = size_t(y - fr.y0) * W;
    const Px* prow = pix.p + size_t(y - fr.ry0) * W;
    // One pixel; `inner`: its neighbours are x + dx (no wrap, no face edge within reach).
    auto pixel = [&](int x, auto innerTag) {
      constexpr bool inner = decltype(innerTag)::value;
      const float c = crow[x];
      float sum = 0.0f;
      if (c != EMPTY_LOG) {
        for (int i = 0; i < 8; i++) {
          const float d = c - nrow[i][inner ? x + edlDx[i] : ncol.p[size_t(i) * W + x]];
          sum += d > 0.0f ? d : 0.0f;
        }
      } else {
        // An empty centre: 100 per drawn neighbour (the shader's outline of the background).
        for (int i = 0; i < 8; i++) sum += nrow[i][inner ? x + edlDx[i] : ncol.p[size_t(i) * W + x]] != EMPTY_LOG ? 100.0f : 0.0f;
      }
      const float shade = fast_exp_neg(-sum * gain);  // exactly 1 for sum 0
      const Px& p = prow[x];
      uint8_t* o = outColor.p + 3 * (ob + x);
      if (c == EMPTY_LOG) {
        shadeOut(o, bg, shade);
        outDepth.p[ob + x] = 0.0f, outId.p[ob + x] = 0;
      } else {
        const uint32_t pc = colourOf(p.key);
        const uint8_t rgb[3] = {uint8_t(pc), uint8_t(pc >> 8), uint8_t(pc >> 16)};
        shadeOut(o, rgb, shade);
        outDepth.p[ob + x] = depthOf(p.key), outId.p[ob + x] = uint32_t(p.key);
      }
    };
    for (int s0 = 0; s0 < W; s0 += cell) {
      const int a = s0 + mx < s0 + cell ? s0 + mx : s0 + cell, b = s0 + cell - mx > a ? s0 + cell - mx : a;
      for (int x = s0; x < a; x++) pixel(x, std::false_type{});
      int x = a;
#ifdef __wasm__
      const EdlRow row{crow, nrow, prow, outColor.p + 3 * ob, outDepth.p + ob, outId.p + ob, gain, bg};
      x = edlRun4(row, a, b);
#endif
      for (; x < b; x++) pixel(x, std::true_type{});
      for (int x = b; x < s0 + cell; x++) pixel(x, std::false_type{});
    }
  }
  return OK;
}

}  // namespace

// projection: 0 equirect, 1 cube, 2 ods. heading: degrees clockwise from +y. y0..y1: region rows.
// shape: 0 square, 1 round. edl: 0 off, 1 on. Returns 0, 1 (bad arguments), 2 (out of memory).
KEXPORT uint32_t raster_begin(uint32_t projection, uint32_t W, uint32_t H, double px, double py, double pz, double heading, double ipd,
                              uint32_t y0, uint32_t y1, uint32_t bgRgb, uint32_t shape, double size, double maxSplat, uint32_t edl,
                              double strength, double radius) {
  fr.begun = false;
  if (projection > 2 || W == 0 || H == 0 || W > 65536 || H > 65536 || y0 >= y1 || y1 > H) return ERR_ARGS;
  if (projection == ODS && (H % 2) != 0) return ERR_ARGS;
  if (projection == CUBE && (W % 3 != 0 || W / 3 * 2 != H)) return ERR_ARGS;
  if (!(size > 0) || !(maxSplat >= 1 && maxSplat <= MAX_SPLAT) || !std::isfinite(heading) || !(ipd >= 0)) return ERR_ARGS;
  if (edl && (!(strength >= 0) || !(radius >= 0) || radius > 64)) return ERR_ARGS;
  fr.proj = int(projection);
  fr.W = int(W), fr.H = int(H);
  fr.px = px, fr.py = py, fr.pz = pz;
  const double PI = 3.141592653589793;
  const double h = heading * PI / 180.0;
  double u0 = 0.75 - heading / 360.0;  // maths angle 0 (east) is compass 90°: (90 − heading)/360 + 0.5
  u0 -= std::floor(u0);
  fr.u0 = float(u0);
  fr.fx = float(std::sin(h)), fr.fy = float(std::cos(h));
  fr.rx = float(std::cos(h)), fr.ry = float(-std::sin(h));
  fr.r = projection == ODS ? float(ipd / 2) : 0.0f;
  fr.eyeH = projection == ODS ? int(H / 2) : int(H);
  fr.F = projection == CUBE ? int(W / 3) : 0;
  fr.pixelAngle = projection == CUBE ? float(2.0 / double(fr.F))
                                     : float(std::fmin(2 * PI / double(W), PI / double(fr.eyeH)));
  fr.round = shape != 0;
  fr.size = float(size), fr.maxSplat = float(maxSplat);
  fr.edl = edl != 0;
  fr.strength = float(strength), fr.radius = float(radius);
  fr.bg[0] = uint8_t(bgRgb >> 16), fr.bg[1] = uint8_t(bgRgb >> 8), fr.bg[2] = uint8_t(bgRgb);
  fr.y0 = int(y0), fr.y1 = int(y1);
  edlMargin = 0;
  if (fr.edl) edlOffsets();
  fr.ry0 = fr.y0 - edlMargin < 0 ? 0 : fr.y0 - edlMargin;
  fr.ry1 = fr.y1 + edlMargin > fr.H ? fr.H : fr.y1 + edlMargin;
  const size_t n = size_t(fr.W) * size_t(fr.ry1 - fr.ry0);
  if (!pix.ensure(n)) return ERR_OOM;
  for (size_t k = 0; k < n; k++) pix.p[k] = Px{EMPTY};
  fr.begun = true;
  return OK;
}

// A scratch area for n points: 3n float32 positions, then n uint32 RGBA8 colours, then n spacing codes
// (uint8) and a table of up to 256 float32 spacings. Grows, never shrinks (no malloc churn per batch).
// Returns its address (0: out of memory).
KEXPORT uint8_t* raster_scratch(uint32_t n) {
  if (!scratch.ensure(size_t(n) * 17 + 16 + 4 * 256 + 16)) return nullptr;
  return scratch.p;
}

Grow<float> pointK;  // per point K of a batch with spacing codes

// Splats n points: xyz float32 (relative to the origin ox, oy, oz, real coordinates), RGBA8 colours
// (alpha 0: not drawn), ids idBase + i + 1. spacing: the node's point spacing (metres). codes (or null):
// point i's splat is sized from table[codes[i]] instead (codes < tableLen <= 256): the engine gives a
// node's points the spacing of the finest drawn level where they are (a node drawn with its children
// is as dense there as the children: sized from its own spacing, its splats were 2-4x too wide).
KEXPORT uint32_t raster_draw(const float* pos, const uint32_t* colors, uint32_t n, double ox, double oy, double oz, double spacing, uint32_t idBase,
                             const uint8_t* codes, const float* table, uint32_t tableLen) {
  if (!fr.begun) return ERR_ARGS;
  if (!(spacing >= 0)) return ERR_ARGS;
  const double k = double(fr.size) / double(fr.pixelAngle);
  Batch b{pos, colors, n, float(ox - fr.px), float(oy - fr.py), float(oz - fr.pz), float(k * spacing), idBase, nullptr};
  if (uint64_t(idBase) + n + 1 > 0xffffffffull) return ERR_ARGS;
  if (!colById.ensure(size_t(idBase) + n + 1)) return ERR_OOM;
  std::memcpy(colById.p + size_t(idBase) + 1, colors, size_t(n) * 4);
  if (codes) {
    if (tableLen == 0 || tableLen > 256) return ERR_ARGS;
    float kt[256];
    for (uint32_t j = 0; j < tableLen; j++) {
      if (!(table[j] >= 0.0f)) return ERR_ARGS;
      kt[j] = float(k * double(table[j]));
    }
    for (uint32_t j = tableLen; j < 256; j++) kt[j] = b.K;  // codes past the table: the node's own spacing
    if (!pointK.ensure(size_t(n) + 4)) return ERR_OOM;
    for (uint32_t i = 0; i < n; i++) pointK.p[i] = kt[codes[i]];
    b.Kp = pointK.p;
  }
  switch (fr.proj) {
    case EQUIRECT: drawEquirect(b); break;
    case ODS: drawOds(b); break;
    default: drawCube(b); break;
  }
  return OK;
}

// Tests: the kernel's own projection of n points (same maths as raster_draw), 8 floats per point:
// x, y, depth of the first entry (mono or left eye), then x, y, depth of the right eye (ods),
// then the splat half-width in x and y (px); NaN where a point is not drawable.
KEXPORT uint32_t raster_project(const float* pos, uint32_t n, double ox, double oy, double oz, double spacing, float* out) {
  if (!fr.begun) return ERR_ARGS;
  const float bx = float(ox - fr.px), by = float(oy - fr.py), bz = float(oz - fr.pz);
  const float K = float(double(fr.size) * spacing / double(fr.pixelAngle)), W2 = 0.5f * float(fr.W);
  for (uint32_t i = 0; i < n; i++) {
    float* o = out + 8 * size_t(i);
    for (int k = 0; k < 8; k++) o[k] = NAN;
    const float x = pos[3 * i] + bx, y = pos[3 * i + 1] + by, z = pos[3 * i + 2] + bz;
    const float d2 = x * x + y * y;
    if (fr.proj == EQUIRECT) {
      const float dep = std::sqrt(d2 + z * z), h = std::sqrt(d2);
      if (!(dep > 0.0f)) continue;
      const float hw = 0.5f * clampSplat(K / dep);
      float hwx = h > 0.0f ? hw * dep / h : W2;
      o[0] = columnOf(fast_atan2(y, x)), o[1] = rowOf(fast_atan2(z, h), 0), o[2] = dep;
      o[6] = hwx > W2 ? W2 : hwx, o[7] = hw;
    } else if (fr.proj == ODS) {
      const float r = fr.r;
      if (!(d2 > r * r)) continue;
      const float t2 = d2 - r * r, t = std::sqrt(t2), dep = std::sqrt(t2 + z * z);
      const float row = rowOf(fast_atan2(z, t), 0), hw = 0.5f * clampSplat(K / dep);
      const float hwx = hw * dep / t;
      o[0] = columnOf(fast_atan2(y * t - x * r, x * t + y * r)), o[1] = row, o[2] = dep;
      o[3] = columnOf(fast_atan2(y * t + x * r, x * t - y * r)), o[4] = row + float(fr.eyeH), o[5] = dep;
      o[6] = hwx > W2 ? W2 : hwx, o[7] = hw;
    } else {
      float px, py, Z;
      int f;
      if (!cubeHit(x, y, z, px, py, Z, f)) continue;
      o[0] = px, o[1] = py, o[2] = std::sqrt(d2 + z * z);
      o[6] = o[7] = 0.5f * clampSplat(K / Z);
    }
  }
  return OK;
}

// EDL (when asked) and the region's outputs. Returns 0, 1 (no frame), 2 (out of memory).
KEXPORT uint32_t raster_finish() {
  if (!fr.begun) return ERR_ARGS;
  const int W = fr.W, rows = fr.y1 - fr.y0;
  const size_t n = size_t(W) * size_t(rows);
  if (!outColor.ensure(n * 3) || !outDepth.ensure(n) || !outId.ensure(n)) return ERR_OOM;
  const size_t base = size_t(fr.y0 - fr.ry0) * size_t(W);
  const uint8_t* bg = fr.bg;
  if (!fr.edl) {
    for (size_t k = 0; k < n; k++) {
      const uint64_t key = pix.p[base + k].key;
      uint8_t* c = outColor.p + 3 * k;
      if (key == EMPTY) {
        c[0] = bg[0], c[1] = bg[1], c[2] = bg[2];
        outDepth.p[k] = 0.0f, outId.p[k] = 0;
      } else {
        const uint32_t col = colourOf(key);
        c[0] = uint8_t(col), c[1] = uint8_t(col >> 8), c[2] = uint8_t(col >> 16);
        outDepth.p[k] = depthOf(key), outId.p[k] = uint32_t(key);
      }
    }
    fr.begun = false;
    return OK;
  }
  const uint32_t rc = edlFinish();
  fr.begun = false;
  return rc;
}

// The last finish's outputs: 0 colour RGB8, 1 depth float32, 2 id uint32 (W × region rows each).
KEXPORT void* raster_out(uint32_t which) {
  return which == 0 ? static_cast<void*>(outColor.p) : which == 1 ? static_cast<void*>(outDepth.p) : static_cast<void*>(outId.p);
}
