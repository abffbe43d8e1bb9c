// Vantage change-detection kernels (standalone wasm, C ABI): M3C2 of one tile's
// core points and exact nearest neighbours (C2C), the hot loops of the
// pipeline nodes filters.m3c2 and filters.c2c.
//
// The TypeScript of packages/change is the reference (validated against
// CloudCompare and PDAL); this is a line-by-line port of it (grid.ts,
// normals.ts, m3c2.ts): the same column grid (cells by counting sort, each
// column sorted by z then index), the same loops in the same order, the same
// double arithmetic without reassociation (no -ffast-math) and the same
// fdlibm-derived acos/cos as V8, so the results are bit-identical to it
// (tests/change-kernel.test.ts checks that). Why a port at all: the tile loop
// runs 2-3x faster here than in V8, and it is most of the change plan's time.
//
// All coordinates are interleaved float64 xyz [x0 y0 z0 x1 ...], relative to
// a local origin (the caller's).
// wasm-build: env-imports
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include "buf.h"

#define KEXPORT extern "C" __attribute__((visibility("default")))

KEXPORT uint32_t kernel_version() { return 1; }

namespace {

constexpr uint32_t OK = 0, ERR_ARGS = 1, ERR_OOM = 2, ERR_NONFINITE = 3;
constexpr double DNAN = std::numeric_limits<double>::quiet_NaN();
constexpr double DINF = std::numeric_limits<double>::infinity();
// Most cells a grid may have (grid.ts MAX_CELLS).
constexpr double MAX_CELLS = double(1 << 26);
constexpr double PI = 3.141592653589793;
constexpr double SQRT1_2 = 0.7071067811865476;

// The JS engine's Math.cos (an import the loader provides): V8's cos is not musl's (1 % of arguments differ in
// the last bit), and the results are to be bit-identical to the TypeScript's. acos agrees (both fdlibm).
extern "C" double js_cos(double) __attribute__((import_module("env"), import_name("js_cos")));


inline int32_t clampCell(double i, int32_t n) { return i < 0 ? 0 : i >= n ? n - 1 : int32_t(i); }
// In double: before coarsening, a tiny cell over a wide extent overflows int32.
inline double cellsOver(double extent, double cell) { return std::max(1.0, std::floor(extent / cell) + 1); }

// grid.ts PointGrid: XY columns, each sorted by z (ties by index), coordinates copied in slot order.
struct Grid {
  double minx = 0, miny = 0, cell = 0;
  int32_t gx = 1, gy = 1;
  Buf<int32_t> start, order;
  Buf<double> sx, sy, sz;

