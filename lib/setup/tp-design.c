/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-design.c — sizing camera, lens and tag array (paper eqs. 3–10) and the sweep that checks
 * which tags stay in view over the travel. The method: docs/DESIGN.md. */
#include <tagpose/tp-design.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-h811.h>
#include "tp-family.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void
tp_design_params_init (TpDesignParams *p)
{
  memset (p, 0, sizeof (*p));
  p->eta = 2.0;
  p->spx = 1.0;
  p->family = "tag36h11";
  p->sampling = 2.0;
  p->n_x = 1;
  p->n_y = 1;
}

void
tp_design_params_init_h811 (TpDesignParams *p, TpDesignH811Path path)
{
  tp_design_params_init (p);
  p->pixel_mm = TP_H811_PIXEL_MM;
  p->res_x = TP_H811_RES_X;
  p->res_y = TP_H811_RES_Y;
  p->focal_mm = TP_H811_FOCAL_MM;
  if (path == TP_DESIGN_H811_CALIBRATED) {
    /* The pinhole distance at which eq. (18)'s camera sees the paper's FOV (tp-h811.h). */
    p->distance_mm = TP_H811_HOME_DISTANCE_MM;
    p->image_distance_mm = TP_H811_IMAGE_DISTANCE_MM;
  } else {
    p->distance_mm = TP_H811_WORKING_DISTANCE_MM;
  }
  p->travel_mm[0] = TP_H811_TRAVEL_X_MM;
  p->travel_mm[1] = TP_H811_TRAVEL_Y_MM;
  p->travel_mm[2] = TP_H811_TRAVEL_Z_MM;
  p->tag_mm = TP_H811_TAG_MM;
  p->n_x = 2;
  p->n_y = 2;
}

void
tp_design_h811_rotation (double travel_deg[3])
{
  travel_deg[0] = TP_H811_TRAVEL_RX_DEG;
  travel_deg[1] = TP_H811_TRAVEL_RY_DEG;
  travel_deg[2] = TP_H811_TRAVEL_RZ_DEG;
}

/* Sets @error unless @value is finite and > 0 (or >= 0 with @zero_ok). */
static gboolean
check_length (double value, gboolean zero_ok, const char *what, GError **error)
{
  if (isfinite (value) && (value > 0.0 || (zero_ok && value == 0.0)))
    return TRUE;
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "%s must be %s (got %g)", what,
      zero_ok ? "finite and >= 0" : "finite and > 0", value);
  return FALSE;
}

static gboolean
check_params (const TpDesignParams *p, GError **error)
{
  if (!check_length (p->pixel_mm, FALSE, "pixel size", error)
      || !check_length (p->distance_mm, FALSE, "working distance", error)
      || !check_length (p->spacer_mm, TRUE, "spacer width", error)
      || !check_length (p->image_distance_mm, TRUE, "image distance", error)
      || !check_length (p->eta, FALSE, "Nyquist factor eta", error)
      || !check_length (p->tag_mm, TRUE, "tag size", error)
      || !check_length (p->travel_mm[0], TRUE, "travel T_x", error)
      || !check_length (p->travel_mm[1], TRUE, "travel T_y", error)
      || !check_length (p->travel_mm[2], TRUE, "travel T_z", error))
    return FALSE;
  if (p->res_x < 1 || p->res_y < 1) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "resolution must be at least 1×1 px (got %d×%d)", p->res_x, p->res_y);
    return FALSE;
  }
  if (!(p->spx > 0.0 && p->spx <= 1.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "sub-pixel factor spx must be in (0, 1] (got %g)", p->spx);
    return FALSE;
  }
  if (!(p->sampling >= 2.0 && isfinite (p->sampling))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "sampling factor p must be at least 2 pixels per bit (Nyquist) (got %g)", p->sampling);
    return FALSE;
  }
  if (p->n_x < 1 || p->n_y < 1) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "wanted tags in view must be at least 1×1 (got %d×%d)", p->n_x, p->n_y);
    return FALSE;
  }
  if ((p->image_distance_mm == 0.0 || p->spacer_mm > 0.0)
      && !check_length (p->focal_mm, FALSE, "focal length (needed by the lens equation)", error))
    return FALSE;
  return TRUE;
}

