/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-render.c — synthetic images: libapriltag finds the rendered corners where the camera
 * model projects them, edges sit where the geometry puts them, and the noise, exposure and
 * PNG plumbing behave. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <sys/wait.h>
#include <glib/gstdio.h>
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>

#include "tp-test-util.h"
#include <tagpose/tp-h811.h>
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-posecsv.h>

#define WIDTH 640
#define HEIGHT 512
#define FOCAL_PX 2400.0           /* 2.4 mm tags at 73 mm are ~79 px */
#define HOME_Z_MM TP_H811_HOME_DISTANCE_MM
#define TAG_SIZE_MM 2.4
#define TAG_GAP_MM 1.3
/* libapriltag's corners on an exact rendering (px): see assert_corner_accuracy. The scatter
 * bounds are what libapriltag 3.3 achieves (measured RMS 0.045-0.06 px, worst corners 0.18 px
 * where an edge runs within a few degrees of a pixel axis); the bias bound is the renderer's. */
#define CORNER_MAX_PX 0.2
#define CORNER_RMS_PX 0.07
#define CORNER_BIAS_PX 0.01
#define ALIGNED_MAX_PX 0.35


static TpLut *
h811_grid (void)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 9, 9, TAG_SIZE_MM, TAG_GAP_MM, 0, &error);
  g_assert_no_error (error);
  return lut;
}

static void
small_camera (TpCamera *cam, gboolean distorted)
{
  tp_camera_init_pinhole (cam, WIDTH, HEIGHT, FOCAL_PX, FOCAL_PX, 0.5 * (WIDTH - 1) + 3.2,
      0.5 * (HEIGHT - 1) - 2.7);
  if (distorted) {
    /* ~3 px of barrel distortion at the image corners, some decentring. */
    const double k[5] = { -0.3, 0.1, 0.0015, -0.001, 0.0 };
    memcpy (cam->dist, k, sizeof (k));
    cam->n_dist = 5;
  }
}

static guint8 *
render (const TpLut *lut, const TpCamera *cam, const TpPose *pose, const TpRenderParams *p)
{
  GError *error = NULL;
  guint8 *img = g_malloc ((gsize) cam->width * cam->height);
  gboolean ok = tp_render (lut, cam, pose, p, img, cam->width, &error);
  g_assert_no_error (error);
  assert_true (ok);
  return img;
}

/* Detects @img with libapriltag at full resolution and compares every corner (minus libapriltag's
 * 0.5 px offset) with the projection of the LUT's corners. Every tag wholly inside the image
 * must be found, and nothing that is not in the LUT. */
static void
check_corners (const TpLut *lut, const TpCamera *cam, const TpPose *pose, const guint8 *img,
    apriltag_family_t *family, CornerStats *stats)
{
  apriltag_detector_t *td = apriltag_detector_create ();
  image_u8_t im = { .width = cam->width, .height = cam->height, .stride = cam->width,
    .buf = (uint8_t *) img };
  zarray_t *dets;
  int expected = 0, found = 0;

  apriltag_detector_add_family_bits (td, family, 0);
  td->quad_decimate = 1.0f;
  td->quad_sigma = 0.0f;
  td->refine_edges = true;
  td->nthreads = 1;
  dets = apriltag_detector_detect (td, &im);

  for (int k = 0; k < zarray_size (dets); k++) {
    apriltag_detection_t *det;
    zarray_get (dets, k, &det);
    assert_non_null (tp_lut_find (lut, det->id));
  }

  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    double uv[8], outer[4][3], outer_uv[8];
    gboolean inside = TRUE;
    apriltag_detection_t *match = NULL;

    /* Expected: the whole total-width square (data bits of reversed-border families lie
     * outside the quad) is at least 2 px inside the image. */
    for (int c = 0; c < 4; c++) {
      double local[3];
      tp_tag_corner_local (tag->size * family->total_width / family->width_at_border, c, local);
      tp_pose_apply (&tag->tag_in_array, local, outer[c]);
    }
    tp_camera_project (cam, pose, &outer[0][0], 4, outer_uv);
    for (int c = 0; c < 4; c++)
      inside &= outer_uv[2 * c] > 2.0 && outer_uv[2 * c] < cam->width - 3.0
          && outer_uv[2 * c + 1] > 2.0 && outer_uv[2 * c + 1] < cam->height - 3.0;
    if (!inside)
      continue;
    tp_camera_project (cam, pose, &tag->corners[0][0], 4, uv);
    expected++;
    for (int k = 0; k < zarray_size (dets); k++) {
      apriltag_detection_t *det;
      zarray_get (dets, k, &det);
      if (det->id == tag->id)
        match = det;
    }
    if (match == NULL) {
      print_error ("tag %d was not detected\n", tag->id);
      continue;
    }
    found++;
    double got[4][2];
    for (int c = 0; c < 4; c++) {
      got[c][0] = match->p[c][0] - 0.5;
      got[c][1] = match->p[c][1] - 0.5;
    }
    tp_test_corner_stats_add (stats, got, (const double (*)[2]) uv);
  }
  assert_true (expected >= 4);
  assert_int_equal (found, expected);

  apriltag_detections_destroy (dets);
  apriltag_detector_destroy (td);
}

/* libapriltag's edge refinement reads whole pixels along each edge normal: each corner it
 * reports scatters by a few hundredths of a pixel around the truth, but without bias. The
 * mean error (position) and the mean radial error (tag scale) check the rendering at the
 * 0.01 px level; the scatter only bounds it. */
static void
assert_corner_accuracy (const CornerStats *s)
{
  assert_true (s->n >= 16);
  assert_true (s->max < CORNER_MAX_PX);
  assert_true (tp_test_corner_stats_rms (s) < CORNER_RMS_PX);
  assert_true (fabs (tp_test_corner_stats_mean (s, 0)) < CORNER_BIAS_PX);
  assert_true (fabs (tp_test_corner_stats_mean (s, 1)) < CORNER_BIAS_PX);
  assert_true (fabs (tp_test_corner_stats_radial (s)) < CORNER_BIAS_PX);
}

/* Renders @lut at each of @poses (x, y, z mm, rx, ry, rz degrees) and checks the corners. */
static void
check_poses (const TpLut *lut, apriltag_family_t *family, const double poses[][6],
    int n_poses, gboolean distorted, CornerStats *stats)
{
  TpRenderParams params;
  TpCamera cam;

  tp_render_params_init (&params);
  small_camera (&cam, distorted);
  for (int i = 0; i < n_poses; i++) {
    TpPose pose;
    guint8 *img;
    tp_pose_from_xyz_euler_deg (poses[i][0], poses[i][1], poses[i][2], poses[i][3],
        poses[i][4], poses[i][5], &pose);
    img = render (lut, &cam, &pose, &params);
    check_corners (lut, &cam, &pose, img, family, stats);
    g_free (img);
  }
}