  uint32_t build(const double* xyz, uint32_t n, double cellSize) {
    double x0 = DINF, y0 = DINF, x1 = -DINF, y1 = -DINF;
    for (uint32_t i = 0; i < n; i++) {
      const double x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
      if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return ERR_NONFINITE;
      if (x < x0) x0 = x;
      if (x > x1) x1 = x;
      if (y < y0) y0 = y;
      if (y > y1) y1 = y;
    }
    if (n == 0) x0 = y0 = x1 = y1 = 0;
    const double ex = x1 - x0, ey = y1 - y0;
    double c = cellSize;
    if (!(c > 0)) return ERR_ARGS;
    while (cellsOver(ex, c) * cellsOver(ey, c) > MAX_CELLS) c *= 2;
    minx = x0; miny = y0; cell = c;
    gx = int32_t(cellsOver(ex, c)); gy = int32_t(cellsOver(ey, c));
    const size_t cells = size_t(gx) * size_t(gy);
    Buf<int32_t> key, fill;
    if (!start.calloc(cells + 1) || !order.alloc(n) || !key.alloc(n) || !fill.alloc(cells) || !sx.alloc(n) || !sy.alloc(n) || !sz.alloc(n)) return ERR_OOM;
    for (uint32_t i = 0; i < n; i++) {
      const int32_t k = clampCell(std::floor((xyz[3 * i] - minx) / cell), gx) + gx * clampCell(std::floor((xyz[3 * i + 1] - miny) / cell), gy);
      key[i] = k;
      start[k + 1]++;
    }
    for (size_t k = 0; k < cells; k++) start[k + 1] += start[k];
    std::memcpy(fill.p, start.p, cells * sizeof(int32_t));
    for (uint32_t i = 0; i < n; i++) order[fill[key[i]]++] = int32_t(i);
    // Each column by z, ties by index: one total order, whatever the sort (the TypeScript uses two).
    for (size_t k = 0; k < cells; k++) {
      const int32_t a = start[k], b = start[k + 1];
      if (b - a < 2) continue;
      std::sort(order.p + a, order.p + b, [xyz](int32_t p, int32_t q) {
        const double zp = xyz[3 * p + 2], zq = xyz[3 * q + 2];
        return zp < zq || (zp == zq && p < q);
      });
    }
    for (uint32_t s = 0; s < n; s++) {
      const int32_t p = order[s];
      sx[s] = xyz[3 * p]; sy[s] = xyz[3 * p + 1]; sz[s] = xyz[3 * p + 2];
    }
    return OK;
  }
};

// grid.ts lowerBound: first slot in [a, b) with z >= value.
inline int32_t lowerBound(const double* sz, int32_t a, int32_t b, double z) {
  while (a < b) {
    const int32_t m = int32_t((uint32_t(a) + uint32_t(b)) >> 1);
    if (sz[m] < z) a = m + 1; else b = m;
  }
  return a;
}

// normals.ts smallestEigenvector (see there for the method).
void smallestEigenvector(const double* m, double* out) {
  const double a00 = m[0], a01 = m[1], a02 = m[2], a11 = m[3], a12 = m[4], a22 = m[5];
  const double p1 = a01 * a01 + a02 * a02 + a12 * a12;
  const double q = (a00 + a11 + a22) / 3;
  const double b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
  const double p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1;
  if (p1 == 0 || p2 == 0) {
    const int j = a00 <= a11 && a00 <= a22 ? 0 : a11 <= a22 ? 1 : 2;
    out[0] = j == 0 ? 1 : 0; out[1] = j == 1 ? 1 : 0; out[2] = j == 2 ? 1 : 0;
    return;
  }
  const double p = std::sqrt(p2 / 6);
  const double det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
  double r = det / (2 * p * p * p);
  r = r < -1 ? -1 : r > 1 ? 1 : r;
  const double lambda = q + 2 * p * js_cos(std::acos(r) / 3 + (2 * PI) / 3);
  const double r00 = a00 - lambda, r11 = a11 - lambda, r22 = a22 - lambda;
  const double c0x = a01 * a12 - a02 * r11, c0y = a02 * a01 - r00 * a12, c0z = r00 * r11 - a01 * a01;
  const double c1x = a01 * r22 - a02 * a12, c1y = a02 * a02 - r00 * r22, c1z = r00 * a12 - a01 * a02;
  const double c2x = r11 * r22 - a12 * a12, c2y = a12 * a02 - a01 * r22, c2z = a01 * a12 - r11 * a02;
  const double n0 = c0x * c0x + c0y * c0y + c0z * c0z, n1 = c1x * c1x + c1y * c1y + c1z * c1z, n2 = c2x * c2x + c2y * c2y + c2z * c2z;
  double x = c0x, y = c0y, z = c0z, nn = n0;
  if (n1 > nn) { x = c1x; y = c1y; z = c1z; nn = n1; }
  if (n2 > nn) { x = c2x; y = c2y; z = c2z; nn = n2; }
  if (!(nn > 0)) { out[0] = 0; out[1] = 0; out[2] = 1; return; }
  const double len = std::sqrt(nn);
  out[0] = x / len; out[1] = y / len; out[2] = z / len;
}

// normals.ts normalsAt for one core: PCA of the points within `radius`, oriented towards o; NaN with < 3.
void normalAt(const Grid& g, double cx, double cy, double cz, double radius, const double* o, double* out) {
  const double r2 = radius * radius;
  int32_t k = 0;
  double sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
  const int32_t i0 = clampCell(std::floor((cx - radius - g.minx) / g.cell), g.gx), i1 = clampCell(std::floor((cx + radius - g.minx) / g.cell), g.gx);
  const int32_t j0 = clampCell(std::floor((cy - radius - g.miny) / g.cell), g.gy), j1 = clampCell(std::floor((cy + radius - g.miny) / g.cell), g.gy);
  const double zl = cz - radius, zh = cz + radius;
  const double *gxs = g.sx.p, *gys = g.sy.p, *gzs = g.sz.p;
  for (int32_t j = j0; j <= j1; j++) {
    for (int32_t i = i0; i <= i1; i++) {
      const int32_t cc = i + g.gx * j, end = g.start[cc + 1];
      for (int32_t s = lowerBound(gzs, g.start[cc], end, zl); s < end && gzs[s] <= zh; s++) {
        const double dx = gxs[s] - cx, dy = gys[s] - cy, dz = gzs[s] - cz;
        if (dx * dx + dy * dy + dz * dz > r2) continue;
        k++; sx += dx; sy += dy; sz += dz;
        sxx += dx * dx; sxy += dx * dy; sxz += dx * dz; syy += dy * dy; syz += dy * dz; szz += dz * dz;
      }
    }
  }
  if (k < 3) { out[0] = out[1] = out[2] = DNAN; return; }
  const double kk = k;
  const double mx = sx / kk, my = sy / kk, mz = sz / kk;
  const double cov[6] = {sxx / kk - mx * mx, sxy / kk - mx * my, sxz / kk - mx * mz, syy / kk - my * my, syz / kk - my * mz, szz / kk - mz * mz};
  smallestEigenvector(cov, out);
  if (out[0] * o[0] + out[1] * o[1] + out[2] * o[2] < 0) { out[0] = -out[0]; out[1] = -out[1]; out[2] = -out[2]; }
}

// m3c2.ts CylinderQuery.run: count, sum and sum of squares of the positions t along the axis of the
// points in the cylinder (centre c, unit axis n, radius R, half-length H); appends t to `ts` when keep.
struct Cylinder {
  Buf<double> ts;
  size_t cap = 0;
  bool ensure(size_t k) {
    if (k < cap) return true;
    size_t c = cap ? 2 * cap : 256;
    double* b = static_cast<double*>(std::realloc(ts.p, c * sizeof(double)));
    if (!b) return false;
    ts.p = b; cap = c;
    return true;
  }

