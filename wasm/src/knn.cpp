// Vantage neighbourhood kernels (standalone wasm, C ABI): PCL-compatible
// k-nearest-neighbour statistics, radius counts, normals and voxel grids.
//
// Every function takes interleaved float32 xyz [x0 y0 z0 x1 ...] of n points.
// "core/halo": only the first nCore points are queried, all n points are
// neighbour candidates (the halo points come from adjacent tiles). Non-finite
// points are never neighbours; querying one gives NaN results.
//
// Exactness. Squared distances are computed exactly like FLANN's L2_Simple in
// PCL (float: ((dx*dx + dy*dy) + dz*dz)), the search is exact (no
// approximation, all pruning bounds are provable float lower bounds), so the
// k smallest distances are the same multiset PCL gets and every statistic
// derived from them is bit-identical (see the per-function notes). Among
// neighbours at exactly equal distance the order (and, at the k-th place,
// which one is kept) is unspecified, as in PCL; the query point itself is
// always first.
//
// Search structure ("column grid"): the points are bucketed into square xy
// columns of side h, each column sorted by z. A query scans its own column
// outwards in z from its own position, then the 8 adjacent columns from a
// per-column cursor (queries are visited column by column in z order, so the
// cursors only move forward), then further rings of columns while their lower
// bound can still beat the current k-th distance. h is tuned per call from a
// sample of exact queries. When the data are so unevenly dense that the grid
// would be slow (measured on the sample), a nanoflann kd-tree (points
// re-laid out in leaf order) gives the same results instead.
//
// nanoflann contains `throw` statements (never reached here), which do not
// compile with -fno-exceptions; build with emscripten's default
// -fignore-exceptions instead (a throw would abort the module):
// wasm-build: exceptions=ignore
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <nanoflann.hpp>
#include "buf.h"

#define KEXPORT extern "C" __attribute__((visibility("default")))

KEXPORT uint32_t kernel_version() { return 2; }

namespace {

constexpr uint32_t MAX_K = 1024;
constexpr uint32_t OK = 0, ERR_ARGS = 1, ERR_OOM = 2, ERR_RANGE = 3;
constexpr float FINF = std::numeric_limits<float>::infinity();
constexpr float FNAN = std::numeric_limits<float>::quiet_NaN();

// 0 = automatic, 1 = always the column grid, 2 = always the kd-tree (tests).
uint32_t g_search_mode = 0;
// Column side / median k-th distance; 1.75 measured best (5-10 % over 1.0) on a uniform cube, autzen and fusa.
double g_alpha = 1.75;
}  // namespace
KEXPORT void knn_set_alpha(double a) { g_alpha = a; }
namespace {
// Diagnostics of the last call (see knn_last_info).
uint32_t g_last_used_tree = 0;
double g_last_h = 0;


inline bool finite3(const float* p) { return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]); }

// FLANN L2_Simple<float> on 3 floats: result = 0; result += diff*diff per axis.
inline float dist2(float ax, float ay, float az, float bx, float by, float bz) {
  const float dx = ax - bx, dy = ay - by, dz = az - bz;
  return dx * dx + dy * dy + dz * dz;
}

// The K smallest (distance, position) pairs seen, ascending; ties keep the
// insertion order. insert() requires d < worst.
struct KBest {
  float d[MAX_K + 1];
  uint32_t i[MAX_K + 1];
  uint32_t cnt = 0, K = 1;
  float worst = FINF;
  void reset() {
    cnt = 0;
    worst = FINF;
  }
  inline void insert(float dist, uint32_t idx) {
    uint32_t p = cnt < K ? cnt++ : K - 1;
    while (p > 0 && d[p - 1] > dist) {
      d[p] = d[p - 1];
      i[p] = i[p - 1];
      --p;
    }
    d[p] = dist;
    i[p] = idx;
    if (cnt == K) worst = d[K - 1];
  }
};

// ------------------------------------------------------------ input cloud

struct Cloud {
  const float* xyz = nullptr;
  uint32_t n = 0, nCore = 0, nFinite = 0;
  double minx = 0, maxx = 0, miny = 0, maxy = 0;
  void scan(const float* p, uint32_t count, uint32_t core) {
    xyz = p;
    n = count;
    nCore = core;
    nFinite = 0;
    minx = miny = std::numeric_limits<double>::infinity();
    maxx = maxy = -std::numeric_limits<double>::infinity();
    for (uint32_t i = 0; i < n; ++i) {
      const float* q = p + 3 * (size_t)i;
      if (!finite3(q)) continue;
      ++nFinite;
      minx = std::min(minx, (double)q[0]);
      maxx = std::max(maxx, (double)q[0]);
      miny = std::min(miny, (double)q[1]);
      maxy = std::max(maxy, (double)q[1]);
    }
    if (!nFinite) minx = maxx = miny = maxy = 0;
  }
};

// ------------------------------------------------------------ column grid

constexpr uint32_t MAX_COLUMNS_FLOOR = 1u << 16;

struct Grid {
  // Finite points sorted by (column, z): P[3t..3t+2], orig[t] = input index.
  Buf<float> P;
  Buf<uint32_t> orig;
  Buf<uint32_t> colStart;  // ncol + 1
  Buf<uint32_t> pos;       // input index -> sorted position (UINT32_MAX: not finite)
  uint32_t m = 0, nx = 1, ny = 1;
  double minx = 0, miny = 0, h = 1, invh = 1, eps = 0;

  static uint32_t maxColumns(uint32_t nFinite) { return std::max<uint32_t>(MAX_COLUMNS_FLOOR, 2 * nFinite); }

  // Smallest h >= want that keeps the column count bounded.
  static double clampH(const Cloud& c, double want) {
    const double ex = c.maxx - c.minx, ey = c.maxy - c.miny;
    if (!(want > 0) || !std::isfinite(want)) want = std::max({ex, ey, 1.0});
    const double cap = maxColumns(c.nFinite);
    for (int it = 0; it < 64; ++it) {
      const double cols = (std::floor(ex / want) + 1) * (std::floor(ey / want) + 1);
      if (cols <= cap) break;
      want *= 1.25;
    }
    return want;
  }

  inline uint32_t colOf(float x, float y) const {
    uint32_t cx = (uint32_t)(((double)x - minx) * invh);
    uint32_t cy = (uint32_t)(((double)y - miny) * invh);
    if (cx >= nx) cx = nx - 1;
    if (cy >= ny) cy = ny - 1;
    return cx + cy * nx;
  }