/* The h811 grid at @poses. */
static void
check_grid_poses (const double poses[][6], int n_poses, gboolean distorted, CornerStats *stats)
{
  TpLut *lut = h811_grid ();
  apriltag_family_t *family = tag36h11_create ();
  check_poses (lut, family, poses, n_poses, distorted, stats);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* x, y, z (mm), rx, ry, rz (degrees) of the array in the camera: shifted, tilted, turned. */
static const double general_poses[][6] = {
  { 0.37, -0.55, HOME_Z_MM, 0.0, 0.0, 7.0 },
  { 1.1, 0.6, 70.0, 12.0, -8.0, 25.0 },
  { -0.8, 0.9, 76.0, -15.0, 10.0, -40.0 },
  { 0.21, 0.13, 73.0, 20.0, 3.0, 63.0 },
  { -0.3, 0.2, 72.0, -6.0, 14.0, -17.0 },
};

static void
test_corners_match_projection (void **state)
{
  for (int distorted = 0; distorted <= 1; distorted++) {
    CornerStats stats = { 0 };
    check_grid_poses (general_poses, G_N_ELEMENTS (general_poses), distorted, &stats);
    tp_test_corner_stats_print (distorted ? "distorted camera" : "pinhole camera", &stats);
    assert_corner_accuracy (&stats);
  }
}

/* With the tag edges along the pixel rows and columns, libapriltag's whole-pixel edge
 * search no longer averages out along an edge: its corners are off by up to ~0.3 px here
 * (it is the detector, test_edge_position shows the rendered edges are exact). This checks
 * ids, corner order and orientation at the home pose and a quarter turn. */
static void
test_corners_axis_aligned (void **state)
{
  static const double aligned_poses[][6] = {
    { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0 },
    { 0.1, 0.2, HOME_Z_MM, 0.0, 0.0, 90.0 },
  };
  for (int distorted = 0; distorted <= 1; distorted++) {
    CornerStats stats = { 0 };
    check_grid_poses (aligned_poses, G_N_ELEMENTS (aligned_poses), distorted, &stats);
    tp_test_corner_stats_print (distorted ? "axis-aligned, distorted camera" : "axis-aligned, pinhole camera",
        &stats);
    assert_true (stats.n >= 16);
    assert_true (stats.max < ALIGNED_MAX_PX);
  }
}

/* Tags lifted off the array plane and tilted are drawn in their own plane. */
static void
test_off_plane_tags (void **state)
{
  /* x, y, z (mm), rx, ry, rz (degrees) of each tag on the array. */
  static const double placements[][6] = {
    { -3.7, -1.85, -0.6, 0.0, 0.0, 0.0 },     /* towards the camera */
    { 0.0, -1.85, 0.0, 14.0, 0.0, 30.0 },     /* tilted and turned in the plane */
    { 3.7, -1.85, 0.4, 0.0, -12.0, 0.0 },     /* away from the camera and tilted */
    { -3.7, 1.85, 0.05, 0.0, 0.0, -90.0 },
    { 0.0, 1.85, -0.25, -9.0, 7.0, 11.0 },
    { 3.7, 1.85, 1.0, 5.0, 5.0, -20.0 },
  };
  static const double poses[][6] = {
    { 0.3, -0.2, HOME_Z_MM, 8.0, -6.0, 5.0 },
    { -0.4, 0.3, 70.0, -10.0, 4.0, -8.0 },
    { 0.1, 0.5, 75.0, 3.0, 12.0, 16.0 },
  };
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
  apriltag_family_t *family = tag36h11_create ();
  CornerStats stats = { 0 };

  g_assert_no_error (error);
  for (guint i = 0; i < G_N_ELEMENTS (placements); i++) {
    TpPose tag_pose;
    tp_pose_from_xyz_euler_deg (placements[i][0], placements[i][1], placements[i][2],
        placements[i][3], placements[i][4], placements[i][5], &tag_pose);
    assert_true (tp_lut_add_tag (lut, 10 + i, TAG_SIZE_MM, &tag_pose, 1.0, &error));
    g_assert_no_error (error);
  }
  check_poses (lut, family, poses, G_N_ELEMENTS (poses), TRUE, &stats);
  tp_test_corner_stats_print ("off-plane tags", &stats);
  assert_corner_accuracy (&stats);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* A family with a reversed border (data bits outside the quad) renders detectably too. */
static void
test_other_family (void **state)
{
  static const double poses[][6] = {
    { 0.2, 0.1, 90.0, 5.0, -5.0, 15.0 },
    { -0.6, 0.4, 85.0, -12.0, 3.0, -28.0 },
    { 0.3, -0.5, 92.0, 7.0, 9.0, 52.0 },
  };
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tagStandard41h12", "mm", 3, 3, TAG_SIZE_MM, 2.5, 100,
      &error);
  apriltag_family_t *family = tagStandard41h12_create ();
  CornerStats stats = { 0 };

  g_assert_no_error (error);
  check_poses (lut, family, poses, G_N_ELEMENTS (poses), FALSE, &stats);
  tp_test_corner_stats_print ("tagStandard41h12", &stats);
  assert_corner_accuracy (&stats);
  tagStandard41h12_destroy (family);
  tp_lut_free (lut);
}

/* Measures the left edge of the black square of the centre tag row by row in @level (the
 * image normalised: 0 black, 1 white): the integral of the normalised intensity across a
 * window around the edge is the edge's position (exact for a step, and for a symmetrically
 * blurred step when the window is centred on the edge). Compares with the projected edge
 * line; returns the mean error, *max_err the largest. */
static double
left_edge_rows (const double *level, const TpCamera *cam, const TpPose *pose, double *max_err)
{
  const double s = TAG_SIZE_MM / 2.0, m = TAG_SIZE_MM / 8.0;
  /* The edge between the white ring and the black border, away from the tag's corners. */
  const double ends[6] = { -s, -s + m, 0.0, -s, s - m, 0.0 };
  double uv[4], sum = 0.0;
  int n = 0;

  tp_camera_project (cam, pose, ends, 2, uv);
  *max_err = 0.0;
  for (int v = (int) ceil (MIN (uv[1], uv[3])); v <= (int) floor (MAX (uv[1], uv[3])); v++) {
    double f = (v - uv[1]) / (uv[3] - uv[1]);
    double edge = uv[0] + f * (uv[2] - uv[0]);
    int u0 = (int) floor (edge + 0.5) - 4, u1 = u0 + 8;   /* 9 px, edge within 0.5 px of centre */
    double acc = 0.0, measured;
    for (int u = u0; u <= u1; u++)
      acc += level[v * cam->width + u];
    measured = u0 - 0.5 + acc;
    sum += measured - edge;
    *max_err = MAX (*max_err, fabs (measured - edge));
    n++;
  }
  assert_true (n > 30);
  return sum / n;
}

/* left_edge_rows() of an 8-bit render with the levels of @p. */
static double
left_edge_error (const guint8 *img, const TpCamera *cam, const TpPose *pose,
    const TpRenderParams *p, double *max_err)
{
  double *level = g_new (double, (gsize) cam->width * cam->height), err;

  for (int i = 0; i < cam->width * cam->height; i++)
    level[i] = (img[i] - p->black) / (p->white - p->black);
  err = left_edge_rows (level, cam, pose, max_err);
  g_free (level);
  return err;
}

static void
test_edge_position (void **state)
{
  /* Slanted and seen obliquely, so that rows sample many sub-pixel phases; and at the home
   * pose, where every row has the same phase (libapriltag is off there, the edges are not). */
  static const double poses[][6] = {
    { 0.123, -0.077, HOME_Z_MM, 4.0, 11.0, 3.0 },
    { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0 },
  };
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;

  small_camera (&cam, FALSE);
  tp_render_params_init (&params);
  for (guint i = 0; i < G_N_ELEMENTS (poses); i++) {
    gboolean slanted = poses[i][5] != 0.0;
    double max_err, mean;
    TpPose pose;
    guint8 *img;

    tp_pose_from_xyz_euler_deg (poses[i][0], poses[i][1], poses[i][2], poses[i][3],
        poses[i][4], poses[i][5], &pose);
    params.blur_sigma_px = 0.0;
    img = render (lut, &cam, &pose, &params);
    mean = left_edge_error (img, &cam, &pose, &params, &max_err);
    print_message ("%s sharp edge: mean %+.5f px, max %.5f px\n",
        slanted ? "slanted" : "aligned", mean, max_err);
    /* Only the rounding of the one or two edge pixels (0.5 DN of 195 each) remains. */
    assert_true (max_err < (slanted ? 0.0052 : 0.0026));
    if (slanted)
      assert_true (fabs (mean) < 0.001);
    g_free (img);

    /* The blur is symmetric: the edge stays. Now several pixels per row are rounded. */
    params.blur_sigma_px = 1.5;
    img = render (lut, &cam, &pose, &params);
    mean = left_edge_error (img, &cam, &pose, &params, &max_err);
    print_message ("%s blurred edge (sigma 1.5 px): mean %+.5f px, max %.5f px\n",
        slanted ? "slanted" : "aligned", mean, max_err);
    assert_true (max_err < 0.015);
    if (slanted)
      assert_true (fabs (mean) < 0.002);
    g_free (img);
  }
  tp_lut_free (lut);
}

static void
test_deterministic_noise (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose pose;
  guint8 *a, *b, *c;

  small_camera (&cam, TRUE);
  tp_render_params_init (&params);
  params.noise_sigma = 2.0;
  params.seed = 1234;
  tp_pose_from_xyz_euler_deg (0.5, 0.2, HOME_Z_MM, 3.0, 2.0, 10.0, &pose);
  a = render (lut, &cam, &pose, &params);
  b = render (lut, &cam, &pose, &params);
  params.seed = 1235;
  c = render (lut, &cam, &pose, &params);
  assert_memory_equal (a, b, WIDTH * HEIGHT);
  assert_memory_not_equal (a, c, WIDTH * HEIGHT);
  g_free (a);
  g_free (b);
  g_free (c);
  tp_lut_free (lut);
}

/* Mean and standard deviation of an image. */
static void
image_stats (const guint8 *img, int n, double *mean, double *std)
{
  double s = 0.0, ss = 0.0;
  for (int i = 0; i < n; i++) {
    s += img[i];
    ss += (double) img[i] * img[i];
  }
  *mean = s / n;
  *std = sqrt (ss / n - *mean * *mean);
}

static void
test_noise_statistics (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose far_away;
  double mean, std;
  guint8 *img;

  /* The camera looks past the array: a flat background. */
  small_camera (&cam, FALSE);
  tp_render_params_init (&params);
  tp_pose_from_xyz_euler_deg (500.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &far_away);

  img = render (lut, &cam, &far_away, &params);
  image_stats (img, WIDTH * HEIGHT, &mean, &std);
  assert_true (mean == params.background && std == 0.0);
  g_free (img);

  for (double sigma = 1.0; sigma <= 4.0; sigma *= 2.0) {
    double expected = sqrt (sigma * sigma + 1.0 / 12.0);   /* plus the rounding to DN */
    params.noise_sigma = sigma;
    params.seed = (guint64) (sigma * 77);
    img = render (lut, &cam, &far_away, &params);
    image_stats (img, WIDTH * HEIGHT, &mean, &std);
    print_message ("noise sigma %.1f: mean %.3f, std %.4f (expected %.4f)\n", sigma, mean,
        std, expected);
    assert_true (fabs (mean - params.background) < 0.02);
    assert_true (fabs (std - expected) < 0.02);
    g_free (img);
  }
  tp_lut_free (lut);
}

/* round(e·x) is within e/2 + 0.5 DN of e·round(x); above 255 it clips. */
static void
check_exposure_scaling (const guint8 *ref, const guint8 *scaled, double e)
{
  double max_dev = 0.0;
  for (int i = 0; i < WIDTH * HEIGHT; i++) {
    double want = e * ref[i];
    if (want - 0.5 * e - 0.5 >= 255.0)
      assert_int_equal (scaled[i], 255);
    else
      max_dev = MAX (max_dev, fabs (MIN (want, 255.0) - scaled[i]));
  }
  assert_true (max_dev <= 0.5 * e + 0.5 + 1e-9);
}

static void
test_exposure (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose pose, far_away;
  guint8 *full, *scaled;
  int n_clipped = 0;

  small_camera (&cam, FALSE);
  tp_render_params_init (&params);
  tp_pose_from_xyz_euler_deg (0.4, 0.3, HOME_Z_MM, 5.0, 5.0, 20.0, &pose);
  full = render (lut, &cam, &pose, &params);
  params.exposure = 0.5;
  scaled = render (lut, &cam, &pose, &params);
  check_exposure_scaling (full, scaled, 0.5);
  g_free (scaled);
  params.exposure = 2.0;
  scaled = render (lut, &cam, &pose, &params);
  check_exposure_scaling (full, scaled, 2.0);
  for (int i = 0; i < WIDTH * HEIGHT; i++)
    n_clipped += scaled[i] == 255;
  assert_true (n_clipped > WIDTH * HEIGHT / 4);
  g_free (scaled);
  g_free (full);

  tp_pose_from_xyz_euler_deg (500.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &far_away);
  params.exposure = 0.25;
  full = render (lut, &cam, &far_away, &params);
  assert_int_equal (full[0], 50);
  assert_int_equal (full[WIDTH * HEIGHT - 1], 50);
  g_free (full);
  tp_lut_free (lut);
}

static void
expect_render_error (const TpLut *lut, const TpCamera *cam, const TpPose *pose,
    const TpRenderParams *p, guint8 *out, int stride, int code, const char *fragment)
{
  GError *error = NULL;
  assert_false (tp_render (lut, cam, pose, p, out, stride, &error));
  assert_non_null (error);
  assert_true (error->domain == TAGPOSE_ERROR);
  assert_int_equal (error->code, code);
  if (strstr (error->message, fragment) == NULL)
    fail_msg ("'%s' does not mention '%s'", error->message, fragment);
  g_error_free (error);
}

/* The camera's response: full well and gamma map every linear level as documented, on a
 * uniform background (no edges, so no rounding of blurred values). */
/* The left edge's bloom at the head-on pose (every row at one sub-pixel phase) under a
 * smooth response (gamma 0.6 at exposure 1.15, no clipping), measured as left_edge_error does
 * on 16-bit renders (no rounding to speak of), the levels normalised after the response; over
 * @n_phases shifts of a tenth of a pixel: its mean and peak-to-peak, px. */
static void
phase_bloom (const TpLut *lut, const TpCamera *cam, int blur_cells, double *mean,
    double *peak_to_peak)
{
  const double px_mm = HOME_Z_MM / FOCAL_PX;
  const gsize n_px = (gsize) cam->width * cam->height;
  guint16 *img = g_new (guint16, n_px);
  double *level = g_new (double, n_px);
  TpRenderParams p;
  double lo, hi, lowest = INFINITY, highest = -INFINITY;
  const int n_phases = 10;
  GError *error = NULL;

  tp_render_params_init (&p);
  p.gamma = 0.6;
  p.exposure = 1.15;
  p.blur_cells = blur_cells;
  lo = 65535.0 * pow (p.black * p.exposure / 255.0, p.gamma);
  hi = 65535.0 * pow (p.white * p.exposure / 255.0, p.gamma);
  *mean = 0.0;
  for (int k = 0; k < n_phases; k++) {
    TpPose pose;
    double d, largest;
    tp_pose_from_xyz_euler_deg (k * 0.1 * px_mm, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &pose);
    assert_true (tp_render_u16 (lut, cam, &pose, &p, 16, img, 2 * cam->width, &error));
    g_assert_no_error (error);
    for (gsize i = 0; i < n_px; i++)
      level[i] = (img[i] - lo) / (hi - lo);
    d = left_edge_rows (level, cam, &pose, &largest);
    *mean += d / n_phases;
    lowest = MIN (lowest, d);
    highest = MAX (highest, d);
  }
  *peak_to_peak = highest - lowest;
  g_free (img);
  g_free (level);
}

/* Where the blur is applied (blur_cells): on the pixel grid an edge's bloom under a smooth
 * response depends on its sub-pixel phase; when cells are blurred before the pixels sum them,
 * as in a camera, that dependence shrinks with the cells (scripts/bloom-phase.py: none in the
 * limit). Measured 2026-12: peak-to-peak 0.0287 px on the pixel grid, 0.0058 px with 2 cells,
 * 0.0018 px with 4; the mean bloom 0.194 px in all three (to 3e-4 px). Linear, 2 cells, the
 * slanted edge of test_edge_position: mean error -9e-5 px, largest 0.0069 px. */
#define PHASE_GRID_MIN_PX 0.02
#define PHASE_CELLS2_MAX_PX 0.012
#define PHASE_CELLS4_MAX_PX 0.0054
#define PHASE_MEAN_AGREE_PX 1e-3
#define CELLS_EDGE_MEAN_PX 3e-4
#define CELLS_EDGE_MAX_PX 0.02

static void
test_blur_cells (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose pose;
  double mean[3], p2p[3], edge_mean, edge_max;
  guint8 *a;
  static const int cells[3] = { 1, 2, 4 };
  GError *error = NULL;

  small_camera (&cam, FALSE);
  for (int i = 0; i < 3; i++) {
    phase_bloom (lut, &cam, cells[i], &mean[i], &p2p[i]);
    print_message ("blur_cells %d: bloom under gamma 0.6 %+.4f px, peak-to-peak over the phase "
        "%.5f px\n", cells[i], mean[i], p2p[i]);
  }
  assert_true (p2p[0] >= PHASE_GRID_MIN_PX);
  assert_true (p2p[1] <= PHASE_CELLS2_MAX_PX);
  assert_true (p2p[2] <= PHASE_CELLS4_MAX_PX);
  assert_true (fabs (mean[1] - mean[0]) <= PHASE_MEAN_AGREE_PX);
  assert_true (fabs (mean[2] - mean[0]) <= PHASE_MEAN_AGREE_PX);

  /* Linear: the blur is symmetric, the edge stays where it was projected (as on the pixel
   * grid, test_edge_position). */
  tp_render_params_init (&params);
  params.blur_cells = 2;
  tp_pose_from_xyz_euler_deg (0.123, -0.077, HOME_Z_MM, 4.0, 11.0, 3.0, &pose);
  a = render (lut, &cam, &pose, &params);
  edge_mean = left_edge_error (a, &cam, &pose, &params, &edge_max);
  print_message ("linear, 2 cells: slanted edge mean %+.5f px, max %.5f px\n", edge_mean,
      edge_max);
  assert_true (fabs (edge_mean) <= CELLS_EDGE_MEAN_PX);
  assert_true (edge_max <= CELLS_EDGE_MAX_PX);
  g_free (a);

  /* Out of range. */
  for (int k = 0; k < 2; k++) {
    guint8 *img = g_malloc (WIDTH * HEIGHT);
    params.blur_cells = k == 0 ? 0 : TP_RENDER_MAX_BLUR_CELLS + 1;
    assert_false (tp_render (lut, &cam, &pose, &params, img, WIDTH, &error));
    g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
    assert_non_null (strstr (error->message, "blur_cells"));
    g_clear_error (&error);
    g_free (img);
  }
  tp_lut_free (lut);
}

static void
test_response (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose far_away;
  static const struct {
    double exposure, full_well, gamma;
  } cases[] = {
    { 1.0, 0.0, 0.5 }, { 0.25, 0.0, 0.5 }, { 1.0, 0.0, 2.2 }, { 1.0, 150.0, 1.0 },
    { 1.0, 150.0, 0.45 }, { 2.0, 0.0, 1.0 }, { 2.0, 300.0, 0.5 }, { 0.5, 0.0, 1.0 / 2.2 },
  };

  small_camera (&cam, FALSE);
  tp_pose_from_xyz_euler_deg (500.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &far_away);
  for (guint k = 0; k < G_N_ELEMENTS (cases); k++) {
    guint8 *img;
    double linear, want;

    tp_render_params_init (&params);
    params.exposure = cases[k].exposure;
    params.full_well = cases[k].full_well;
    params.gamma = cases[k].gamma;
    img = render (lut, &cam, &far_away, &params);
    linear = params.background * params.exposure;
    if (params.full_well > 0.0)
      linear = MIN (linear, params.full_well);
    want = MIN (255.0, floor (255.0 * pow (linear / 255.0, params.gamma) + 0.5));
    for (int i = 0; i < WIDTH * HEIGHT; i++)
      if (img[i] != want)
        fail_msg ("case %u: pixel %d is %d, want %g", k, i, img[i], want);
    g_free (img);
  }
  tp_lut_free (lut);
}

/* Vignetting follows 1 − v·(r/r_corner)² about the principal point; glare leaves a uniform
 * image as it is, keeps the light of a scene and lifts its darkest modules towards the local
 * mean. */
static void
test_vignetting_and_glare (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  TpPose far_away, pose;
  guint8 *img, *glared;
  double cx, cy, r2_corner = 0.0, sum = 0.0, sum_glared = 0.0;
  int dark = 255, dark_glared = 255;

  small_camera (&cam, FALSE);
  cx = cam.K[2];
  cy = cam.K[5];
  for (int k = 0; k < 4; k++) {
    double du = (k & 1 ? WIDTH - 0.5 : -0.5) - cx, dv = (k & 2 ? HEIGHT - 0.5 : -0.5) - cy;
    r2_corner = MAX (r2_corner, du * du + dv * dv);
  }
  tp_pose_from_xyz_euler_deg (500.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &far_away);
  tp_render_params_init (&params);
  params.vignetting = 0.4;
  params.blur_sigma_px = 0.0;
  img = render (lut, &cam, &far_away, &params);
  for (int v = 0; v < HEIGHT; v += 7)
    for (int u = 0; u < WIDTH; u += 5) {
      double r2 = (u - cx) * (u - cx) + (v - cy) * (v - cy);
      assert_double_near (img[v * WIDTH + u], params.background * (1 - 0.4 * r2 / r2_corner), 0.5);
    }
  /* The farthest pixel centre is half a pixel's diagonal inside the corner: 40 % less light. */
  assert_double_near (img[(HEIGHT - 1) * WIDTH], 0.6 * params.background, 1.5);
  g_free (img);

  tp_render_params_init (&params);
  params.glare = 0.1;
  params.glare_sigma_px = 20;
  img = render (lut, &cam, &far_away, &params);
  for (int i = 0; i < WIDTH * HEIGHT; i++)
    assert_int_equal (img[i], (int) params.background);
  g_free (img);

  tp_pose_from_xyz_euler_deg (0.4, 0.3, HOME_Z_MM, 5.0, 5.0, 20.0, &pose);
  params.glare = 0.0;
  img = render (lut, &cam, &pose, &params);
  params.glare = 0.1;
  glared = render (lut, &cam, &pose, &params);
  for (int i = 0; i < WIDTH * HEIGHT; i++) {
    sum += img[i];
    sum_glared += glared[i];
    dark = MIN (dark, img[i]);
    dark_glared = MIN (dark_glared, glared[i]);
  }
  print_message ("glare 10 %%, sigma 20 px: mean %.3f -> %.3f DN, darkest %d -> %d DN\n",
      sum / (WIDTH * HEIGHT), sum_glared / (WIDTH * HEIGHT), dark, dark_glared);
  /* Light is moved, not made: the mean changes only by what the clamped borders reflect
   * (measured 0.006 DN). */
  assert_double_near (sum_glared / (WIDTH * HEIGHT), sum / (WIDTH * HEIGHT), 0.02);
  /* The darkest black module gets a tenth of its neighbourhood's excess over black (25 DN); the
   * neighbourhood is a mix of white (220) and black (measured: 6 DN, a local mean of ~85). */
  assert_true (dark_glared - dark >= 0.1 * 0.2 * (220 - 25));
  assert_true (dark_glared - dark <= 0.1 * 0.5 * (220 - 25));
  g_free (img);
  g_free (glared);
  tp_lut_free (lut);
}

static void
test_bad_args (void **state)
{
  TpLut *lut = h811_grid ();
  TpRenderParams params, bad;
  TpCamera cam, empty;
  TpPose pose;
  guint8 *buf = g_malloc (WIDTH * HEIGHT);
  GError *error = NULL;

  small_camera (&cam, FALSE);
  tp_render_params_init (&params);
  tp_pose_from_xyz_euler_deg (0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &pose);

  expect_render_error (NULL, &cam, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "LUT");
  expect_render_error (lut, NULL, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "camera");
  expect_render_error (lut, &cam, NULL, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "pose");
  expect_render_error (lut, &cam, &pose, NULL, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "param");
  expect_render_error (lut, &cam, &pose, &params, NULL, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "output");
  expect_render_error (lut, &cam, &pose, &params, buf, WIDTH - 1, TAGPOSE_ERROR_INVALID_ARG,
      "stride");

  tp_camera_init_pinhole (&empty, 0, 0, FOCAL_PX, FOCAL_PX, 0.0, 0.0);
  expect_render_error (lut, &empty, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "0×0");

  bad = params;
  bad.supersample = 0;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "supersample");
  bad = params;
  bad.blur_sigma_px = -1.0;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "blur");
  bad = params;
  bad.noise_sigma = NAN;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "noise");
  bad = params;
  bad.exposure = -0.5;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "exposure");
  bad = params;
  bad.vignetting = 1.5;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "vignetting");
  bad = params;
  bad.glare = NAN;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "glare");
  bad = params;
  bad.glare_sigma_px = 0;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "glare sigma");
  bad = params;
  bad.full_well = -1;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "full well");
  bad = params;
  bad.gamma = 0;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "gamma");
  bad = params;
  bad.white = INFINITY;
  expect_render_error (lut, &cam, &pose, &bad, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "white");

  pose.t[2] = NAN;
  expect_render_error (lut, &cam, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "pose");
  pose.t[2] = HOME_Z_MM;

  /* A family libapriltag does not know. */
  g_free (lut->family);
  lut->family = g_strdup ("tag99h99");
  expect_render_error (lut, &cam, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_NOT_FOUND, "tag99h99");
  tp_lut_free (lut);

  /* An id beyond the family's codes (tag36h11 has 587), which tp_lut_add_tag refuses but a
   * hand-built TpLut can hold. */
  lut = tp_lut_new ("tag36h11", "mm", &error);
  g_assert_no_error (error);
  assert_true (tp_lut_add_tag (lut, 586, TAG_SIZE_MM, &pose, 1.0, &error));
  g_array_index (lut->tags, TpLutTag, 0).id = 587;
  expect_render_error (lut, &cam, &pose, &params, buf, WIDTH, TAGPOSE_ERROR_INVALID_ARG, "587");
  tp_lut_free (lut);

  g_free (buf);
}