  bool run(const Grid& g, const double* c, const double* n, double R, double H, bool keep, double* out) {
    const double cx = c[0], cy = c[1], cz = c[2], nx = n[0], ny = n[1], nz = n[2];
    const double *sx = g.sx.p, *sy = g.sy.p, *sz = g.sz.p;
    const double cell = g.cell, mx = g.minx, my = g.miny;
    const int32_t gx = g.gx, gy = g.gy;
    const double ax = cx - H * nx, ay = cy - H * ny, bx = cx + H * nx, by = cy + H * ny;
    const double rz = std::fabs(H * nz) + R * std::sqrt(std::max(0.0, 1 - nz * nz));
    const double zl = cz - rz, zh = cz + rz;
    const int32_t i0 = clampCell(std::floor((std::min(ax, bx) - R - mx) / cell), gx), i1 = clampCell(std::floor((std::max(ax, bx) + R - mx) / cell), gx);
    const int32_t j0 = clampCell(std::floor((std::min(ay, by) - R - my) / cell), gy), j1 = clampCell(std::floor((std::max(ay, by) + R - my) / cell), gy);
    const double dx = bx - ax, dy = by - ay, len2 = dx * dx + dy * dy;
    const double hd = cell * SQRT1_2, reach = R + hd, reach2 = reach * reach;
    const double R2 = R * R;
    const double nxy = std::sqrt(nx * nx + ny * ny);
    size_t k = 0;
    double s1 = 0, s2 = 0;
    const bool tall = double(j1 - j0 + 1) * double(i1 - i0 + 1) > 9 && nxy > 1e-6;
    double zlo = zl, zhi = zh;
    for (int32_t j = j0; j <= j1; j++) {
      const double ccy = my + (j + 0.5) * cell;
      int32_t ia = i0, ib = i1;
      if (tall) {
        const double ya = ccy - 0.5 * cell - R, yb = ccy + 0.5 * cell + R;
        double u0 = 0, u1 = 1;
        if (std::fabs(dy) > 1e-12) {
          const double p = (ya - ay) / dy, q = (yb - ay) / dy;
          u0 = std::max(0.0, std::min(p, q)); u1 = std::min(1.0, std::max(p, q));
          if (u0 > u1) continue;
        }
        const double xa = ax + std::min(u0 * dx, u1 * dx), xb = ax + std::max(u0 * dx, u1 * dx);
        ia = clampCell(std::floor((xa - R - mx) / cell), gx); ib = clampCell(std::floor((xb + R - mx) / cell), gx);
      }
      for (int32_t i = ia; i <= ib; i++) {
        if (tall) {
          const double ccx = mx + (i + 0.5) * cell;
          const double u = std::max(0.0, std::min(1.0, ((ccx - ax) * dx + (ccy - ay) * dy) / len2));
          const double ex = ccx - (ax + u * dx), ey = ccy - (ay + u * dy);
          if (ex * ex + ey * ey > reach2) continue;
          const double along = ((ccx - cx) * nx + (ccy - cy) * ny) / nxy;
          const double t0 = std::max(-H, (along - hd - R) / nxy), t1 = std::min(H, (along + hd + R) / nxy);
          if (t0 > t1) continue;
          const double za = cz + t0 * nz, zb = cz + t1 * nz, rr = R * nxy;
          zlo = std::max(zl, std::min(za, zb) - rr); zhi = std::min(zh, std::max(za, zb) + rr);
        }
        const int32_t cc = i + gx * j;
        const int32_t end = g.start[cc + 1];
        for (int32_t s = lowerBound(sz, g.start[cc], end, zlo); s < end && sz[s] <= zhi; s++) {
          const double px = sx[s] - cx, py = sy[s] - cy, pz = sz[s] - cz;
          const double t = px * nx + py * ny + pz * nz;
          if (t > H || t < -H || px * px + py * py + pz * pz - t * t > R2) continue;
          if (keep) {
            if (!ensure(k)) return false;
            ts[k] = t;
          }
          k++; s1 += t; s2 += t * t;
        }
      }
    }
    out[0] = double(k); out[1] = s1; out[2] = s2;
    return true;
  }
};

// m3c2.ts quantile: linear interpolation of the sorted a[0..n) (numpy's default).
double quantile(const double* a, size_t n, double q) {
  const double h = double(n - 1) * q;
  const size_t lo = size_t(std::floor(h)), hi = std::min(n - 1, lo + 1);
  return a[lo] + (h - double(lo)) * (a[hi] - a[lo]);
}

constexpr double IQR_PER_SIGMA = 1.3489795003921634;

// m3c2.ts stats: [count, position, variance] of one epoch's points in the cylinder.
bool cylinderStats(Cylinder& q, const Grid& g, const double* c, const double* n, double R, double H, bool median, double* st) {
  double acc[3];
  if (!q.run(g, c, n, R, H, median, acc)) return false;
  const double k = acc[0];
  if (!(k > 0)) { st[0] = 0; st[1] = DNAN; st[2] = DNAN; return true; }
  if (!median) {
    const double mean = acc[1] / k;
    st[0] = k; st[1] = mean; st[2] = std::max(0.0, acc[2] / k - mean * mean);
    return true;
  }
  const size_t m = size_t(k);
  std::sort(q.ts.p, q.ts.p + m);
  const double sigma = (quantile(q.ts.p, m, 0.75) - quantile(q.ts.p, m, 0.25)) / IQR_PER_SIGMA;
  st[0] = k; st[1] = quantile(q.ts.p, m, 0.5); st[2] = sigma * sigma;
  return true;
}

}  // namespace