/* The lens equation 1/f = 1/g + 1/b solved for the conjugate of @x; NaN when @x <= f. */
static double
conjugate (double f, double x)
{
  return x > f ? f * x / (x - f) : NAN;
}

/* t_b and the whole tag's width in modules, from libapriltag's family. */
static gboolean
family_bits (const char *name, int *width_at_border, int *total_width, GError **error)
{
  const TpFamily *fam = tp_family_find (name);
  if (fam == NULL) {
    char *list = tp_family_list ();
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "unknown tag family '%s' (one of %s)",
        name ? name : "(null)", list);
    g_free (list);
    return FALSE;
  }
  apriltag_family_t *tf = fam->create ();
  *width_at_border = tf->width_at_border;
  *total_width = tf->total_width;
  fam->destroy (tf);
  return TRUE;
}

/* Eq. (10): the largest gap for @n whole tags of @t in a window of @fov. */
static double
spacing (double fov, int n, double t)
{
  return (fov - (n + 1) * t) / n;
}

gboolean
tp_design_compute (const TpDesignParams *p, TpDesign *d, GError **error)
{
  if (!check_params (p, error))
    return FALSE;

  memset (d, 0, sizeof (*d));
  if (!family_bits (p->family, &d->tag_bits, &d->tag_total_bits, error))
    return FALSE;
  g_strlcpy (d->family, p->family, sizeof (d->family));
  d->res_x = p->res_x;
  d->res_y = p->res_y;
  d->pixel_mm = p->pixel_mm;

  /* Eq. (3). */
  d->sensor_mm[0] = p->res_x * p->pixel_mm;
  d->sensor_mm[1] = p->res_y * p->pixel_mm;

  /* Distance and image distance at home, eq. (5) with a spacer. */
  d->thin_lens = p->image_distance_mm == 0.0 || p->spacer_mm > 0.0;
  if (p->spacer_mm > 0.0) {
    double b = p->image_distance_mm > 0.0 ? p->image_distance_mm
        : conjugate (p->focal_mm, p->distance_mm);
    d->image_distance_mm = b + p->spacer_mm;
    d->distance_mm = conjugate (p->focal_mm, d->image_distance_mm);
  } else {
    d->distance_mm = p->distance_mm;
    d->image_distance_mm = d->thin_lens ? conjugate (p->focal_mm, p->distance_mm)
        : p->image_distance_mm;
  }
  if (!isfinite (d->distance_mm) || !isfinite (d->image_distance_mm)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "no real image: the working distance (%g mm) or the image distance with the spacer "
        "must exceed the focal length (%g mm)", p->distance_mm, p->focal_mm);
    return FALSE;
  }
  if (!(p->travel_mm[2] < d->distance_mm)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "travel T_z (%g mm) must be smaller than the working distance (%g mm)",
        p->travel_mm[2], d->distance_mm);
    return FALSE;
  }

  /* Eq. (4): FOV = (g/f - 1)·L in the thin lens, which equals g/b·L there. */
  d->scale = d->thin_lens ? (d->distance_mm - p->focal_mm) / p->focal_mm
      : d->distance_mm / d->image_distance_mm;
  for (int k = 0; k < 2; k++)
    d->fov_mm[k] = d->scale * d->sensor_mm[k];

  /* Eq. (6), eq. (8). */
  d->epsilon_mm = p->eta * p->spx * d->fov_mm[0] / p->res_x;
  for (int k = 0; k < 2; k++)
    d->ata_mm[k] = d->fov_mm[k] + 2.0 * p->travel_mm[k];

  /* Eq. (9), as printed for the thin lens (the lens refocused at g_max); the fixed
   * calibrated camera's scale at g_max otherwise. */
  d->g_max_mm = d->distance_mm + p->travel_mm[2];
  d->scale_max = d->thin_lens ? (d->g_max_mm - p->focal_mm) / p->focal_mm
      : d->g_max_mm / d->image_distance_mm;
  d->t_min_mm = p->pixel_mm * p->sampling * d->tag_bits * d->scale_max;
  d->tag_mm = p->tag_mm > 0.0 ? p->tag_mm : d->t_min_mm;
  d->tag_too_small = d->tag_mm < d->t_min_mm;

  /* Eq. (10) at home and at the nearest distance, where the fixed camera sees least. */
  d->g_min_mm = d->distance_mm - p->travel_mm[2];
  const int n[2] = { p->n_x, p->n_y };
  for (int k = 0; k < 2; k++) {
    d->t_max_mm[k] = d->fov_mm[k] / (n[k] + 1);
    d->spacing_mm[k] = spacing (d->fov_mm[k], n[k], d->tag_mm);
    d->fov_near_mm[k] = d->sensor_mm[k] * d->g_min_mm / d->image_distance_mm;
    d->spacing_near_mm[k] = spacing (d->fov_near_mm[k], n[k], d->tag_mm);
    d->tag_too_large |= d->spacing_mm[k] < 0.0;
  }
  return TRUE;
}

