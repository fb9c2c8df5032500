/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-render.c — synthetic images of a tag array: exact area coverage, blur, exposure, noise.
 *
 * Geometry. Every pixel corner (u ± 0.5, v ± 0.5) gets its ray, distortion removed
 * (tp_camera_undistort_points, one call per row of corners, then K⁻¹). The ray meets the array plane z = 0 at P0; a grid of bins over that
 * plane lists the tags that can be seen near P0. Each candidate tag is intersected in its own
 * plane, so tags lifted or tilted off the array plane (measured LUTs) are drawn where they
 * are: a tag's box in the bins is its square's footprint on z = 0 padded by the parallax
 * |z| · tan(ray angle) over the image's rays. Where tags overlap, the nearest along the ray
 * wins; tags are not culled when seen from behind.
 *
 * Colour. A tag's square of total_width modules (module = size / width_at_border, centred on
 * the tag) shows apriltag_to_image(): row 0 at the smallest tag-frame y, column 0 at the
 * smallest x, so that libapriltag reports the corners of docs/CONVENTIONS.md. Around the tags
 * the array plate is white: the bounding rectangle of all tag squares, grown on every side by
 * the widest square (about one pitch of a grid). Beyond the plate is the background level.
 *
 * Coverage. A pixel's footprint on a plane is the convex hull of its four corner hits: exact
 * for a pinhole, and distortion bends a pixel's edges by ~1e-5 px only. So a pixel whose four
 * corners fall in the same module is uniform, and so is a plate pixel whose corners are farther
 * from every tag box than the footprint is wide. A pixel that sees one tag (and the white
 * plate around it) gets its exact area coverage by clipping its footprint, in the tag plane,
 * against the tag's non-white modules (the area ratio between the tag plane and the image
 * varies across one pixel by ~3·tan(tilt)/f, below 1e-3 of the pixel's contrast). Only where
 * two tags or the plate's edge meet in one pixel are supersample² rays averaged, bilinearly
 * interpolated between the corner rays (exact for a pinhole, ~1e-5 px off with distortion).
 *
 * Then the optics: vignetting (a radial fall-off of the light, 1 − v·(r/r_corner)²), defocus (a
 * separable Gaussian blur, clamped borders) and veiling glare (a share of the light spread by a
 * wide Gaussian, three box passes). Then the sensor: exposure, Gaussian noise (xoshiro256**
 * seeded through splitmix64, Box–Muller), saturation at the full well. Then the encoding:
 * gamma, rounding and clipping to 0..255. Each stage with its default is the identity, so the
 * default images do not change when a stage is added.
 */
#include <tagpose/tp-render.h>

#include <math.h>
#include <string.h>

#include <apriltag/apriltag.h>

#include <tagpose/tp-error.h>
#include "tp-family.h"
#include "tp-maths.h"

/* Labels of a point: >= 0 is a module, tag_index · LABEL_STRIDE + row · total_width + col. */
#define LABEL_PLATE (-1)
#define LABEL_BACKGROUND (-2)
#define LABEL_STRIDE 256
#define MAX_TOTAL_WIDTH 16        /* total_width² must fit in LABEL_STRIDE */
#define MAX_BINS (1 << 20)
/* Rays steeper than this to the array plane's normal are not used to pad the tag boxes. */
#define MAX_PARALLAX_TAN 1e3
#define PARALLAX_SAMPLES 17       /* per image axis, when estimating the steepest ray */
#define MAX_BLUR_SIGMA_PX 100.0
#define BLUR_RADIUS_SIGMAS 4.0
#define MAX_GLARE_SIGMA_PX 1000.0
#define GLARE_BOX_PASSES 3        /* box blurs whose sum approximates the glare's Gaussian */

/* One tag as the renderer sees it. */
typedef struct {
  double M[9];           /* camera-frame direction -> tag-frame direction */
  double C[3];           /* camera centre in the tag frame, LUT unit */
  double half;           /* half edge of the total-width square, LUT unit */
  double inv_module;     /* modules per LUT unit */
  int total_width;       /* modules per side */
  const float *levels;   /* total_width² module levels (exposure 1), borrowed from the cache */
  double box[4];         /* xmin, ymin, xmax, ymax of P0 for rays that can hit the square */
} RenderTag;

typedef struct {
  double Rt[9];          /* camera-frame direction -> array-frame direction */
  double Ca[3];          /* camera centre in the array frame */
  RenderTag *tags;
  int n_tags;
  double plate[4];       /* white plate, xmin, ymin, xmax, ymax on z = 0 */
  double bin_origin[2];
  double bin_cell;       /* bin edge, LUT unit */
  double inv_bin_cell;
  int nbx, nby;
  int *bin_start;        /* nbx·nby + 1 offsets into bin_tags */
  int *bin_tags;         /* tag indices, per bin: tags whose box is within bin_cell of the bin */
  float white, background;
} Scene;

/* What one ray sees. */
typedef struct {
  double x, y;           /* ray (x, y, 1), camera frame */
  double px, py;         /* P0 on the array plane, NaN when the ray misses it */
  double clear;          /* no tag box is within this (Chebyshev) distance of P0 */
  int bin;               /* bin of P0, -1 outside the grid */
  int label;
  float level;           /* intensity at exposure 1, DN */
} Sample;

