/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-design.c — the paper's design equations (3)–(10) and the sweep of the travel. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tp-design.h>
#include <tagpose/tp-error.h>

/* The paper prints its numbers with 2 decimals (3 for 1.065 µm): a value reproduces a
 * printed one when it rounds to it. */
#define assert_rounds_to(value, printed, decimals) \
  assert_double_near ((value), (printed), 0.5 * pow (10.0, -(decimals)) + 1e-12)

#define H811_L_X (2448 * 3.45e-3)
#define H811_L_Y (2048 * 3.45e-3)

static void
compute_ok (const TpDesignParams *p, TpDesign *d)
{
  GError *error = NULL;
  gboolean ok = tp_design_compute (p, d, &error);
  if (!ok)
    fail_msg ("tp_design_compute: %s", error->message);
}

/* ---- equations ---- */

/* The paper's formulas with the inputs it states (g = 48 mm, f = 35 mm): eq. (4) gives a
 * quarter of the FOV the paper reports. */
static void
test_h811_formulas (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_FORMULA);
  compute_ok (&p, &d);
  assert_true (d.thin_lens);
  assert_double_near (d.sensor_mm[0], 8.4456, 1e-12);
  assert_double_near (d.sensor_mm[1], 7.0656, 1e-12);
  assert_double_near (d.distance_mm, 48.0, 0);
  assert_double_near (d.image_distance_mm, 35.0 * 48.0 / 13.0, 1e-12);
  assert_double_near (d.scale, 13.0 / 35.0, 1e-15);
  assert_double_near (d.fov_mm[0], 13.0 / 35.0 * 8.4456, 1e-12);   /* 3.1369 mm, not 13.03 */
  assert_double_near (d.fov_mm[1], 13.0 / 35.0 * 7.0656, 1e-12);   /* 2.6244 mm, not 10.91 */
  assert_double_near (d.epsilon_mm, 2.0 * d.fov_mm[0] / 2448, 1e-15);
  assert_double_near (d.ata_mm[0], d.fov_mm[0] + 34.0, 1e-12);
  assert_double_near (d.ata_mm[1], d.fov_mm[1] + 32.0, 1e-12);
  /* Eq. (9): t_b = 8 (tag36h11's width_at_border), g_max = 48 + 6.5. */
  assert_int_equal (d.tag_bits, 8);
  assert_int_equal (d.tag_total_bits, 10);
  assert_double_near (d.g_max_mm, 54.5, 1e-12);
  assert_double_near (d.t_min_mm, 3.45e-3 * 2 * 8 * (54.5 - 35.0) / 35.0, 1e-15);
  /* Eq. (10): 2 × 2 tags of 2.4 mm need 7.2 mm, more than this FOV. */
  assert_double_near (d.spacing_mm[0], (d.fov_mm[0] - 3 * 2.4) / 2, 1e-12);
  assert_double_near (d.t_max_mm[1], d.fov_mm[1] / 3, 1e-12);
  assert_true (d.tag_too_large);
  assert_false (d.tag_too_small);
}

/* The calibrated path (b = fx·px of eq. 18, pinhole) reproduces every number the paper
 * prints: FOV 13.03 × 10.91 mm, ε 10.65 µm (1.065 µm at spx 0.1), ATA 47.03 × 42.91 mm. */
static void
test_h811_paper_numbers (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  compute_ok (&p, &d);
  assert_false (d.thin_lens);
  assert_double_near (d.image_distance_mm, 13742.116 * 3.45e-3, 1e-12);
  assert_double_near (d.fov_mm[0], H811_L_X * d.distance_mm / d.image_distance_mm, 1e-12);
  assert_rounds_to (d.fov_mm[0], 13.03, 2);
  assert_rounds_to (d.fov_mm[1], 10.91, 2);
  assert_rounds_to (d.epsilon_mm * 1e3, 10.65, 2);
  assert_rounds_to (d.ata_mm[0], 47.03, 2);
  assert_rounds_to (d.ata_mm[1], 42.91, 2);
  /* Eq. (9) with the fixed camera's scale at g_max. */
  assert_double_near (d.t_min_mm, 3.45e-3 * 2 * 8 * (d.distance_mm + 6.5) / d.image_distance_mm,
      1e-15);
  /* The paper's 2.4 mm tags with its 1.3 mm gap leave 2 × 2 in view: 1.3 <= D. */
  assert_false (d.tag_too_large);
  assert_true (d.spacing_mm[0] >= 1.3 && d.spacing_mm[1] >= 1.3);

  p.spx = 0.1;
  compute_ok (&p, &d);
  assert_rounds_to (d.epsilon_mm * 1e3, 1.065, 3);
}