void
tp_design_camera (const TpDesign *d, TpCamera *cam)
{
  double f_px = d->image_distance_mm / d->pixel_mm;
  tp_camera_init_pinhole (cam, d->res_x, d->res_y, f_px, f_px,
      (d->res_x - 1) / 2.0, (d->res_y - 1) / 2.0);
}

TpLut *
tp_design_new_array (const TpDesign *d, double gap_mm, GError **error)
{
  double gap = gap_mm >= 0.0 ? gap_mm : MIN (d->spacing_near_mm[0], d->spacing_near_mm[1]);
  if (!(gap >= 0.0) || !isfinite (gap)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "no room between the tags: eq. (10) at g_min gives a gap of %g mm for tags of %g mm",
        gap, d->tag_mm);
    return NULL;
  }
  /* c tags span c·pitch - gap >= ATA. */
  double pitch = d->tag_mm + gap;
  int cols = MAX (1, (int) ceil ((d->ata_mm[0] + gap) / pitch - 1e-9));
  int rows = MAX (1, (int) ceil ((d->ata_mm[1] + gap) / pitch - 1e-9));
  return tp_lut_new_grid (d->family, "mm", rows, cols, d->tag_mm, gap, 0, error);
}

/* ---- the sweep ---- */

void
tp_design_sweep_init (TpDesignSweep *s)
{
  memset (s, 0, sizeof (*s));
  s->step_mm = 0.1;
  s->levels_z = 5;
  s->levels_rot = 3;
  s->n_x = 1;
  s->n_y = 1;
}

/* The sampled values of one axis: @n evenly over [-half, half], or only 0. g_free() them. */
static double *
axis_samples (double half, int n, int *n_out)
{
  if (half == 0.0 || n == 1) {
    *n_out = 1;
    return g_new0 (double, 1);
  }
  double *v = g_new (double, n);
  for (int i = 0; i < n; i++)
    v[i] = -half + 2.0 * half * i / (n - 1);
  *n_out = n;
  return v;
}

