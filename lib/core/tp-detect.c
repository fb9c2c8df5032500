/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-detect.c — AprilTag detection over libapriltag, tracking from frame to frame, and the
 * worker threads of the per-tag work. */
#include <tagpose/tp-detect.h>
#include <tagpose/tp-error.h>

#include <errno.h>
#include <math.h>
#include <string.h>

#include <apriltag/apriltag.h>
#include "tp-family.h"
#include "tp-maths.h"
#include "tp-profile.h"
#include <tagpose/tp-refine.h>

/* Re-centring passes of the corner fit, at most (tp-refine's default is 2). */
#define REFINE_MAX_PASSES 6

/* Smallest image libapriltag is asked to work on, px per side. */
#define TP_DETECT_MIN_SIZE 8

/* Largest decode table a detector may build. libapriltag's table grows with the square of the
 * code length per corrected bit: max-hamming 2 costs 36 MB for tag36h11 but 7.5 GB for
 * tagCircle49h12. */
#define TP_DECODE_TABLE_BUDGET (256u << 20)

struct _TpDetector {
  TpDetectorParams params;        /* params.family points to family_name */
  char *family_name;              /* owned */
  const TpFamily *entry;     /* static */
  apriltag_family_t *family;      /* owned, registered in td */
  apriltag_detector_t *td;        /* owned */
  guint8 *scratch;                /* copy of the frame when libapriltag would blur it in place */
  gsize scratch_size;
  /* 16-bit frames: the 8-bit image the quad search sees, and the table that makes it. */
  guint8 *frame8;
  gsize frame8_size;
  guint8 *to8;                    /* 65536 entries: 16-bit value -> 8-bit */
  int to8_bits;                   /* the significant bits to8 is for, 0 = none yet */
  /* Auto decimation (params.quad_decimate 0): */
  double auto_qd;                 /* for the next frame, 0 = no tags known: search */
  guint auto_count;               /* tags the last frame found */
  double effective_qd;            /* the decimation the last frame was searched at */
  /* The per-tag work's helper threads (the calling thread works too): made at the first batch
   * that needs them, kept until the thread count changes or the detector is freed. */
  GThreadPool *pool;
  int pool_helpers;               /* threads in @pool */
  GMutex pool_lock;
  GCond pool_done;
  int pool_pending;               /* helpers not done with the current batch, under pool_lock */
  /* Tracking. */
  gboolean can_track;             /* the settings and the family allow it */
  GArray *tracks;                 /* Track: the last frame's tags */
  GArray *tracks_next;            /* scratch for the next */
  GArray *found;                  /* gboolean scratch: per track, found this frame */
  int track_width, track_height;  /* the size of the frame @tracks are in */
  int since_search;               /* frames since the last full search */
  int last_dropped;               /* the last search's count of tags dropped at the border */
  double min_contrast;            /* the edge fit's least contrast (TpRefineParams' default),
                                     DN: the edge search and the id check ask the same */
  TpDetectorStats stats;          /* of the last frame */
};

/* A tag being tracked. */
typedef struct {
  int id;
  double corners[4][2];           /* in the last frame, px */
  double center[2];               /* px */
  double motion[4][2];            /* the corners' change from the frame before, px (0 when that
                                     frame did not have the tag) */
} Track;

int
tp_detector_threads (const TpDetectorParams *p)
{
  return p->nthreads > 0 ? p->nthreads : MIN ((int) g_get_num_processors (), TP_DETECT_MAX_THREADS);
}

void
tp_detector_params_init (TpDetectorParams *p)
{
  p->family = "tag36h11";
  p->quad_decimate = 0.0;
  p->nthreads = 0;
  p->quad_sigma = 0.0;
  p->refine_edges = TRUE;
  p->decode_sharpening = 0.25;
  p->max_hamming = 2;
  p->min_margin = 0.0;
  p->border_px = 4.0;
  p->refine_corners = TRUE;
  p->correct_bloom = TRUE;
  p->fit_profile = TRUE;
  p->camera = NULL;
  p->tracking = TRUE;
  p->redetect_interval = TP_DETECT_DEFAULT_REDETECT_INTERVAL;
}

const char *const *
tp_detector_family_names (void)
{
  return tp_family_names ();
}

int
tp_detector_max_hamming_for (const char *family)
{
  const TpFamily *entry = tp_family_find (family);
  apriltag_family_t *fam;
  int h = 0;

  if (entry == NULL)
    return -1;
  fam = entry->create ();
  while (h < 3 && tp_family_decode_table_bytes (fam, h + 1) <= TP_DECODE_TABLE_BUDGET)
    h++;
  entry->destroy (fam);
  return h;
}

static gboolean
check_params (const TpDetectorParams *p, const TpFamily **entry, GError **error)
{
  if (p->family == NULL || (*entry = tp_family_find (p->family)) == NULL) {
    char *known = tp_family_list ();
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND,
        "family: unknown AprilTag family '%s' (known: %s)",
        p->family ? p->family : "(null)", known);
    g_free (known);
    return FALSE;
  }
  if (!(p->quad_decimate == 0.0
          || (p->quad_decimate >= 1.0 && p->quad_decimate <= TP_DETECT_MAX_QUAD_DECIMATE))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "quad-decimate: %g is not 0 (auto) or in 1 .. %g", p->quad_decimate,
        TP_DETECT_MAX_QUAD_DECIMATE);
    return FALSE;
  }
  /* libapriltag decimates by the whole part but scales the corners back by the value itself. */
  if (p->quad_decimate != 1.5 && p->quad_decimate != floor (p->quad_decimate)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "quad-decimate: %g is neither 1.5 nor a whole number (libapriltag would decimate by "
        "%d but scale the corners by %g)", p->quad_decimate, (int) p->quad_decimate,
        p->quad_decimate);
    return FALSE;
  }
  if (p->nthreads < 0 || p->nthreads > TP_DETECT_MAX_THREADS) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "nthreads: %d is not in 0 (all cores) .. %d", p->nthreads, TP_DETECT_MAX_THREADS);
    return FALSE;
  }
  if (!isfinite (p->quad_sigma)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "quad-sigma: %g is not finite", p->quad_sigma);
    return FALSE;
  }
  if (!(p->decode_sharpening >= 0.0) || !isfinite (p->decode_sharpening)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "decode-sharpening: %g is not a finite value >= 0", p->decode_sharpening);
    return FALSE;
  }
  if (p->max_hamming < 0 || p->max_hamming > 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "max-hamming: %d is not in 0..3", p->max_hamming);
    return FALSE;
  }
  if (isnan (p->min_margin)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "min-margin: NaN");
    return FALSE;
  }
  if (!(p->border_px >= 0.0) || !isfinite (p->border_px)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "border-px: %g is not a finite value >= 0", p->border_px);
    return FALSE;
  }
  if (p->redetect_interval < 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "redetect-interval: %d is not >= 0 (0: only when a tag is lost)", p->redetect_interval);
    return FALSE;
  }
  return TRUE;
}

/* A libapriltag detector with @entry's family registered for @max_hamming corrected bits.
 * The decode table of the family is built here, and is large for big families. */
static apriltag_detector_t *
build_detector (const TpFamily *entry, int max_hamming, apriltag_family_t **family,
    GError **error)
{
  apriltag_family_t *fam = entry->create ();
  apriltag_detector_t *td;
  guint64 bytes = tp_family_decode_table_bytes (fam, max_hamming);

  if (bytes > TP_DECODE_TABLE_BUDGET) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "max-hamming: %d for %s needs a %.1f GB decode table (limit %u MB); use at most %d",
        max_hamming, entry->name, bytes / 1e9, TP_DECODE_TABLE_BUDGET >> 20,
        tp_detector_max_hamming_for (entry->name));
    entry->destroy (fam);
    return NULL;
  }
  td = apriltag_detector_create ();
  errno = 0;
  apriltag_detector_add_family_bits (td, fam, max_hamming);
  if (errno == ENOMEM) {
    apriltag_detector_destroy (td);
    entry->destroy (fam);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED,
        "family: out of memory building the decode table of %s for max-hamming %d",
        entry->name, max_hamming);
    return NULL;
  }
  *family = fam;
  return td;
}

/* Tracking checks a tag's id on its modules inside a plain black border and the white ring
 * around that: tag16h5, tag25h9, tag36h10, tag36h11. */
static gboolean
track_family_ok (const apriltag_family_t *f)
{
  guint8 modules[TP_REFINE_MAX_MODULES];
  int w;

  return f->total_width >= f->width_at_border + 2
      && tp_family_modules (f, 0, modules, sizeof modules, &w);
}