/* The printed FOV pins the distance down to 73.1727–73.1734 mm (docs/DESIGN.md): just
 * outside, 10.91 or 13.03 no longer comes out. */
static void
test_h811_distance_window (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  p.distance_mm = 73.1726;
  compute_ok (&p, &d);
  assert_true (d.fov_mm[1] < 10.905);
  p.distance_mm = 73.1735;
  compute_ok (&p, &d);
  assert_true (d.fov_mm[0] > 13.035);
  /* 73.14 mm (13742.116 · 13.03 / 2448) gives 13.03 but 10.90. */
  p.distance_mm = 13742.116 * 13.03 / 2448;
  compute_ok (&p, &d);
  assert_rounds_to (d.fov_mm[0], 13.03, 2);
  assert_rounds_to (d.fov_mm[1], 10.90, 2);
}

/* Eq. (5): b = (1/f - 1/g)^-1, g' = (1/f - 1/(b + w))^-1, then eq. (4) at g'. */
static void
test_spacer (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_FORMULA);
  p.distance_mm = 100.0;
  p.spacer_mm = 10.0;
  compute_ok (&p, &d);
  double b = 1.0 / (1.0 / 35.0 - 1.0 / 100.0);
  double g2 = 1.0 / (1.0 / 35.0 - 1.0 / (b + 10.0));
  assert_true (d.thin_lens);
  assert_double_near (d.distance_mm, g2, 1e-12);            /* 77.47 mm, not the paper's 48 */
  assert_double_near (d.image_distance_mm, b + 10.0, 1e-12);
  assert_double_near (d.fov_mm[0], (g2 / 35.0 - 1.0) * H811_L_X, 1e-12);
  assert_double_near (d.fov_mm[0], H811_L_X * g2 / (b + 10.0), 1e-12);

  /* b from a calibration without the spacer: b + w = 60 images g' = 35·60/25 = 84 mm. */
  p.image_distance_mm = 50.0;
  compute_ok (&p, &d);
  assert_double_near (d.distance_mm, 84.0, 1e-12);
  assert_double_near (d.fov_mm[1], 1.4 * H811_L_Y, 1e-12);
}

/* Eq. (6) with a colour camera and sub-pixeling; eq. (9) with other families. */
static void
test_eta_spx_and_families (void **state)
{
  TpDesignParams p;
  TpDesign d, d36;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  compute_ok (&p, &d36);
  p.eta = 3.0;
  p.spx = 0.25;
  compute_ok (&p, &d);
  assert_double_near (d.epsilon_mm, 3.0 * 0.25 * d.fov_mm[0] / 2448, 1e-15);
  assert_double_near (d.epsilon_mm, 0.375 * d36.epsilon_mm, 1e-15);

  /* tagStandard41h12: 5 modules across the black square's edge, 9 across the whole tag. */
  p.family = "tagStandard41h12";
  compute_ok (&p, &d);
  assert_int_equal (d.tag_bits, 5);
  assert_int_equal (d.tag_total_bits, 9);
  assert_double_near (d.t_min_mm, d36.t_min_mm * 5.0 / 8.0, 1e-15);
  p.family = "tag16h5";
  compute_ok (&p, &d);
  assert_int_equal (d.tag_bits, 6);
  assert_int_equal (d.tag_total_bits, 8);
  p.sampling = 3.0;
  compute_ok (&p, &d);
  assert_double_near (d.t_min_mm, d36.t_min_mm * 6.0 / 8.0 * 1.5, 1e-15);
}