  uint32_t build(const Cloud& c, double hh) {
    h = hh;
    invh = 1.0 / h;
    minx = c.minx;
    miny = c.miny;
    nx = (uint32_t)((c.maxx - c.minx) * invh) + 1;
    ny = (uint32_t)((c.maxy - c.miny) * invh) + 1;
    eps = 1e-6 * h + 1e-13 * (std::fabs(minx) + std::fabs(miny) + (nx + ny) * h);
    const size_t ncol = (size_t)nx * ny;
    m = c.nFinite;
    Buf<uint32_t> col;
    if (!col.alloc(c.n) || !colStart.calloc(ncol + 1) || !P.alloc(3 * (size_t)m) || !orig.alloc(m) || !pos.alloc(c.n))
      return ERR_OOM;
    for (uint32_t i = 0; i < c.n; ++i) {
      const float* q = c.xyz + 3 * (size_t)i;
      if (!finite3(q)) {
        col[i] = UINT32_MAX;
        continue;
      }
      const uint32_t k = colOf(q[0], q[1]);
      col[i] = k;
      colStart[k + 1]++;
    }
    for (size_t k = 0; k < ncol; ++k) colStart[k + 1] += colStart[k];
    {
      // scatter, using pos[] as the per-column write cursor scratch
      Buf<uint32_t> fill;
      if (!fill.alloc(ncol)) return ERR_OOM;
      std::memcpy(fill.p, colStart.p, ncol * sizeof(uint32_t));
      for (uint32_t i = 0; i < c.n; ++i)
        if (col[i] != UINT32_MAX) orig[fill[col[i]]++] = i;
    }
    // sort every column by z (ties by input index: deterministic)
    const float* xyz = c.xyz;
    for (size_t k = 0; k < ncol; ++k) {
      uint32_t* a = orig.p + colStart[k];
      const uint32_t len = colStart[k + 1] - colStart[k];
      auto less = [xyz](uint32_t u, uint32_t v) {
        const float zu = xyz[3 * (size_t)u + 2], zv = xyz[3 * (size_t)v + 2];
        return zu < zv || (zu == zv && u < v);
      };
      if (len <= 24) {
        for (uint32_t s = 1; s < len; ++s) {
          const uint32_t v = a[s];
          uint32_t t = s;
          while (t > 0 && less(v, a[t - 1])) {
            a[t] = a[t - 1];
            --t;
          }
          a[t] = v;
        }
      } else {
        std::sort(a, a + len, less);
      }
    }
    for (uint32_t i = 0; i < c.n; ++i) pos[i] = UINT32_MAX;
    for (uint32_t t = 0; t < m; ++t) {
      const uint32_t i = orig[t];
      pos[i] = t;
      P[3 * (size_t)t] = xyz[3 * (size_t)i];
      P[3 * (size_t)t + 1] = xyz[3 * (size_t)i + 1];
      P[3 * (size_t)t + 2] = xyz[3 * (size_t)i + 2];
    }
    return OK;
  }

  // Float lower bound of fl(d*d) for every |d| >= g (g a double gap), with a
  // safety margin covering the rounding of column assignment / boundaries.
  inline float lbSq(double g) const {
    g -= eps;
    if (!(g > 0)) return 0.0f;
    float f = (float)g;
    if ((double)f > g) f = std::nextafter(f, 0.0f);
    return f * f;
  }
};

// Per-query geometry: gaps from the query to its column's four sides.
struct QueryFrame {
  int cx, cy;
  double gLoX, gHiX, gLoY, gHiY;
  float lbx[3], lby[3];  // offsets -1, 0, +1
  void init(const Grid& g, float qx, float qy, uint32_t col) {
    cx = (int)(col % g.nx);
    cy = (int)(col / g.nx);
    const double x0 = g.minx + cx * g.h, y0 = g.miny + cy * g.h;
    gLoX = (double)qx - x0;
    gHiX = x0 + g.h - (double)qx;
    gLoY = (double)qy - y0;
    gHiY = y0 + g.h - (double)qy;
    lbx[0] = g.lbSq(gLoX);
    lbx[1] = 0;
    lbx[2] = g.lbSq(gHiX);
    lby[0] = g.lbSq(gLoY);
    lby[1] = 0;
    lby[2] = g.lbSq(gHiY);
  }
  inline float axisLb(const Grid& g, int o, bool isX) const {
    if (o == 0) return 0.0f;
    const double lo = isX ? gLoX : gLoY, hi = isX ? gHiX : gHiY;
    if (o == 1) return isX ? lbx[2] : lby[2];
    if (o == -1) return isX ? lbx[0] : lby[0];
    return o > 0 ? g.lbSq(hi + (o - 1) * g.h) : g.lbSq(lo + (-o - 1) * g.h);
  }
};

// First index in [s, e) of the sorted column with z >= qz.
inline uint32_t lowerZ(const float* P, uint32_t s, uint32_t e, float qz) {
  while (s < e) {
    const uint32_t mid = s + ((e - s) >> 1);
    if (P[3 * (size_t)mid + 2] < qz) s = mid + 1;
    else e = mid;
  }
  return s;
}

// ---- k nearest neighbours on the grid

struct KnnScan {
  const float* P;
  float qx, qy, qz;
  KBest& best;
  uint32_t work = 0;  // points evaluated + columns visited (cost estimate)
  // scan [t, e) upwards in z, then [s, t) downwards, with xy lower bound lb
  inline void column(uint32_t s, uint32_t t, uint32_t e, float lb) {
    ++work;
    for (uint32_t u = t; u < e; ++u) {
      const float* p = P + 3 * (size_t)u;
      const float dz = p[2] - qz;
      if (lb + dz * dz >= best.worst) break;
      const float dx = p[0] - qx, dy = p[1] - qy;
      const float d = dx * dx + dy * dy + dz * dz;
      ++work;
      if (d < best.worst) best.insert(d, u);
    }
    for (uint32_t u = t; u > s;) {
      --u;
      const float* p = P + 3 * (size_t)u;
      const float dz = p[2] - qz;
      if (lb + dz * dz >= best.worst) break;
      const float dx = p[0] - qx, dy = p[1] - qy;
      const float d = dx * dx + dy * dy + dz * dz;
      ++work;
      if (d < best.worst) best.insert(d, u);
    }
  }
};

// Neighbour order within the 3x3 block: edges first, then corners.
constexpr int NB_OX[8] = {-1, 1, 0, 0, -1, 1, -1, 1};
constexpr int NB_OY[8] = {0, 0, -1, 1, -1, -1, 1, 1};

