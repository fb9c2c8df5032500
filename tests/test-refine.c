/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-refine.c — sub-pixel quad refinement on rendered tags: refined corners against the
 * projected LUT corners, from perturbed and from libapriltag seeds, through the paper's camera,
 * a small camera and a distorted one, noise-free and noisy; the homography and centre helpers;
 * bad input. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <time.h>

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>

#include "tp-test-util.h"
#include <tagpose/tp-h811.h>
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-lut.h>
#include <tagpose/tp-refine.h>

#define HOME_Z_MM TP_H811_HOME_DISTANCE_MM
#define SEED_ERROR_PX 0.3         /* perturbed seeds: truth ± this, uniform per coordinate */
#define NOISE_DN 2.0

/* Noise-free bounds. The row-sum centroid is exact for a straight edge in an area-sampled,
 * symmetrically blurred image at any angle and phase, so what remains is the rounding to whole
 * DN: ±0.5 DN on the ~5 ramp pixels of a row against 195 DN of contrast, ~0.003 px per row.
 * Along a slanted edge it averages out (measured 0.0003-0.002 px RMS); along an edge that runs
 * exactly on a pixel axis (the home pose) every row is the same and it does not (0.004-0.0055 px
 * RMS, at most 0.008 px). Bias: the rounding errors of different tags differ in sign. */
#define CLEAN_RMS_PX 0.01
#define CLEAN_MAX_PX 0.015
#define CLEAN_BIAS_PX 0.003


/* Where the seeds come from. */
typedef enum {
  SEED_PERTURBED,         /* projected truth ± SEED_ERROR_PX */
  SEED_APRILTAG,          /* libapriltag 3.3 (QD 2, refine_edges), minus 0.5 px */
} SeedKind;

/* One rendered scene. */
typedef struct {
  const TpLut *lut;
  apriltag_family_t *family;
  const TpCamera *cam;
  double pose[6];         /* x, y, z (mm), rx, ry, rz (degrees) of the array in the camera */
  guint8 *img;            /* cam->width × cam->height, stride = width */
} Scene;

/* The paper's camera (eq. 18, no distortion): 2.4 mm tags at 73 mm are ~450 px. */
static void
paper_camera (TpCamera *cam)
{
  tp_camera_init_pinhole (cam, TP_H811_RES_X, TP_H811_RES_Y, TP_H811_FX_PX, TP_H811_FX_PX,
      TP_H811_CX_PX, TP_H811_CY_PX);
}

/* 640×512 at f = 2400 px: tags of ~79 px; @distorted adds ~3.6 px of barrel distortion at the
 * image corners and some decentring (edges of tags there bow by up to ~0.1 px). */
static void
small_camera (TpCamera *cam, gboolean distorted)
{
  tp_camera_init_pinhole (cam, 640, 512, 2400.0, 2400.0, 322.7, 252.8);
  if (distorted) {
    const double k[5] = { -0.3, 0.1, 0.0015, -0.001, 0.0 };
    memcpy (cam->dist, k, sizeof (k));
    cam->n_dist = 5;
  }
}

static TpLut *
load_h811 (void)
{
  GError *error = NULL;
  char *path = tp_test_data_path ("h811.lut");
  TpLut *lut = tp_lut_load (path, &error);
  g_assert_no_error (error);
  g_free (path);
  return lut;
}

static void
pose_from_6 (const double p[6], TpPose *pose)
{
  tp_pose_from_xyz_euler_deg (p[0], p[1], p[2], p[3], p[4], p[5], pose);
}

/* Renders @lut at @pose6 through @cam (default settings: blur 0.8 px, 25/220 DN). */
static void
scene_render (Scene *sc, const TpLut *lut, apriltag_family_t *family, const TpCamera *cam,
    const double pose6[6], double noise, guint64 seed)
{
  GError *error = NULL;
  TpRenderParams params;
  TpPose pose;

  sc->lut = lut;
  sc->family = family;
  sc->cam = cam;
  memcpy (sc->pose, pose6, sizeof (sc->pose));
  sc->img = g_malloc ((gsize) cam->width * cam->height);
  tp_render_params_init (&params);
  params.noise_sigma = noise;
  params.seed = seed;
  pose_from_6 (pose6, &pose);
  assert_true (tp_render (lut, cam, &pose, &params, sc->img, cam->width, &error));
  g_assert_no_error (error);
}

/* The projected corners of @tag; FALSE unless its whole total-width square is 2 px inside. */
static gboolean
true_corners (const Scene *sc, const TpLutTag *tag, double uv[4][2])
{
  double outer[4][3], outer_uv[4][2];
  gboolean inside = TRUE;
  TpPose pose;

  pose_from_6 (sc->pose, &pose);
  for (int c = 0; c < 4; c++) {
    double local[3];
    tp_tag_corner_local (tag->size * sc->family->total_width / sc->family->width_at_border, c,
        local);
    tp_pose_apply (&tag->tag_in_array, local, outer[c]);
  }
  tp_camera_project (sc->cam, &pose, &outer[0][0], 4, &outer_uv[0][0]);
  for (int c = 0; c < 4; c++)
    inside &= outer_uv[c][0] > 2.0 && outer_uv[c][0] < sc->cam->width - 3.0
        && outer_uv[c][1] > 2.0 && outer_uv[c][1] < sc->cam->height - 3.0;
  tp_camera_project (sc->cam, &pose, &tag->corners[0][0], 4, &uv[0][0]);
  return inside;
}