static void
apply_numeric_params (apriltag_detector_t *td, const TpDetectorParams *p)
{
  td->quad_decimate = p->quad_decimate > 0.0 ? (float) p->quad_decimate : 1.0f;
  /* libapriltag 3.3's parallel union-find races (AprilRobotics/apriltag#387; it crashed test
   * runs here now and then): its search keeps one thread unless nthreads asks for more. The
   * corner fits, ours, use all cores. */
  td->nthreads = p->nthreads > 0 ? p->nthreads : 1;
  td->quad_sigma = (float) p->quad_sigma;
  /* With the corner fit, tagpose's own edge search (snap_quad, at full resolution) does what
   * libapriltag's refine_edges does, in a fifth of the time at the paper's geometry: its
   * search steps 0.25 px over ±(quad_decimate + 1) px, ~2.7 ms a frame of 5.5 tags at QD 13. */
  td->refine_edges = p->refine_edges && !p->refine_corners;
  td->decode_sharpening = p->decode_sharpening;
}

static void
release_detector (TpDetector *det)
{
  if (det->td == NULL)
    return;
  /* The detector uninitialises the family's decode table, so it goes first. */
  apriltag_detector_destroy (det->td);
  det->entry->destroy (det->family);
  det->td = NULL;
  det->family = NULL;
}

TpDetector *
tp_detector_new (const TpDetectorParams *params, GError **error)
{
  TpDetector *det = g_new0 (TpDetector, 1);

  TpRefineParams rp;

  tp_refine_params_init (&rp);
  det->min_contrast = rp.min_contrast;
  g_mutex_init (&det->pool_lock);
  g_cond_init (&det->pool_done);
  det->tracks = g_array_new (FALSE, FALSE, sizeof (Track));
  det->tracks_next = g_array_new (FALSE, FALSE, sizeof (Track));
  det->found = g_array_new (FALSE, FALSE, sizeof (gboolean));

  if (!tp_detector_set_params (det, params, error)) {
    tp_detector_free (det);
    return NULL;
  }
  return det;
}

gboolean
tp_detector_set_params (TpDetector *det, const TpDetectorParams *params, GError **error)
{
  const TpFamily *entry = NULL;

  g_return_val_if_fail (det != NULL && params != NULL, FALSE);

  if (!check_params (params, &entry, error))
    return FALSE;

  if (det->td == NULL || entry != det->entry || params->max_hamming != det->params.max_hamming) {
    apriltag_family_t *family = NULL;
    apriltag_detector_t *td = build_detector (entry, params->max_hamming, &family, error);
    if (td == NULL)
      return FALSE;
    release_detector (det);
    det->td = td;
    det->family = family;
    det->entry = entry;
  }

  apply_numeric_params (det->td, params);
  /* Another thread count, other helpers (made at the next batch that needs them). */
  if (det->pool != NULL && tp_detector_threads (params) - 1 != det->pool_helpers) {
    g_thread_pool_free (det->pool, FALSE, TRUE);
    det->pool = NULL;
  }
  /* New settings, a new search. */
  det->auto_qd = 0.0;
  det->auto_count = 0;
  g_array_set_size (det->tracks, 0);
  det->can_track = params->refine_corners && track_family_ok (det->family);
  det->params = *params;
  g_free (det->family_name);
  det->family_name = g_strdup (entry->name);
  det->params.family = det->family_name;
  return TRUE;
}

const TpDetectorParams *
tp_detector_get_params (const TpDetector *det)
{
  g_return_val_if_fail (det != NULL, NULL);
  return &det->params;
}

/* Without decimation libapriltag blurs (or sharpens) its input in place when quad_sigma is
 * set; the frame is borrowed and read-only, so it gets a private copy then (same detections). */
static gboolean
filters_in_place (const apriltag_detector_t *td)
{
  return !(td->quad_decimate > 1) && td->quad_sigma != 0;
}

static double
distance_to_edge (const double p[2], int width, int height)
{
  /* The pixel grid spans [-0.5, width - 0.5] × [-0.5, height - 0.5] in OpenCV pixels. */
  double d = MIN (p[0] + 0.5, width - 0.5 - p[0]);
  d = MIN (d, p[1] + 0.5);
  return MIN (d, height - 0.5 - p[1]);
}

/* TRUE when the whole tag, its white quiet zone included, lies at least @border px inside the
 * image. A tag cut by the image edge is still decoded when only its border is cut, but libapriltag
 * then fits the quad to the edge of the image and reports corners up to tens of px off, some of
 * them well inside the image: checking the corners alone lets such tags through. */
static gboolean
quiet_zone_inside (const TpDetection *d, const apriltag_family_t *family, int width, int height,
    double border)
{
  /* The tag square [-1, 1]² spans width_at_border modules; the tag, total_width modules. */
  const double k = (double) family->total_width / family->width_at_border;
  const double square[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };

  for (int c = 0; c < 4; c++) {
    double p[2], w;
    if (distance_to_edge (d->corners[c], width, height) < border)
      return FALSE;
    w = d->H[6] * k * square[c][0] + d->H[7] * k * square[c][1] + d->H[8];
    p[0] = (d->H[0] * k * square[c][0] + d->H[1] * k * square[c][1] + d->H[2]) / w;
    p[1] = (d->H[3] * k * square[c][0] + d->H[4] * k * square[c][1] + d->H[5]) / w;
    if (!(w > 0) || distance_to_edge (p, width, height) < border)
      return FALSE;
  }
  return TRUE;
}

/* A detection before its corner fit: not refined, no bloom, no edge noise, not tracked. */
static void
init_detection (TpDetection *out)
{
  memset (out, 0, sizeof *out);
  out->refined = FALSE;
  out->bloom_px = NAN;
  out->bloom_sigma_px = NAN;
  for (int e = 0; e < 4; e++)
    for (int k = 0; k < 3; k++)
      out->edge_cov[e][k] = NAN;
  out->bloom_shared_sd_px = out->bloom_own_sd_px = 0.0;
  out->tracked = FALSE;
  out->profile_fitted = FALSE;
}

/* Gives @d the quad @corners with its homography and centre. FALSE (@d untouched) when the
 * quad is degenerate. */
static gboolean
set_corners (TpDetection *d, const double corners[4][2])
{
  double H[9], centre[2];

  if (!tp_quad_homography (corners, H) || !tp_quad_center (corners, centre))
    return FALSE;
  memcpy (d->corners, corners, sizeof d->corners);
  memcpy (d->H, H, sizeof H);
  memcpy (d->center, centre, sizeof centre);
  return TRUE;
}

/* Copies @ad into @out, moving every coordinate by -0.5 px (libapriltag -> OpenCV). */
static void
convert_detection (const apriltag_detection_t *ad, TpDetection *out)
{
  init_detection (out);
  out->id = ad->id;
  out->hamming = ad->hamming;
  out->decision_margin = ad->decision_margin;
  out->center[0] = ad->c[0] - 0.5;
  out->center[1] = ad->c[1] - 0.5;
  for (int i = 0; i < 4; i++) {
    out->corners[i][0] = ad->p[i][0] - 0.5;
    out->corners[i][1] = ad->p[i][1] - 0.5;
  }
  /* H' = T(-0.5)·H: each of the first two rows loses 0.5 × the third. */
  for (int c = 0; c < 3; c++) {
    double h2 = MATD_EL (ad->H, 2, c);
    out->H[c] = MATD_EL (ad->H, 0, c) - 0.5 * h2;
    out->H[3 + c] = MATD_EL (ad->H, 1, c) - 0.5 * h2;
    out->H[6 + c] = h2;
  }
}

/* The frame the corner fits and the saturation count read: the caller's plane, at its own
 * depth (the quad search may have seen an 8-bit copy). */
typedef struct {
  const void *data;
  int width, height;
  int stride;             /* bytes */
  int bits;               /* 0: 8-bit pixels; else 16-bit ones with this many significant bits */
  double scale;           /* 8-bit DN per pixel value: 1, or 255 / (2^bits − 1) */
} Frame;

/* Pixel (@u, @v) of @f, in 8-bit DN. */
static inline double
frame_pixel (const Frame *f, int u, int v)
{
  if (f->bits == 0)
    return ((const guint8 *) f->data)[(gsize) v * f->stride + u];
  return ((const guint16 *) f->data)[(gsize) v * (f->stride / 2) + u] * f->scale;
}

/* The bilinear value of @f at (@x, @y) px into @value, 8-bit DN; FALSE outside the pixel
 * centres. */