// Exact k nearest of the point at sorted position j. cursors (8 entries,
// NB order) are per-query-column cursors (first z >= qz), or null to binary
// search. Returns the work counter.
uint32_t gridKnn(const Grid& g, uint32_t j, uint32_t col, uint32_t* cursors, KBest& best) {
  const float* P = g.P.p;
  KnnScan sc{P, P[3 * (size_t)j], P[3 * (size_t)j + 1], P[3 * (size_t)j + 2], best};
  best.reset();
  sc.column(g.colStart[col], j, g.colStart[col + 1], 0.0f);
  QueryFrame f;
  f.init(g, sc.qx, sc.qy, col);
  const int nx = (int)g.nx, ny = (int)g.ny;
  for (int k = 0; k < 8; ++k) {
    const int x = f.cx + NB_OX[k], y = f.cy + NB_OY[k];
    if (x < 0 || y < 0 || x >= nx || y >= ny) continue;
    const float lb = f.lbx[NB_OX[k] + 1] + f.lby[NB_OY[k] + 1];
    if (lb >= best.worst) continue;
    const uint32_t c = (uint32_t)(x + y * nx);
    const uint32_t s = g.colStart[c], e = g.colStart[c + 1];
    if (s == e) continue;
    uint32_t t;
    if (cursors) {
      t = cursors[k];
      while (t < e && P[3 * (size_t)t + 2] < sc.qz) ++t;
      cursors[k] = t;
    } else {
      t = lowerZ(P, s, e, sc.qz);
    }
    sc.column(s, t, e, lb);
  }
  for (int r = 2;; ++r) {
    // lower bound of the whole ring r, over the sides that exist
    float ringLb = FINF;
    const bool left = f.cx - r >= 0, right = f.cx + r < nx, down = f.cy - r >= 0, up = f.cy + r < ny;
    if (!left && !right && !down && !up) break;
    if (left) ringLb = std::min(ringLb, f.axisLb(g, -r, true));
    if (right) ringLb = std::min(ringLb, f.axisLb(g, r, true));
    if (down) ringLb = std::min(ringLb, f.axisLb(g, -r, false));
    if (up) ringLb = std::min(ringLb, f.axisLb(g, r, false));
    // columns beyond the grid on some side are absent, the others can be near
    if (!(ringLb < best.worst)) break;
    for (int oy = -r; oy <= r; ++oy) {
      const int y = f.cy + oy;
      if (y < 0 || y >= ny) continue;
      const float lby = f.axisLb(g, oy, false);
      if (lby >= best.worst) continue;
      const int step = (oy == -r || oy == r) ? 1 : 2 * r;
      for (int ox = -r; ox <= r; ox += step) {
        const int x = f.cx + ox;
        if (x < 0 || x >= nx) continue;
        const float lb = f.axisLb(g, ox, true) + lby;
        if (lb >= best.worst) continue;
        const uint32_t c = (uint32_t)(x + y * nx);
        const uint32_t s = g.colStart[c], e = g.colStart[c + 1];
        if (s == e) continue;
        sc.column(s, lowerZ(P, s, e, sc.qz), e, lb);
      }
    }
  }
  return sc.work;
}

// Visit every finite core query in grid order with its k nearest (K incl. self).
template <class Emit>
void gridForEachKnn(const Grid& g, const Cloud& c, KBest& best, Emit&& emit) {
  uint32_t cursors[8];
  const int nx = (int)g.nx, ny = (int)g.ny;
  for (int cy = 0; cy < ny; ++cy) {
    for (int cx = 0; cx < nx; ++cx) {
      const uint32_t col = (uint32_t)(cx + cy * nx);
      const uint32_t s = g.colStart[col], e = g.colStart[col + 1];
      if (s == e) continue;
      for (int k = 0; k < 8; ++k) {
        const int x = cx + NB_OX[k], y = cy + NB_OY[k];
        cursors[k] = (x < 0 || y < 0 || x >= nx || y >= ny) ? 0 : g.colStart[x + y * nx];
      }
      for (uint32_t j = s; j < e; ++j) {
        if (g.orig[j] >= c.nCore) continue;
        gridKnn(g, j, col, cursors, best);
        emit(g.orig[j], best);
      }
    }
  }
}

// ---- kd-tree fallback (same results, robust to very uneven density)