/* The larger component of the mean error vector, px. */
static double
bias (const CornerStats *s)
{
  return MAX (fabs (tp_test_corner_stats_mean (s, 0)), fabs (tp_test_corner_stats_mean (s, 1)));
}

static const apriltag_detection_t *
find_detection (zarray_t *dets, int id)
{
  for (int k = 0; k < zarray_size (dets); k++) {
    apriltag_detection_t *det;
    zarray_get (dets, k, &det);
    if (det->id == id)
      return det;
  }
  return NULL;
}

/* libapriltag's detections, as our detector runs it: QD 2, full-resolution edge refinement. */
static zarray_t *
apriltag_detect (const Scene *sc, apriltag_detector_t **td_out)
{
  apriltag_detector_t *td = apriltag_detector_create ();
  image_u8_t im = { .width = sc->cam->width, .height = sc->cam->height,
    .stride = sc->cam->width, .buf = sc->img };
  apriltag_detector_add_family_bits (td, sc->family, 0);
  td->quad_decimate = 2.0f;
  td->quad_sigma = 0.0f;
  td->refine_edges = true;
  td->nthreads = 1;
  *td_out = td;
  return apriltag_detector_detect (td, &im);
}

/* This thread's CPU time, µs: the machine is shared, wall time would time the neighbours. */
static double
cpu_time_us (void)
{
  struct timespec ts;
  clock_gettime (CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

/* Refines every tag wholly in view, seeded by @kind, into @refined (@seeds, may be NULL,
 * collects the seeds' own errors; @elapsed_us, may be NULL, accumulates the refinement's CPU
 * time and @n_quads the count). Every such tag must refine. */
static void
refine_scene (const Scene *sc, SeedKind kind, CornerStats *refined, CornerStats *seeds,
    double *elapsed_us, int *n_quads)
{
  apriltag_detector_t *td = NULL;
  zarray_t *dets = NULL;
  GRand *rand = g_rand_new_with_seed (4711);
  TpRefineParams rp;
  int n_tags = 0;

  tp_refine_params_init (&rp);
  rp.width_at_border = sc->family->width_at_border;
  rp.camera = sc->cam;
  if (kind == SEED_APRILTAG)
    dets = apriltag_detect (sc, &td);
  for (guint i = 0; i < tp_lut_size (sc->lut); i++) {
    const TpLutTag *tag = tp_lut_get (sc->lut, i);
    double truth[4][2], corners[4][2];
    TpRefineStats st;
    GError *error = NULL;
    double t0;
    gboolean ok;

    if (!true_corners (sc, tag, truth))
      continue;
    n_tags++;
    if (kind == SEED_PERTURBED) {
      for (int c = 0; c < 4; c++)
        for (int k = 0; k < 2; k++)
          corners[c][k] = truth[c][k] + g_rand_double_range (rand, -SEED_ERROR_PX,
              SEED_ERROR_PX);
    } else {
      const apriltag_detection_t *det = find_detection (dets, tag->id);
      if (det == NULL)
        fail_msg ("libapriltag missed tag %d", tag->id);
      for (int c = 0; c < 4; c++)
        for (int k = 0; k < 2; k++)
          corners[c][k] = det->p[c][k] - 0.5;
    }
    if (seeds != NULL)
      tp_test_corner_stats_add (seeds, (const double (*)[2]) corners, (const double (*)[2]) truth);
    t0 = cpu_time_us ();
    ok = tp_refine_quad (sc->img, sc->cam->width, sc->cam->height, sc->cam->width, corners, &rp,
        &st, &error);
    if (elapsed_us != NULL) {
      *elapsed_us += cpu_time_us () - t0;
      (*n_quads)++;
    }
    if (!ok)
      fail_msg ("tag %d: %s", tag->id, error->message);
    /* libapriltag's seeds on these renders are within the window: no extra passes */
    assert_true (st.passes >= 1 && st.passes <= rp.max_passes);
    assert_true (st.max_shift_px <= 1.0);
    for (int e = 0; e < 4; e++) {
      assert_true (st.n_used[e] >= 8 && st.n_rejected[e] < st.n_used[e] / 4);
      assert_true (st.residual_rms_px[e] < 0.05);
      assert_true (fabs (st.contrast[e] - 195.0) < 20.0);
    }
    tp_test_corner_stats_add (refined, (const double (*)[2]) corners, (const double (*)[2]) truth);
  }
  assert_true (n_tags >= 4);

  g_rand_free (rand);
  if (td != NULL) {
    apriltag_detections_destroy (dets);
    apriltag_detector_destroy (td);
  }
}

/* Renders @lut at each of @poses with @noise and refines from both kinds of seeds. */
static void
measure (const TpLut *lut, const TpCamera *cam, const double poses[][6], int n_poses,
    double noise, CornerStats *perturbed, CornerStats *apriltag, CornerStats *apriltag_seeds,
    double *elapsed_us, int *n_quads)
{
  apriltag_family_t *family = tag36h11_create ();
  for (int i = 0; i < n_poses; i++) {
    Scene sc;
    scene_render (&sc, lut, family, cam, poses[i], noise, 1000 + i);
    refine_scene (&sc, SEED_PERTURBED, perturbed, NULL, elapsed_us, n_quads);
    refine_scene (&sc, SEED_APRILTAG, apriltag, apriltag_seeds, NULL, NULL);
    g_free (sc.img);
  }
  tag36h11_destroy (family);
}

static void
report_all (const char *what, const CornerStats *perturbed, const CornerStats *apriltag,
    const CornerStats *apriltag_seeds)
{
  char *a = g_strdup_printf ("%s, seeds ±%.1f px:", what, SEED_ERROR_PX);
  char *b = g_strdup_printf ("%s, libapriltag seeds:", what);
  tp_test_corner_stats_print (a, perturbed);
  tp_test_corner_stats_print (b, apriltag);
  tp_test_corner_stats_print ("  (libapriltag itself)", apriltag_seeds);
  g_free (a);
  g_free (b);
}

static void
assert_clean (const CornerStats *s)
{
  assert_true (s->n >= 16);
  assert_true (tp_test_corner_stats_rms (s) < CLEAN_RMS_PX);
  assert_true (s->max < CLEAN_MAX_PX);
  assert_true (bias (s) < CLEAN_BIAS_PX);
  assert_true (fabs (tp_test_corner_stats_radial (s)) < CLEAN_BIAS_PX);
}

/* (a) The paper's camera at home (edges along the pixel axes, where libapriltag is worst),
 * tilted and turned. */
static const double paper_poses[][6] = {
  { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0 },
  { 0.031, -0.047, HOME_Z_MM, 5.0, -5.0, 20.0 },
  { -0.052, 0.023, HOME_Z_MM + 0.4, -5.0, 5.0, -20.0 },
};

static void
test_paper_camera (void **state)
{
  TpLut *lut = load_h811 ();
  double elapsed_us = 0.0;
  int n_quads = 0;
  TpCamera cam;

  paper_camera (&cam);
  for (int i = 0; i < (int) G_N_ELEMENTS (paper_poses); i++) {
    CornerStats perturbed = { 0 }, apriltag = { 0 }, seeds = { 0 };
    char *what = g_strdup_printf ("paper camera, pose %d", i);
    measure (lut, &cam, &paper_poses[i], 1, 0.0, &perturbed, &apriltag, &seeds, &elapsed_us,
        &n_quads);
    report_all (what, &perturbed, &apriltag, &seeds);
    assert_clean (&perturbed);
    assert_clean (&apriltag);
    g_free (what);
  }
  print_message ("%.0f µs of CPU per quad of ~450 px edges (%d quads)\n",
      elapsed_us / n_quads, n_quads);
  tp_lut_free (lut);
}

/* (b) and (c): 79 px tags, pinhole and distorted, at home and tilted and turned. */
static const double small_poses[][6] = {
  { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0 },
  { 0.37, -0.55, HOME_Z_MM, 5.0, -5.0, 20.0 },
  { -0.8, 0.9, 76.0, -5.0, 5.0, -20.0 },
  { 0.21, 0.13, 71.0, 3.0, 4.0, 63.0 },
};

static void
test_small_camera (void **state)
{
  TpLut *lut = load_h811 ();

  for (int distorted = 0; distorted <= 1; distorted++) {
    CornerStats perturbed = { 0 }, apriltag = { 0 }, seeds = { 0 };
    TpCamera cam;
    small_camera (&cam, distorted);
    measure (lut, &cam, small_poses, G_N_ELEMENTS (small_poses), 0.0, &perturbed, &apriltag,
        &seeds, NULL, NULL);
    report_all (distorted ? "distorted small camera" : "small camera", &perturbed, &apriltag,
        &seeds);
    assert_clean (&perturbed);
    assert_clean (&apriltag);
  }
  tp_lut_free (lut);
}

/* With 2 DN of noise on 195 DN of contrast, a sample's window sum (7 bilinear points, Σw² =
 * 5.5) scatters by ~2·√5.5·0.8/195 ≈ 0.019 px (measured 0.018). A line through N samples over
 * the middle ~85 % of an edge puts its ends (the corners) ~2.2·0.018/√N off, and a corner takes
 * that from two lines: √2 × 2.2 × 0.018/√N; the mid-level, fitted from 2 × 8 (4 for the small
 * tags) points per sample, adds 2n/R times its error. Expected ~0.004 px at the paper scale
 * (N ≈ 260), ~0.009 px for 79 px tags (N ≈ 45); measured 0.0047 and 0.012 px. The bounds leave
 * 1.6 times that; the means lie within a few RMS/√n_corners of zero. */
static void
test_noise (void **state)
{
  TpLut *lut = load_h811 ();
  TpCamera paper, small;
  CornerStats perturbed = { 0 }, apriltag = { 0 }, seeds = { 0 };

  paper_camera (&paper);
  measure (lut, &paper, paper_poses, 2, NOISE_DN, &perturbed, &apriltag, &seeds, NULL, NULL);
  report_all ("paper camera, 2 DN noise", &perturbed, &apriltag, &seeds);
  assert_true (tp_test_corner_stats_rms (&perturbed) < 0.008 && tp_test_corner_stats_rms (&apriltag) < 0.008);
  assert_true (bias (&perturbed) < 0.003 && fabs (tp_test_corner_stats_radial (&perturbed)) < 0.003);
  assert_true (bias (&apriltag) < 0.003 && fabs (tp_test_corner_stats_radial (&apriltag)) < 0.003);

  memset (&perturbed, 0, sizeof (perturbed));
  memset (&apriltag, 0, sizeof (apriltag));
  memset (&seeds, 0, sizeof (seeds));
  small_camera (&small, TRUE);
  measure (lut, &small, small_poses, G_N_ELEMENTS (small_poses), NOISE_DN, &perturbed,
      &apriltag, &seeds, NULL, NULL);
  report_all ("distorted small camera, 2 DN noise", &perturbed, &apriltag, &seeds);
  assert_true (tp_test_corner_stats_rms (&perturbed) < 0.02 && tp_test_corner_stats_rms (&apriltag) < 0.02);
  assert_true (bias (&perturbed) < 0.004 && fabs (tp_test_corner_stats_radial (&perturbed)) < 0.004);
  assert_true (bias (&apriltag) < 0.004 && fabs (tp_test_corner_stats_radial (&apriltag)) < 0.004);
  tp_lut_free (lut);
}

/* A reversed-border family: the quad is white inside (its data ring lies outside), so the
 * inner level is the bright one. */
static void
test_reversed_border (void **state)
{
  static const double poses[][6] = {
    { 0.2, 0.1, 90.0, 5.0, -5.0, 15.0 },
    { -0.6, 0.4, 85.0, 0.0, 0.0, 0.0 },
  };
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tagStandard41h12", "mm", 3, 3, 2.4, 2.5, 100, &error);
  apriltag_family_t *family = tagStandard41h12_create ();
  CornerStats refined = { 0 };
  TpCamera cam;

  g_assert_no_error (error);
  assert_true (family->reversed_border);
  small_camera (&cam, FALSE);
  for (guint i = 0; i < G_N_ELEMENTS (poses); i++) {
    Scene sc;
    scene_render (&sc, lut, family, &cam, poses[i], 0.0, 0);
    refine_scene (&sc, SEED_PERTURBED, &refined, NULL, NULL, NULL);
    g_free (sc.img);
  }
  tp_test_corner_stats_print ("tagStandard41h12, seeds ±0.3 px:", &refined);
  assert_clean (&refined);
  tagStandard41h12_destroy (family);
  tp_lut_free (lut);
}

/* H maps the tag square's corners onto the quad, is libapriltag's H (up to scale, after the
 * 0.5 px shift) and maps (0, 0) to tp_quad_center, which is libapriltag's centre. */
static void
test_homography_and_center (void **state)
{
  TpLut *lut = load_h811 ();
  apriltag_family_t *family = tag36h11_create ();
  static const double tag_square[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };
  static const double pose[6] = { 0.4, -0.3, 70.0, 12.0, -9.0, 33.0 };
  apriltag_detector_t *td;
  zarray_t *dets;
  TpCamera cam;
  Scene sc;

  small_camera (&cam, FALSE);
  scene_render (&sc, lut, family, &cam, pose, 0.0, 0);
  dets = apriltag_detect (&sc, &td);
  assert_true (zarray_size (dets) >= 4);
  for (int k = 0; k < zarray_size (dets); k++) {
    apriltag_detection_t *det;
    double corners[4][2], H[9], ref[9], centre[2], w;
    zarray_get (dets, k, &det);
    for (int c = 0; c < 4; c++) {
      corners[c][0] = det->p[c][0] - 0.5;
      corners[c][1] = det->p[c][1] - 0.5;
    }
    assert_true (tp_quad_homography ((const double (*)[2]) corners, H));
    assert_true (H[8] == 1.0);
    for (int c = 0; c < 4; c++) {
      const double *t = tag_square[c];
      double hw = H[6] * t[0] + H[7] * t[1] + H[8];
      assert_true (fabs ((H[0] * t[0] + H[1] * t[1] + H[2]) / hw - corners[c][0]) < 1e-9);
      assert_true (fabs ((H[3] * t[0] + H[4] * t[1] + H[5]) / hw - corners[c][1]) < 1e-9);
    }
    /* libapriltag's H in OpenCV pixels: T(-0.5)·H, scaled to ref[8] = 1. */
    for (int c = 0; c < 3; c++) {
      ref[c] = MATD_EL (det->H, 0, c) - 0.5 * MATD_EL (det->H, 2, c);
      ref[3 + c] = MATD_EL (det->H, 1, c) - 0.5 * MATD_EL (det->H, 2, c);
      ref[6 + c] = MATD_EL (det->H, 2, c);
    }
    w = ref[8];
    for (int i = 0; i < 9; i++)
      assert_true (fabs (ref[i] / w - H[i]) < 1e-9 * MAX (1.0, fabs (H[i])));
    assert_true (tp_quad_center ((const double (*)[2]) corners, centre));
    assert_true (fabs (centre[0] - H[2]) < 1e-9 && fabs (centre[1] - H[5]) < 1e-9);
    assert_true (fabs (centre[0] - (det->c[0] - 0.5)) < 1e-6);
    assert_true (fabs (centre[1] - (det->c[1] - 0.5)) < 1e-6);
  }
  apriltag_detections_destroy (dets);
  apriltag_detector_destroy (td);

  /* Three collinear corners; a bow tie (diagonals that do not cross). */
  {
    const double collinear[4][2] = { { 0, 0 }, { 10, 0 }, { 20, 0 }, { 5, 10 } };
    const double bow_tie[4][2] = { { 0, 0 }, { 10, 10 }, { 10, 0 }, { 0, 10 } };
    double H[9] = { 0 }, centre[2] = { -7, -7 };
    assert_false (tp_quad_homography (collinear, H));
    assert_true (H[8] == 0.0);
    assert_false (tp_quad_center (bow_tie, centre));
    assert_true (centre[0] == -7 && centre[1] == -7);
  }
  g_free (sc.img);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* Expects failure with @code, the corners untouched. */
static void
expect_refine_error (const guint8 *data, int width, int height, int stride,
    const double corners[4][2], const TpRefineParams *rp, int code)
{
  GError *error = NULL;
  double work[4][2];
  memcpy (work, corners, sizeof (work));
  assert_false (tp_refine_quad (data, width, height, stride, work, rp, NULL, &error));
  assert_non_null (error);
  assert_true (error->domain == TAGPOSE_ERROR);
  if (error->code != code)
    fail_msg ("expected code %d, got %d: %s", code, error->code, error->message);
  assert_memory_equal (work, corners, sizeof (work));
  g_error_free (error);
}

/* The centre tag, turned by 7°, through the small camera, and its projected corners. */
static void
centre_tag_scene (Scene *sc, TpLut *lut, apriltag_family_t *family, TpCamera *cam,
    double truth[4][2])
{
  static const double turned[6] = { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 7.0 };
  small_camera (cam, FALSE);
  scene_render (sc, lut, family, cam, turned, 0.0, 0);
  assert_true (true_corners (sc, tp_lut_find (lut, 40), truth));
}

/* A view into the image (data offset, stride > width) gives the same corners, shifted; a view
 * cut so close to the tag that the windows or level reads leave it fails. */
static void
test_views_and_borders (void **state)
{
  TpLut *lut = load_h811 ();
  apriltag_family_t *family = tag36h11_create ();
  double truth[4][2], full[4][2], local[4][2], cut[4][2], xmin = INFINITY, ymin = INFINITY;
  TpRefineParams rp;
  GError *error = NULL;
  gboolean ok;
  TpCamera cam;
  Scene sc;
  int x0, y0;

  centre_tag_scene (&sc, lut, family, &cam, truth);
  tp_refine_params_init (&rp);
  memcpy (full, truth, sizeof (full));
  full[0][0] += 0.2;
  full[2][1] -= 0.25;
  memcpy (local, full, sizeof (local));
  ok = tp_refine_quad (sc.img, cam.width, cam.height, cam.width, full, &rp, NULL, &error);
  g_assert_no_error (error);
  assert_true (ok);

  /* A 130×130 view with the tag inside, 20 px of margin at the top left. */
  for (int c = 0; c < 4; c++) {
    xmin = MIN (xmin, truth[c][0]);
    ymin = MIN (ymin, truth[c][1]);
  }
  x0 = (int) xmin - 20;
  y0 = (int) ymin - 20;
  for (int c = 0; c < 4; c++) {
    local[c][0] -= x0;
    local[c][1] -= y0;
  }
  ok = tp_refine_quad (sc.img + y0 * cam.width + x0, 130, 130, cam.width, local, &rp, NULL,
      &error);
  g_assert_no_error (error);
  assert_true (ok);
  for (int c = 0; c < 4; c++) {
    assert_true (fabs (local[c][0] + x0 - full[c][0]) < 1e-9);
    assert_true (fabs (local[c][1] + y0 - full[c][1]) < 1e-9);
  }

  /* The same view starting 2 px left of the tag: the window (3 px out) and the outer level
   * reads (3-6 px out) leave it. */
  x0 = (int) xmin - 2;
  for (int c = 0; c < 4; c++) {
    cut[c][0] = truth[c][0] - x0;
    cut[c][1] = truth[c][1] - y0;
  }
  expect_refine_error (sc.img + y0 * cam.width + x0, 130, 130, cam.width,
      (const double (*)[2]) cut, &rp, TAGPOSE_ERROR_DEGENERATE);
  /* And the tag half outside the image. */
  for (int c = 0; c < 4; c++)
    cut[c][0] = truth[c][0] - xmin - 40.0;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) cut, &rp,
      TAGPOSE_ERROR_DEGENERATE);

  g_free (sc.img);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

static void
test_bad_input (void **state)
{
  TpLut *lut = load_h811 ();
  apriltag_family_t *family = tag36h11_create ();
  double truth[4][2], quad[4][2];
  TpRefineParams rp, bad;
  TpRenderParams dim;
  GError *error = NULL;
  TpCamera cam;
  TpPose pose;
  Scene sc;
  guint8 *flat;
  gboolean ok;

  centre_tag_scene (&sc, lut, family, &cam, truth);
  tp_refine_params_init (&rp);

  /* No contrast: a plain grey image, and a tag rendered at 5 DN of contrast. */
  flat = g_malloc ((gsize) cam.width * cam.height);
  memset (flat, 128, (gsize) cam.width * cam.height);
  expect_refine_error (flat, cam.width, cam.height, cam.width, (const double (*)[2]) truth, &rp,
      TAGPOSE_ERROR_DEGENERATE);
  tp_render_params_init (&dim);
  dim.black = 100.0;
  dim.white = 105.0;
  dim.background = 105.0;
  pose_from_6 (sc.pose, &pose);
  ok = tp_render (lut, &cam, &pose, &dim, flat, cam.width, &error);
  g_assert_no_error (error);
  assert_true (ok);
  expect_refine_error (flat, cam.width, cam.height, cam.width, (const double (*)[2]) truth, &rp,
      TAGPOSE_ERROR_DEGENERATE);
  /* ... which passes with a lower threshold: the refinement itself works at 5 DN. */
  bad = rp;
  bad.min_contrast = 2.0;
  memcpy (quad, truth, sizeof (quad));
  ok = tp_refine_quad (flat, cam.width, cam.height, cam.width, quad, &bad, NULL, &error);
  g_assert_no_error (error);
  assert_true (ok);
  for (int c = 0; c < 4; c++)
    assert_true (hypot (quad[c][0] - truth[c][0], quad[c][1] - truth[c][1]) < 0.05);
  g_free (flat);

  /* Degenerate quads: collinear corners, a bow tie, a point, a quad of 2 px modules. */
  memcpy (quad, truth, sizeof (quad));
  quad[1][0] = 0.5 * (quad[0][0] + quad[2][0]);
  quad[1][1] = 0.5 * (quad[0][1] + quad[2][1]);
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &rp, TAGPOSE_ERROR_DEGENERATE);
  memcpy (quad, truth, sizeof (quad));
  memcpy (quad[1], truth[2], sizeof (quad[1]));
  memcpy (quad[2], truth[1], sizeof (quad[2]));
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &rp, TAGPOSE_ERROR_DEGENERATE);
  for (int c = 0; c < 4; c++)
    memcpy (quad[c], truth[0], sizeof (quad[c]));
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &rp, TAGPOSE_ERROR_DEGENERATE);
  {
    const double tiny[4][2] = { { 300, 266 }, { 316, 266 }, { 316, 250 }, { 300, 250 } };
    expect_refine_error (sc.img, cam.width, cam.height, cam.width, tiny, &rp,
        TAGPOSE_ERROR_DEGENERATE);
  }

  /* A seed off by more than the window but within TP_REFINE_SEED_MODULES of a module walks to
   * the edges, a window a pass, and gives the same corners as a good seed; one off by more than
   * that is refused. (This tag's modules are 9.8 px: a window of 2 px, not 3, leaves room
   * between the two.) */
  {
    TpRefineParams narrow = rp;
    const double module = hypot (truth[1][0] - truth[0][0], truth[1][1] - truth[0][1])
        / narrow.width_at_border;
    const double far_px = 0.95 * TP_REFINE_SEED_MODULES * module;
    double good[4][2];
    TpRefineStats st;
    narrow.max_halfwidth_px = 2.0;
    print_message ("module %.2f px: a seed %.2f px off\n", module, far_px);
    assert_true (far_px > 1.3 * narrow.max_halfwidth_px);
    memcpy (good, truth, sizeof (good));
    ok = tp_refine_quad (sc.img, cam.width, cam.height, cam.width, good, &narrow, NULL, &error);
    g_assert_no_error (error);
    assert_true (ok);
    memcpy (quad, truth, sizeof (quad));
    for (int c = 0; c < 4; c++) {
      quad[c][0] += far_px;
      quad[c][1] -= 0.3 * far_px;
    }
    ok = tp_refine_quad (sc.img, cam.width, cam.height, cam.width, quad, &narrow, &st, &error);
    g_assert_no_error (error);
    assert_true (ok);
    assert_true (st.passes > narrow.max_passes);
    for (int c = 0; c < 4; c++)
      assert_true (hypot (quad[c][0] - good[c][0], quad[c][1] - good[c][1]) < 1e-3);
    memcpy (quad, truth, sizeof (quad));
    for (int c = 0; c < 4; c++)
      quad[c][0] += 1.3 * TP_REFINE_SEED_MODULES * module;
    expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
        &narrow, TAGPOSE_ERROR_DEGENERATE);
  }

  /* Bad arguments. */
  memcpy (quad, truth, sizeof (quad));
  expect_refine_error (NULL, cam.width, cam.height, cam.width, (const double (*)[2]) quad, &rp,
      TAGPOSE_ERROR_INVALID_ARG);
  expect_refine_error (sc.img, cam.width, cam.height, cam.width - 1,
      (const double (*)[2]) quad, &rp, TAGPOSE_ERROR_INVALID_ARG);
  expect_refine_error (sc.img, 1, cam.height, cam.width, (const double (*)[2]) quad, &rp,
      TAGPOSE_ERROR_INVALID_ARG);
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      NULL, TAGPOSE_ERROR_INVALID_ARG);
  quad[2][1] = NAN;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad, &rp,
      TAGPOSE_ERROR_INVALID_ARG);
  memcpy (quad, truth, sizeof (quad));
  bad = rp;
  bad.width_at_border = 0.0;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);
  bad = rp;
  bad.max_passes = 0;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);
  bad = rp;
  bad.sample_step_px = 0.0;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);
  bad = rp;
  bad.max_halfwidth_px = NAN;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);
  bad = rp;
  bad.max_halfwidth_px = TP_REFINE_MAX_HALFWIDTH_PX + 0.5;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);
  bad = rp;
  bad.end_modules = 4.0;
  expect_refine_error (sc.img, cam.width, cam.height, cam.width, (const double (*)[2]) quad,
      &bad, TAGPOSE_ERROR_INVALID_ARG);

  g_free (sc.img);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* ---- 16-bit planes ---- */