static inline gboolean
frame_sample (const Frame *f, double x, double y, double *value)
{
  int u, v;
  double fx, fy;

  if (!(x >= 0.0 && y >= 0.0 && x <= f->width - 1 && y <= f->height - 1))
    return FALSE;
  u = MIN ((int) x, f->width - 2);
  v = MIN ((int) y, f->height - 2);
  fx = x - u;
  fy = y - v;
  *value = (1.0 - fy) * ((1.0 - fx) * frame_pixel (f, u, v) + fx * frame_pixel (f, u + 1, v))
      + fy * ((1.0 - fx) * frame_pixel (f, u, v + 1) + fx * frame_pixel (f, u + 1, v + 1));
  return TRUE;
}

/* Replaces libapriltag's corners, centre and homography by those of tagpose's edge fit; keeps
 * them where the fit fails (low contrast, tiny modules): the solvers still get a quad. */
static void
refine_detection (const TpDetector *det, const Frame *f, TpDetection *d)
{
  TpRefineParams rp;
  TpRefineStats stats;
  double corners[4][2];
  guint8 modules[TP_REFINE_MAX_MODULES];
  int w;

  tp_refine_params_init (&rp);
  rp.width_at_border = det->family->width_at_border;
  rp.camera = det->params.camera;
  /* Until converged (tp-refine stops once no corner moves, or would move on the next pass, by
   * 1e-4 px): a tracked tag's fit, seeded from its prediction, then ends where a detected
   * one's, seeded by libapriltag, does. */
  rp.max_passes = REFINE_MAX_PASSES;
  /* With the tag's modules the edge fit measures and removes the bloom (tp-refine.h). */
  if (det->params.correct_bloom
      && tp_family_modules (det->family, d->id, modules, sizeof modules, &w))
    rp.modules = modules;
  memcpy (corners, d->corners, sizeof corners);
  if (!(f->bits == 0
          ? tp_refine_quad (f->data, f->width, f->height, f->stride, corners, &rp, &stats, NULL)
          : tp_refine_quad_u16 (f->data, f->width, f->height, f->stride, f->bits, corners, &rp,
              &stats, NULL)))
    return;
  d->bloom_px = stats.bloom_px;
  d->bloom_sigma_px = stats.bloom_sigma_px;
  if (!set_corners (d, (const double (*)[2]) corners))
    return;
  memcpy (d->edge_cov, stats.edge_cov, sizeof d->edge_cov);
  d->refined = TRUE;
}

/* The nearest pixel index to @x >= -0.5 (lround's, but for exact ties below 0), or -1 below. */
static inline int
nearest_index (double x)
{
  return x < -0.5 ? -1 : (int) (x + 0.5);
}

/* The share of the pixels within TP_DETECT_SATURATION_BAND_PX of the quad's edges (sampled at
 * whole px along each edge, at most SATURATION_POINTS of them, whole px across, nearest pixel)
 * that are at the frame's maximum (255, or 2^bits − 1). */
#define SATURATION_POINTS 128   /* per edge: a share, told as well by fewer (every px along
                                   450 px edges took a tenth of the fit time) */

G_ALWAYS_INLINE static inline float
edge_saturation_any (const Frame *f, const double corners[4][2], const gboolean wide)
{
  const int width = f->width, height = f->height;
  const guint max = !wide ? 255u : (1u << f->bits) - 1u;
  const gsize stride = !wide ? (gsize) f->stride : (gsize) f->stride / 2;
  guint64 n = 0, clipped = 0;

  for (int e = 0; e < 4; e++) {
    const double *a = corners[e], *b = corners[(e + 1) % 4];
    double d[2] = { b[0] - a[0], b[1] - a[1] }, len = hypot (d[0], d[1]), nrm[2];
    if (!(len >= 1.0) || !(len < (double) G_MAXINT))
      continue;
    nrm[0] = d[1] / len;
    nrm[1] = -d[0] / len;
    const int step = MAX (1, (int) ceil (len / SATURATION_POINTS));
    for (int i = 0; i <= (int) len; i += step) {
      const double x0 = a[0] + d[0] * i / len, y0 = a[1] + d[1] * i / len;
      for (int k = -TP_DETECT_SATURATION_BAND_PX; k <= TP_DETECT_SATURATION_BAND_PX; k++) {
        const double x = x0 + k * nrm[0], y = y0 + k * nrm[1];
        int u, v;
        if (!(x < width - 0.5 && y < height - 0.5))
          continue;
        u = nearest_index (x);
        v = nearest_index (y);
        if (u < 0 || v < 0)
          continue;
        n++;
        if (!wide)
          clipped += ((const guint8 *) f->data)[(gsize) v * stride + u] >= max;
        else
          clipped += ((const guint16 *) f->data)[(gsize) v * stride + u] >= max;
      }
    }
  }
  return n > 0 ? (float) ((double) clipped / n) : 0.0f;
}

static float
edge_saturation (const Frame *f, const double corners[4][2])
{
  return f->bits == 0 ? edge_saturation_any (f, corners, FALSE)
      : edge_saturation_any (f, corners, TRUE);
}

/* The frame's bloom: each tag's own δ pooled with the frame's (tp_maths_pool_bloom, which
 * says why); tags that measured none get the frame's. The corners move by the change. */
static void
pool_bloom (const TpDetector *det, GArray *dets)
{
  const guint n = dets->len;
  double *own = g_new (double, 5 * n), *sigma = own + n, *pooled = own + 2 * n;
  double *shared_sd = own + 3 * n, *own_sd = own + 4 * n;

  for (guint i = 0; i < n; i++) {
    const TpDetection *d = &g_array_index (dets, TpDetection, i);
    own[i] = d->bloom_px;
    sigma[i] = d->bloom_sigma_px;
  }
  if (n == 0 || !tp_maths_pool_bloom ((int) n, own, sigma, pooled, shared_sd, own_sd)) {
    g_free (own);
    return;
  }
  for (guint i = 0; i < n; i++) {
    TpDetection *d = &g_array_index (dets, TpDetection, i);
    double corners[4][2], here = isfinite (own[i]) ? own[i] : 0.0;

    if (!d->refined)
      continue;
    d->bloom_shared_sd_px = shared_sd[i];
    d->bloom_own_sd_px = own_sd[i];
    if (pooled[i] == here) {
      d->bloom_px = pooled[i];   /* the corners already carry it */
      continue;
    }
    memcpy (corners, d->corners, sizeof corners);
    if (!tp_refine_move_edges (corners, det->params.camera, pooled[i] - here)
        || !set_corners (d, (const double (*)[2]) corners))
      continue;
    d->bloom_px = pooled[i];
  }
  g_free (own);
}

/* Fits the frame's clipped edge profile with its tags' corners (tp-profile.h) when a tag clips
 * with an edge near a pixel axis (under PROFILE_MAX_SWEEP_PX of rows or columns), where the
 * window sum keeps the clipped edges' pixel-phase error, and takes those corners unless the fit
 * fails or moves a corner by more than PROFILE_MAX_MOVE_PX (then the frame keeps the edge
 * fit's). */
#define PROFILE_MAX_MOVE_PX 0.5       /* the edge fit's corners are off by at most ~0.2 px there */
#define PROFILE_MAX_SWEEP_PX 16.0      /* an edge that crosses fewer rows or columns (2° on the
                                          paper's 450 px tags) keeps the window sum's phase
                                          error (tests/test-imaging.c: 1° leaves 0.27 µm, 0° 5 µm) */

static const TpCamera *distortion_of (const TpDetector *det);

static void
fit_profile (TpDetector *det, const Frame *f, GArray *dets)
{
  const guint n = dets->len;
  TpProfileTag *tags;
  guint8 (*modules)[TP_REFINE_MAX_MODULES];
  guint *index, m = 0;
  gboolean aligned = FALSE;

  if (n == 0)
    return;
  for (guint i = 0; i < n; i++) {
    const TpDetection *d = &g_array_index (dets, TpDetection, i);
    aligned = aligned || (d->refined && d->saturated_fraction > TP_DETECT_OVEREXPOSED_FRACTION
        && tp_quad_axis_sweep_px (d->corners) < PROFILE_MAX_SWEEP_PX);
  }
  if (!aligned)
    return;
  tags = g_new (TpProfileTag, n);
  modules = g_malloc (sizeof *modules * n);
  index = g_new (guint, n);
  for (guint i = 0; i < n; i++) {
    const TpDetection *d = &g_array_index (dets, TpDetection, i);
    int w;
    if (!d->refined || !tp_family_modules (det->family, d->id, modules[m], TP_REFINE_MAX_MODULES,
            &w))
      continue;
    memcpy (tags[m].corners, d->corners, sizeof tags[m].corners);
    tags[m].modules = modules[m];
    tags[m].width_at_border = w;
    index[m++] = i;
  }
  if (m > 0
      && tp_profile_fit (f->data, f->width, f->height, f->stride, f->bits, distortion_of (det),
          tags, (int) m, NULL, NULL)) {
    double worst = 0.0;
    for (guint k = 0; k < m; k++) {
      const TpDetection *d = &g_array_index (dets, TpDetection, index[k]);
      for (int c = 0; c < 4; c++)
        worst = MAX (worst, hypot (tags[k].corners[c][0] - d->corners[c][0],
                tags[k].corners[c][1] - d->corners[c][1]));
    }
    if (worst <= PROFILE_MAX_MOVE_PX) {
      for (guint k = 0; k < m; k++) {
        TpDetection *d = &g_array_index (dets, TpDetection, index[k]);
        if (set_corners (d, (const double (*)[2]) tags[k].corners))
          d->profile_fitted = TRUE;
      }
      det->stats.profile_fitted = TRUE;
    }
  }
  g_free (tags);
  g_free (modules);
  g_free (index);
}