struct TreeCloud {
  const float* pts;
  uint32_t n;
  inline size_t kdtree_get_point_count() const { return n; }
  inline float kdtree_get_pt(size_t idx, size_t dim) const { return pts[idx * 3 + dim]; }
  template <class BBOX>
  bool kdtree_get_bbox(BBOX&) const { return false; }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, TreeCloud, float>, TreeCloud, 3,
                                                 uint32_t>;
constexpr int TREE_LEAF = 12;

// Result set for nanoflann collecting into a KBest (exact: insert iff d < worst).
struct KBestSet {
  KBest& b;
  inline size_t size() const { return b.cnt; }
  inline bool full() const { return b.cnt == b.K; }
  inline float worstDist() const { return b.worst; }
  inline bool addPoint(float d, uint32_t idx) {
    if (d < b.worst) b.insert(d, idx);
    return true;
  }
};

// The finite points re-laid out in the tree's leaf order (position t holds
// input point orig[t]), and the tree over them.
struct TreeIndex {
  Buf<float> P;
  Buf<uint32_t> orig;
  uint32_t m = 0;
  TreeCloud tc{nullptr, 0};
  Tree* tree = nullptr;
  ~TreeIndex() { delete tree; }
  uint32_t build(const Cloud& c) {
    m = c.nFinite;
    if (!P.alloc(3 * (size_t)m) || !orig.alloc(m)) return ERR_OOM;
    uint32_t t = 0;
    for (uint32_t i = 0; i < c.n; ++i) {
      const float* q = c.xyz + 3 * (size_t)i;
      if (!finite3(q)) continue;
      orig[t] = i;
      std::memcpy(P.p + 3 * (size_t)t, q, 3 * sizeof(float));
      ++t;
    }
    tc = TreeCloud{P.p, m};
    tree = new (std::nothrow) Tree(3, tc, nanoflann::KDTreeSingleIndexAdaptorParams(TREE_LEAF));
    if (!tree) return ERR_OOM;
    // relayout in leaf order, vAcc becomes the identity
    Buf<float> sorted;
    Buf<uint32_t> sorig;
    if (!sorted.alloc(3 * (size_t)m) || !sorig.alloc(m)) return ERR_OOM;
    auto& vacc = tree->vAcc;
    for (uint32_t u = 0; u < m; ++u) {
      const uint32_t v = vacc[u];
      std::memcpy(sorted.p + 3 * (size_t)u, P.p + 3 * (size_t)v, 3 * sizeof(float));
      sorig[u] = orig[v];
      vacc[u] = u;
    }
    std::swap(P.p, sorted.p);
    std::swap(orig.p, sorig.p);
    tc.pts = P.p;  // the tree refers to tc
    return OK;
  }
  void knn(uint32_t j, KBest& best) const {
    best.reset();
    KBestSet rs{best};
    tree->findNeighbors(rs, P.p + 3 * (size_t)j, nanoflann::SearchParams(32, 0.0f, true));
    // the query first among the zero distances (as in the grid search)
    for (uint32_t p = 1; p < best.cnt && best.d[p] == best.d[0]; ++p) {
      if (best.i[p] == j) {
        for (uint32_t u = p; u > 0; --u) {
          best.i[u] = best.i[u - 1];
          best.d[u] = best.d[u - 1];
        }
        best.i[0] = j;
        best.d[0] = 0.0f;
        break;
      }
    }
  }
};

// ---- choosing the search structure

// Column side h for k-nearest queries (K incl. self), from exact queries on a
// sample. Leaves `g` built with the chosen h; sets useTree when the sampled
// cost says the kd-tree will be faster.
uint32_t prepareKnn(const Cloud& c, uint32_t K, Grid& g, bool& useTree, KBest& best) {
  useTree = g_search_mode == 2;
  if (useTree) return OK;
  const double ex = c.maxx - c.minx, ey = c.maxy - c.miny;
  const double area = ex * ey;
  double h0;
  const double ALPHA = 1.0;
  if (area > 0) h0 = ALPHA * std::sqrt(K * area / (M_PI * c.nFinite));
  else if (ex > 0 || ey > 0) h0 = std::max(ex, ey) * K / c.nFinite;
  else h0 = 1.0;
  h0 = Grid::clampH(c, h0);
  uint32_t rc = g.build(c, h0);
  if (rc) return rc;
  if (c.nCore == 0 || g_search_mode == 1 || c.nFinite < 2 * K + 64) return OK;
  // sample of core queries: exact (K)-th distances and work per query
  constexpr uint32_t S = 512;
  float rs[S];
  uint32_t ns = 0;
  uint64_t work = 0;
  const uint32_t step = std::max<uint32_t>(1, c.nCore / S);
  for (uint32_t i = step / 2; i < c.nCore && ns < S; i += step) {
    const uint32_t j = g.pos[i];
    if (j == UINT32_MAX) continue;
    const float* q = g.P.p + 3 * (size_t)j;
    work += gridKnn(g, j, g.colOf(q[0], q[1]), nullptr, best);
    rs[ns++] = best.cnt == K ? std::sqrt(best.d[K - 1]) : FINF;
  }
  if (!ns) return OK;
  std::nth_element(rs, rs + ns / 2, rs + ns);
  const double rmed = rs[ns / 2];
  if (std::isfinite(rmed) && rmed > 0) {
    const double h = Grid::clampH(c, g_alpha * rmed);
    if (h < 0.8 * h0 || h > 1.25 * h0) {
      rc = g.build(c, h);
      if (rc) return rc;
      work = 0;
      for (uint32_t i = step / 2, t = 0; i < c.nCore && t < ns; i += step) {
        const uint32_t j = g.pos[i];
        if (j == UINT32_MAX) continue;
        const float* q = g.P.p + 3 * (size_t)j;
        work += gridKnn(g, j, g.colOf(q[0], q[1]), nullptr, best);
        ++t;
      }
    }
  }
  // kd-tree cost is roughly log-like in n; switch when the grid is far worse
  const double perQuery = (double)work / ns;
  const double treeCost = 6.0 * K + 40.0 * std::log2((double)c.nFinite + 2);
  useTree = g_search_mode == 0 && perQuery > 3.0 * treeCost;
  return OK;
}

// Visit every finite core query with its K nearest: emit(inputIndex, best,
// P, orig) where best.i are positions into P (xyz of the structure in use)
// and orig maps positions to input indices.
template <class Emit>
uint32_t forEachKnn(const Cloud& c, uint32_t K, Emit&& emit) {
  KBest* best = static_cast<KBest*>(std::malloc(sizeof(KBest)));
  if (!best) return ERR_OOM;
  new (best) KBest();
  best->K = K;
  uint32_t rc = OK;
  bool useTree = false;
  {
    Grid g;
    rc = prepareKnn(c, K, g, useTree, *best);
    g_last_used_tree = useTree;
    g_last_h = useTree ? 0 : g.h;
    if (rc == OK && !useTree) {
      const float* P = g.P.p;
      const uint32_t* orig = g.orig.p;
      gridForEachKnn(g, c, *best, [&](uint32_t i, KBest& b) { emit(i, b, P, orig); });
    }
  }  // grid freed before a tree is built
  if (rc == OK && useTree) {
    TreeIndex t;
    rc = t.build(c);
    if (rc == OK) {
      for (uint32_t j = 0; j < t.m; ++j) {
        if (t.orig[j] >= c.nCore) continue;
        t.knn(j, *best);
        emit(t.orig[j], *best, (const float*)t.P.p, (const uint32_t*)t.orig.p);
      }
    }
  }
  std::free(best);
  return rc;
}

// ------------------------------------------------------------ PCA (PCL)

// pcl::computeRoots2
inline void computeRoots2(float b, float c, float roots[3]) {
  roots[0] = 0.0f;
  float d = (float)((double)(b * b) - 4.0 * (double)c);
  if (d < 0.0) d = 0.0f;
  const float sd = std::sqrt(d);
  roots[2] = 0.5f * (b + sd);
  roots[1] = 0.5f * (b - sd);
}

// pcl::computeRoots (m: symmetric 3x3, row-major m[r*3+c])
void computeRoots(const float m[9], float roots[3]) {
  const float m00 = m[0], m01 = m[1], m02 = m[2], m11 = m[4], m12 = m[5], m22 = m[8];
  const float c0 = m00 * m11 * m22 + 2.0f * m01 * m02 * m12 - m00 * m12 * m12 - m11 * m02 * m02 - m22 * m01 * m01;
  const float c1 = m00 * m11 - m01 * m01 + m00 * m22 - m02 * m02 + m11 * m22 - m12 * m12;
  const float c2 = m00 + m11 + m22;
  if (std::fabs(c0) < std::numeric_limits<float>::epsilon()) {
    computeRoots2(c2, c1, roots);
    return;
  }
  const float s_inv3 = (float)(1.0 / 3.0);
  const float s_sqrt3 = std::sqrt(3.0f);
  const float c2_over_3 = c2 * s_inv3;
  float a_over_3 = (c1 - c2 * c2_over_3) * s_inv3;
  if (a_over_3 > 0.0f) a_over_3 = 0.0f;
  const float half_b = 0.5f * (c0 + c2_over_3 * (2.0f * c2_over_3 * c2_over_3 - c1));
  float q = half_b * half_b + a_over_3 * a_over_3 * a_over_3;
  if (q > 0.0f) q = 0.0f;
  const float rho = std::sqrt(-a_over_3);
  const float theta = std::atan2(std::sqrt(-q), half_b) * s_inv3;
  const float cos_theta = std::cos(theta);
  const float sin_theta = std::sin(theta);
  roots[0] = c2_over_3 + 2.0f * rho * cos_theta;
  roots[1] = c2_over_3 - rho * (cos_theta + s_sqrt3 * sin_theta);
  roots[2] = c2_over_3 - rho * (cos_theta - s_sqrt3 * sin_theta);
  if (roots[0] >= roots[1]) std::swap(roots[0], roots[1]);
  if (roots[1] >= roots[2]) {
    std::swap(roots[1], roots[2]);
    if (roots[0] >= roots[1]) std::swap(roots[0], roots[1]);
  }
  if (roots[0] <= 0) computeRoots2(c2, c1, roots);
}

inline void cross(const float a[3], const float b[3], float out[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}
inline float sqNorm(const float v[3]) { return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]; }

// pcl::eigen33 (smallest eigenvalue and its eigenvector), plus all three
// eigenvalues (ascending, unscaled).
void eigen33(const float mat[9], float& eigenvalue, float evec[3], float evals[3]) {
  float scale = 0.0f;
  for (int i = 0; i < 9; ++i) scale = std::max(scale, std::fabs(mat[i]));
  if (scale <= std::numeric_limits<float>::min()) scale = 1.0f;
  float s[9];
  for (int i = 0; i < 9; ++i) s[i] = mat[i] / scale;
  float roots[3];
  computeRoots(s, roots);
  eigenvalue = roots[0] * scale;
  for (int i = 0; i < 3; ++i) evals[i] = roots[i] * scale;
  s[0] -= roots[0];
  s[4] -= roots[0];
  s[8] -= roots[0];
  float v1[3], v2[3], v3[3];
  cross(s, s + 3, v1);
  cross(s, s + 6, v2);
  cross(s + 3, s + 6, v3);
  const float l1 = sqNorm(v1), l2 = sqNorm(v2), l3 = sqNorm(v3);
  const float* v;
  float l;
  if (l1 >= l2 && l1 >= l3) v = v1, l = l1;
  else if (l2 >= l1 && l2 >= l3) v = v2, l = l2;
  else v = v3, l = l3;
  const float sl = std::sqrt(l);
  evec[0] = v[0] / sl;
  evec[1] = v[1] / sl;
  evec[2] = v[2] / sl;
}

// pcl::NormalEstimation::computePointNormal + flipNormalTowardsViewpoint for
// the neighbours idx[0..cnt) (positions into P, idx[0] nearest).
void pclNormal(const float* P, const uint32_t* idx, uint32_t cnt, const float* q, const float vp[3], float nrm[3],
               float& curvature, float evals[3]) {
  if (cnt < 3) {
    nrm[0] = nrm[1] = nrm[2] = curvature = FNAN;
    evals[0] = evals[1] = evals[2] = FNAN;
    return;
  }
  // computeMeanAndCovarianceMatrix (PCL >= 1.12: shifted by the first point)
  float accu[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  const float* k0 = P + 3 * (size_t)idx[0];
  const float Kx = k0[0], Ky = k0[1], Kz = k0[2];
  for (uint32_t u = 0; u < cnt; ++u) {
    const float* p = P + 3 * (size_t)idx[u];
    const float x = p[0] - Kx, y = p[1] - Ky, z = p[2] - Kz;
    accu[0] += x * x;
    accu[1] += x * y;
    accu[2] += x * z;
    accu[3] += y * y;
    accu[4] += y * z;
    accu[5] += z * z;
    accu[6] += x;
    accu[7] += y;
    accu[8] += z;
  }
  const float cntf = (float)cnt;
  for (int i = 0; i < 9; ++i) accu[i] /= cntf;
  float cov[9];
  cov[0] = accu[0] - accu[6] * accu[6];
  cov[1] = accu[1] - accu[6] * accu[7];
  cov[2] = accu[2] - accu[6] * accu[8];
  cov[4] = accu[3] - accu[7] * accu[7];
  cov[5] = accu[4] - accu[7] * accu[8];
  cov[8] = accu[5] - accu[8] * accu[8];
  cov[3] = cov[1];
  cov[6] = cov[2];
  cov[7] = cov[5];
  // solvePlaneParameters
  float ev;
  eigen33(cov, ev, nrm, evals);
  const float eig_sum = cov[0] + cov[4] + cov[8];
  curvature = eig_sum != 0 ? std::fabs(ev / eig_sum) : 0.0f;
  // flipNormalTowardsViewpoint (float version)
  const float vx = vp[0] - q[0], vy = vp[1] - q[1], vz = vp[2] - q[2];
  const float cos_theta = vx * nrm[0] + vy * nrm[1] + vz * nrm[2];
  if (cos_theta < 0) {
    nrm[0] *= -1;
    nrm[1] *= -1;
    nrm[2] *= -1;
  }
}

// ------------------------------------------------------------ radix sort

// Stable LSD radix sort of (key, value) by the low `bits` bits of key.
uint32_t radixSort(uint64_t* keys, uint32_t* vals, uint32_t n, uint32_t bits) {
  constexpr uint32_t RB = 11, RS = 1u << RB;
  if (n < 2 || bits == 0) return OK;
  Buf<uint64_t> kt;
  Buf<uint32_t> vt;
  Buf<uint32_t> hist;
  if (!kt.alloc(n) || !vt.alloc(n) || !hist.alloc(RS)) return ERR_OOM;
  uint64_t *ks = keys, *kd = kt.p;
  uint32_t *vs = vals, *vd = vt.p;
  for (uint32_t shift = 0; shift < bits; shift += RB) {
    std::memset(hist.p, 0, RS * sizeof(uint32_t));
    for (uint32_t i = 0; i < n; ++i) hist[(ks[i] >> shift) & (RS - 1)]++;
    if (hist[(ks[0] >> shift) & (RS - 1)] == n) continue;
    uint32_t sum = 0;
    for (uint32_t b = 0; b < RS; ++b) {
      const uint32_t v = hist[b];
      hist[b] = sum;
      sum += v;
    }
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t o = hist[(ks[i] >> shift) & (RS - 1)]++;
      kd[o] = ks[i];
      vd[o] = vs[i];
    }
    std::swap(ks, kd);
    std::swap(vs, vd);
  }
  if (ks != keys) {
    std::memcpy(keys, ks, (size_t)n * sizeof(uint64_t));
    std::memcpy(vals, vs, (size_t)n * sizeof(uint32_t));
  }
  return OK;
}

inline uint32_t bitsFor(uint64_t range) {
  uint32_t b = 0;
  while (b < 64 && (range >> b) != 0) ++b;
  return b;
}

}  // namespace

