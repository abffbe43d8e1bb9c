/*
 * The reference of the panorama figures (npm run bench:panorama): a bare C loop that projects every point
 * analytically into both eyes of an ODS panorama (the rules of packages/panorama/src/projection.ts: tangent ray
 * from the eye circle of radius ipd/2, compass azimuth relative to the heading, equirect rows per eye, left eye
 * on top) with 1-pixel splats and a depth test (nearest wins; equal depth: the earlier point). No LOD, no splat
 * sizes, no EDL, no colouring beyond copying the stored RGB: the floor under any renderer of these points.
 *
 * float32 maths (libm's atan2f/asinf/sqrtf, exact to float rounding): the points are float32 relative to the
 * file's origin anyway, and it is the faster floor (20 M points, 2360×3200, 2 threads on this machine: 0.95 s in
 * float, 1.23 s with the same loop in double).
 *
 * Two threads, one per eye (each owns its half of the image, so there are no shared writes and no locks): what
 * "on these 2 cores" means in the figure. `threads 1` runs both eyes on one thread for comparison.
 *
 * Input (written by tests/bench/panorama/points.ts): u32 n, then n × f32 xyz relative to the file's origin,
 * then n × u32 RGBA. The view position is given relative to the same origin.
 *
 * usage: bare <points.bin> <W> <H> <px> <py> <pz> <heading°> <ipd m> <threads 1|2> <repeats> [out.ppm]
 * prints one JSON line: points, covered pixels (both eyes), seconds (best and median of the repeats; the loop
 * only: buffer clear + projection + depth test, not the file read).
 */
#define _DEFAULT_SOURCE
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static uint32_t n;
static float *xyz;
static uint32_t *rgba;
static int W, H;
static double pos[3], heading, ipd;

typedef struct { int eye0, eye1; float *depth; uint32_t *color; } Job;

/* One eye (0 left, 1 right) of every point into rows [eye·H/2, (eye+1)·H/2) of depth/color. */
static void project_eye(int eye, float *depth, uint32_t *color) {
  const int EH = H / 2;
  const float r = (float)(ipd / 2), r2 = r * r;
  const float toDeg = (float)(180.0 / M_PI), sign = eye == 0 ? -1.0f : 1.0f, hd = (float)heading;
  const float px = (float)pos[0], py = (float)pos[1], pz = (float)pos[2];
  float *zb = depth + (size_t)eye * EH * W;
  uint32_t *cb = color + (size_t)eye * EH * W;
  for (size_t i = 0; i < (size_t)EH * W; i++) zb[i] = INFINITY;
  for (uint32_t k = 0; k < n; k++) {
    const float x = xyz[3 * k] - px, y = xyz[3 * k + 1] - py, z = xyz[3 * k + 2] - pz;
    const float d2 = x * x + y * y;
    if (d2 <= r2) continue;
    const float h2 = d2 - r2, h = sqrtf(h2);
    /* alpha = beta -/+ asin(r/d) (maths angle); compass azimuth = 90° - alpha; relative to the heading,
       wrapped to [-180, 180) (heading in [0, 360): at most two turns off). */
    const float alpha = atan2f(y, x) + sign * asinf(r / sqrtf(d2));
    float a = 90.0f - alpha * toDeg - hd;
    while (a < -180.f) a += 360.f;
    while (a >= 180.f) a -= 360.f;
    const float el = atan2f(z, h) * toDeg;
    int ix = (int)((a / 360.0f + 0.5f) * W), iy = (int)((0.5f - el / 180.0f) * EH);
    if (ix >= W) ix -= W;
    if (iy < 0) iy = 0; else if (iy >= EH) iy = EH - 1;
    const float dist = sqrtf(h2 + z * z);
    const size_t p = (size_t)iy * W + ix;
    if (dist < zb[p]) { zb[p] = dist; cb[p] = rgba[k]; }
  }
}

static void *run_job(void *arg) {
  Job *j = (Job *)arg;
  for (int e = j->eye0; e <= j->eye1; e++) project_eye(e, j->depth, j->color);
  return NULL;
}

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

static int cmp(const void *a, const void *b) { double x = *(const double *)a, y = *(const double *)b; return x < y ? -1 : x > y; }

int main(int argc, char **argv) {
  if (argc < 11) { fprintf(stderr, "usage: bare <points.bin> <W> <H> <px> <py> <pz> <heading> <ipd> <threads> <repeats> [out.ppm]\n"); return 2; }
  FILE *f = fopen(argv[1], "rb");
  if (!f) { perror(argv[1]); return 1; }
  if (fread(&n, 4, 1, f) != 1) { fprintf(stderr, "%s: truncated\n", argv[1]); return 1; }
  xyz = malloc((size_t)n * 12); rgba = malloc((size_t)n * 4);
  if (!xyz || !rgba || fread(xyz, 12, n, f) != n || fread(rgba, 4, n, f) != n) { fprintf(stderr, "%s: truncated or out of memory\n", argv[1]); return 1; }
  fclose(f);
  W = atoi(argv[2]); H = atoi(argv[3]);
  pos[0] = atof(argv[4]); pos[1] = atof(argv[5]); pos[2] = atof(argv[6]);
  heading = atof(argv[7]); ipd = atof(argv[8]);
  const int threads = atoi(argv[9]), repeats = atoi(argv[10]);
  if (W <= 0 || H <= 0 || H % 2 || (threads != 1 && threads != 2) || repeats < 1) { fprintf(stderr, "bad arguments\n"); return 2; }
  float *depth = malloc((size_t)W * H * 4);
  uint32_t *color = calloc((size_t)W * H, 4);
  double *t = malloc(sizeof(double) * repeats);
  for (int rep = 0; rep < repeats; rep++) {
    const double t0 = now();
    if (threads == 2) {
      Job a = { 0, 0, depth, color }, b = { 1, 1, depth, color };
      pthread_t th;
      pthread_create(&th, NULL, run_job, &b);
      run_job(&a);
      pthread_join(th, NULL);
    } else {
      Job a = { 0, 1, depth, color };
      run_job(&a);
    }
    t[rep] = now() - t0;
  }
  size_t covered = 0;
  for (size_t i = 0; i < (size_t)W * H; i++) covered += depth[i] < INFINITY;
  qsort(t, repeats, sizeof(double), cmp);
  printf("{\"points\":%u,\"covered\":%zu,\"threads\":%d,\"repeats\":%d,\"best\":%.6f,\"median\":%.6f}\n", n, covered, threads, repeats, t[0], t[repeats / 2]);
  if (argc > 11) {
    FILE *o = fopen(argv[11], "wb");
    if (!o) { perror(argv[11]); return 1; }
    fprintf(o, "P6\n%d %d\n255\n", W, H);
    for (size_t i = 0; i < (size_t)W * H; i++) { const uint32_t c = color[i]; fputc(c & 255, o); fputc((c >> 8) & 255, o); fputc((c >> 16) & 255, o); }
    fclose(o);
  }
  return 0;
}