/* ---- The per-tag work, on the calling thread and the detector's helpers ---- */

/* A batch of per-tag items: each thread takes the next until none is left. */
typedef struct _Batch Batch;
struct _Batch {
  const TpDetector *det;
  const Frame *frame;
  guint n;                        /* items */
  void (*work) (Batch *batch, guint i);
  GArray *dets;                   /* TpDetection: item i's tag */
  const Track *tracks;            /* tracking: the tags to look for */
  gboolean *found;                /* tracking: item i's tag was found */
  gint next;                      /* atomic: the next item to take */
  gint lost;                      /* atomic, tracking: a tag was lost, the frame will be
                                     searched: the other items need not be measured */
};

static void
batch_work (Batch *b)
{
  guint i;

  while ((i = (guint) g_atomic_int_add (&b->next, 1)) < b->n)
    b->work (b, i);
}

static void
helper_func (gpointer data, gpointer user_data)
{
  TpDetector *det = user_data;

  batch_work (data);
  g_mutex_lock (&det->pool_lock);
  if (--det->pool_pending == 0)
    g_cond_signal (&det->pool_done);
  g_mutex_unlock (&det->pool_lock);
}

/* Runs @b on up to tp_detector_threads() threads, the caller's among them, and returns when
 * every item is done. The helpers are made once (exclusive threads of a GThreadPool, which
 * start at once and wait for work); if they cannot be made the caller does all the work. */
static void
run_batch (TpDetector *det, Batch *b)
{
  const int threads = tp_detector_threads (&det->params);
  int helpers = MIN (threads, (int) b->n) - 1;

  if (helpers > 0 && det->pool == NULL) {
    det->pool = g_thread_pool_new (helper_func, det, threads - 1, TRUE, NULL);
    det->pool_helpers = det->pool != NULL ? threads - 1 : 0;
  }
  helpers = det->pool != NULL ? MIN (helpers, det->pool_helpers) : 0;
  if (helpers > 0) {
    g_mutex_lock (&det->pool_lock);
    det->pool_pending = helpers;
    g_mutex_unlock (&det->pool_lock);
    for (int i = 0; i < helpers; i++)
      if (!g_thread_pool_push (det->pool, b, NULL)) {
        g_mutex_lock (&det->pool_lock);
        det->pool_pending--;
        g_mutex_unlock (&det->pool_lock);
      }
  }
  batch_work (b);
  if (helpers > 0) {
    g_mutex_lock (&det->pool_lock);
    while (det->pool_pending > 0)
      g_cond_wait (&det->pool_done, &det->pool_lock);
    g_mutex_unlock (&det->pool_lock);
  }
}

static gboolean snap_quad (const TpDetector *det, const Frame *f, double corners[4][2]);

/* After libapriltag: the edge search (refine_edges; libapriltag's own is off when the corners
 * are fitted), the corner fit and the saturation count of detection @i. */
static void
refine_item (Batch *b, guint i)
{
  TpDetection *d = &g_array_index (b->dets, TpDetection, i);

  if (b->det->params.refine_corners) {
    if (b->det->params.refine_edges) {
      double snapped[4][2];
      memcpy (snapped, d->corners, sizeof snapped);
      /* Where no edge shows (a cut or faint tag) the fit starts from libapriltag's quad. */
      if (snap_quad (b->det, b->frame, snapped))
        memcpy (d->corners, snapped, sizeof snapped);
    }
    refine_detection (b->det, b->frame, d);
  }
  d->saturated_fraction = edge_saturation (b->frame, (const double (*)[2]) d->corners);
}

static void
refine_all (TpDetector *det, const Frame *frame, GArray *dets)
{
  Batch b = { det, frame, dets->len, refine_item, dets, NULL, NULL, 0, 0 };

  run_batch (det, &b);
}

/* ---- Tracking ---- */

/* The detector's lens model when it has distortion, else NULL: ideal pixels are image pixels. */
static const TpCamera *
distortion_of (const TpDetector *det)
{
  const TpCamera *cam = det->params.camera;

  return cam != NULL && tp_camera_has_distortion (cam) ? cam : NULL;
}

static void
image_to_ideal (const TpCamera *cam, const double *image, int n, double *ideal)
{
  if (cam != NULL)
    tp_camera_undistort_points (cam, image, n, ideal);
  else
    memmove (ideal, image, sizeof (double) * 2 * n);
}

/* Up to 4 points. @ideal may alias @image. */
static void
ideal_to_image (const TpCamera *cam, const double *ideal, int n, double *image)
{
  double rays[3 * 4];

  g_assert (n <= 4);
  if (cam == NULL) {
    memmove (image, ideal, sizeof (double) * 2 * n);
    return;
  }
  for (int i = 0; i < n; i++) {
    rays[3 * i] = (ideal[2 * i] - cam->K[2]) / cam->K[0];
    rays[3 * i + 1] = (ideal[2 * i + 1] - cam->K[5]) / cam->K[4];
    rays[3 * i + 2] = 1.0;
  }
  tp_camera_project (cam, NULL, rays, n, image);
}

/* The total least-squares line n·p = c through @pts (@n of them, those with @keep or all when
 * it is NULL) into @line (n0, n1, c). */
static void
tls_line (const double (*pts)[2], const gboolean *keep, int n, double line[3])
{
  double m[2] = { 0.0, 0.0 }, sxx = 0.0, sxy = 0.0, syy = 0.0, angle;
  int k = 0;

  for (int i = 0; i < n; i++)
    if (keep == NULL || keep[i]) {
      m[0] += pts[i][0];
      m[1] += pts[i][1];
      k++;
    }
  m[0] /= k;
  m[1] /= k;
  for (int i = 0; i < n; i++)
    if (keep == NULL || keep[i]) {
      double dx = pts[i][0] - m[0], dy = pts[i][1] - m[1];
      sxx += dx * dx;
      sxy += dx * dy;
      syy += dy * dy;
    }
  angle = 0.5 * atan2 (2.0 * sxy, sxx - syy);
  line[0] = -sin (angle);
  line[1] = cos (angle);
  line[2] = line[0] * m[0] + line[1] * m[1];
}

/* Profiles across each edge of a predicted quad, over the middle SNAP_SPAN of it, and the
 * samples of a profile per module (its step is at least 1 px). */
#define SNAP_PROFILES 12
#define SNAP_SPAN 0.6
#define SNAP_STEPS_PER_MODULE 20.0
#define SNAP_MAX_STEPS 128
/* The edge fit needs this many px per module (tp-refine.c). */
#define SNAP_MIN_MODULE_PX 2.5
/* Profiles whose step is off the line by more than this (px, or 3 robust sigmas) are left out. */
#define SNAP_OUTLIER_PX 0.5

/* Moves each edge of the quad @corners (a prediction, px; in and out) onto the tag's outer
 * edge within TP_DETECT_TRACK_RANGE_MODULES of it: on profiles across the edge, the strongest
 * dark-to-light step outwards, placed by the centroid of the step between the black border's
 * level and the white ring's; one robust line per edge, in undistorted pixels, and their
 * intersections. A coarse measurement (~0.1 px) that brings the edge fit's windows (a few px)
 * onto the edges. FALSE when an edge shows no such step of min_contrast DN on most profiles,
 * or the quad is degenerate. */