/* Tag size: t_min when none is given, flags when too small or too large. */
static void
test_tag_size (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  p.tag_mm = 0.0;
  compute_ok (&p, &d);
  assert_double_near (d.tag_mm, d.t_min_mm, 0);
  assert_false (d.tag_too_small);
  p.tag_mm = 0.9 * d.t_min_mm;
  compute_ok (&p, &d);
  assert_true (d.tag_too_small);
  /* 3 × 3 tags of 2.4 mm: D_x = (13.035 - 9.6)/3 > 0, D_y = (10.905 - 9.6)/3 > 0; 4 × 4 not. */
  p.tag_mm = 2.4;
  p.n_x = p.n_y = 3;
  compute_ok (&p, &d);
  assert_double_near (d.spacing_mm[1], (d.fov_mm[1] - 4 * 2.4) / 3, 1e-12);
  assert_false (d.tag_too_large);
  p.n_x = p.n_y = 4;
  compute_ok (&p, &d);
  assert_true (d.tag_too_large);
  /* At the nearest distance the fixed camera sees (g - T_z)/g of the FOV. */
  assert_double_near (d.fov_near_mm[0], d.fov_mm[0] * (d.distance_mm - 6.5) / d.distance_mm, 1e-12);
  assert_double_near (d.spacing_near_mm[0], (d.fov_near_mm[0] - 5 * 2.4) / 4, 1e-12);
}

static void
expect_invalid (const TpDesignParams *p, const char *needle)
{
  TpDesign d;
  GError *error = NULL;
  assert_false (tp_design_compute (p, &d, &error));
  assert_non_null (error);
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  if (strstr (error->message, needle) == NULL)
    fail_msg ("message '%s' does not name '%s'", error->message, needle);
  g_error_free (error);
}

static void
test_bad_params (void **state)
{
  TpDesignParams good, p;
  (void) state;

  tp_design_params_init_h811 (&good, TP_DESIGN_H811_FORMULA);
  p = good; p.pixel_mm = 0.0; expect_invalid (&p, "pixel size");
  p = good; p.res_y = 0; expect_invalid (&p, "resolution");
  p = good; p.distance_mm = NAN; expect_invalid (&p, "working distance");
  p = good; p.focal_mm = 0.0; expect_invalid (&p, "focal length");
  p = good; p.distance_mm = 35.0; expect_invalid (&p, "no real image");
  p = good; p.spx = 0.0; expect_invalid (&p, "spx");
  p = good; p.spx = 1.5; expect_invalid (&p, "spx");
  p = good; p.eta = -2.0; expect_invalid (&p, "eta");
  p = good; p.sampling = 1.9; expect_invalid (&p, "sampling");
  p = good; p.n_x = 0; expect_invalid (&p, "wanted tags");
  p = good; p.family = "tag99h1"; expect_invalid (&p, "tag99h1");
  p = good; p.travel_mm[1] = -1.0; expect_invalid (&p, "T_y");
  p = good; p.travel_mm[2] = 48.0; expect_invalid (&p, "T_z");
  p = good; p.tag_mm = -2.4; expect_invalid (&p, "tag size");
  p = good; p.spacer_mm = INFINITY; expect_invalid (&p, "spacer");
  /* A calibrated b without spacer needs no focal length; with a spacer it does, and b + w
   * must exceed f. */
  p = good; p.image_distance_mm = 40.0; p.focal_mm = 0.0;
  TpDesign d;
  compute_ok (&p, &d);
  p.spacer_mm = 5.0; expect_invalid (&p, "focal length");
  p.focal_mm = 50.0; expect_invalid (&p, "no real image");
}