void
tp_render_params_init (TpRenderParams *p)
{
  p->supersample = 16;
  p->blur_sigma_px = 0.8;
  p->white = 220.0;
  p->black = 25.0;
  p->background = 200.0;
  p->exposure = 1.0;
  p->noise_sigma = 0.0;
  p->seed = 0;
  p->vignetting = 0.0;
  p->glare = 0.0;
  p->glare_sigma_px = 50.0;
  p->full_well = 0.0;
  p->gamma = 1.0;
  p->blur_cells = 1;
}

/* Chebyshev distance from (x, y) to a box, 0 inside. */
static inline double
box_distance (const double box[4], double x, double y)
{
  double dx = MAX (box[0] - x, x - box[2]);
  double dy = MAX (box[1] - y, y - box[3]);
  return MAX (MAX (dx, dy), 0.0);
}

static void
sample_ray (const Scene *s, double x, double y, Sample *out)
{
  const double *Rt = s->Rt;
  double da[3] = {
    Rt[0] * x + Rt[1] * y + Rt[2],
    Rt[3] * x + Rt[4] * y + Rt[5],
    Rt[6] * x + Rt[7] * y + Rt[8],
  };
  double lambda0 = -s->Ca[2] / da[2];
  double best = INFINITY, fx, fy;

  out->x = x;
  out->y = y;
  out->px = out->py = NAN;
  out->clear = 0.0;
  out->bin = -1;
  out->label = LABEL_BACKGROUND;
  out->level = s->background;
  if (!(lambda0 > 0.0))       /* also NaN rays */
    return;

  out->px = s->Ca[0] + lambda0 * da[0];
  out->py = s->Ca[1] + lambda0 * da[1];
  out->clear = s->bin_cell;
  if (out->px >= s->plate[0] && out->px <= s->plate[2]
      && out->py >= s->plate[1] && out->py <= s->plate[3]) {
    out->label = LABEL_PLATE;
    out->level = s->white;
  }

  fx = (out->px - s->bin_origin[0]) * s->inv_bin_cell;
  fy = (out->py - s->bin_origin[1]) * s->inv_bin_cell;
  if (!(fx >= 0.0 && fy >= 0.0 && fx < s->nbx && fy < s->nby))
    return;
  out->bin = (int) fy * s->nbx + (int) fx;     /* truncation is floor here */

  for (int k = s->bin_start[out->bin]; k < s->bin_start[out->bin + 1]; k++) {
    int ti = s->bin_tags[k];
    const RenderTag *t = &s->tags[ti];
    double dist = box_distance (t->box, out->px, out->py);
    double dt[3], lambda, mx, my;

    if (dist > 0.0) {
      out->clear = MIN (out->clear, dist);
      continue;
    }
    out->clear = 0.0;
    dt[0] = t->M[0] * x + t->M[1] * y + t->M[2];
    dt[1] = t->M[3] * x + t->M[4] * y + t->M[5];
    dt[2] = t->M[6] * x + t->M[7] * y + t->M[8];
    lambda = -t->C[2] / dt[2];
    if (!(lambda > 0.0 && lambda < best))
      continue;
    mx = (t->C[0] + lambda * dt[0] + t->half) * t->inv_module;
    my = (t->C[1] + lambda * dt[1] + t->half) * t->inv_module;
    if (mx >= 0.0 && my >= 0.0 && mx < t->total_width && my < t->total_width) {
      int cell = (int) my * t->total_width + (int) mx;
      best = lambda;
      out->label = ti * LABEL_STRIDE + cell;
      out->level = t->levels[cell];
    }
  }
}

/* Area of a polygon of @n points (x, y interleaved), signed. */
static double
polygon_area (const double *p, int n)
{
  double a = 0.0;
  for (int i = 0, j = n - 1; i < n; j = i++)
    a += (p[2 * j] - p[2 * i]) * (p[2 * j + 1] + p[2 * i + 1]);
  return 0.5 * a;
}

/* Sutherland–Hodgman step: keeps the part of @in where sign · (p[axis] - bound) >= 0. */
static int
clip_polygon (const double *in, int n, double *out, int axis, double bound, double sign)
{
  int m = 0;
  for (int i = 0; i < n; i++) {
    const double *p = &in[2 * i], *q = &in[2 * ((i + 1) % n)];
    double dp = sign * (p[axis] - bound), dq = sign * (q[axis] - bound);
    if (dp >= 0.0) {
      out[2 * m] = p[0];
      out[2 * m + 1] = p[1];
      m++;
    }
    if ((dp >= 0.0) != (dq >= 0.0)) {
      double f = dp / (dp - dq);
      out[2 * m] = p[0] + f * (q[0] - p[0]);
      out[2 * m + 1] = p[1] + f * (q[1] - p[1]);
      m++;
    }
  }
  return m;
}

/* Area of the convex quad @q (module units) inside the unit cell at (col, row). */
static double
cell_overlap (const double q[8], int col, int row)
{
  double a[16], b[16];
  int n = clip_polygon (q, 4, a, 0, col, 1.0);
  n = clip_polygon (a, n, b, 0, col + 1, -1.0);
  n = clip_polygon (b, n, a, 1, row, 1.0);
  n = clip_polygon (a, n, b, 1, row + 1, -1.0);
  return n >= 3 ? fabs (polygon_area (b, n)) : 0.0;
}