// ======================================================================= API

// 0 = automatic, 1 = column grid only, 2 = kd-tree only (for tests).
KEXPORT void knn_set_search_mode(uint32_t mode) { g_search_mode = mode <= 2 ? mode : 0; }
// Bit 0: the last kNN call used the kd-tree.
KEXPORT uint32_t knn_last_used_tree() { return g_last_used_tree; }
KEXPORT double knn_last_column_size() { return g_last_h; }

// PCL StatisticalOutlierRemoval, first pass, for the first nCore points:
// mean[i] = (float)(sum_{j=1..k} (double)sqrtf(d2_j) / k) with d2_0 <= d2_1
// <= ... the k+1 smallest float squared distances from point i to all finite
// points (d2_0 = 0: the point itself), summed in ascending order; exactly
// PCL 1.13's `dist_sum += sqrt(nn_dists[k])` (float sqrt as compiled by
// emscripten/libc++, then added in double). kth[i] = sqrtf(d2_k).
// With fewer than k other points: the mean over those there are (NaN when
// none) and kth = +inf. Non-finite points: NaN, NaN.
// Returns 0, 1 (k == 0 or k > 1024 or nCore > n), 2 (out of memory).
KEXPORT uint32_t knn_mean_distances(const float* xyz, uint32_t n, uint32_t nCore, uint32_t k, float* mean, float* kth) {
  if (k == 0 || k > MAX_K || nCore > n) return ERR_ARGS;
  Cloud c;
  c.scan(xyz, n, nCore);
  for (uint32_t i = 0; i < nCore; ++i) mean[i] = kth[i] = FNAN;
  if (c.nFinite == 0) return OK;
  const uint32_t K = std::min(k + 1, c.nFinite);
  return forEachKnn(c, K, [&](uint32_t i, const KBest& b, const float*, const uint32_t*) {
    double sum = 0;
    for (uint32_t u = 1; u < b.cnt; ++u) sum += (double)std::sqrt(b.d[u]);
    if (b.cnt == k + 1) {
      mean[i] = (float)(sum / k);
      kth[i] = std::sqrt(b.d[k]);
    } else {
      mean[i] = b.cnt > 1 ? (float)(sum / (b.cnt - 1)) : FNAN;
      kth[i] = FINF;
    }
  });
}