static gboolean
snap_quad (const TpDetector *det, const Frame *f, double corners[4][2])
{
  const double min_contrast = det->min_contrast;
  const TpCamera *cam = distortion_of (det);
  const double wb = det->family->width_at_border;
  double quad[4][2], centre[2], lines[4][3];

  image_to_ideal (cam, &corners[0][0], 4, &quad[0][0]);
  if (!tp_maths_quad_is_convex ((const double (*)[2]) quad, NULL)
      || !tp_maths_quad_center ((const double (*)[2]) quad, centre))
    return FALSE;
  for (int e = 0; e < 4; e++) {
    const double *a = quad[e], *b = quad[(e + 1) % 4];
    const double d[2] = { b[0] - a[0], b[1] - a[1] }, len = hypot (d[0], d[1]);
    const double module = len / wb;
    double n[2], step, m, range, prof[SNAP_MAX_STEPS], pts[SNAP_PROFILES][2];
    double res[SNAP_PROFILES], limit;
    gboolean keep[SNAP_PROFILES];
    int h, q1, q2, s0, n_steps, k_lo, k_hi, n_pts = 0, n_keep = 0;

    if (!(module >= SNAP_MIN_MODULE_PX))
      return FALSE;
    n[0] = d[1] / len;
    n[1] = -d[0] / len;
    if (n[0] * (a[0] - centre[0]) + n[1] * (a[1] - centre[1]) < 0.0) {
      n[0] = -n[0];
      n[1] = -n[1];
    }
    /* In profile steps: the module m, the search range, the gradient's half-width h, and the
     * level reads q1..q2 off the step, inside the border module and the white ring. */
    step = MAX (1.0, module / SNAP_STEPS_PER_MODULE);
    m = module / step;
    range = TP_DETECT_TRACK_RANGE_MODULES * m;
    h = CLAMP ((int) lround (0.1 * m), 1, 3);
    q2 = MAX (1, (int) floor (0.45 * m));
    q1 = CLAMP ((int) lround (0.15 * m), 1, q2);
    s0 = -(int) ceil (range) - q2 - h;
    n_steps = 1 - 2 * s0;
    g_assert (n_steps <= SNAP_MAX_STEPS);
    k_lo = -(int) floor (range) - s0;
    k_hi = (int) floor (range) - s0;

    for (int j = 0; j < SNAP_PROFILES; j++) {
      const double t = 0.5 - 0.5 * SNAP_SPAN + SNAP_SPAN * j / (SNAP_PROFILES - 1);
      const double p[2] = { a[0] + t * d[0], a[1] + t * d[1] };
      double ends[2][2], best = -INFINITY, black = 0.0, white = 0.0, sum = 0.0, s;
      gboolean inside = TRUE;
      int kb = -1;

      /* The profile's ends in the image; the distortion is affine over it. */
      for (int k = 0; k < 2; k++) {
        double sk = (k == 0 ? s0 : -s0) * step;
        ends[k][0] = p[0] + sk * n[0];
        ends[k][1] = p[1] + sk * n[1];
      }
      ideal_to_image (cam, &ends[0][0], 2, &ends[0][0]);
      for (int k = 0; k < n_steps && inside; k++) {
        double u = (double) k / (n_steps - 1);
        inside = frame_sample (f, ends[0][0] + u * (ends[1][0] - ends[0][0]),
            ends[0][1] + u * (ends[1][1] - ends[0][1]), &prof[k]);
      }
      if (!inside)
        continue;
      for (int k = k_lo; k <= k_hi; k++) {
        double g = 0.0;
        for (int i = 1; i <= h; i++)
          g += prof[k + i] - prof[k - i];
        if (g > best) {
          best = g;
          kb = k;
        }
      }
      for (int i = q1; i <= q2; i++) {
        black += prof[kb - i] / (q2 - q1 + 1);
        white += prof[kb + i] / (q2 - q1 + 1);
      }
      if (!(white - black >= min_contrast))
        continue;
      /* A step from black to white between profile points kb - q1 and kb + q1 leaves
       * (position − first point + 1/2) points' worth of darkness below white. */
      for (int k = kb - q1; k <= kb + q1; k++)
        sum += (white - prof[k]) / (white - black);
      s = (s0 + kb - q1 - 0.5 + sum) * step;
      pts[n_pts][0] = p[0] + s * n[0];
      pts[n_pts][1] = p[1] + s * n[1];
      n_pts++;
    }
    if (n_pts < SNAP_PROFILES / 2)
      return FALSE;
    tls_line ((const double (*)[2]) pts, NULL, n_pts, lines[e]);
    for (int j = 0; j < n_pts; j++)
      res[j] = fabs (lines[e][0] * pts[j][0] + lines[e][1] * pts[j][1] - lines[e][2]);
    {
      double copy[SNAP_PROFILES];
      memcpy (copy, res, sizeof (double) * n_pts);
      limit = MAX (SNAP_OUTLIER_PX, 3.0 * 1.4826 * tp_maths_median (copy, n_pts));
    }
    for (int j = 0; j < n_pts; j++)
      n_keep += keep[j] = res[j] <= limit;
    if (n_keep < SNAP_PROFILES / 2)
      return FALSE;
    tls_line ((const double (*)[2]) pts, keep, n_pts, lines[e]);
  }
  for (int c = 0; c < 4; c++) {
    const double *l0 = lines[(c + 3) % 4], *l1 = lines[c];
    double den = l0[0] * l1[1] - l0[1] * l1[0];
    if (!(fabs (den) > 1e-6))
      return FALSE;
    quad[c][0] = (l0[2] * l1[1] - l1[2] * l0[1]) / den;
    quad[c][1] = (l0[0] * l1[2] - l1[0] * l0[2]) / den;
  }
  if (!tp_maths_quad_is_convex ((const double (*)[2]) quad, NULL))
    return FALSE;
  ideal_to_image (cam, &quad[0][0], 4, &corners[0][0]);
  return TRUE;
}

/* The mean of five reads about the point (@x, @y) of the tag square (the module's middle and
 * a quarter module either way) through the ideal-pixel homography @H, into @value (8-bit
 * DN). FALSE when a read leaves the image. */
static gboolean
read_module (const Frame *f, const TpCamera *cam, const double H[9], double module,
    double x, double y, double *value)
{
  static const double offsets[5][2] = { { 0, 0 }, { -1, 0 }, { 1, 0 }, { 0, -1 }, { 0, 1 } };
  double sum = 0.0;

  for (int i = 0; i < 5; i++) {
    double p[2], v;
    tp_maths_homography_apply (H, x + 0.25 * module * offsets[i][0],
        y + 0.25 * module * offsets[i][1], p);
    ideal_to_image (cam, p, 1, p);
    if (!frame_sample (f, p[0], p[1], &v))
      return FALSE;
    sum += v;
  }
  *value = sum / 5.0;
  return TRUE;
}

/* Least squares of v = c0 + c1·x + c2·y from the normal equations @A (3×3, row-major, the
 * upper triangle filled) and @r; FALSE when singular. */
static gboolean
solve_plane (double A[9], const double r[3], double c[3])
{
  double det;

  A[3] = A[1];
  A[6] = A[2];
  A[7] = A[5];
  det = A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6])
      + A[2] * (A[3] * A[7] - A[4] * A[6]);
  if (!(fabs (det) > 1e-12))
    return FALSE;
  for (int k = 0; k < 3; k++) {
    double M[9];
    memcpy (M, A, sizeof M);
    for (int i = 0; i < 3; i++)
      M[3 * i + k] = r[i];
    c[k] = (M[0] * (M[4] * M[8] - M[5] * M[7]) - M[1] * (M[3] * M[8] - M[5] * M[6])
        + M[2] * (M[3] * M[7] - M[4] * M[6])) / det;
  }
  return TRUE;
}

/* The largest tag (total_width, modules) whose code check_code() reads. */
#define CHECK_MAX_WIDTH 16

/* Checks that the fitted quad of @d holds tag @d->id, reading it as libapriltag decodes:
 * each code module's value less a threshold halfway between the black border's level and the
 * white ring's (each fitted as a plane over the tag: the light may change across it), the
 * values sharpened by decode_sharpening (libapriltag's Laplacian over the code modules), a bit
 * white when positive. Sets @d->hamming to the bits that differ from the id's code and
 * @d->decision_margin to libapriltag's measure (the lesser of the mean value of the bits read
 * white and of those read black, DN). TRUE when the count is at most max_hamming, the margin
 * at least min_margin and the border's contrast at least min_contrast. */