/* Exact coverage of the footprint of corners @c (top-left, top-right, bottom-right,
 * bottom-left) on tag @t, white outside the tag's non-white modules. FALSE when a corner ray
 * does not meet the tag's plane in front of the camera. */
static gboolean
tag_coverage (const Scene *s, const RenderTag *t, const Sample *const c[4], float *level)
{
  double q[8], area, lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };
  double deficit = 0.0;
  int col0, col1, row0, row1;

  for (int i = 0; i < 4; i++) {
    double dt[3], lambda;
    dt[0] = t->M[0] * c[i]->x + t->M[1] * c[i]->y + t->M[2];
    dt[1] = t->M[3] * c[i]->x + t->M[4] * c[i]->y + t->M[5];
    dt[2] = t->M[6] * c[i]->x + t->M[7] * c[i]->y + t->M[8];
    lambda = -t->C[2] / dt[2];
    if (!(lambda > 0.0 && isfinite (lambda)))
      return FALSE;
    for (int k = 0; k < 2; k++) {
      q[2 * i + k] = (t->C[k] + lambda * dt[k] + t->half) * t->inv_module;
      lo[k] = MIN (lo[k], q[2 * i + k]);
      hi[k] = MAX (hi[k], q[2 * i + k]);
    }
  }
  area = fabs (polygon_area (q, 4));
  if (!(area > 0.0))
    return FALSE;

  col0 = MAX ((int) floor (lo[0]), 0);
  row0 = MAX ((int) floor (lo[1]), 0);
  col1 = MIN ((int) floor (hi[0]), t->total_width - 1);
  row1 = MIN ((int) floor (hi[1]), t->total_width - 1);
  for (int row = row0; row <= row1; row++)
    for (int col = col0; col <= col1; col++) {
      float cell_level = t->levels[row * t->total_width + col];
      if (cell_level != s->white)
        deficit += (s->white - cell_level) * cell_overlap (q, col, row);
    }
  *level = (float) (s->white - deficit / area);
  return TRUE;
}

/* Mean of supersample² rays bilinearly interpolated between the corner rays. */
static float
supersampled_level (const Scene *s, const Sample *const c[4], int supersample)
{
  double sum = 0.0;
  for (int j = 0; j < supersample; j++) {
    double fy = (j + 0.5) / supersample;
    double lx = c[0]->x + fy * (c[3]->x - c[0]->x), ly = c[0]->y + fy * (c[3]->y - c[0]->y);
    double rx = c[1]->x + fy * (c[2]->x - c[1]->x), ry = c[1]->y + fy * (c[2]->y - c[1]->y);
    for (int i = 0; i < supersample; i++) {
      double fx = (i + 0.5) / supersample;
      Sample sm;
      sample_ray (s, lx + fx * (rx - lx), ly + fx * (ry - ly), &sm);
      sum += sm.level;
    }
  }
  return (float) (sum / ((double) supersample * supersample));
}

/* Intensity of the pixel with corners @c: top-left, top-right, bottom-right, bottom-left. */
static float
pixel_level (const Scene *s, const Sample *const c[4], int supersample)
{
  int label = c[0]->label;
  gboolean same = c[1]->label == label && c[2]->label == label && c[3]->label == label;
  double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY }, extent;
  int hit_tag = -1, n_hits = 0;

  if (same && label >= 0)
    return c[0]->level;

  for (int i = 0; i < 4; i++) {
    lo[0] = MIN (lo[0], c[i]->px);
    lo[1] = MIN (lo[1], c[i]->py);
    hi[0] = MAX (hi[0], c[i]->px);
    hi[1] = MAX (hi[1], c[i]->py);
  }
  extent = MAX (hi[0] - lo[0], hi[1] - lo[1]);
  /* NaN (a corner misses the plane) fails both tests. */
  if (same && extent < c[0]->clear)
    return c[0]->level;
  if (!(extent < s->bin_cell))
    return supersampled_level (s, c, supersample);

  /* The footprint lies within bin_cell of P0 of corner 0, so its bin lists every tag that
   * can be seen in this pixel. */
  if (c[0]->bin >= 0) {
    for (int k = s->bin_start[c[0]->bin]; k < s->bin_start[c[0]->bin + 1]; k++) {
      const double *box = s->tags[s->bin_tags[k]].box;
      if (box[0] <= hi[0] && box[2] >= lo[0] && box[1] <= hi[1] && box[3] >= lo[1]) {
        hit_tag = s->bin_tags[k];
        n_hits++;
      }
    }
  }
  if (n_hits == 0 && same)
    return c[0]->level;
  if (n_hits == 1) {
    gboolean on_tag_or_plate = TRUE;
    float level;
    for (int i = 0; i < 4; i++)
      on_tag_or_plate &= c[i]->label == LABEL_PLATE
          || (c[i]->label >= 0 && c[i]->label / LABEL_STRIDE == hit_tag);
    if (on_tag_or_plate && tag_coverage (s, &s->tags[hit_tag], c, &level))
      return level;
  }
  return supersampled_level (s, c, supersample);
}