/* The generated array: just enough tags to span ATA, the gap of eq. (10) by default. */
static void
test_new_array (void **state)
{
  TpDesignParams p;
  TpDesign d;
  GError *error = NULL;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  compute_ok (&p, &d);
  for (int pass = 0; pass < 2; pass++) {
    double gap = pass == 0 ? 1.3 : MIN (d.spacing_near_mm[0], d.spacing_near_mm[1]);
    TpLut *lut = tp_design_new_array (&d, pass == 0 ? 1.3 : -1.0, &error);
    assert_non_null (lut);
    const TpLutTag *first = tp_lut_get (lut, 0), *last = tp_lut_get (lut, tp_lut_size (lut) - 1);
    double span_x = last->corners[1][0] - first->corners[0][0];
    double span_y = last->corners[0][1] - first->corners[3][1];
    double pitch = 2.4 + gap;
    assert_double_near (first->size, 2.4, 0);
    assert_double_near (tp_lut_get (lut, 1)->tag_in_array.t[0] - first->tag_in_array.t[0], pitch,
        1e-9);
    assert_true (span_x >= d.ata_mm[0] && span_x - pitch < d.ata_mm[0]);
    assert_true (span_y >= d.ata_mm[1] && span_y - pitch < d.ata_mm[1]);
    assert_string_equal (lut->family, "tag36h11");
    tp_lut_free (lut);
  }

  p.n_x = 5;
  compute_ok (&p, &d);
  assert_null (tp_design_new_array (&d, -1.0, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  g_clear_error (&error);
}

/* ---- the sweep ---- */

/* A small calibrated design: 200 × 100 px of 10 µm, b = 10 mm, g = 50 mm: FOV 10 × 5 mm. */
static void
small_design (TpDesign *d, double t_z)
{
  TpDesignParams p;
  tp_design_params_init (&p);
  p.pixel_mm = 0.01;
  p.res_x = 200;
  p.res_y = 100;
  p.image_distance_mm = 10.0;
  p.distance_mm = 50.0;
  p.travel_mm[2] = t_z;
  p.tag_mm = 2.0;
  compute_ok (&p, d);
}

static void
sweep_ok (const TpCamera *cam, const TpLut *lut, double distance, const TpDesignSweep *s,
    TpDesignSweepResult *r)
{
  GError *error = NULL;
  if (!tp_design_sweep (cam, lut, distance, s, r, &error))
    fail_msg ("tp_design_sweep: %s", error->message);
}

static void
assert_results_equal (const TpDesignSweepResult *a, const TpDesignSweepResult *b)
{
  assert_int_equal (a->n_poses, b->n_poses);
  assert_int_equal (a->min_tags, b->min_tags);
  assert_int_equal (a->max_tags, b->max_tags);
  assert_int_equal (a->poses_without_tag, b->poses_without_tag);
  assert_int_equal (a->grid, b->grid);
  assert_int_equal (a->poses_without_block, b->poses_without_block);
  for (int k = 0; k < 6; k++) {
    assert_double_near (a->worst_pose[k], b->worst_pose[k], 0);
    assert_double_near (a->worst_block_pose[k], b->worst_block_pose[k], 0);
  }
}

/* The sweep's samples of one axis, as tp-design.h states them. */
static int
samples (double half, int n, double *out)
{
  if (half == 0.0 || n == 1) {
    out[0] = 0.0;
    return 1;
  }
  for (int i = 0; i < n; i++)
    out[i] = -half + 2.0 * half * i / (n - 1);
  return n;
}

/* Tags of a centred grid (n of @size at @pitch) wholly inside the window [-half - shift,
 * half - shift] on the array: the array moved by @shift under a window of half width @half.
 * Fails when an edge is within 1e-9 mm of the window's, where rounding would decide. */
static int
count_1d (int n, double size, double pitch, double half, double shift)
{
  int count = 0;
  for (int i = 0; i < n; i++) {
    double c = (i - (n - 1) / 2.0) * pitch + shift;
    double lo = c - size / 2 - (-half), hi = half - (c + size / 2);
    if (fabs (lo) < 1e-9 || fabs (hi) < 1e-9)
      fail_msg ("tag edge on the window edge: choose other numbers");
    count += lo > 0 && hi > 0;
  }
  return count;
}

/* Translations only, without distortion: a tag is in view when its extent in x and in y is;
 * the window at distance g + z is FOV·(g + z)/g. So the count at (x, y, z) is count_x·count_y,
 * an n_x × n_y block is in view when count_x >= n_x and count_y >= n_y, and the sweep must
 * agree pose for pose in total. */
static void
check_translations (const TpDesign *d, int rows, int cols, double size, double gap,
    const double travel[3], double step, int levels_z, int n_x, int n_y)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", rows, cols, size, gap, 0, &error);
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  double xs[2000], ys[2000], zs[50];

  assert_non_null (lut);
  tp_design_camera (d, &cam);
  tp_design_sweep_init (&s);
  memcpy (s.travel_mm, travel, sizeof (s.travel_mm));
  s.step_mm = step;
  s.levels_z = levels_z;
  s.n_x = n_x;
  s.n_y = n_y;
  sweep_ok (&cam, lut, d->distance_mm, &s, &r);

  int nx = samples (travel[0], (int) ceil (2 * travel[0] / step) + 1, xs);
  int ny = samples (travel[1], (int) ceil (2 * travel[1] / step) + 1, ys);
  int nz = samples (travel[2], levels_z, zs);
  int min_tags = G_MAXINT, max_tags = 0;
  guint64 without_tag = 0, without_block = 0;
  for (int iz = 0; iz < nz; iz++) {
    double zoom = (d->distance_mm + zs[iz]) / d->distance_mm;
    for (int iy = 0; iy < ny; iy++) {
      int cy = count_1d (rows, size, size + gap, d->fov_mm[1] / 2 * zoom, ys[iy]);
      for (int ix = 0; ix < nx; ix++) {
        int cx = count_1d (cols, size, size + gap, d->fov_mm[0] / 2 * zoom, xs[ix]);
        min_tags = MIN (min_tags, cx * cy);
        max_tags = MAX (max_tags, cx * cy);
        without_tag += cx * cy == 0;
        without_block += cx < n_x || cy < n_y;
      }
    }
  }
  assert_true (r.grid);
  assert_int_equal (r.n_poses, (guint64) nx * ny * nz);
  assert_int_equal (r.min_tags, min_tags);
  assert_int_equal (r.max_tags, max_tags);
  assert_int_equal (r.poses_without_tag, without_tag);
  assert_int_equal (r.poses_without_block, without_block);
  tp_lut_free (lut);
}

static void
test_sweep_translations (void **state)
{
  TpDesign d;
  (void) state;

  /* A 9 × 7 grid of 2 mm tags at a 3 mm pitch (26 × 20 mm) under a 10 × 5 mm window moving
   * ±6.1 × ±4.3 mm and ±5 mm in z: 1 to 3 columns, 0 to 2 rows. */
  small_design (&d, 5.0);
  check_translations (&d, 7, 9, 2.0, 1.0, (double[3]) { 6.1, 4.3, 5.0 }, 0.13, 3, 2, 1);
  /* 1 × 2 wanted: 2 columns of 1 row are 2 tags but no block. */
  check_translations (&d, 7, 9, 2.0, 1.0, (double[3]) { 6.1, 4.3, 5.0 }, 0.13, 3, 1, 2);
  /* Travel beyond the array: no tag at the ends. */
  check_translations (&d, 3, 3, 2.0, 1.0, (double[3]) { 9.1, 0.0, 0.0 }, 0.27, 1, 1, 1);
}

/* The paper's claim for its 35 mm array, smaller than ATA: at least one tag remains
 * visible over the translations (§4.3), with the calibrated camera; not 2 × 2. */
static void
test_sweep_h811_translations (void **state)
{
  TpDesignParams p;
  TpDesign d;
  (void) state;

  tp_design_params_init_h811 (&p, TP_DESIGN_H811_CALIBRATED);
  compute_ok (&p, &d);
  check_translations (&d, 9, 9, 2.4, 1.3, p.travel_mm, 0.31, 3, 2, 2);

  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 9, 9, 2.4, 1.3, 0, &error);
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  tp_design_camera (&d, &cam);
  tp_design_sweep_init (&s);
  memcpy (s.travel_mm, p.travel_mm, sizeof (s.travel_mm));
  s.step_mm = 0.31;
  s.n_x = s.n_y = 2;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 1);
  assert_int_equal (r.poses_without_tag, 0);
  assert_true (r.poses_without_block > 0);
  /* Worst at a corner of the travel, nearest to the camera. */
  assert_double_near (fabs (r.worst_pose[0]), 17.0, 1e-12);
  assert_double_near (fabs (r.worst_pose[1]), 16.0, 1e-12);
  assert_double_near (r.worst_pose[2], -6.5, 1e-12);
  tp_lut_free (lut);

  /* data/h811.lut is that array. */
  char *path = tp_test_data_path ("h811.lut");
  TpDesignSweepResult r_file;
  lut = tp_lut_load (path, &error);
  g_free (path);
  assert_non_null (lut);
  sweep_ok (&cam, lut, d.distance_mm, &s, &r_file);
  assert_results_equal (&r, &r_file);
  tp_lut_free (lut);
}