// M3C2 of the cores of one tile (tile.ts m3c2Tile, i.e. m3c2.ts m3c2 with computed normals and no
// registration error): normals of epoch 1 at normalRadius (oriented towards o), cylinder statistics of both
// epochs, distance = position 2 - position 1, lod95 = 1.96 * sqrt(v1/n1 + v2/n2) (NaN when n1 or n2 <
// minStats). cores == NULL: the first nCore points of e1. Returns 0, 1 (bad arguments), 2 (out of memory),
// 3 (a non-finite coordinate).
KEXPORT uint32_t m3c2_tile(const double* e1, uint32_t n1, const double* e2, uint32_t n2, const double* cores, uint32_t nCore,
                           double R, double H, double normalRadius, uint32_t median, uint32_t minStats, double ox, double oy,
                           double oz, double* distance, double* lod95, uint32_t* cnt1, uint32_t* cnt2) {
  if (!(R > 0) || !(H > 0) || !(normalRadius > 0)) return ERR_ARGS;
  if (!cores && nCore > n1) return ERR_ARGS;
  const double* cs = cores ? cores : e1;
  Grid g1, g2;
  uint32_t rc = g1.build(e1, n1, R);
  if (rc == OK) rc = g2.build(e2, n2, R);
  if (rc != OK) return rc;
  const double o[3] = {ox, oy, oz};
  Cylinder q;
  const bool med = median != 0;
  for (uint32_t i = 0; i < nCore; i++) {
    const double* c = cs + 3 * size_t(i);
    double nv[3];
    normalAt(g1, c[0], c[1], c[2], normalRadius, o, nv);
    if (!(std::isfinite(nv[0]) && std::isfinite(nv[1]) && std::isfinite(nv[2]))) {
      distance[i] = lod95[i] = DNAN; cnt1[i] = cnt2[i] = 0;
      continue;
    }
    double a[3], b[3];
    if (!cylinderStats(q, g1, c, nv, R, H, med, a) || !cylinderStats(q, g2, c, nv, R, H, med, b)) return ERR_OOM;
    const double k1 = a[0], k2 = b[0];
    distance[i] = b[1] - a[1];
    lod95[i] = k1 < minStats || k2 < minStats ? DNAN : 1.96 * (std::sqrt(a[2] / k1 + b[2] / k2) + 0.0);
    cnt1[i] = uint32_t(k1); cnt2[i] = uint32_t(k2);
  }
  return OK;
}