/* The largest tan of the angle between an image ray and the array plane's normal. */
static double
steepest_ray_tan (const TpCamera *cam, const double Rt[9])
{
  double tan_max = 0.0;
  for (int j = 0; j < PARALLAX_SAMPLES; j++)
    for (int i = 0; i < PARALLAX_SAMPLES; i++) {
      double u = -0.5 + cam->width * (double) i / (PARALLAX_SAMPLES - 1);
      double v = -0.5 + cam->height * (double) j / (PARALLAX_SAMPLES - 1);
      double r[2], da[3], tan_ray;
      tp_camera_pixel_to_ray (cam, u, v, r);
      for (int k = 0; k < 3; k++)
        da[k] = Rt[3 * k] * r[0] + Rt[3 * k + 1] * r[1] + Rt[3 * k + 2];
      tan_ray = hypot (da[0], da[1]) / fabs (da[2]);
      if (isfinite (tan_ray))
        tan_max = MAX (tan_max, MIN (tan_ray, MAX_PARALLAX_TAN));
    }
  return tan_max;
}

static void
transpose3 (const double A[9], double out[9])
{
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++)
      out[3 * c + r] = A[3 * r + c];
}

/* Module levels of each tag id at exposure 1, computed once per id. Values: float arrays
 * owned by the table. */
static GHashTable *
module_levels (const TpLut *lut, apriltag_family_t *family, const TpRenderParams *params,
    GError **error)
{
  GHashTable *cache = g_hash_table_new_full (g_direct_hash, g_direct_equal, NULL, g_free);
  int tw = family->total_width;

  for (guint i = 0; i < tp_lut_size (lut); i++) {
    int id = tp_lut_get (lut, i)->id;
    image_u8_t *im;
    float *levels;

    if (g_hash_table_contains (cache, GINT_TO_POINTER (id)))
      continue;
    if (id < 0 || (guint32) id >= family->ncodes) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "tag id %d is not in family %s (ids 0..%u)", id, family->name, family->ncodes - 1);
      g_hash_table_unref (cache);
      return NULL;
    }
    im = apriltag_to_image (family, id);
    levels = g_new (float, tw * tw);
    for (int r = 0; r < tw; r++)
      for (int c = 0; c < tw; c++)
        levels[r * tw + c] = (float) (params->black
            + (params->white - params->black) * (im->buf[r * im->stride + c] / 255.0));
    free (im->buf);
    free (im);
    g_hash_table_insert (cache, GINT_TO_POINTER (id), levels);
  }
  return cache;
}