/* A single tag of 4 mm under a 5 × 5 mm window: in view unrotated and at ±10° about z
 * (extent 4(cos + sin) = 4.63 mm), not at ±20° (5.13 mm) or ±45°. */
static void
test_sweep_rotation (void **state)
{
  TpDesignParams p;
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  GError *error = NULL;
  (void) state;

  tp_design_params_init (&p);
  p.pixel_mm = 0.01;
  p.res_x = p.res_y = 100;
  p.image_distance_mm = 10.0;
  p.distance_mm = 50.0;
  compute_ok (&p, &d);
  tp_design_camera (&d, &cam);
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 4.0, 0.0, 0, &error);
  tp_design_sweep_init (&s);

  const struct { double rz; int in_view; } cases[] = { { 10, 3 }, { 20, 1 }, { 45, 1 } };
  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    s.travel_deg[2] = cases[i].rz;
    sweep_ok (&cam, lut, d.distance_mm, &s, &r);
    assert_int_equal (r.n_poses, 3);
    assert_int_equal (r.poses_without_tag, 3 - cases[i].in_view);
    assert_int_equal (r.max_tags, 1);
    if (cases[i].in_view < 3)
      assert_double_near (fabs (r.worst_pose[5]), cases[i].rz, 1e-12);
  }
  tp_lut_free (lut);

  /* A 1 mm tag tilted by ±30° about x stays in view about its centre; about a pivot 10 mm
   * behind the array it swings by 10·sin 30° = 5 mm, out of the window. */
  lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 1.0, 0.0, 0, &error);
  s.travel_deg[2] = 0.0;
  s.travel_deg[0] = 30.0;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.poses_without_tag, 0);
  s.pivot_mm[2] = 10.0;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.poses_without_tag, 2);
  assert_int_equal (r.min_tags, 0);
  tp_lut_free (lut);
}