/* An empty LUT renders as plain background. */
static void
test_empty_lut (void **state)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
  TpRenderParams params;
  TpCamera cam;
  TpPose pose;
  guint8 *img;
  double mean, std;

  g_assert_no_error (error);
  small_camera (&cam, FALSE);
  tp_render_params_init (&params);
  tp_pose_from_xyz_euler_deg (0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0, &pose);
  img = render (lut, &cam, &pose, &params);
  image_stats (img, WIDTH * HEIGHT, &mean, &std);
  assert_true (mean == params.background && std == 0.0);
  g_free (img);
  tp_lut_free (lut);
}

/* Small PNGs made with a reference encoder: RGB 3×2 (black, white, grey 100 / red, green,
 * blue), 16-bit grey 2×2 (0, 0xffff / 0x8080, 0x1234), palette 2×1 (index 1, 0 of
 * grey 10, 200), grey+alpha 2×1 (77 transparent, 150 opaque). */
static const guint8 png_rgb8_3x2[] = {
  0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d,
  0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x02,
  0x08, 0x02, 0x00, 0x00, 0x00, 0x12, 0x16, 0xf1, 0x4d, 0x00, 0x00, 0x00,
  0x17, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0x60, 0x60, 0x60, 0xf8,
  0xff, 0xff, 0x7f, 0x4a, 0x4a, 0x0a, 0xc3, 0x7f, 0x10, 0x13, 0x84, 0x01,
  0x49, 0xe8, 0x07, 0x27, 0x7d, 0x79, 0x23, 0xd0, 0x00, 0x00, 0x00, 0x00,
  0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
};
static const guint8 png_gray16_2x2[] = {
  0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d,
  0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x02,
  0x10, 0x00, 0x00, 0x00, 0x00, 0x07, 0x4d, 0x8e, 0xbb, 0x00, 0x00, 0x00,
  0x12, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0x60, 0x60, 0xf8, 0xff,
  0x9f, 0xa1, 0xa1, 0x41, 0xc8, 0x04, 0x00, 0x10, 0xd5, 0x03, 0x45, 0xf1,
  0xf7, 0xe7, 0xa6, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae,
  0x42, 0x60, 0x82,
};
static const guint8 png_palette_2x1[] = {
  0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d,
  0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x01,
  0x08, 0x03, 0x00, 0x00, 0x00, 0xc3, 0xfc, 0x8f, 0xb8, 0x00, 0x00, 0x00,
  0x06, 0x50, 0x4c, 0x54, 0x45, 0x0a, 0x0a, 0x0a, 0xc8, 0xc8, 0xc8, 0x28,
  0xd1, 0xb2, 0x50, 0x00, 0x00, 0x00, 0x0b, 0x49, 0x44, 0x41, 0x54, 0x78,
  0xda, 0x63, 0x60, 0x64, 0x00, 0x00, 0x00, 0x05, 0x00, 0x02, 0x42, 0xc2,
  0x44, 0x9f, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42,
  0x60, 0x82,
};
static const guint8 png_gray_alpha_2x1[] = {
  0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d,
  0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x01,
  0x08, 0x04, 0x00, 0x00, 0x00, 0x5e, 0x2b, 0xb7, 0x01, 0x00, 0x00, 0x00,
  0x0d, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0xf0, 0x65, 0x98, 0xf6,
  0x1f, 0x00, 0x03, 0x64, 0x01, 0xe3, 0xaf, 0x3d, 0xda, 0xad, 0x00, 0x00,
  0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
};