/* Fills the per-tag geometry, the plate and the bins of @s. */
static void
build_scene (Scene *s, const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const apriltag_family_t *family, GHashTable *levels)
{
  double tan_max, dom[4], min_half = INFINITY, max_edge = 0.0;
  int n_bins, *fill;

  transpose3 (array_in_camera->R, s->Rt);
  tp_rot_apply (s->Rt, array_in_camera->t, s->Ca);
  for (int k = 0; k < 3; k++)
    s->Ca[k] = -s->Ca[k];
  tan_max = steepest_ray_tan (cam, s->Rt);

  s->n_tags = tp_lut_size (lut);
  s->tags = g_new0 (RenderTag, MAX (s->n_tags, 1));
  dom[0] = dom[1] = INFINITY;
  dom[2] = dom[3] = -INFINITY;
  s->plate[0] = s->plate[1] = INFINITY;
  s->plate[2] = s->plate[3] = -INFINITY;

  for (int i = 0; i < s->n_tags; i++) {
    const TpLutTag *lt = tp_lut_get (lut, i);
    RenderTag *t = &s->tags[i];
    double Rtag_t[9], d[3], cam_in_tag[3], max_z = 0.0, pad;
    double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };

    t->total_width = family->total_width;
    t->inv_module = family->width_at_border / lt->size;
    t->half = 0.5 * family->total_width / t->inv_module;
    t->levels = g_hash_table_lookup (levels, GINT_TO_POINTER (lt->id));

    /* Camera direction -> tag direction: (R_array · R_tag)^T = R_tag^T · Rt. */
    transpose3 (lt->tag_in_array.R, Rtag_t);
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++)
        t->M[3 * r + c] = Rtag_t[3 * r] * s->Rt[c] + Rtag_t[3 * r + 1] * s->Rt[3 + c]
            + Rtag_t[3 * r + 2] * s->Rt[6 + c];
    for (int k = 0; k < 3; k++)
      d[k] = s->Ca[k] - lt->tag_in_array.t[k];
    tp_rot_apply (Rtag_t, d, cam_in_tag);
    memcpy (t->C, cam_in_tag, sizeof (t->C));

    for (int corner = 0; corner < 4; corner++) {
      double local[3] = {
        (corner & 1) ? t->half : -t->half, (corner & 2) ? t->half : -t->half, 0.0
      }, a[3];
      tp_pose_apply (&lt->tag_in_array, local, a);
      for (int k = 0; k < 2; k++) {
        lo[k] = MIN (lo[k], a[k]);
        hi[k] = MAX (hi[k], a[k]);
      }
      max_z = MAX (max_z, fabs (a[2]));
    }
    for (int k = 0; k < 2; k++) {
      s->plate[k] = MIN (s->plate[k], lo[k]);
      s->plate[2 + k] = MAX (s->plate[2 + k], hi[k]);
    }
    /* 25 % over the sampled steepest ray, plus rounding slack. */
    pad = 1.25 * max_z * tan_max + 1e-9 * t->half;
    t->box[0] = lo[0] - pad;
    t->box[1] = lo[1] - pad;
    t->box[2] = hi[0] + pad;
    t->box[3] = hi[1] + pad;
    for (int k = 0; k < 2; k++) {
      dom[k] = MIN (dom[k], t->box[k]);
      dom[2 + k] = MAX (dom[2 + k], t->box[2 + k]);
    }
    min_half = MIN (min_half, t->half);
    max_edge = MAX (max_edge, 2.0 * t->half);
  }

  if (s->n_tags == 0) {
    /* No plate, no bins: everything is background. */
    s->bin_cell = s->inv_bin_cell = 1.0;
    s->nbx = s->nby = 0;
    s->bin_start = g_new0 (int, 1);
    s->bin_tags = g_new0 (int, 1);
    return;
  }

  for (int k = 0; k < 2; k++) {
    s->plate[k] -= max_edge;
    s->plate[2 + k] += max_edge;
    dom[k] = MIN (dom[k], s->plate[k]);
    dom[2 + k] = MAX (dom[2 + k], s->plate[2 + k]);
  }
  /* Bins of half a tag square's half edge; coarser if that would be too many. */
  s->bin_cell = 0.5 * min_half;
  while ((dom[2] - dom[0]) / s->bin_cell + 3.0 > MAX_BINS / ((dom[3] - dom[1]) / s->bin_cell
          + 3.0))
    s->bin_cell *= 2.0;
  s->inv_bin_cell = 1.0 / s->bin_cell;
  s->bin_origin[0] = dom[0] - s->bin_cell;
  s->bin_origin[1] = dom[1] - s->bin_cell;
  s->nbx = (int) ceil ((dom[2] - dom[0]) / s->bin_cell) + 2;
  s->nby = (int) ceil ((dom[3] - dom[1]) / s->bin_cell) + 2;
  n_bins = s->nbx * s->nby;

  /* Two passes (count, fill) over each tag's box dilated by one bin. */
  s->bin_start = g_new0 (int, n_bins + 1);
  fill = g_new0 (int, n_bins);
  for (int pass = 0; pass < 2; pass++) {
    for (int i = 0; i < s->n_tags; i++) {
      const double *box = s->tags[i].box;
      int bx0 = MAX ((int) floor ((box[0] - s->bin_origin[0]) / s->bin_cell) - 1, 0);
      int by0 = MAX ((int) floor ((box[1] - s->bin_origin[1]) / s->bin_cell) - 1, 0);
      int bx1 = MIN ((int) floor ((box[2] - s->bin_origin[0]) / s->bin_cell) + 1, s->nbx - 1);
      int by1 = MIN ((int) floor ((box[3] - s->bin_origin[1]) / s->bin_cell) + 1, s->nby - 1);
      for (int by = by0; by <= by1; by++)
        for (int bx = bx0; bx <= bx1; bx++) {
          int b = by * s->nbx + bx;
          if (pass == 0)
            s->bin_start[b + 1]++;
          else
            s->bin_tags[s->bin_start[b] + fill[b]++] = i;
        }
    }
    if (pass == 0) {
      for (int b = 0; b < n_bins; b++)
        s->bin_start[b + 1] += s->bin_start[b];
      s->bin_tags = g_new (int, MAX (s->bin_start[n_bins], 1));
    }
  }
  g_free (fill);
}

static void
free_scene (Scene *s)
{
  g_free (s->tags);
  g_free (s->bin_start);
  g_free (s->bin_tags);
}

/* Area-correct intensities at exposure 1 into @img (width × height floats). */
static void
rasterise (const Scene *s, const TpCamera *cam, int supersample, float *img)
{
  int w = cam->width, h = cam->height;
  Sample *top = g_new (Sample, w + 1), *bottom = g_new (Sample, w + 1), *swap;
  double *uv = g_new (double, 2 * (w + 1));

  for (int v = 0; v <= h; v++) {
    /* One call per row of corners: the ideal pinhole pixels, then rays through K. */
    for (int u = 0; u <= w; u++) {
      uv[2 * u] = u - 0.5;
      uv[2 * u + 1] = v - 0.5;
    }
    tp_camera_undistort_points (cam, uv, w + 1, uv);
    for (int u = 0; u <= w; u++)
      sample_ray (s, (uv[2 * u] - cam->K[2]) / cam->K[0], (uv[2 * u + 1] - cam->K[5]) / cam->K[4],
          &bottom[u]);
    if (v > 0) {
      float *row = &img[(gsize) (v - 1) * w];
      for (int u = 0; u < w; u++) {
        const Sample *const c[4] = { &top[u], &top[u + 1], &bottom[u + 1], &bottom[u] };
        row[u] = pixel_level (s, c, supersample);
      }
    }
    swap = top;
    top = bottom;
    bottom = swap;
  }
  g_free (top);
  g_free (bottom);
  g_free (uv);
}

/* @cam with @n × @n cells per pixel (@n = 1: @cam itself): cell (i, j) of pixel (u, v) is pixel
 * (n·u + i, n·v + j), its centre at u − 1/2 + (i + 1/2)/n (pixel centres at integers), so K
 * gains the factor n and the principal point n·c + (n − 1)/2. */