// Former single-cloud entry point: knn_mean_distances with nCore = n.
KEXPORT uint32_t sor_mean_distances(const float* xyz, uint32_t n, uint32_t k, float* out) {
  if (k > MAX_K) return ERR_ARGS;
  if (k == 0) {
    for (uint32_t i = 0; i < n; ++i) out[i] = FNAN;
    return OK;
  }
  float* kth = static_cast<float*>(std::malloc((size_t)std::max(n, 1u) * sizeof(float)));
  if (!kth) return ERR_OOM;
  const uint32_t rc = knn_mean_distances(xyz, n, n, k, out, kth);
  std::free(kth);
  return rc;
}

// k nearest (including the point itself, first) of each of the first nCore
// points, ascending squared float distance: indices[i*k + u] (input indices),
// dist2[i*k + u]. Missing entries (fewer than k finite points): index
// 0xffffffff, dist2 +inf; a non-finite query gets 0xffffffff / NaN.
KEXPORT uint32_t knn_search(const float* xyz, uint32_t n, uint32_t nCore, uint32_t k, uint32_t* indices, float* d2) {
  if (k == 0 || k > MAX_K || nCore > n) return ERR_ARGS;
  Cloud c;
  c.scan(xyz, n, nCore);
  for (size_t u = 0; u < (size_t)nCore * k; ++u) {
    indices[u] = UINT32_MAX;
    d2[u] = FNAN;
  }
  if (c.nFinite == 0) return OK;
  const uint32_t K = std::min(k, c.nFinite);
  return forEachKnn(c, K, [&](uint32_t i, const KBest& b, const float*, const uint32_t* orig) {
    for (uint32_t u = 0; u < k; ++u) {
      const size_t o = (size_t)i * k + u;
      if (u < b.cnt) {
        indices[o] = orig[b.i[u]];
        d2[o] = b.d[u];
      } else {
        indices[o] = UINT32_MAX;
        d2[o] = FINF;
      }
    }
  });
}

// pcl::NormalEstimation with setKSearch(k) (k includes the query point) for
// the first nCore points: PCA of the k nearest (PCL's shifted single-pass
// covariance in float, pcl::eigen33), normal = eigenvector of the smallest
// eigenvalue, flipped when (viewpoint - p) . n < 0, curvature =
// |lambda0 / trace|. normals 3*nCore, curvature nCore, eigenvalues 3*nCore
// (ascending), kth = sqrtf of the largest of the k squared distances (+inf
// when fewer than k finite points). Fewer than 3 neighbours or a non-finite
// query: NaN.
KEXPORT uint32_t normals(const float* xyz, uint32_t n, uint32_t nCore, uint32_t k, float vx, float vy, float vz,
                         float* nrm, float* curvature, float* evals, float* kth) {
  if (k == 0 || k > MAX_K || nCore > n) return ERR_ARGS;
  Cloud c;
  c.scan(xyz, n, nCore);
  for (uint32_t i = 0; i < nCore; ++i) {
    nrm[3 * (size_t)i] = nrm[3 * (size_t)i + 1] = nrm[3 * (size_t)i + 2] = FNAN;
    evals[3 * (size_t)i] = evals[3 * (size_t)i + 1] = evals[3 * (size_t)i + 2] = FNAN;
    curvature[i] = kth[i] = FNAN;
  }
  if (c.nFinite == 0) return OK;
  const uint32_t K = std::min(k, c.nFinite);
  const float vp[3] = {vx, vy, vz};
  return forEachKnn(c, K, [&](uint32_t i, const KBest& b, const float* P, const uint32_t*) {
    pclNormal(P, b.i, b.cnt, xyz + 3 * (size_t)i, vp, nrm + 3 * (size_t)i, curvature[i], evals + 3 * (size_t)i);
    kth[i] = b.cnt == k ? std::sqrt(b.d[k - 1]) : FINF;
  });
}

// Multi-scale PCA (eigen-features at several neighbourhood sizes) for the
// first nCore points: ONE search of the K = ks[nScales - 1] nearest (ks
// ascending, 3 <= ks[s] <= 1024, the query point included), then for each
// scale s the covariance of the ks[s] nearest (a prefix of the same ascending
// list), accumulated in double about the query point and solved by eigen33 as
// in normals (float). Per core point i and scale s, at o = i * nScales + s:
// evals[3o..3o+2] ascending eigenvalues, nrm[3o..3o+2] the unit eigenvector of
// the smallest (sign as eigen33 gives it), kthAll[o] = sqrtf of the ks[s]-th
// squared distance (+inf when fewer points exist: then the PCA uses those
// there are, NaN below 3). kth[i] = kthAll at the largest scale, what a
// caller checks halos with. Non-finite queries: NaN.
// Returns 0, 1 (bad ks / nCore), 2 (out of memory).
KEXPORT uint32_t eigen_scales(const float* xyz, uint32_t n, uint32_t nCore, const uint32_t* ks, uint32_t nScales,
                              float* evals, float* nrm, float* kthAll, float* kth) {
  if (nScales == 0 || nScales > 16 || nCore > n) return ERR_ARGS;
  for (uint32_t s = 0; s < nScales; ++s)
    if (ks[s] < 3 || ks[s] > MAX_K || (s > 0 && ks[s] <= ks[s - 1])) return ERR_ARGS;
  Cloud c;
  c.scan(xyz, n, nCore);
  for (size_t o = 0; o < (size_t)nCore * nScales; ++o) {
    evals[3 * o] = evals[3 * o + 1] = evals[3 * o + 2] = FNAN;
    nrm[3 * o] = nrm[3 * o + 1] = nrm[3 * o + 2] = FNAN;
    kthAll[o] = FNAN;
  }
  for (uint32_t i = 0; i < nCore; ++i) kth[i] = FNAN;
  if (c.nFinite == 0) return OK;
  const uint32_t K = std::min(ks[nScales - 1], c.nFinite);
  return forEachKnn(c, K, [&](uint32_t i, const KBest& b, const float* P, const uint32_t*) {
    const float* q = P + 3 * (size_t)b.i[0];
    double sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
    uint32_t u = 0;
    for (uint32_t s = 0; s < nScales; ++s) {
      const uint32_t want = std::min(ks[s], b.cnt);
      for (; u < want; ++u) {
        const float* p = P + 3 * (size_t)b.i[u];
        const double x = (double)p[0] - q[0], y = (double)p[1] - q[1], z = (double)p[2] - q[2];
        sx += x; sy += y; sz += z;
        sxx += x * x; sxy += x * y; sxz += x * z; syy += y * y; syz += y * z; szz += z * z;
      }
      const size_t o = (size_t)i * nScales + s;
      kthAll[o] = b.cnt >= ks[s] ? std::sqrt(b.d[ks[s] - 1]) : FINF;
      if (u < 3) continue;
      const double inv = 1.0 / u, mx = sx * inv, my = sy * inv, mz = sz * inv;
      float cov[9];
      cov[0] = (float)(sxx * inv - mx * mx);
      cov[1] = cov[3] = (float)(sxy * inv - mx * my);
      cov[2] = cov[6] = (float)(sxz * inv - mx * mz);
      cov[4] = (float)(syy * inv - my * my);
      cov[5] = cov[7] = (float)(syz * inv - my * mz);
      cov[8] = (float)(szz * inv - mz * mz);
      float ev;
      eigen33(cov, ev, nrm + 3 * o, evals + 3 * o);
    }
    kth[i] = kthAll[(size_t)i * nScales + nScales - 1];
  });
}