/* The whole tag (total_width modules) versus the black square, and the margin. */
static void
test_sweep_outer_and_margin (void **state)
{
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  GError *error = NULL;
  (void) state;

  small_design (&d, 0.0);        /* 10 × 5 mm */
  tp_design_camera (&d, &cam);
  /* tag36h11 of 4.4 mm: 5.5 mm with its white border, more than the 5 mm window. */
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 4.4, 0.0, 0, &error);
  tp_design_sweep_init (&s);
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 1);
  s.outer = TRUE;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 0);
  /* 0.3 mm spare on each side in y is 0.3 mm · fx / g = 6 px. */
  s.outer = FALSE;
  s.margin_px = 5.9;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 1);
  s.margin_px = 6.1;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 0);
  tp_lut_free (lut);
}

/* A tag is in view when its corners are inside [-0.5, w - 0.5] × [-0.5, h - 0.5], OpenCV's
 * pixel convention: a corner 0.01 px inside each edge counts, 0.01 px outside does not. */
static void
test_sweep_image_edges (void **state)
{
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  GError *error = NULL;
  (void) state;

  small_design (&d, 0.0);        /* 200 × 100 px, fx 1000 px, 50 mm: 0.05 mm per px */
  tp_design_camera (&d, &cam);
  tp_design_sweep_init (&s);
  /* Edge pixel coordinate relative to the centre (99.5, 49.5), and the side of the tag. */
  const struct { int axis; double edge_px; double side; } edges[] = {
    { 0, 100.0, +1 }, { 0, -100.0, -1 }, { 1, 50.0, +1 }, { 1, -50.0, -1 },
  };
  for (guint i = 0; i < G_N_ELEMENTS (edges); i++)
    for (int inside = 0; inside < 2; inside++) {
      double corner_px = edges[i].edge_px - edges[i].side * (inside ? 0.01 : -0.01);
      TpPose pose;
      TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
      tp_pose_identity (&pose);
      /* A small tag (0.2 mm, 4 px), so its centre is near the edge too. */
      pose.t[edges[i].axis] = corner_px * 0.05 - edges[i].side * 0.1;
      assert_true (tp_lut_add_tag (lut, 0, 0.2, &pose, 1.0, &error));
      sweep_ok (&cam, lut, d.distance_mm, &s, &r);
      if (r.min_tags != inside)
        fail_msg ("edge %u, corner at %g px from the centre: %d tags", i, corner_px, r.min_tags);
      tp_lut_free (lut);
    }
}

/* Distortion goes through tp_camera_project: pincushion (k1 > 0) pushes corners near the
 * image's corners out of it. A negligible k1 (which turns off the pinhole-only culling)
 * changes nothing in a full 6-D sweep. */