static gboolean
check_code (const TpDetector *det, const Frame *f, TpDetection *d)
{
  const double min_contrast = det->min_contrast;
  const apriltag_family_t *fam = det->family;
  const int w = fam->width_at_border, tw = fam->total_width, lo = (w - tw) / 2;
  const double module = 2.0 / w;
  const TpCamera *cam = distortion_of (det);
  const guint64 code = fam->codes[d->id];
  double quad[4][2], H[9], A[2][9] = { { 0 } }, r[2][3] = { { 0 } }, level[2][3];
  double values[CHECK_MAX_WIDTH * CHECK_MAX_WIDTH] = { 0 };
  double white_score = 0.0, black_score = 0.0, n_white = 1.0, n_black = 1.0;
  const double k = det->params.decode_sharpening;
  int errors = 0;

  g_assert (tw <= CHECK_MAX_WIDTH);
  image_to_ideal (cam, &d->corners[0][0], 4, &quad[0][0]);
  if (!tp_maths_quad_homography ((const double (*)[2]) quad, H))
    return FALSE;
  /* The levels: the border's modules (0 and w − 1) are black, the ring around it white. */
  for (int my = -1; my <= w; my++)
    for (int mx = -1; mx <= w; mx++) {
      const int ring = mx == -1 || mx == w || my == -1 || my == w ? 1
          : mx == 0 || mx == w - 1 || my == 0 || my == w - 1 ? 0 : -1;
      const double x = -1.0 + (mx + 0.5) * module, y = -1.0 + (my + 0.5) * module;
      const double row[3] = { 1.0, x, y };
      double v;
      if (ring < 0)
        continue;
      if (!read_module (f, cam, H, module, x, y, &v))
        return FALSE;
      for (int i = 0; i < 3; i++) {
        for (int j = i; j < 3; j++)
          A[ring][3 * i + j] += row[i] * row[j];
        r[ring][i] += row[i] * v;
      }
    }
  if (!solve_plane (A[0], r[0], level[0]) || !solve_plane (A[1], r[1], level[1])
      || !(level[1][0] - level[0][0] >= min_contrast))
    return FALSE;
  /* libapriltag's layout: bit i is the (nbits − 1 − i)-th bit of the code, at module
   * (bit_x, bit_y) of the border's grid; 1 is white. Its values sit in a total_width² grid,
   * zero but at the code modules, which is what it sharpens. */
  for (guint i = 0; i < fam->nbits; i++) {
    const double x = -1.0 + (fam->bit_x[i] + 0.5) * module;
    const double y = -1.0 + (fam->bit_y[i] + 0.5) * module;
    const double threshold = 0.5 * (level[0][0] + level[1][0] + (level[0][1] + level[1][1]) * x
        + (level[0][2] + level[1][2]) * y);
    double v;
    if (!read_module (f, cam, H, module, x, y, &v))
      return FALSE;
    values[(fam->bit_y[i] - lo) * tw + fam->bit_x[i] - lo] = v - threshold;
  }
  for (guint i = 0; i < fam->nbits; i++) {
    const int x = fam->bit_x[i] - lo, y = fam->bit_y[i] - lo;
    const gboolean want = (code >> (fam->nbits - 1 - i)) & 1;
    double v = values[y * tw + x], laplacian = 4.0 * v;
    if (x > 0)
      laplacian -= values[y * tw + x - 1];
    if (x < tw - 1)
      laplacian -= values[y * tw + x + 1];
    if (y > 0)
      laplacian -= values[(y - 1) * tw + x];
    if (y < tw - 1)
      laplacian -= values[(y + 1) * tw + x];
    v += k * laplacian;
    errors += (v > 0.0) != want;
    if (v > 0.0) {
      white_score += v;
      n_white++;
    } else {
      black_score -= v;
      n_black++;
    }
  }
  d->hamming = errors;
  d->decision_margin = (float) MIN (white_score / n_white, black_score / n_black);
  return errors <= det->params.max_hamming && d->decision_margin >= det->params.min_margin;
}

/* Measures tracked tag @t in @f into @d: its predicted corners, the coarse edge search, the
 * edge fit (as detections get), the border and the id check. FALSE when it is lost. */
static gboolean
measure_track (const TpDetector *det, const Frame *f, const Track *t, TpDetection *d)
{
  init_detection (d);
  d->id = t->id;
  for (int c = 0; c < 4; c++)
    for (int k = 0; k < 2; k++)
      d->corners[c][k] = t->corners[c][k] + t->motion[c][k];
  if (!snap_quad (det, f, d->corners))
    return FALSE;
  refine_detection (det, f, d);
  if (!d->refined
      || !quiet_zone_inside (d, det->family, f->width, f->height, det->params.border_px)
      || !check_code (det, f, d))
    return FALSE;
  d->saturated_fraction = edge_saturation (f, (const double (*)[2]) d->corners);
  d->tracked = TRUE;
  return TRUE;
}

static void
track_item (Batch *b, guint i)
{
  b->found[i] = !g_atomic_int_get (&b->lost) && measure_track (b->det, b->frame,
      &b->tracks[i], &g_array_index (b->dets, TpDetection, i));
  if (!b->found[i])
    g_atomic_int_set (&b->lost, 1);
}

/* Tracking is due: allowed, tags known in a frame of this size, and no search due. */
static gboolean
tracking_due (const TpDetector *det, int width, int height)
{
  const TpDetectorParams *p = &det->params;

  return p->tracking && det->can_track && det->tracks->len > 0 && width == det->track_width
      && height == det->track_height
      && (p->redetect_interval == 0 || det->since_search + 1 < p->redetect_interval);
}

/* Measures every tracked tag in @frame into @out (in the tracks' order); FALSE (@out
 * emptied) when one is lost. */
static gboolean
track_all (TpDetector *det, const Frame *frame, GArray *out)
{
  const guint n = det->tracks->len;
  Batch b = { det, frame, n, track_item, out, (const Track *) det->tracks->data, NULL, 0, 0 };

  g_array_set_size (out, n);
  g_array_set_size (det->found, n);
  b.found = (gboolean *) det->found->data;
  run_batch (det, &b);
  for (guint i = 0; i < n; i++)
    if (!b.found[i]) {
      g_array_set_size (out, 0);
      return FALSE;
    }
  return TRUE;
}

/* The frame's tags become the tracks, each with its corners' motion since the last frame
 * (the same id, the nearest centre). */
static void
remember_tracks (TpDetector *det, const GArray *dets, int width, int height)
{
  GArray *next = det->tracks_next;

  g_array_set_size (next, 0);
  for (guint i = 0; i < dets->len; i++) {
    const TpDetection *d = &g_array_index (dets, TpDetection, i);
    const Track *prev = NULL;
    double best = INFINITY;
    Track t;

    t.id = d->id;
    memcpy (t.corners, d->corners, sizeof t.corners);
    memcpy (t.center, d->center, sizeof t.center);
    for (guint j = 0; j < det->tracks->len; j++) {
      const Track *o = &g_array_index (det->tracks, Track, j);
      double dist = hypot (o->center[0] - d->center[0], o->center[1] - d->center[1]);
      if (o->id == d->id && dist < best) {
        best = dist;
        prev = o;
      }
    }
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++)
        t.motion[c][k] = prev != NULL ? d->corners[c][k] - prev->corners[c][k] : 0.0;
    g_array_append_val (next, t);
  }
  det->tracks_next = det->tracks;
  det->tracks = next;
  det->track_width = width;
  det->track_height = height;
}

void
tp_detector_reset_tracking (TpDetector *det)
{
  g_return_if_fail (det != NULL);
  g_array_set_size (det->tracks, 0);
}

void
tp_detector_get_stats (const TpDetector *det, TpDetectorStats *stats)
{
  g_return_if_fail (det != NULL && stats != NULL);
  *stats = det->stats;
}

/* apriltag_detector_detect() is not reentrant for one detector (shared worker pool, timing
 * profile, and here the scratch copy): callers serialise per TpDetector. */
/* The size of the image libapriltag's quad search works on: @width × @height decimated as
 * image_u8_decimate() does (1.5 is a special case there; other factors are truncated). */
static void
quad_image_size (float quad_decimate, int width, int height, int *w, int *h)
{
  if (quad_decimate == 1.5f) {
    *w = width / 3 * 2;
    *h = height / 3 * 2;
  } else if (quad_decimate > 1) {
    int factor = (int) quad_decimate;
    *w = 1 + (width - 1) / factor;
    *h = 1 + (height - 1) / factor;
  } else {
    *w = width;
    *h = height;
  }
}

/* Refuses a frame whose quad-search image libapriltag cannot take (it would crash or abort). */
static gboolean
check_quad_image (float quad_decimate, int width, int height, GError **error)
{
  int w, h;

  quad_image_size (quad_decimate, width, height, &w, &h);
  if (w < TP_DETECT_MIN_QUAD_IMAGE || h < TP_DETECT_MIN_QUAD_IMAGE) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "detect: a %d×%d px frame at quad-decimate %g leaves %d×%d px for the quad search, "
        "under the %d×%d libapriltag needs: lower quad-decimate", width, height,
        quad_decimate, w, h, TP_DETECT_MIN_QUAD_IMAGE, TP_DETECT_MIN_QUAD_IMAGE);
    return FALSE;
  }
  if (w >= TP_DETECT_MAX_QUAD_IMAGE || h >= TP_DETECT_MAX_QUAD_IMAGE) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "detect: a %d×%d px frame at quad-decimate %g leaves %d×%d px for the quad search; "
        "libapriltag takes under %d px a side: raise quad-decimate or crop the frame", width,
        height, quad_decimate, w, h, TP_DETECT_MAX_QUAD_IMAGE);
    return FALSE;
  }
  return TRUE;
}