static void
fine_camera (const TpCamera *cam, int n, TpCamera *fine)
{
  *fine = *cam;
  fine->width = n * cam->width;
  fine->height = n * cam->height;
  fine->K[0] = n * cam->K[0];
  fine->K[1] = n * cam->K[1];
  fine->K[2] = n * cam->K[2] + 0.5 * (n - 1);
  fine->K[4] = n * cam->K[4];
  fine->K[5] = n * cam->K[5] + 0.5 * (n - 1);
}

/* Separable Gaussian blur of @img in place, borders clamped. */
static void
gaussian_blur (float *img, int w, int h, double sigma)
{
  int radius = (int) ceil (BLUR_RADIUS_SIGMAS * sigma);
  int n = 2 * radius + 1;
  float *kernel = g_new (float, n);
  float *line = g_new (float, w + 2 * radius);
  float *tmp = g_new (float, (gsize) w * h);
  double sum = 0.0;

  for (int i = 0; i < n; i++) {
    double x = i - radius;
    sum += exp (-0.5 * x * x / (sigma * sigma));
  }
  for (int i = 0; i < n; i++) {
    double x = i - radius;
    kernel[i] = (float) (exp (-0.5 * x * x / (sigma * sigma)) / sum);
  }

  for (int v = 0; v < h; v++) {
    const float *src = &img[(gsize) v * w];
    float *dst = &tmp[(gsize) v * w];
    for (int i = 0; i < w + 2 * radius; i++)
      line[i] = src[CLAMP (i - radius, 0, w - 1)];
    for (int u = 0; u < w; u++) {
      float acc = 0.0f;
      for (int i = 0; i < n; i++)
        acc += kernel[i] * line[u + i];
      dst[u] = acc;
    }
  }
  for (int v = 0; v < h; v++) {
    float *dst = &img[(gsize) v * w];
    memset (dst, 0, sizeof (float) * w);
    for (int i = 0; i < n; i++) {
      const float *src = &tmp[(gsize) CLAMP (v + i - radius, 0, h - 1) * w];
      for (int u = 0; u < w; u++)
        dst[u] += kernel[i] * src[u];
    }
  }
  g_free (kernel);
  g_free (line);
  g_free (tmp);
}

/* Vignetting: the light falls off as 1 − v·(r/r_corner)², r from the principal point and r_corner
 * its distance to the farthest image corner (a smooth, cos⁴-like law to second order). */
static void
apply_vignetting (float *img, const TpCamera *cam, double v)
{
  double cx = cam->K[2], cy = cam->K[5], r2_corner = 0.0;

  for (int k = 0; k < 4; k++) {
    double du = (k & 1 ? cam->width - 0.5 : -0.5) - cx, dv = (k & 2 ? cam->height - 0.5 : -0.5) - cy;
    r2_corner = MAX (r2_corner, du * du + dv * dv);
  }
  for (int y = 0; y < cam->height; y++) {
    float *row = &img[(gsize) y * cam->width];
    double dv2 = (y - cy) * (y - cy);
    for (int x = 0; x < cam->width; x++)
      row[x] *= (float) (1.0 - v * ((x - cx) * (x - cx) + dv2) / r2_corner);
  }
}

/* One box blur of half-width @r along a line of @n samples @stride apart (clamped ends), into
 * @out (contiguous). A running sum in double keeps it exact enough over 5000 px. */
static void
box_line (const float *in, int n, gsize stride, int r, float *out)
{
  double sum = 0.0, inv = 1.0 / (2 * r + 1);

  for (int i = -r - 1; i < r; i++)
    sum += in[(gsize) CLAMP (i, 0, n - 1) * stride];
  for (int i = 0; i < n; i++) {
    sum += in[(gsize) CLAMP (i + r, 0, n - 1) * stride]
        - in[(gsize) CLAMP (i - r - 1, 0, n - 1) * stride];
    out[i] = (float) (sum * inv);
  }
}

/* Veiling glare: (1 − g)·img + g·G_sigma*img, the wide Gaussian approximated by
 * GLARE_BOX_PASSES box blurs of equal variance per axis (σ² = passes·((2r+1)² − 1)/12). */
static void
apply_glare (float *img, int w, int h, double g, double sigma)
{
  int r = MAX (1, (int) floor (0.5 * (sqrt (12.0 * sigma * sigma / GLARE_BOX_PASSES + 1.0) - 1.0) + 0.5));
  float *spread = g_memdup2 (img, sizeof (float) * w * h);
  float *line = g_new (float, MAX (w, h));

  for (int pass = 0; pass < GLARE_BOX_PASSES; pass++) {
    for (int y = 0; y < h; y++) {
      box_line (&spread[(gsize) y * w], w, 1, r, line);
      memcpy (&spread[(gsize) y * w], line, sizeof (float) * w);
    }
    for (int x = 0; x < w; x++) {
      box_line (&spread[x], h, w, r, line);
      for (int y = 0; y < h; y++)
        spread[(gsize) y * w + x] = line[y];
    }
  }
  for (gsize i = 0; i < (gsize) w * h; i++)
    img[i] = (float) ((1.0 - g) * img[i] + g * spread[i]);
  g_free (line);
  g_free (spread);
}