static void
test_sweep_distortion (void **state)
{
  TpDesign d;
  TpCamera cam, distorted;
  TpDesignSweep s;
  TpDesignSweepResult r, rd;
  GError *error = NULL;
  (void) state;

  small_design (&d, 2.0);
  tp_design_camera (&d, &cam);
  /* A 4.8 mm tag: its corners at 98 % of the half height, normalised radius ~0.053. */
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 4.8, 0.0, 0, &error);
  tp_design_sweep_init (&s);
  distorted = cam;
  distorted.n_dist = 5;
  distorted.dist[0] = 20.0;     /* radial factor 1 + 20·0.0028 = 1.06 */
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 1);
  sweep_ok (&distorted, lut, d.distance_mm, &s, &r);
  assert_int_equal (r.min_tags, 0);
  tp_lut_free (lut);

  lut = tp_lut_new_grid ("tag36h11", "mm", 7, 9, 2.0, 1.0, 0, &error);
  memcpy (s.travel_mm, (double[3]) { 6.1, 4.3, 2.0 }, sizeof (s.travel_mm));
  memcpy (s.travel_deg, (double[3]) { 8.0, 8.0, 25.0 }, sizeof (s.travel_deg));
  s.pivot_mm[2] = 3.0;
  s.step_mm = 0.37;
  s.n_x = 2;
  s.n_y = 1;
  distorted.dist[0] = 1e-12;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r);
  sweep_ok (&distorted, lut, d.distance_mm, &s, &rd);
  assert_true (r.min_tags < r.max_tags && r.poses_without_block > 0);
  assert_results_equal (&r, &rd);
  tp_lut_free (lut);
}

/* The default gap, eq. (10) at g - T_z, keeps n_x × n_y in view over all translations;
 * 0.2 mm more does not. */
static void
test_new_array_keeps_block (void **state)
{
  TpDesignParams p;
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r;
  GError *error = NULL;
  (void) state;

  tp_design_params_init (&p);
  p.pixel_mm = 0.01;
  p.res_x = 200;
  p.res_y = 100;
  p.image_distance_mm = 10.0;
  p.distance_mm = 50.0;
  memcpy (p.travel_mm, (double[3]) { 6.0, 4.0, 5.0 }, sizeof (p.travel_mm));
  p.tag_mm = 1.0;
  p.n_x = 3;
  p.n_y = 2;
  compute_ok (&p, &d);
  tp_design_camera (&d, &cam);
  tp_design_sweep_init (&s);
  memcpy (s.travel_mm, p.travel_mm, sizeof (s.travel_mm));
  s.n_x = 3;
  s.n_y = 2;
  for (int wider = 0; wider < 2; wider++) {
    double gap = MIN (d.spacing_near_mm[0], d.spacing_near_mm[1]) + (wider ? 0.2 : 0.0);
    TpLut *lut = tp_design_new_array (&d, wider ? gap : -1.0, &error);
    assert_non_null (lut);
    assert_double_near (tp_lut_get (lut, 1)->tag_in_array.t[0]
        - tp_lut_get (lut, 0)->tag_in_array.t[0], 1.0 + gap, 1e-9);
    sweep_ok (&cam, lut, d.distance_mm, &s, &r);
    if (wider)
      assert_true (r.poses_without_block > 0);
    else
      assert_int_equal (r.poses_without_block, 0);
    tp_lut_free (lut);
  }
}