namespace {

// Result set counting points with d <= thr (nanoflann adds iff d < worstDist).
struct CountSet {
  float thr, worstD;
  uint32_t count = 0, stopAt;
  inline size_t size() const { return count; }
  inline bool full() const { return true; }
  inline float worstDist() const { return worstD; }
  inline bool addPoint(float d, uint32_t) {
    if (d <= thr) ++count;
    return count < stopAt;
  }
};

}  // namespace

// PCL RadiusOutlierRemoval neighbour counts for the first nCore points:
// out[i] = min(cap, number of OTHER finite points j with
// (double)d2f(i, j) <= radius * radius), d2f the float squared distance as
// in FLANN. (PCL 1.13 on a dense cloud searches the min+1 nearest and keeps a
// point iff `!(r*r < nn_dists[min])` in double; a point is an inlier iff
// out[i] >= min with cap >= min.) Non-finite queries: 0.
KEXPORT uint32_t radius_counts(const float* xyz, uint32_t n, uint32_t nCore, double radius, uint32_t cap, uint32_t* out) {
  if (nCore > n || !(radius >= 0) || !std::isfinite(radius)) return ERR_ARGS;
  for (uint32_t i = 0; i < nCore; ++i) out[i] = 0;
  Cloud c;
  c.scan(xyz, n, nCore);
  if (c.nFinite == 0 || cap == 0) return OK;
  const double r2 = radius * radius;
  // largest float <= r2: (double)d <= r2  <=>  d <= thr for float d
  float thr = (float)r2;
  if ((double)thr > r2) thr = std::nextafter(thr, 0.0f);
  const uint32_t stopAt = cap == UINT32_MAX ? UINT32_MAX : cap + 1;  // + the point itself
  if (g_search_mode == 2) {
    TreeIndex t;
    const uint32_t rc = t.build(c);
    if (rc) return rc;
    g_last_used_tree = 1;
    for (uint32_t j = 0; j < t.m; ++j) {
      if (t.orig[j] >= nCore) continue;
      CountSet cs{thr, std::nextafter(thr, FINF), 0, stopAt};
      t.tree->findNeighbors(cs, t.P.p + 3 * (size_t)j, nanoflann::SearchParams(32, 0.0f, false));
      out[t.orig[j]] = std::min(cs.count - 1, cap);
    }
    return OK;
  }
  Grid g;
  const uint32_t rc = g.build(c, Grid::clampH(c, std::max(radius * 1.0001, 1e-30)));
  if (rc) return rc;
  g_last_used_tree = 0;
  g_last_h = g.h;
  const float* P = g.P.p;
  const int nx = (int)g.nx, ny = (int)g.ny;
  for (int cy = 0; cy < ny; ++cy) {
    for (int cx = 0; cx < nx; ++cx) {
      const uint32_t col = (uint32_t)(cx + cy * nx);
      const uint32_t s0 = g.colStart[col], e0 = g.colStart[col + 1];
      for (uint32_t j = s0; j < e0; ++j) {
        if (g.orig[j] >= nCore) continue;
        const float qx = P[3 * (size_t)j], qy = P[3 * (size_t)j + 1], qz = P[3 * (size_t)j + 2];
        QueryFrame f;
        f.init(g, qx, qy, col);
        uint32_t cnt = 0;
        // rings until their lower bound exceeds thr
        for (int r = 0; cnt < stopAt; ++r) {
          if (r > 0) {
            float ringLb = FINF;
            const bool any = f.cx - r >= 0 || f.cx + r < nx || f.cy - r >= 0 || f.cy + r < ny;
            if (!any) break;
            if (f.cx - r >= 0) ringLb = std::min(ringLb, f.axisLb(g, -r, true));
            if (f.cx + r < nx) ringLb = std::min(ringLb, f.axisLb(g, r, true));
            if (f.cy - r >= 0) ringLb = std::min(ringLb, f.axisLb(g, -r, false));
            if (f.cy + r < ny) ringLb = std::min(ringLb, f.axisLb(g, r, false));
            if (ringLb > thr) break;
          }
          for (int oy = -r; oy <= r && cnt < stopAt; ++oy) {
            const int y = f.cy + oy;
            if (y < 0 || y >= ny) continue;
            const float lby = f.axisLb(g, oy, false);
            if (lby > thr) continue;
            const int step = (oy == -r || oy == r) ? 1 : 2 * r;
            for (int ox = -r; ox <= r && cnt < stopAt; ox += step) {
              const int x = f.cx + ox;
              if (x < 0 || x >= nx) continue;
              const float lb = f.axisLb(g, ox, true) + lby;
              if (lb > thr) continue;
              const uint32_t cc = (uint32_t)(x + y * nx);
              const uint32_t s = g.colStart[cc], e = g.colStart[cc + 1];
              if (s == e) continue;
              const uint32_t t0 = cc == col ? j : lowerZ(P, s, e, qz);
              for (uint32_t u = t0; u < e && cnt < stopAt; ++u) {
                const float* p = P + 3 * (size_t)u;
                const float dz = p[2] - qz;
                if (lb + dz * dz > thr) break;
                if (dist2(p[0], p[1], p[2], qx, qy, qz) <= thr) ++cnt;
              }
              for (uint32_t u = t0; u > s && cnt < stopAt;) {
                --u;
                const float* p = P + 3 * (size_t)u;
                const float dz = p[2] - qz;
                if (lb + dz * dz > thr) break;
                if (dist2(p[0], p[1], p[2], qx, qy, qz) <= thr) ++cnt;
              }
            }
          }
        }
        out[g.orig[j]] = std::min(cnt - 1, cap);
      }
    }
  }
  return OK;
}