/* One libapriltag search at decimation @qd (checked by the caller): the detections that pass
 * the margin and the border into @out (cleared first), those dropped at the border counted in
 * @n_dropped. */
static void
search (TpDetector *det, const guint8 *data, int width, int height, int stride, double qd,
    GArray *out, int *n_dropped)
{
  const guint8 *buf = data;

  g_array_set_size (out, 0);
  *n_dropped = 0;
  det->td->quad_decimate = (float) qd;
  det->effective_qd = qd;
  det->stats.n_searches++;
  if (filters_in_place (det->td)) {
    gsize size = (gsize) stride * (height - 1) + width;
    if (size > det->scratch_size) {
      g_free (det->scratch);
      det->scratch = g_malloc (size);
      det->scratch_size = size;
    }
    memcpy (det->scratch, data, size);
    buf = det->scratch;
  }

  image_u8_t im = { .width = width, .height = height, .stride = stride, .buf = (guint8 *) buf };
  zarray_t *found = apriltag_detector_detect (det->td, &im);

  for (int i = 0; i < zarray_size (found); i++) {
    apriltag_detection_t *ad;
    TpDetection d;

    zarray_get (found, i, &ad);
    if (ad->decision_margin < det->params.min_margin)
      continue;
    convert_detection (ad, &d);
    if (!quiet_zone_inside (&d, det->family, width, height, det->params.border_px)) {
      (*n_dropped)++;
      continue;
    }
    g_array_append_val (out, d);
  }
  apriltag_detections_destroy (found);
}

/* The largest decimation libapriltag takes (1.5 or whole, at most @qd) whose quad-search image
 * of @width × @height is usable, or 0. */
static double
usable_qd (double qd, int width, int height)
{
  for (; qd >= 1.0; qd = qd > 2.0 ? floor (qd) - 1.0 : qd == 2.0 ? 1.5 : qd == 1.5 ? 1.0 : 0.0)
    if (check_quad_image ((float) qd, width, height, NULL))
      return qd;
  return 0.0;
}

/* The decimation for the next frame: the tags' smallest module, in px, over
 * TP_DETECT_AUTO_MODULE_PX (what the quad search needs with margin), 1.5 or whole, at most
 * TP_DETECT_AUTO_MAX_QD. */
static double
auto_qd_for (const TpDetector *det, const GArray *dets)
{
  double module = INFINITY, qd;

  for (guint i = 0; i < dets->len; i++) {
    const TpDetection *d = &g_array_index (dets, TpDetection, i);
    double edges = 0.0;
    for (int c = 0; c < 4; c++)
      edges += hypot (d->corners[(c + 1) % 4][0] - d->corners[c][0],
          d->corners[(c + 1) % 4][1] - d->corners[c][1]) / 4;
    module = MIN (module, edges / det->family->width_at_border);
  }
  qd = module / TP_DETECT_AUTO_MODULE_PX;
  if (qd >= 2.0)
    return MIN (floor (qd), TP_DETECT_AUTO_MAX_QD);
  return qd >= 1.5 ? 1.5 : 1.0;
}

/* Whether the last frame's tags that @found (this frame's search) lacks have left the frame:
 * the tags both have give the motion (a similarity: shift, turn, scale, from their centres),
 * which puts a corner of every missing one's quiet zone (the whole tag, as quiet_zone_inside
 * wants it; its quad scaled about its centre) out of the frame less border_px. FALSE when no tag
 * is shared, or the last frame was of another size. */
static gboolean
missing_tags_left (const TpDetector *det, const GArray *found, int width, int height)
{
  const double border = det->params.border_px;
  const double quiet = (double) det->family->total_width / det->family->width_at_border;
  double m0[2] = { 0, 0 }, m1[2] = { 0, 0 }, num[2] = { 0, 0 }, den = 0.0, a[2], b[2];
  int n = 0;

  if (det->track_width != width || det->track_height != height || det->tracks->len == 0)
    return FALSE;
  /* The shared tags' centres before (z) and now (w), as complex numbers: w ≈ a·z + b. */
  for (int pass = 0; pass < 2; pass++)
    for (guint i = 0; i < det->tracks->len; i++) {
      const Track *t = &g_array_index (det->tracks, Track, i);
      for (guint j = 0; j < found->len; j++) {
        const TpDetection *d = &g_array_index (found, TpDetection, j);
        if (d->id != t->id)
          continue;
        if (pass == 0) {
          m0[0] += t->center[0];
          m0[1] += t->center[1];
          m1[0] += d->center[0];
          m1[1] += d->center[1];
          n++;
        } else {
          const double z[2] = { t->center[0] - m0[0], t->center[1] - m0[1] };
          const double w[2] = { d->center[0] - m1[0], d->center[1] - m1[1] };
          /* w · conj (z) */
          num[0] += w[0] * z[0] + w[1] * z[1];
          num[1] += w[1] * z[0] - w[0] * z[1];
          den += z[0] * z[0] + z[1] * z[1];
        }
        break;
      }
      if (pass == 0 && i + 1 == det->tracks->len) {
        if (n == 0)
          return FALSE;
        m0[0] /= n;
        m0[1] /= n;
        m1[0] /= n;
        m1[1] /= n;
      }
    }
  /* One shared tag: a shift only. */
  a[0] = n >= 2 && den > 0.0 ? num[0] / den : 1.0;
  a[1] = n >= 2 && den > 0.0 ? num[1] / den : 0.0;
  b[0] = m1[0] - (a[0] * m0[0] - a[1] * m0[1]);
  b[1] = m1[1] - (a[0] * m0[1] + a[1] * m0[0]);
  for (guint i = 0; i < det->tracks->len; i++) {
    const Track *t = &g_array_index (det->tracks, Track, i);
    gboolean shared = FALSE, inside = TRUE;
    for (guint j = 0; j < found->len && !shared; j++)
      shared = g_array_index (found, TpDetection, j).id == t->id;
    if (shared)
      continue;
    for (int c = 0; c < 4; c++) {
      /* The corner of its quiet zone (the whole tag: a search drops it unless that is in). */
      const double u = t->center[0] + quiet * (t->corners[c][0] - t->center[0]);
      const double v = t->center[1] + quiet * (t->corners[c][1] - t->center[1]);
      const double x = a[0] * u - a[1] * v + b[0], y = a[0] * v + a[1] * u + b[1];
      inside = inside && x >= border && y >= border && x <= width - 1 - border
          && y <= height - 1 - border;
    }
    if (inside)
      return FALSE;
  }
  return TRUE;
}

/* quad_decimate 0: the decimation the last frame's tags allow; without them (the first frame,
 * after frames without tags) from coarse to fine until tags are found. A frame that finds
 * fewer tags than the one before, unless those it lacks have left the frame (as many were found
 * cut by the border, or missing_tags_left), is searched again at half the decimation, and the
 * better result kept. */
static gboolean
search_auto (TpDetector *det, const guint8 *data, int width, int height, int stride,
    GArray *out, int *n_dropped, GError **error)
{
  double qd = usable_qd (det->auto_qd > 0.0 ? det->auto_qd : TP_DETECT_AUTO_MAX_QD, width, height);

  if (qd == 0.0)
    return check_quad_image (1.0f, width, height, error);
  search (det, data, width, height, stride, qd, out, n_dropped);
  if (det->auto_qd == 0.0) {
    while (out->len == 0 && qd > 1.0) {
      qd = usable_qd (qd > 2.0 ? floor (qd / 2.0) : 1.0, width, height);
      if (qd == 0.0)
        break;
      search (det, data, width, height, stride, qd, out, n_dropped);
    }
    /* The first tags found may be a lucky few of a search too coarse for their modules: the
     * frame is searched again at the decimation they call for, once, if that is finer. */
    if (out->len > 0) {
      double want = usable_qd (auto_qd_for (det, out), width, height);
      if (want > 0.0 && want < qd) {
        GArray *again = g_array_new (FALSE, FALSE, sizeof (TpDetection));
        int dropped = 0;
        search (det, data, width, height, stride, want, again, &dropped);
        if (again->len > out->len) {
          g_array_set_size (out, 0);
          g_array_append_vals (out, again->data, again->len);
          *n_dropped = dropped;
        } else {
          det->effective_qd = qd;
        }
        g_array_unref (again);
      }
    }
  } else if (out->len + *n_dropped < det->auto_count && qd > 1.0
      && !missing_tags_left (det, out, width, height)) {
    double finer = usable_qd (qd > 2.0 ? floor (qd / 2.0) : 1.0, width, height);
    GArray *again = g_array_new (FALSE, FALSE, sizeof (TpDetection));
    int dropped = 0;
    if (finer > 0.0) {
      search (det, data, width, height, stride, finer, again, &dropped);
      if (again->len > out->len) {
        g_array_set_size (out, 0);
        g_array_append_vals (out, again->data, again->len);
        *n_dropped = dropped;
      } else {
        det->effective_qd = qd;
      }
    }
    g_array_unref (again);
  }
  det->auto_count = out->len;
  det->auto_qd = out->len > 0 ? auto_qd_for (det, out) : 0.0;
  return TRUE;
}