/* tp_refine_quad_u16 on low-contrast renders (20 DN between black and white on the 8-bit
 * scale, no noise), where rounding to 8 bits is what limits the corners: each sample's window
 * sum carries ±0.5 DN of rounding on ~5 ramp pixels against 20 DN, ~0.03 px, which does not
 * average out along an edge on a pixel axis (measured 0.021 px RMS over 224 corners). The same
 * linear images at 16 and 12 bits: their RMS below the limits, neither worse than 8 bits'. */
#define U16_LOW_CONTRAST_RMS_PX 0.001    /* 16 bits (measured 0.0004 px; 8 bits 0.021 px) */
#define U12_LOW_CONTRAST_RMS_PX 0.008    /* 12 bits (measured 0.0032 px) */

static void
test_u16_low_contrast (void **state)
{
  TpLut *lut = load_h811 ();
  apriltag_family_t *family = tag36h11_create ();
  CornerStats s8 = { 0 }, s16 = { 0 }, s12 = { 0 };
  TpCamera cam;

  small_camera (&cam, FALSE);
  for (guint i = 0; i < G_N_ELEMENTS (small_poses); i++) {
    const gsize n_px = (gsize) cam.width * cam.height;
    guint8 *img8 = g_malloc (n_px);
    guint16 *img16 = g_new (guint16, n_px), *img12 = g_new (guint16, n_px);
    GRand *rand = g_rand_new_with_seed (99 + i);
    TpRenderParams params;
    TpRefineParams rp;
    GError *error = NULL;
    Scene sc = { lut, family, &cam, { 0 }, img8 };
    TpPose pose;

    memcpy (sc.pose, small_poses[i], sizeof (sc.pose));
    pose_from_6 (sc.pose, &pose);
    tp_render_params_init (&params);
    params.white = 130.0;
    params.black = 110.0;
    params.background = 125.0;
    assert_true (tp_render (lut, &cam, &pose, &params, img8, cam.width, &error));
    assert_true (tp_render_u16 (lut, &cam, &pose, &params, 16, img16, 2 * cam.width, &error));
    assert_true (tp_render_u16 (lut, &cam, &pose, &params, 12, img12, 2 * cam.width, &error));
    g_assert_no_error (error);
    tp_refine_params_init (&rp);

    for (guint t = 0; t < tp_lut_size (lut); t++) {
      const TpLutTag *tag = tp_lut_get (lut, t);
      double truth[4][2], seed[4][2], c8[4][2], c16[4][2], c12[4][2];
      TpRefineStats st;

      if (!true_corners (&sc, tag, truth))
        continue;
      for (int c = 0; c < 4; c++)
        for (int k = 0; k < 2; k++)
          seed[c][k] = truth[c][k] + g_rand_double_range (rand, -SEED_ERROR_PX, SEED_ERROR_PX);
      memcpy (c8, seed, sizeof c8);
      memcpy (c16, seed, sizeof c16);
      memcpy (c12, seed, sizeof c12);
      if (!tp_refine_quad (img8, cam.width, cam.height, cam.width, c8, &rp, NULL, &error))
        fail_msg ("8 bits, tag %d: %s", tag->id, error->message);
      if (!tp_refine_quad_u16 (img12, cam.width, cam.height, 2 * cam.width, 12, c12, &rp, NULL,
              &error))
        fail_msg ("12 bits, tag %d: %s", tag->id, error->message);
      if (!tp_refine_quad_u16 (img16, cam.width, cam.height, 2 * cam.width, 16, c16, &rp, &st,
              &error))
        fail_msg ("16 bits, tag %d: %s", tag->id, error->message);
      /* The levels are on the 8-bit scale whatever the depth. */
      for (int e = 0; e < 4; e++)
        assert_double_near (st.contrast[e], 20.0, 2.0);
      tp_test_corner_stats_add (&s8, (const double (*)[2]) c8, (const double (*)[2]) truth);
      tp_test_corner_stats_add (&s16, (const double (*)[2]) c16, (const double (*)[2]) truth);
      tp_test_corner_stats_add (&s12, (const double (*)[2]) c12, (const double (*)[2]) truth);
    }
    g_rand_free (rand);
    g_free (img8);
    g_free (img16);
    g_free (img12);
  }
  tp_test_corner_stats_print ("20 DN of contrast, 8 bits", &s8);
  tp_test_corner_stats_print ("20 DN of contrast, 12 bits", &s12);
  tp_test_corner_stats_print ("20 DN of contrast, 16 bits", &s16);
  assert_true (s16.n >= 16 && s16.n == s8.n && s12.n == s8.n);
  assert_true (tp_test_corner_stats_rms (&s16) <= tp_test_corner_stats_rms (&s8));
  assert_true (tp_test_corner_stats_rms (&s12) <= tp_test_corner_stats_rms (&s8));
  assert_true (tp_test_corner_stats_rms (&s16) < U16_LOW_CONTRAST_RMS_PX);
  assert_true (tp_test_corner_stats_rms (&s12) < U12_LOW_CONTRAST_RMS_PX);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* An 8-bit image widened to 16 bits (v·257, the full range, or v at 8 significant bits) gives
 * the 8-bit corners and statistics, whatever the stride; bad 16-bit arguments are refused. */
static void
test_u16_parity_and_bad_input (void **state)
{
  TpLut *lut = load_h811 ();
  apriltag_family_t *family = tag36h11_create ();
  const int bits[] = { 16, 8 };
  double truth[4][2], want[4][2];
  TpRefineStats want_st;
  TpRefineParams rp;
  GError *error = NULL;
  TpCamera cam;
  Scene sc;

  centre_tag_scene (&sc, lut, family, &cam, truth);
  tp_refine_params_init (&rp);
  memcpy (want, truth, sizeof want);
  want[0][0] += 0.2;
  want[2][1] -= 0.25;
  {
    double seed[4][2];
    memcpy (seed, want, sizeof seed);
    assert_true (tp_refine_quad (sc.img, cam.width, cam.height, cam.width, want, &rp, &want_st,
            &error));
    g_assert_no_error (error);
    for (guint b = 0; b < G_N_ELEMENTS (bits); b++) {
      const int stride = cam.width + 3;   /* pixels: rows padded */
      guint16 *wide = g_new (guint16, (gsize) stride * cam.height);
      double got[4][2];
      TpRefineStats st;

      for (int v = 0; v < cam.height; v++)
        for (int u = 0; u < stride; u++)
          wide[v * stride + u] = u < cam.width
              ? sc.img[v * cam.width + u] * (bits[b] == 16 ? 257 : 1) : 0xffff;
      memcpy (got, seed, sizeof got);
      assert_true (tp_refine_quad_u16 (wide, cam.width, cam.height, 2 * stride, bits[b], got,
              &rp, &st, &error));
      g_assert_no_error (error);
      for (int c = 0; c < 4; c++)
        for (int k = 0; k < 2; k++)
          assert_double_near (got[c][k], want[c][k], 1e-9);
      assert_int_equal (st.passes, want_st.passes);
      for (int e = 0; e < 4; e++) {
        assert_int_equal (st.n_used[e], want_st.n_used[e]);
        assert_double_near (st.contrast[e], want_st.contrast[e], 1e-9);
      }

      /* Bad arguments: an odd stride, one too small, a misaligned buffer, 0 or 17 bits. */
      {
        const struct { const guint8 *data; int stride, bits; } bad[] = {
          { (const guint8 *) wide, 2 * stride - 1, 16 },
          { (const guint8 *) wide, 2 * cam.width - 2, 16 },
          { (const guint8 *) wide + 1, 2 * stride, 16 },
          { (const guint8 *) wide, 2 * stride, 0 },
          { (const guint8 *) wide, 2 * stride, 17 },
          { NULL, 2 * stride, 16 },
        };
        for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
          memcpy (got, seed, sizeof got);
          assert_false (tp_refine_quad_u16 ((const guint16 *) (gconstpointer) bad[i].data,
                  cam.width, cam.height, bad[i].stride, bad[i].bits, got, &rp, NULL, &error));
          assert_true (error != NULL && error->domain == TAGPOSE_ERROR
              && error->code == TAGPOSE_ERROR_INVALID_ARG);
          g_clear_error (&error);
          assert_memory_equal (got, seed, sizeof got);
        }
      }
      g_free (wide);
    }
  }
  g_free (sc.img);
  tag36h11_destroy (family);
  tp_lut_free (lut);
}