// PCL VoxelGrid (leaf lx, ly, lz; float): voxel of a point
// (ix, iy, iz) = (int)floorf(x * (1.0f / lx)), ... (float arithmetic as PCL,
// origin 0). Non-finite points are skipped. Voxels are ordered by
// (iz, iy, ix), which is PCL's output order. Writes the address of a result
// block {m, keys (int32 3m), sums (double 3m, summed in input order), counts
// (uint32 m), centroids (float 3m = sums / count)} to *result; release it with
// voxel_grid_free. Returns 0, 1 (bad leaf), 2 (out of memory), 3 (a voxel
// index outside int32).
KEXPORT uint32_t voxel_grid(const float* xyz, uint32_t n, float lx, float ly, float lz, uint32_t* result) {
  *result = 0;
  if (!(lx > 0) || !(ly > 0) || !(lz > 0) || !std::isfinite(lx) || !std::isfinite(ly) || !std::isfinite(lz))
    return ERR_ARGS;
  const float inv[3] = {1.0f / lx, 1.0f / ly, 1.0f / lz};
  Buf<int32_t> ijk;
  Buf<uint32_t> idx;
  if (!ijk.alloc(3 * (size_t)std::max(n, 1u)) || !idx.alloc(std::max(n, 1u))) return ERR_OOM;
  uint32_t m0 = 0;
  int64_t lo[3] = {INT64_MAX, INT64_MAX, INT64_MAX}, hi[3] = {INT64_MIN, INT64_MIN, INT64_MIN};
  for (uint32_t i = 0; i < n; ++i) {
    const float* p = xyz + 3 * (size_t)i;
    if (!finite3(p)) continue;
    for (int a = 0; a < 3; ++a) {
      const float f = std::floor(p[a] * inv[a]);
      if (!(f >= -2147483648.0f && f < 2147483648.0f)) return ERR_RANGE;
      const int32_t v = (int32_t)f;
      ijk[3 * (size_t)m0 + a] = v;
      lo[a] = std::min<int64_t>(lo[a], v);
      hi[a] = std::max<int64_t>(hi[a], v);
    }
    idx[m0++] = i;
  }
  uint32_t bx = 0, by = 0, bz = 0;
  if (m0) {
    bx = bitsFor((uint64_t)(hi[0] - lo[0]));
    by = bitsFor((uint64_t)(hi[1] - lo[1]));
    bz = bitsFor((uint64_t)(hi[2] - lo[2]));
  }
  // order of the m0 finite points by (iz, iy, ix), stable
  Buf<uint32_t> order;
  if (!order.alloc(std::max(m0, 1u))) return ERR_OOM;
  for (uint32_t u = 0; u < m0; ++u) order[u] = u;
  if (bx + by + bz <= 64) {
    Buf<uint64_t> key;
    if (!key.alloc(std::max(m0, 1u))) return ERR_OOM;
    for (uint32_t u = 0; u < m0; ++u) {
      const uint64_t kx = (uint64_t)(ijk[3 * (size_t)u] - lo[0]), ky = (uint64_t)(ijk[3 * (size_t)u + 1] - lo[1]),
                     kz = (uint64_t)(ijk[3 * (size_t)u + 2] - lo[2]);
      // a component with 0 bits is 0 (its shift could be 64)
      key[u] = kx | (by ? ky << bx : 0) | (bz ? kz << (bx + by) : 0);
    }
    const uint32_t rc = radixSort(key.p, order.p, m0, bx + by + bz);
    if (rc) return rc;
  } else {
    const int32_t* K = ijk.p;
    std::stable_sort(order.p, order.p + m0, [K](uint32_t a, uint32_t b) {
      for (int ax = 2; ax >= 0; --ax) {
        if (K[3 * (size_t)a + ax] != K[3 * (size_t)b + ax]) return K[3 * (size_t)a + ax] < K[3 * (size_t)b + ax];
      }
      return false;
    });
  }
  uint32_t m = 0;
  for (uint32_t u = 0; u < m0; ++u) {
    if (u == 0) {
      m = 1;
      continue;
    }
    const int32_t* a = ijk.p + 3 * (size_t)order[u - 1];
    const int32_t* b = ijk.p + 3 * (size_t)order[u];
    if (a[0] != b[0] || a[1] != b[1] || a[2] != b[2]) ++m;
  }
  // one block: header (5 words, padded to 8 bytes), keys, sums, counts, centroids
  const size_t hdr = 8 * sizeof(uint32_t);
  const size_t offSums = hdr, offKeys = offSums + 24 * (size_t)m, offCounts = offKeys + 12 * (size_t)m,
               offCent = offCounts + 4 * (size_t)m, total = offCent + 12 * (size_t)m;
  uint8_t* block = static_cast<uint8_t*>(std::malloc(total));
  if (!block) return ERR_OOM;
  uint32_t* head = reinterpret_cast<uint32_t*>(block);
  double* sums = reinterpret_cast<double*>(block + offSums);
  int32_t* keys = reinterpret_cast<int32_t*>(block + offKeys);
  uint32_t* counts = reinterpret_cast<uint32_t*>(block + offCounts);
  float* cent = reinterpret_cast<float*>(block + offCent);
  int64_t v = -1;
  for (uint32_t u = 0; u < m0; ++u) {
    const int32_t* b = ijk.p + 3 * (size_t)order[u];
    if (u == 0 || std::memcmp(b, ijk.p + 3 * (size_t)order[u - 1], 3 * sizeof(int32_t)) != 0) {
      ++v;
      keys[3 * v] = b[0];
      keys[3 * v + 1] = b[1];
      keys[3 * v + 2] = b[2];
      sums[3 * v] = sums[3 * v + 1] = sums[3 * v + 2] = 0;
      counts[v] = 0;
    }
    const float* p = xyz + 3 * (size_t)idx[order[u]];
    sums[3 * v] += p[0];
    sums[3 * v + 1] += p[1];
    sums[3 * v + 2] += p[2];
    counts[v]++;
  }
  for (uint32_t w = 0; w < m; ++w) {
    for (int a = 0; a < 3; ++a) cent[3 * (size_t)w + a] = (float)(sums[3 * (size_t)w + a] / counts[w]);
  }
  head[0] = m;
  head[1] = (uint32_t)(uintptr_t)keys;
  head[2] = (uint32_t)(uintptr_t)sums;
  head[3] = (uint32_t)(uintptr_t)counts;
  head[4] = (uint32_t)(uintptr_t)cent;
  *result = (uint32_t)(uintptr_t)block;
  return OK;
}

KEXPORT void voxel_grid_free(uint32_t result) { std::free(reinterpret_cast<void*>((uintptr_t)result)); }