/* A LUT in µm sweeps as the same array in mm; tags off a grid are counted, not blocked. */
static void
test_sweep_units_and_non_grid (void **state)
{
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpDesignSweepResult r_mm, r_um;
  GError *error = NULL;
  (void) state;

  small_design (&d, 0.0);
  tp_design_camera (&d, &cam);
  TpLut *mm = tp_lut_new_grid ("tag36h11", "mm", 3, 5, 2.0, 1.0, 0, &error);
  TpLut *um = tp_lut_new_grid ("tag36h11", "um", 3, 5, 2000.0, 1000.0, 0, &error);
  tp_design_sweep_init (&s);
  s.travel_mm[0] = 5.1;
  s.step_mm = 0.2;
  s.n_x = 3;
  sweep_ok (&cam, mm, d.distance_mm, &s, &r_mm);
  sweep_ok (&cam, um, d.distance_mm, &s, &r_um);
  assert_true (r_mm.min_tags < r_mm.max_tags && r_mm.poses_without_block > 0);
  assert_results_equal (&r_mm, &r_um);
  tp_lut_free (mm);
  tp_lut_free (um);

  /* A grid whose tags are off by up to 1 µm (a measured LUT) is still a grid. */
  TpLut *jittered = tp_lut_new ("tag36h11", "mm", &error);
  for (int i = 0; i < 6; i++) {
    TpPose pose;
    tp_pose_identity (&pose);
    pose.t[0] = (i % 3 - 1) * 3.0 + 1e-3 * sin (i + 1.0);
    pose.t[1] = (i / 3 - 0.5) * 3.0 + 1e-3 * cos (i + 1.0);
    assert_true (tp_lut_add_tag (jittered, i, 1.8, &pose, 1.0, &error));
  }
  tp_design_sweep_init (&s);
  s.n_x = 3;
  s.n_y = 2;
  sweep_ok (&cam, jittered, d.distance_mm, &s, &r_mm);
  assert_true (r_mm.grid);
  assert_int_equal (r_mm.min_tags, 6);
  assert_int_equal (r_mm.poses_without_block, 0);
  tp_lut_free (jittered);

  /* Three tags in a row and one off it: no grid; 3 × 1 means any three tags. */
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
  const double xy[4][2] = { { -3, 0 }, { 0, 0 }, { 3, 0 }, { 0, 1.5 } };
  for (int i = 0; i < 4; i++) {
    TpPose pose;
    tp_pose_identity (&pose);
    pose.t[0] = xy[i][0];
    pose.t[1] = xy[i][1];
    assert_true (tp_lut_add_tag (lut, i, 1.0, &pose, 1.0, &error));
  }
  tp_design_sweep_init (&s);
  s.n_x = 3;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r_mm);
  assert_false (r_mm.grid);
  assert_int_equal (r_mm.min_tags, 4);
  assert_int_equal (r_mm.poses_without_block, 0);
  s.n_x = 5;
  sweep_ok (&cam, lut, d.distance_mm, &s, &r_mm);
  assert_int_equal (r_mm.poses_without_block, 1);
  tp_lut_free (lut);
}

static void
test_sweep_bad (void **state)
{
  TpDesign d;
  TpCamera cam;
  TpDesignSweep good, s;
  TpDesignSweepResult r;
  GError *error = NULL;
  (void) state;

  small_design (&d, 0.0);
  tp_design_camera (&d, &cam);
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 2, 2, 1.0, 1.0, 0, &error);
  tp_design_sweep_init (&good);

  const struct { const char *field; int which; } cases[] = {
    { "step", 0 }, { "levels", 1 }, { "levels", 2 }, { "travel", 3 }, { "rotation", 4 },
    { "margin", 5 }, { "pivot", 6 }, { "wanted", 7 }, { "too fine", 8 },
  };
  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    s = good;
    switch (cases[i].which) {
      case 0: s.step_mm = 0.0; break;
      case 1: s.levels_z = 0; break;
      case 2: s.levels_rot = -1; break;
      case 3: s.travel_mm[0] = NAN; break;
      case 4: s.travel_deg[2] = -5.0; break;
      case 5: s.margin_px = -1.0; break;
      case 6: s.pivot_mm[1] = INFINITY; break;
      case 7: s.n_y = 0; break;
      default: s.travel_mm[1] = 10.0; s.step_mm = 1e-6; break;
    }
    assert_false (tp_design_sweep (&cam, lut, d.distance_mm, &s, &r, &error));
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
    if (strstr (error->message, cases[i].field) == NULL)
      fail_msg ("case %u: '%s' does not name '%s'", i, error->message, cases[i].field);
    g_clear_error (&error);
  }
  assert_false (tp_design_sweep (&cam, lut, 0.0, &good, &r, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  g_clear_error (&error);
  tp_lut_free (lut);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_h811_formulas),
    cmocka_unit_test (test_h811_paper_numbers),
    cmocka_unit_test (test_h811_distance_window),
    cmocka_unit_test (test_spacer),
    cmocka_unit_test (test_eta_spx_and_families),
    cmocka_unit_test (test_tag_size),
    cmocka_unit_test (test_bad_params),
    cmocka_unit_test (test_new_array),
    cmocka_unit_test (test_new_array_keeps_block),
    cmocka_unit_test (test_sweep_translations),
    cmocka_unit_test (test_sweep_h811_translations),
    cmocka_unit_test (test_sweep_rotation),
    cmocka_unit_test (test_sweep_outer_and_margin),
    cmocka_unit_test (test_sweep_image_edges),
    cmocka_unit_test (test_sweep_distortion),
    cmocka_unit_test (test_sweep_units_and_non_grid),
    cmocka_unit_test (test_sweep_bad),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