/* tp_quad_axis_sweep_px: a square along the pixel axes sweeps nothing, one turned by θ sweeps
 * side·sin θ on every edge, a quad stretched along one axis is told by its least-swept edge. */
static void
test_axis_sweep (void **state)
{
  const double side = 450.0, centre[2] = { 812.3, 640.7 };
  double quad[4][2];

  for (int c = 0; c < 4; c++) {
    quad[c][0] = centre[0] + 0.5 * side * (c == 1 || c == 2 ? 1 : -1);
    quad[c][1] = centre[1] + 0.5 * side * (c < 2 ? 1 : -1);
  }
  assert_double_near (tp_quad_axis_sweep_px ((const double (*)[2]) quad), 0.0, 0.0);
  for (int k = 0; k < 4; k++) {
    /* turned by 0.5°, 1°, 10° and 44° (44°: the other axis is nearer, sin 44°) */
    const double deg[] = { 0.5, 1.0, 10.0, 44.0 }, a = deg[k] * G_PI / 180.0;
    double turned[4][2];
    for (int c = 0; c < 4; c++) {
      const double dx = quad[c][0] - centre[0], dy = quad[c][1] - centre[1];
      turned[c][0] = centre[0] + cos (a) * dx - sin (a) * dy;
      turned[c][1] = centre[1] + sin (a) * dx + cos (a) * dy;
    }
    assert_double_near (tp_quad_axis_sweep_px ((const double (*)[2]) turned), side * sin (a),
        1e-9);
  }
  /* one corner moved 3 px: its edges sweep 3 px and 0 px */
  quad[1][1] += 3.0;
  assert_double_near (tp_quad_axis_sweep_px ((const double (*)[2]) quad), 0.0, 0.0);
  quad[2][0] += 5.0;
  quad[3][0] -= 4.0;
  quad[0][1] -= 2.0;
  quad[3][1] += 2.0;   /* edges 0..3 sweep 5, 5, 2 and 4 px */
  assert_double_near (tp_quad_axis_sweep_px ((const double (*)[2]) quad), 2.0, 1e-9);
  quad[2][0] = NAN;
  assert_true (isnan (tp_quad_axis_sweep_px ((const double (*)[2]) quad)));
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_paper_camera),
    cmocka_unit_test (test_small_camera),
    cmocka_unit_test (test_noise),
    cmocka_unit_test (test_reversed_border),
    cmocka_unit_test (test_homography_and_center),
    cmocka_unit_test (test_views_and_borders),
    cmocka_unit_test (test_bad_input),
    cmocka_unit_test (test_u16_low_contrast),
    cmocka_unit_test (test_u16_parity_and_bad_input),
    cmocka_unit_test (test_axis_sweep),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