/* Writes @bytes to @dir/@name and reads it back as grey. */
static guint8 *
read_png_bytes (const char *dir, const char *name, const guint8 *bytes, gsize n, int *w, int *h)
{
  GError *error = NULL;
  char *path = g_build_filename (dir, name, NULL);
  guint8 *data;
  assert_true (g_file_set_contents (path, (const char *) bytes, n, &error));
  data = tp_read_png_gray8 (path, w, h, &error);
  g_assert_no_error (error);
  g_free (path);
  return data;
}

static void
test_png_roundtrip (void **state)
{
  enum { W = 37, H = 23, STRIDE = 40 };
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "frame.png", NULL);
  guint8 src[STRIDE * H];
  guint8 *back;
  int w = 0, h = 0;
  guint64 x = 88172645463325252ull;

  for (int i = 0; i < STRIDE * H; i++) {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    src[i] = (guint8) x;
  }
  assert_true (tp_write_png_gray8 (path, src, W, H, STRIDE, &error));
  g_assert_no_error (error);
  back = tp_read_png_gray8 (path, &w, &h, &error);
  g_assert_no_error (error);
  assert_int_equal (w, W);
  assert_int_equal (h, H);
  for (int v = 0; v < H; v++)
    assert_memory_equal (back + v * W, src + v * STRIDE, W);
  g_free (back);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_png_conversions (void **state)
{
  char *dir = tp_test_tmpdir ();
  guint8 *d;
  int w, h;

  d = read_png_bytes (dir, "rgb.png", png_rgb8_3x2, sizeof (png_rgb8_3x2), &w, &h);
  assert_int_equal (w, 3);
  assert_int_equal (h, 2);
  /* Greys stay exact; pure colours get Rec. 709 luma weights (±1 DN of rounding). */
  assert_int_equal (d[0], 0);
  assert_int_equal (d[1], 255);
  assert_int_equal (d[2], 100);
  assert_true (abs (d[3] - 54) <= 1);
  assert_true (abs (d[4] - 182) <= 1);
  assert_true (abs (d[5] - 18) <= 1);
  g_free (d);

  d = read_png_bytes (dir, "g16.png", png_gray16_2x2, sizeof (png_gray16_2x2), &w, &h);
  assert_int_equal (w, 2);
  assert_int_equal (h, 2);
  assert_int_equal (d[0], 0);
  assert_int_equal (d[1], 255);
  assert_int_equal (d[2], 128);
  assert_int_equal (d[3], 18);
  g_free (d);

  d = read_png_bytes (dir, "pal.png", png_palette_2x1, sizeof (png_palette_2x1), &w, &h);
  assert_int_equal (w, 2);
  assert_int_equal (h, 1);
  assert_int_equal (d[0], 200);
  assert_int_equal (d[1], 10);
  g_free (d);

  d = read_png_bytes (dir, "ga.png", png_gray_alpha_2x1, sizeof (png_gray_alpha_2x1), &w, &h);
  assert_int_equal (w, 2);
  assert_int_equal (d[0], 77);
  assert_int_equal (d[1], 150);
  g_free (d);

  tp_test_rmtree (dir);
  g_free (dir);
}