/* xoshiro256** seeded through splitmix64: fast, and the same numbers on every platform. */
typedef struct {
  guint64 s[4];
} Rng;

static guint64
splitmix64 (guint64 *state)
{
  guint64 z = (*state += G_GUINT64_CONSTANT (0x9e3779b97f4a7c15));
  z = (z ^ (z >> 30)) * G_GUINT64_CONSTANT (0xbf58476d1ce4e5b9);
  z = (z ^ (z >> 27)) * G_GUINT64_CONSTANT (0x94d049bb133111eb);
  return z ^ (z >> 31);
}

static void
rng_seed (Rng *rng, guint64 seed)
{
  for (int i = 0; i < 4; i++)
    rng->s[i] = splitmix64 (&seed);
}

static inline guint64
rotl64 (guint64 x, int k)
{
  return (x << k) | (x >> (64 - k));
}

static guint64
rng_next (Rng *rng)
{
  guint64 *s = rng->s;
  guint64 result = rotl64 (s[1] * 5, 7) * 9;
  guint64 t = s[1] << 17;
  s[2] ^= s[0];
  s[3] ^= s[1];
  s[1] ^= s[2];
  s[0] ^= s[3];
  s[2] ^= t;
  s[3] = rotl64 (s[3], 45);
  return result;
}

/* Uniform in (0, 1]. */
static double
rng_uniform (Rng *rng)
{
  return ((rng_next (rng) >> 11) + 1) * 0x1.0p-53;
}

/* Exposure, noise, full well, gamma, rounding and clipping of @img into @out: 8-bit pixels
 * for @bits 0, else 16-bit ones of @bits significant bits, the 0..255 scale stretched to
 * 0..2^bits − 1 before the rounding (@stride in bytes). */
static void
quantise (const float *img, int w, int h, const TpRenderParams *params, int bits, void *out,
    int stride)
{
  const double top = bits == 0 ? 255.0 : (double) ((1u << bits) - 1u);
  const double to_out = top / 255.0;
  Rng rng;
  double spare = 0.0;
  gboolean have_spare = FALSE;

  rng_seed (&rng, params->seed);
  for (int v = 0; v < h; v++) {
    const float *src = &img[(gsize) v * w];
    guint8 *dst = (guint8 *) out + (gsize) v * stride;
    guint16 *dst16 = (guint16 *) (gpointer) dst;
    for (int u = 0; u < w; u++) {
      double value = src[u] * params->exposure;
      if (params->noise_sigma > 0.0) {
        /* Box–Muller gives two normals per pair of uniforms. */
        if (!have_spare) {
          double r = sqrt (-2.0 * log (rng_uniform (&rng)));
          double phi = 2.0 * G_PI * rng_uniform (&rng);
          value += params->noise_sigma * r * cos (phi);
          spare = r * sin (phi);
        } else {
          value += params->noise_sigma * spare;
        }
        have_spare = !have_spare;
      }
      if (params->full_well > 0.0)
        value = MIN (value, params->full_well);
      if (params->gamma != 1.0)
        value = value > 0.0 ? 255.0 * pow (value / 255.0, params->gamma) : 0.0;
      if (bits == 0)
        dst[u] = (guint8) CLAMP (floor (value + 0.5), 0.0, 255.0);
      else
        dst16[u] = (guint16) CLAMP (floor (value * to_out + 0.5), 0.0, top);
    }
  }
}

static gboolean
check_level (const char *name, double value, GError **error)
{
  if (isfinite (value))
    return TRUE;
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "render: %s level is not finite", name);
  return FALSE;
}