static gboolean
check_sweep (const TpDesignSweep *s, GError **error)
{
  for (int k = 0; k < 3; k++) {
    if (!check_length (s->travel_mm[k], TRUE, "sweep travel", error)
        || !check_length (s->travel_deg[k], TRUE, "sweep rotation", error))
      return FALSE;
    if (!isfinite (s->pivot_mm[k])) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "sweep pivot must be finite");
      return FALSE;
    }
  }
  if (!check_length (s->step_mm, FALSE, "sweep step", error)
      || !check_length (s->margin_px, TRUE, "sweep margin", error))
    return FALSE;
  if (s->levels_z < 1 || s->levels_rot < 1 || s->n_x < 1 || s->n_y < 1) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "sweep levels and wanted tags must be at least 1 (z %d, rotation %d, tags %d×%d)",
        s->levels_z, s->levels_rot, s->n_x, s->n_y);
    return FALSE;
  }
  /* Keeps the x and y sample counts well inside an int (and far beyond any useful run). */
  for (int k = 0; k < 2; k++)
    if (s->travel_mm[k] / s->step_mm > 1e6) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "sweep step %g mm is too fine for a travel of %g mm", s->step_mm, s->travel_mm[k]);
      return FALSE;
    }
  return TRUE;
}

static int
compare_doubles (const void *a, const void *b)
{
  double x = *(const double *) a, y = *(const double *) b;
  return (x > y) - (x < y);
}

/* Sorts @v (n values) and merges values within @tol; returns how many distinct remain. */
static int
distinct_values (double *v, int n, double tol)
{
  int m = 0;
  qsort (v, n, sizeof (double), compare_doubles);
  for (int i = 0; i < n; i++)
    if (m == 0 || v[i] - v[m - 1] > tol)
      v[m++] = v[i];
  return m;
}

/* Index of the distinct value within @tol of @x, or -1. */
static int
find_value (const double *v, int n, double x, double tol)
{
  for (int i = 0; i < n; i++)
    if (fabs (v[i] - x) <= tol)
      return i;
  return -1;
}

/* Where each tag sits when the tags' centres form a full rectangular grid (in x and y of the
 * array frame): cell[row·cols + col] = tag index. NULL when they do not. g_free() it. */
static int *
grid_cells (const TpLut *lut, int *rows, int *cols)
{
  int n = tp_lut_size (lut);
  double *xs = g_new (double, n), *ys = g_new (double, n), min_size = INFINITY;
  int *cell = NULL;

  for (int i = 0; i < n; i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    xs[i] = tag->tag_in_array.t[0];
    ys[i] = tag->tag_in_array.t[1];
    min_size = MIN (min_size, tag->size);
  }
  /* Centres of distinct columns are at least a tag apart; a twentieth of a tag is rounding
   * or the scatter of a measured array. */
  double tol = 0.05 * min_size;
  int nx = distinct_values (xs, n, tol), ny = distinct_values (ys, n, tol);
  if ((gint64) nx * ny == n) {
    cell = g_new (int, n);
    for (int i = 0; i < n; i++)
      cell[i] = -1;
    for (int i = 0; i < n && cell != NULL; i++) {
      const TpLutTag *tag = tp_lut_get (lut, i);
      int c = find_value (xs, nx, tag->tag_in_array.t[0], tol);
      int r = find_value (ys, ny, tag->tag_in_array.t[1], tol);
      if (c < 0 || r < 0 || cell[r * nx + c] >= 0)
        g_clear_pointer (&cell, g_free);
      else
        cell[r * nx + c] = i;
    }
  }
  g_free (xs);
  g_free (ys);
  *rows = ny;
  *cols = nx;
  return cell;
}

/* TRUE when some n_y rows × n_x columns of grid cells are all in view. @sum is scratch of
 * (rows + 1)·(cols + 1) ints: the summed-area table of @in_view over the cells. */