static void
expect_png_read_error (const char *path, int code)
{
  GError *error = NULL;
  int w, h;
  assert_null (tp_read_png_gray8 (path, &w, &h, &error));
  assert_non_null (error);
  assert_int_equal (error->code, code);
  if (strstr (error->message, path) == NULL)
    fail_msg ("'%s' does not name '%s'", error->message, path);
  g_error_free (error);
}

static void
test_png_errors (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *missing = g_build_filename (dir, "missing.png", NULL);
  char *text = g_build_filename (dir, "text.png", NULL);
  char *cut = g_build_filename (dir, "cut.png", NULL);
  char *unwritable = g_build_filename (dir, "no-such-dir", "out.png", NULL);
  guint8 pixel = 0;

  expect_png_read_error (missing, TAGPOSE_ERROR_IO);
  assert_true (g_file_set_contents (text, "not an image\n", -1, NULL));
  expect_png_read_error (text, TAGPOSE_ERROR_PARSE);
  assert_true (g_file_set_contents (cut, (const char *) png_rgb8_3x2, 50, NULL));
  expect_png_read_error (cut, TAGPOSE_ERROR_PARSE);

  assert_false (tp_write_png_gray8 (unwritable, &pixel, 1, 1, 1, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_IO);
  assert_non_null (strstr (error->message, unwritable));
  g_clear_error (&error);
  assert_false (tp_write_png_gray8 (missing, NULL, 1, 1, 1, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (tp_write_png_gray8 (missing, &pixel, 2, 1, 1, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);

  g_free (missing);
  g_free (text);
  g_free (cut);
  g_free (unwritable);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* ---- 16 bits ---- */

/* tp_render_u16 quantises the same linear image as tp_render, finer: at 16 bits v16/257 is
 * within 0.5 + 0.5/257 DN of the 8-bit pixel (both round one value), at 12 bits v12·255/4095
 * within 0.5 + 0.5·255/4095; and the 16 bits hold what 8 cannot (unclipped pixels are
 * multiples of 257 only by chance). Clipping is at the top of each range. */
static void
test_render_u16 (void **state)
{
  TpLut *lut = h811_grid ();
  TpCamera cam;
  TpPose pose;
  TpRenderParams p;
  GError *error = NULL;
  const gsize n = (gsize) WIDTH * HEIGHT;
  guint16 *img16 = g_new (guint16, n), *img12 = g_new (guint16, n);
  guint8 *img8;
  gsize finer = 0, clipped8 = 0, clipped12 = 0;

  small_camera (&cam, FALSE);
  tp_pose_from_xyz_euler_deg (0.3, -0.2, HOME_Z_MM, 4.0, -3.0, 11.0, &pose);
  tp_render_params_init (&p);
  p.noise_sigma = 1.5;
  p.seed = 5;
  p.exposure = 1.2;   /* white at 264: clips */
  img8 = render (lut, &cam, &pose, &p);
  assert_true (tp_render_u16 (lut, &cam, &pose, &p, 16, img16, 2 * WIDTH, &error));
  assert_true (tp_render_u16 (lut, &cam, &pose, &p, 12, img12, 2 * WIDTH, &error));
  g_assert_no_error (error);
  for (gsize i = 0; i < n; i++) {
    if (fabs (img16[i] / 257.0 - img8[i]) > 0.5 + 0.5 / 257 + 1e-9)
      fail_msg ("pixel %zu: 16-bit %u, 8-bit %u", i, img16[i], img8[i]);
    if (fabs (img12[i] * 255.0 / 4095 - img8[i]) > 0.5 + 0.5 * 255 / 4095 + 1e-9)
      fail_msg ("pixel %zu: 12-bit %u, 8-bit %u", i, img12[i], img8[i]);
    assert_true (img12[i] <= 4095);
    finer += img16[i] % 257 != 0 && img8[i] != 255;
    clipped8 += img8[i] == 255;
    clipped12 += img12[i] == 4095;
  }
  print_message ("16 bits: %.1f %% of the unclipped pixels between 8-bit levels; clipped %zu "
      "(8 bits), %zu (12 bits)\n", 100.0 * finer / (n - clipped8), clipped8, clipped12);
  /* 256 in 257 of them with the noise. */
  assert_true (finer > 0.98 * (n - clipped8));
  assert_true (clipped8 > 0 && clipped12 > 0 && clipped12 <= clipped8);

  /* Bad arguments. */
  assert_false (tp_render_u16 (lut, &cam, &pose, &p, 0, img16, 2 * WIDTH, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (tp_render_u16 (lut, &cam, &pose, &p, 17, img16, 2 * WIDTH, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (tp_render_u16 (lut, &cam, &pose, &p, 16, img16, 2 * WIDTH - 1, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (tp_render_u16 (lut, &cam, &pose, &p, 16, img16, 2 * WIDTH - 2, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);

  g_free (img8);
  g_free (img16);
  g_free (img12);
  tp_lut_free (lut);
}

/* 16-bit PNGs: written at 16 and at 12 significant bits (sBIT) and read back exactly, with
 * their depth; the 8-bit reader scales them to 8 bits; 8-bit and palette files come through
 * the 16-bit reader as 8 bits; values over the depth are refused, naming the pixel. */
static void
test_png16 (void **state)
{
  enum { W = 37, H = 23, STRIDE = 41 };   /* pixels */
  const int depths[] = { 16, 12 };
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "frame16.png", NULL);
  guint16 src[STRIDE * H], *back;
  guint8 *back8;
  int w = 0, h = 0, bits = 0;
  guint64 x = 88172645463325252ull;

  for (guint d = 0; d < G_N_ELEMENTS (depths); d++) {
    for (int i = 0; i < STRIDE * H; i++) {
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      src[i] = (guint16) (x & ((1u << depths[d]) - 1u));
    }
    assert_true (tp_write_png_gray16 (path, src, W, H, 2 * STRIDE, depths[d], &error));
    g_assert_no_error (error);
    back = tp_read_png_gray16 (path, &w, &h, &bits, &error);
    g_assert_no_error (error);
    assert_int_equal (w, W);
    assert_int_equal (h, H);
    assert_int_equal (bits, depths[d]);
    for (int v = 0; v < H; v++)
      assert_memory_equal (back + v * W, src + v * STRIDE, 2 * W);
    g_free (back);

    /* The 8-bit reader: libpng's scaling of the stored 16-bit samples (value << (16 - bits),
     * or replicated into the low bits), within a level of value·255/(2^bits − 1). */
    back8 = tp_read_png_gray8 (path, &w, &h, &error);
    g_assert_no_error (error);
    for (int v = 0; v < H; v++)
      for (int u = 0; u < W; u++) {
        double want = src[v * STRIDE + u] * 255.0 / ((1u << depths[d]) - 1u);
        if (fabs (back8[v * W + u] - want) > 1.0)
          fail_msg ("%d bits, (%d, %d): 8-bit %u for %u", depths[d], u, v, back8[v * W + u],
              src[v * STRIDE + u]);
      }
    g_free (back8);
  }

  /* The reference encoder's 16-bit file (no sBIT) at 16 bits, and 8-bit files at 8. */
  assert_true (g_file_set_contents (path, (const char *) png_gray16_2x2,
          sizeof (png_gray16_2x2), &error));
  back = tp_read_png_gray16 (path, &w, &h, &bits, &error);
  g_assert_no_error (error);
  assert_int_equal (bits, 16);
  assert_int_equal (back[0], 0);
  assert_int_equal (back[1], 0xffff);
  assert_int_equal (back[2], 0x8080);
  assert_int_equal (back[3], 0x1234);
  g_free (back);
  assert_true (g_file_set_contents (path, (const char *) png_palette_2x1,
          sizeof (png_palette_2x1), &error));
  back = tp_read_png_gray16 (path, &w, &h, &bits, &error);
  g_assert_no_error (error);
  assert_int_equal (bits, 8);
  assert_int_equal (w, 2);
  assert_int_equal (back[0], 200);
  assert_int_equal (back[1], 10);
  g_free (back);
  {
    guint8 px8[6] = { 0, 1, 127, 128, 254, 255 };
    assert_true (tp_write_png_gray8 (path, px8, 3, 2, 3, &error));
    back = tp_read_png_gray16 (path, &w, &h, &bits, &error);
    g_assert_no_error (error);
    assert_int_equal (bits, 8);
    for (int i = 0; i < 6; i++)
      assert_int_equal (back[i], px8[i]);
    g_free (back);
  }

  /* A 12-bit image with a 13-bit value; bad depths. */
  src[5 * STRIDE + 3] = 4096;
  assert_false (tp_write_png_gray16 (path, src, W, H, 2 * STRIDE, 12, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  if (strstr (error->message, "(3, 5)") == NULL || strstr (error->message, path) == NULL)
    fail_msg ("'%s' does not name the pixel and the file", error->message);
  g_clear_error (&error);
  assert_false (tp_write_png_gray16 (path, src, W, H, 2 * STRIDE, 0, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (tp_write_png_gray16 (path, src, W, H, 2 * W - 2, 16, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_null (tp_read_png_gray16 (dir, &w, &h, &bits, &error));
  assert_non_null (error);
  g_clear_error (&error);

  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* Runs tagpose-render with @args (a NULL-terminated list); returns its exit status and
 * its standard error in *err (g_free it). */
static int
run_tool (const char *const *args, char **err)
{
  const char *tools = g_getenv ("TAGPOSE_TOOLS_DIR");
  char *tool = g_build_filename (tools ? tools : "tools", "tagpose-render", NULL);
  GPtrArray *argv = g_ptr_array_new ();
  GError *error = NULL;
  int status = -1;

  g_ptr_array_add (argv, tool);
  for (int i = 0; args[i] != NULL; i++)
    g_ptr_array_add (argv, (char *) args[i]);
  g_ptr_array_add (argv, NULL);
  assert_true (g_spawn_sync (NULL, (char **) argv->pdata, NULL, G_SPAWN_DEFAULT, NULL, NULL,
          NULL, err, &status, &error));
  g_assert_no_error (error);
  g_ptr_array_free (argv, TRUE);
  g_free (tool);
  return WIFEXITED (status) ? WEXITSTATUS (status) : -1;
}

/* A staircase through the tool: the frames, the truth, and the same pixels as tp_render. */
static void
test_tool_staircase (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *lut_path = g_build_filename (dir, "grid.lut", NULL);
  char *cam_path = g_build_filename (dir, "camera.yml", NULL);
  char *out_dir = g_build_filename (dir, "out", NULL);
  char *truth_path = g_build_filename (out_dir, "truth.csv", NULL);
  char *frame_path = g_build_filename (out_dir, "frame-00003.png", NULL);
  const char *const args[] = {
    "--lut", lut_path, "--camera", cam_path, "--out-dir", out_dir, "--pose",
    "0.2,-0.1,73,1,2,5", "--staircase", "x,0.01,2,2", "--noise", "1.5", "--seed", "40",
    "--quiet", NULL
  };
  const double expected_steps[] = { 0, 0, 1, 1, 2, 2, 1, 1, 0, 0 };
  TpLut *lut = h811_grid ();
  TpRenderParams params;
  TpCamera cam;
  GArray *rows;
  guint8 *frame, *expected;
  char *err = NULL;
  int w = 0, h = 0;

  small_camera (&cam, TRUE);
  assert_true (tp_lut_save (lut, lut_path, &error));
  assert_true (tp_camera_save (&cam, cam_path, &error));
  g_assert_no_error (error);

  assert_int_equal (run_tool (args, &err), 0);
  g_free (err);

  rows = tp_pose_csv_load (truth_path, &error);
  g_assert_no_error (error);
  assert_int_equal (rows->len, G_N_ELEMENTS (expected_steps));
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *row = &g_array_index (rows, TpPoseRow, i);
    double xyz[3], euler[3];
    assert_int_equal (row->frame, i);
    assert_int_equal (row->pts_ns, (gint64) i * 100000000);
    assert_true (row->valid);
    assert_int_equal (row->tags_rejected, 0);
    assert_true (row->tags_used >= 9);
    tp_pose_to_xyz_euler_deg (&row->pose, xyz, euler);
    assert_true (fabs (xyz[0] - (0.2 + 0.01 * expected_steps[i])) < 1e-9);
    assert_true (fabs (xyz[1] + 0.1) < 1e-9 && fabs (xyz[2] - 73.0) < 1e-9);
    assert_true (fabs (euler[0] - 1.0) < 1e-6 && fabs (euler[1] - 2.0) < 1e-6
        && fabs (euler[2] - 5.0) < 1e-6);
  }

  /* Frame 3: noise seed 40 + 3 at the truth's pose. */
  frame = tp_read_png_gray8 (frame_path, &w, &h, &error);
  g_assert_no_error (error);
  assert_int_equal (w, WIDTH);
  assert_int_equal (h, HEIGHT);
  tp_render_params_init (&params);
  params.noise_sigma = 1.5;
  params.seed = 43;
  expected = render (lut, &cam, &g_array_index (rows, TpPoseRow, 3).pose, &params);
  assert_memory_equal (frame, expected, WIDTH * HEIGHT);

  g_free (frame);
  g_free (expected);
  g_array_unref (rows);
  tp_lut_free (lut);
  g_free (lut_path);
  g_free (cam_path);
  g_free (truth_path);
  g_free (frame_path);
  g_free (out_dir);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_tool_bad_options (void **state)
{
  const char *const no_out[] = { "--pose", "0,0,73,0,0,0", NULL };
  const char *const bad_axis[] = { "--out-dir", "/nonexistent", "--staircase", "q,1,2,3", NULL };
  const char *const bad_pose[] = { "--out-dir", "/nonexistent", "--pose", "1,2", NULL };
  const char *const bad_noise[] = { "--out-dir", "/nonexistent", "--noise", "-1", NULL };
  const char *const bad_gamma[] = { "--out-dir", "/nonexistent", "--gamma", "0", NULL };
  const char *const bad_vignetting[] = { "--out-dir", "/nonexistent", "--vignetting", "1.1", NULL };
  const char *const bad_glare[] = { "--out-dir", "/nonexistent", "--glare", "-0.1", NULL };
  const char *const bad_glare_sigma[] = { "--out-dir", "/nonexistent", "--glare-sigma", "0", NULL };
  const char *const bad_full_well[] = { "--out-dir", "/nonexistent", "--full-well", "-5", NULL };
  const char *const bad_blur_cells[] = { "--out-dir", "/nonexistent", "--blur-cells", "5", NULL };
  const struct {
    const char *const *args;
    const char *option;
  } cases[] = {
    { no_out, "--out-dir" }, { bad_axis, "--staircase" }, { bad_pose, "--pose" },
    { bad_noise, "--noise" }, { bad_gamma, "--gamma" }, { bad_vignetting, "--vignetting" },
    { bad_glare, "--glare:" }, { bad_glare_sigma, "--glare-sigma" }, { bad_full_well, "--full-well" },
    { bad_blur_cells, "--blur-cells" },
  };

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *err = NULL;
    assert_int_equal (run_tool (cases[i].args, &err), 2);
    if (strstr (err, cases[i].option) == NULL)
      fail_msg ("'%s' does not name %s", err, cases[i].option);
    g_free (err);
  }
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_corners_match_projection),
    cmocka_unit_test (test_corners_axis_aligned),
    cmocka_unit_test (test_off_plane_tags),
    cmocka_unit_test (test_other_family),
    cmocka_unit_test (test_edge_position),
    cmocka_unit_test (test_deterministic_noise),
    cmocka_unit_test (test_noise_statistics),
    cmocka_unit_test (test_exposure),
    cmocka_unit_test (test_response),
    cmocka_unit_test (test_blur_cells),
    cmocka_unit_test (test_vignetting_and_glare),
    cmocka_unit_test (test_bad_args),
    cmocka_unit_test (test_empty_lut),
    cmocka_unit_test (test_png_roundtrip),
    cmocka_unit_test (test_png_conversions),
    cmocka_unit_test (test_png_errors),
    cmocka_unit_test (test_render_u16),
    cmocka_unit_test (test_png16),
    cmocka_unit_test (test_tool_staircase),
    cmocka_unit_test (test_tool_bad_options),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