/* @stride in bytes, @bytes_per_pixel 1 or 2. */
static gboolean
check_args (const TpLut *lut, const TpCamera *cam, const TpPose *pose,
    const TpRenderParams *p, const void *out, int stride, int bytes_per_pixel, GError **error)
{
  const char *missing = lut == NULL ? "LUT" : cam == NULL ? "camera"
      : pose == NULL ? "pose" : p == NULL ? "parameters" : out == NULL ? "output buffer" : NULL;

  if (missing != NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "render: no %s given", missing);
    return FALSE;
  }
  if (cam->width <= 0 || cam->height <= 0 || (gint64) cam->width * cam->height > G_MAXINT32) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: camera size %d×%d is not usable", cam->width, cam->height);
    return FALSE;
  }
  if (stride / bytes_per_pixel < cam->width || stride % bytes_per_pixel != 0
      || ((guintptr) out) % bytes_per_pixel != 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        bytes_per_pixel == 1 ? "render: stride %d is less than the width %d"
        : "render: stride %d bytes does not hold %d 16-bit pixels, or is odd, or the buffer is",
        stride, cam->width);
    return FALSE;
  }
  if (p->blur_cells < 1 || p->blur_cells > TP_RENDER_MAX_BLUR_CELLS) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: blur_cells must be 1 .. %d (got %d)", TP_RENDER_MAX_BLUR_CELLS, p->blur_cells);
    return FALSE;
  }
  if (p->supersample < 1) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: supersample must be >= 1 (got %d)", p->supersample);
    return FALSE;
  }
  if (!(p->blur_sigma_px >= 0.0 && p->blur_sigma_px <= MAX_BLUR_SIGMA_PX)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: blur sigma must be in [0, %g] px (got %g)", MAX_BLUR_SIGMA_PX,
        p->blur_sigma_px);
    return FALSE;
  }
  if (!(p->exposure >= 0.0 && isfinite (p->exposure))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: exposure must be finite and >= 0 (got %g)", p->exposure);
    return FALSE;
  }
  if (!(p->noise_sigma >= 0.0 && isfinite (p->noise_sigma))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: noise sigma must be finite and >= 0 (got %g)", p->noise_sigma);
    return FALSE;
  }
  if (!(p->vignetting >= 0.0 && p->vignetting <= 1.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: vignetting must be in [0, 1] (got %g)", p->vignetting);
    return FALSE;
  }
  if (!(p->glare >= 0.0 && p->glare <= 1.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: glare must be in [0, 1] (got %g)", p->glare);
    return FALSE;
  }
  if (!(p->glare_sigma_px > 0.0 && p->glare_sigma_px <= MAX_GLARE_SIGMA_PX)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: glare sigma must be in (0, %g] px (got %g)", MAX_GLARE_SIGMA_PX,
        p->glare_sigma_px);
    return FALSE;
  }
  if (!(p->full_well >= 0.0 && isfinite (p->full_well))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: full well must be finite and >= 0 (got %g)", p->full_well);
    return FALSE;
  }
  if (!(p->gamma > 0.0 && p->gamma <= 10.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: gamma must be in (0, 10] (got %g)", p->gamma);
    return FALSE;
  }
  if (!tp_maths_pose_is_finite (pose)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "render: the pose is not finite");
    return FALSE;
  }
  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    if (!tp_maths_pose_is_finite (&tag->tag_in_array) || !(tag->size > 0.0 && isfinite (tag->size))) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "render: tag %d has a non-finite pose or size", tag->id);
      return FALSE;
    }
  }
  return check_level ("white", p->white, error) && check_level ("black", p->black, error)
      && check_level ("background", p->background, error);
}

/* tp_render() into 8-bit (@bits 0) or 16-bit pixels; arguments checked by the caller. */
static gboolean
render_any (const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const TpRenderParams *params, int bits, void *out, int stride, GError **error)
{
  const TpFamily *entry;
  apriltag_family_t *family;
  GHashTable *levels;
  Scene scene = { 0 };
  float *img;

  entry = tp_family_find (lut->family);
  if (entry == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "render: unknown AprilTag family '%s'",
        lut->family ? lut->family : "(none)");
    return FALSE;
  }
  family = entry->create ();
  if (family->total_width > MAX_TOTAL_WIDTH) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: family %s is wider than %d modules", family->name, MAX_TOTAL_WIDTH);
    entry->destroy (family);
    return FALSE;
  }
  levels = module_levels (lut, family, params, error);
  if (levels == NULL) {
    entry->destroy (family);
    return FALSE;
  }

  /* The optics blur the light before the pixels integrate it: with blur_cells N the scene is
   * rasterised on N × N cells per pixel (N = 1: the pixels), blurred there, then summed. */
  const int n = params->blur_cells;
  TpCamera grid;
  float *cells;
  fine_camera (cam, n, &grid);
  build_scene (&scene, lut, &grid, array_in_camera, family, levels);
  scene.white = (float) params->white;
  scene.background = (float) params->background;

  img = g_new (float, (gsize) cam->width * cam->height);
  cells = n > 1 ? g_new (float, (gsize) grid.width * grid.height) : img;
  rasterise (&scene, &grid, params->supersample, cells);
  if (params->vignetting > 0.0)
    apply_vignetting (cells, &grid, params->vignetting);
  if (params->blur_sigma_px > 0.0)
    gaussian_blur (cells, grid.width, grid.height, n * params->blur_sigma_px);
  if (n > 1) {
    for (int v = 0; v < cam->height; v++)
      for (int u = 0; u < cam->width; u++) {
        double sum = 0.0;
        for (int j = 0; j < n; j++)
          for (int i = 0; i < n; i++)
            sum += cells[(gsize) (n * v + j) * grid.width + n * u + i];
        img[(gsize) v * cam->width + u] = (float) (sum / (n * n));
      }
    g_free (cells);
  }
  if (params->glare > 0.0)
    apply_glare (img, cam->width, cam->height, params->glare, params->glare_sigma_px);
  quantise (img, cam->width, cam->height, params, bits, out, stride);

  g_free (img);
  free_scene (&scene);
  g_hash_table_unref (levels);
  entry->destroy (family);
  return TRUE;
}

gboolean
tp_render (const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const TpRenderParams *params, guint8 *out, int stride, GError **error)
{
  if (!check_args (lut, cam, array_in_camera, params, out, stride, 1, error))
    return FALSE;
  return render_any (lut, cam, array_in_camera, params, 0, out, stride, error);
}

gboolean
tp_render_u16 (const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const TpRenderParams *params, int significant_bits, guint16 *out, int stride_bytes,
    GError **error)
{
  if (!check_args (lut, cam, array_in_camera, params, out, stride_bytes, 2, error))
    return FALSE;
  if (significant_bits < 1 || significant_bits > 16) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "render: %d significant bits is not in 1..16", significant_bits);
    return FALSE;
  }
  return render_any (lut, cam, array_in_camera, params, significant_bits, out, stride_bytes,
      error);
}