static gboolean
has_block (const gboolean *in_view, const int *cell, int rows, int cols, int n_x, int n_y,
    int *sum)
{
  int w = cols + 1;
  if (n_x > cols || n_y > rows)
    return FALSE;
  for (int c = 0; c <= cols; c++)
    sum[c] = 0;
  for (int r = 0; r < rows; r++) {
    sum[(r + 1) * w] = 0;
    for (int c = 0; c < cols; c++)
      sum[(r + 1) * w + c + 1] = in_view[cell[r * cols + c]] + sum[r * w + c + 1]
          + sum[(r + 1) * w + c] - sum[r * w + c];
  }
  for (int r = n_y; r <= rows; r++)
    for (int c = n_x; c <= cols; c++)
      if (sum[r * w + c] - sum[(r - n_y) * w + c] - sum[r * w + c - n_x]
          + sum[(r - n_y) * w + c - n_x] == n_x * n_y)
        return TRUE;
  return FALSE;
}

/* The tags as the sweep tests them, array frame, mm: each tag's corners scaled about its
 * centre (1: the black square), and its centre. */
typedef struct {
  int n;
  double *corners;  /* 4·n×3 */
  double *centres;  /* n×3 */
} Outlines;

static void
outlines_init (Outlines *o, const TpLut *lut, double scale)
{
  o->n = tp_lut_size (lut);
  o->corners = g_new (double, 12 * o->n);
  o->centres = g_new (double, 3 * o->n);
  for (int i = 0; i < o->n; i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    for (int k = 0; k < 3; k++) {
      double centre = tag->tag_in_array.t[k];
      o->centres[3 * i + k] = centre * lut->unit_in_mm;
      for (int c = 0; c < 4; c++)
        o->corners[12 * i + 3 * c + k] =
            (centre + (tag->corners[c][k] - centre) * scale) * lut->unit_in_mm;
    }
  }
}

static void
outlines_clear (Outlines *o)
{
  g_free (o->corners);
  g_free (o->centres);
}

/* The pose of the array in the camera after the motion @m (x y z mm, rx ry rz deg). */
static void
moved_array (const double m[6], const double pivot[3], double distance, TpPose *pose)
{
  double rotated_pivot[3];
  tp_rot_from_euler (m[3] * G_PI / 180.0, m[4] * G_PI / 180.0, m[5] * G_PI / 180.0, pose->R);
  tp_rot_apply (pose->R, pivot, rotated_pivot);
  for (int k = 0; k < 3; k++)
    pose->t[k] = pivot[k] - rotated_pivot[k] + m[k];
  pose->t[2] += distance;
}

/* Counts the whole tags in view and marks them in @in_view.
 *
 * Without distortion, a tag whose centre projects outside the image cannot be in view: the
 * projection maps the square in front of the camera to a convex quadrilateral whose
 * diagonals meet at the centre's image, and the image area is convex. Such tags are not
 * projected; the others' corners go through tp_camera_project. @corners (4·n×3) and @uv
 * (4·n×2) are scratch. */
static int
count_in_view (const TpCamera *cam, const TpPose *pose, const Outlines *o, double margin,
    double *corners, double *uv, int *candidates, gboolean *in_view)
{
  const double lo = -0.5 + margin, hi_u = cam->width - 0.5 - margin;
  const double hi_v = cam->height - 0.5 - margin;
  const gboolean cull = !tp_camera_has_distortion (cam);
  const double x_lo = (lo - cam->K[2]) / cam->K[0], x_hi = (hi_u - cam->K[2]) / cam->K[0];
  const double y_lo = (lo - cam->K[5]) / cam->K[4], y_hi = (hi_v - cam->K[5]) / cam->K[4];
  int n_candidates = 0, count = 0;

  for (int i = 0; i < o->n; i++) {
    double c[3];
    in_view[i] = FALSE;
    tp_pose_apply (pose, &o->centres[3 * i], c);
    if (cull && c[2] > 0.0) {
      double x = c[0] / c[2], y = c[1] / c[2];
      if (x < x_lo || x > x_hi || y < y_lo || y > y_hi)
        continue;
    }
    memcpy (&corners[12 * n_candidates], &o->corners[12 * i], 12 * sizeof (double));
    candidates[n_candidates++] = i;
  }
  tp_camera_project (cam, pose, corners, 4 * n_candidates, uv);
  for (int j = 0; j < n_candidates; j++) {
    gboolean inside = TRUE;
    for (int c = 0; c < 4 && inside; c++) {
      double u = uv[8 * j + 2 * c], v = uv[8 * j + 2 * c + 1];
      /* Written so that NaN (a corner behind the camera) is outside. */
      inside = u >= lo && u <= hi_u && v >= lo && v <= hi_v;
    }
    in_view[candidates[j]] = inside;
    count += inside;
  }
  return count;
}