double
tp_detector_get_effective_quad_decimate (const TpDetector *det)
{
  return det->effective_qd;
}

/* The checks both depths share: @bytes_per_pixel 1 or 2, @stride in bytes. */
static gboolean
check_frame (const void *data, int width, int height, int stride, int bytes_per_pixel,
    GError **error)
{
  if (data == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "detect: no image data");
    return FALSE;
  }
  if (width < TP_DETECT_MIN_SIZE || height < TP_DETECT_MIN_SIZE) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "detect: image %d×%d px is smaller than %d×%d", width, height,
        TP_DETECT_MIN_SIZE, TP_DETECT_MIN_SIZE);
    return FALSE;
  }
  if (width > G_MAXINT / bytes_per_pixel || stride < width * bytes_per_pixel) {
    if (bytes_per_pixel == 1)
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "detect: stride %d is smaller than the width %d", stride, width);
    else
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "detect: stride %d bytes does not hold the width of %d 16-bit pixels", stride, width);
    return FALSE;
  }
  return TRUE;
}

static void frame_to_8bit (TpDetector *det, const Frame *f);

/* Tracks the last frame's tags in @frame or, when that is not due or loses one, searches the
 * 8-bit @data8 (@stride8 bytes per row; NULL for a 16-bit frame: made when needed) and fits the
 * corners in @frame. */
static gboolean
detect_frame (TpDetector *det, const guint8 *data8, int stride8, const Frame *frame,
    GArray *out, int *n_border_dropped, GError **error)
{
  const int width = frame->width, height = frame->height;
  const gint64 t0 = g_get_monotonic_time ();
  gint64 t_search = 0;
  int n_dropped = 0;
  gboolean tracked = FALSE, ok = TRUE;

  memset (&det->stats, 0, sizeof det->stats);
  if (tracking_due (det, width, height)) {
    tracked = track_all (det, frame, out);
    det->stats.track_lost = !tracked;
  }
  if (tracked) {
    det->since_search++;
    n_dropped = det->last_dropped;
    det->stats.n_tracked = out->len;
    /* Auto decimation follows the tags' size for the next search. */
    if (det->params.quad_decimate == 0.0) {
      det->auto_count = out->len;
      det->auto_qd = auto_qd_for (det, out);
    }
  } else {
    gint64 t1 = g_get_monotonic_time ();
    if (data8 == NULL) {
      frame_to_8bit (det, frame);
      data8 = det->frame8;
      stride8 = width;
    }
    if (det->params.quad_decimate > 0.0) {
      ok = check_quad_image (det->td->quad_decimate, width, height, error);
      if (ok)
        search (det, data8, width, height, stride8, det->params.quad_decimate, out, &n_dropped);
    } else
      ok = search_auto (det, data8, width, height, stride8, out, &n_dropped, error);
    t_search = g_get_monotonic_time () - t1;
    det->stats.searched = ok;
    if (!ok) {
      g_array_set_size (det->tracks, 0);
      g_array_set_size (out, 0);
      return FALSE;
    }
    refine_all (det, frame, out);
    det->since_search = 0;
    det->last_dropped = n_dropped;
  }
  if (det->params.refine_corners && det->params.correct_bloom)
    pool_bloom (det, out);
  if (det->params.refine_corners && det->params.correct_bloom && det->params.fit_profile)
    fit_profile (det, frame, out);
  /* The tags to track, and for auto decimation the tags the next frame is compared with. */
  remember_tracks (det, out, width, height);

  det->stats.total_s = (g_get_monotonic_time () - t0) / 1e6;
  det->stats.search_s = t_search / 1e6;
  det->stats.fit_s = det->stats.total_s - det->stats.search_s;
  if (n_border_dropped)
    *n_border_dropped = n_dropped;
  return TRUE;
}

gboolean
tp_detector_detect (TpDetector *det, const guint8 *data, int width, int height,
    int stride, GArray *out, int *n_border_dropped, GError **error)
{
  const Frame frame = { data, width, height, stride, 0, 1.0 };

  g_return_val_if_fail (det != NULL && out != NULL, FALSE);
  g_return_val_if_fail (g_array_get_element_size (out) == sizeof (TpDetection), FALSE);

  g_array_set_size (out, 0);
  if (n_border_dropped)
    *n_border_dropped = 0;
  if (!check_frame (data, width, height, stride, 1, error))
    return FALSE;
  return detect_frame (det, data, stride, &frame, out, n_border_dropped, error);
}

/* The 8-bit image of the 16-bit frame @f for the quad search, into det->frame8 (stride =
 * width): value·255/(2^bits − 1), rounded, values above 2^bits − 1 at 255; through a table,
 * one look-up a pixel. */
static void
frame_to_8bit (TpDetector *det, const Frame *f)
{
  const int width = f->width, height = f->height, bits = f->bits;
  const guint32 max = (1u << bits) - 1u;
  const gsize size = (gsize) width * height;

  if (det->to8_bits != bits) {
    if (det->to8 == NULL)
      det->to8 = g_malloc (65536);
    for (guint32 v = 0; v < 65536; v++)
      det->to8[v] = v >= max ? 255 : (guint8) ((v * 255u + max / 2) / max);
    det->to8_bits = bits;
  }
  if (size > det->frame8_size) {
    g_free (det->frame8);
    det->frame8 = g_malloc (size);
    det->frame8_size = size;
  }
  for (int v = 0; v < height; v++) {
    const guint16 *src = (const guint16 *) ((const guint8 *) f->data + (gsize) v * f->stride);
    guint8 *dst = det->frame8 + (gsize) v * width;
    for (int u = 0; u < width; u++)
      dst[u] = det->to8[src[u]];
  }
}

gboolean
tp_detector_detect_u16 (TpDetector *det, const guint16 *data, int width, int height,
    int stride_bytes, int significant_bits, GArray *out, int *n_border_dropped, GError **error)
{
  const Frame frame = { data, width, height, stride_bytes, significant_bits,
    255.0 / ((1u << CLAMP (significant_bits, 1, 16)) - 1u) };

  g_return_val_if_fail (det != NULL && out != NULL, FALSE);
  g_return_val_if_fail (g_array_get_element_size (out) == sizeof (TpDetection), FALSE);

  g_array_set_size (out, 0);
  if (n_border_dropped)
    *n_border_dropped = 0;
  if (!check_frame (data, width, height, stride_bytes, 2, error))
    return FALSE;
  if (stride_bytes % 2 != 0 || ((guintptr) data) % 2 != 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "detect: 16-bit rows must start at even addresses (stride %d bytes)", stride_bytes);
    return FALSE;
  }
  if (significant_bits < 1 || significant_bits > 16) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "detect: %d significant bits is not in 1..16", significant_bits);
    return FALSE;
  }
  /* The 8-bit image is made only if the frame is searched (not when it is tracked). */
  return detect_frame (det, NULL, 0, &frame, out, n_border_dropped, error);
}

void
tp_detector_free (TpDetector *det)
{
  if (det == NULL)
    return;
  /* The helpers finish (they are idle between frames) before the detector goes. */
  if (det->pool != NULL)
    g_thread_pool_free (det->pool, FALSE, TRUE);
  g_mutex_clear (&det->pool_lock);
  g_cond_clear (&det->pool_done);
  if (det->tracks != NULL)
    g_array_unref (det->tracks);
  if (det->tracks_next != NULL)
    g_array_unref (det->tracks_next);
  if (det->found != NULL)
    g_array_unref (det->found);
  release_detector (det);
  g_free (det->scratch);
  g_free (det->frame8);
  g_free (det->to8);
  g_free (det->family_name);
  g_free (det);
}