gboolean
tp_design_sweep (const TpCamera *cam, const TpLut *lut, double distance_mm,
    const TpDesignSweep *s, TpDesignSweepResult *result, GError **error)
{
  int width_at_border, total_width;

  if (!check_sweep (s, error)
      || !check_length (distance_mm, FALSE, "sweep distance", error)
      || !family_bits (lut->family, &width_at_border, &total_width, error))
    return FALSE;
  if (tp_lut_size (lut) == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "the array has no tags");
    return FALSE;
  }

  int n = tp_lut_size (lut), rows, cols;
  int *cell = grid_cells (lut, &rows, &cols);
  Outlines o;
  outlines_init (&o, lut, s->outer ? (double) total_width / width_at_border : 1.0);
  double *corners = g_new (double, 12 * n), *uv = g_new (double, 8 * n);
  int *candidates = g_new (int, n);
  gboolean *in_view = g_new (gboolean, n);
  int *sum = cell ? g_new (int, (rows + 1) * (cols + 1)) : NULL;
  int n_x_samples, n_y_samples, n_z, n_rot[3];
  double *xs = axis_samples (s->travel_mm[0],
      (int) ceil (2.0 * s->travel_mm[0] / s->step_mm) + 1, &n_x_samples);
  double *ys = axis_samples (s->travel_mm[1],
      (int) ceil (2.0 * s->travel_mm[1] / s->step_mm) + 1, &n_y_samples);
  double *zs = axis_samples (s->travel_mm[2], s->levels_z, &n_z);
  double *rots[3];
  for (int k = 0; k < 3; k++)
    rots[k] = axis_samples (s->travel_deg[k], s->levels_rot, &n_rot[k]);

  memset (result, 0, sizeof (*result));
  result->min_tags = G_MAXINT;
  result->grid = cell != NULL;
  for (int a = 0; a < n_rot[0]; a++)
    for (int b = 0; b < n_rot[1]; b++)
      for (int c = 0; c < n_rot[2]; c++)
        for (int iz = 0; iz < n_z; iz++)
          for (int iy = 0; iy < n_y_samples; iy++)
            for (int ix = 0; ix < n_x_samples; ix++) {
              double m[6] = { xs[ix], ys[iy], zs[iz], rots[0][a], rots[1][b], rots[2][c] };
              TpPose pose;
              moved_array (m, s->pivot_mm, distance_mm, &pose);
              int count = count_in_view (cam, &pose, &o, s->margin_px, corners, uv,
                  candidates, in_view);
              gboolean block = cell ? has_block (in_view, cell, rows, cols, s->n_x, s->n_y, sum)
                  : count >= s->n_x * s->n_y;

              result->n_poses++;
              if (count < result->min_tags) {
                result->min_tags = count;
                memcpy (result->worst_pose, m, sizeof (m));
              }
              result->max_tags = MAX (result->max_tags, count);
              result->poses_without_tag += count == 0;
              if (!block && result->poses_without_block++ == 0)
                memcpy (result->worst_block_pose, m, sizeof (m));
            }

  for (int k = 0; k < 3; k++)
    g_free (rots[k]);
  g_free (xs);
  g_free (ys);
  g_free (zs);
  g_free (sum);
  g_free (in_view);
  g_free (candidates);
  g_free (uv);
  g_free (corners);
  outlines_clear (&o);
  g_free (cell);
  return TRUE;
}
