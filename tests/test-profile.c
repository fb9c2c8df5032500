/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-profile.c — the frame's clipped edge profile fitted with the tags' geometry
 * (lib/core/tp-profile.c) on frames of the array square to the sensor, where the corner fit
 * keeps the clipped edges' pixel-phase error (docs/REFINEMENT.md, "Edges along the pixel
 * axes"): the paper's geometry, a 1600² crop (2 × 2 tags), 2 DN of noise, 6 poses, the
 * pixel-grid blur and the optics' (blur_cells 2). Started from the detector's corners, the
 * fit's corners and the joint SQPnP pose from them must be within the limits below (≤ 3× what
 * was measured), and where the frame clips many times nearer the truth than the detector's. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include "tp-profile.h"
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#define CROP_PX 1600
#define N_POSES 6

/* The paper's LUT (owned by the caller) and the crop's pinhole camera. */
static TpLut *
load_crop (TpCamera *cam)
{
  GError *error = NULL;
  char *lut_path = tp_test_data_path ("h811.lut");
  TpLut *lut = tp_lut_load (lut_path, &error);

  g_assert_no_error (error);
  g_free (lut_path);
  tp_camera_init_pinhole (cam, CROP_PX, CROP_PX, TP_H811_FX_PX, TP_H811_FX_PX,
      0.5 * (CROP_PX - 1), 0.5 * (CROP_PX - 1));
  return lut;
}

/* A detector with the defaults but tracking off, @cam's lens and @fit_profile. Owned. */
static TpDetector *
new_detector (const TpCamera *cam, gboolean fit_profile)
{
  GError *error = NULL;
  TpDetectorParams dp;
  TpDetector *det;

  tp_detector_params_init (&dp);
  dp.tracking = FALSE;
  dp.camera = cam;
  dp.fit_profile = fit_profile;
  det = tp_detector_new (&dp, &error);
  g_assert_no_error (error);
  return det;
}

typedef struct {
  double worst_corner_px[2];   /* [0]: the detector's, [1]: the fit's */
  double worst_xy_um[2], worst_z_um[2];
} Result;

/* Renders the 3 head-on poses at @exposure (@blur_cells), fits, and fills @res. */
static void
measure (double exposure, int blur_cells, Result *res)
{
  /* x, y offsets from the crop's centre and z from home, mm; the first three tuned the
   * profile's smoothness, the last three did not */
  static const double off[N_POSES][3] = {
    { 0.1, -0.13, 0.3 }, { 0.37, 0.21, 0.1 }, { -0.52, 0.44, -0.1 },
    { 0.23, 0.05, 0.5 }, { -0.31, -0.27, 0.2 }, { 0.45, -0.4, -0.1 },
  };
  GError *error = NULL;
  TpCamera cam;
  TpLut *lut = load_crop (&cam);
  guint8 *img = g_malloc (CROP_PX * CROP_PX);
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpDetector *det = new_detector (NULL, FALSE);   /* the start: the edge fit's corners */

  memset (res, 0, sizeof *res);
  for (int i = 0; i < N_POSES; i++) {
    TpPose truth;
    TpRenderParams rp;
    TpProfileTag tags[16];
    guint8 modules[16][TP_REFINE_MAX_MODULES];
    TpProfileStats st;
    int n = 0;

    tp_pose_from_xyz_euler_deg (-1.85 + off[i][0], -1.85 + off[i][1],
        TP_H811_HOME_DISTANCE_MM + off[i][2], 0, 0, 0, &truth);
    tp_render_params_init (&rp);
    rp.exposure = exposure;
    rp.noise_sigma = 2.0;
    rp.seed = (i < 3 ? 100 : 197) + i;
    rp.blur_cells = blur_cells;
    assert_true (tp_render (lut, &cam, &truth, &rp, img, CROP_PX, &error));
    assert_true (tp_detector_detect (det, img, CROP_PX, CROP_PX, CROP_PX, dets, NULL, &error));
    assert_true (dets->len == 4 && dets->len <= G_N_ELEMENTS (tags));
    for (guint k = 0; k < dets->len; k++) {
      const TpDetection *d = &g_array_index (dets, TpDetection, k);
      assert_true (d->refined);
      memcpy (tags[n].corners, d->corners, sizeof tags[n].corners);
      assert_true (tp_refine_modules_for ("tag36h11", d->id, modules[n],
              &tags[n].width_at_border));
      tags[n].modules = modules[n];
      n++;
    }
    if (!tp_profile_fit (img, CROP_PX, CROP_PX, CROP_PX, 0, NULL, tags, n, &st, &error))
      fail_msg ("pose %d: %s", i, error->message);
    print_message ("pose %d: %d samples, %d steps, rms %.2f DN\n", i, st.n_samples,
        st.iterations, st.rms_dn);
    for (int v = 0; v < 2; v++) {
      TpJointParams jp;
      TpJointPose out;
      for (int k = 0; k < n; k++) {
        TpDetection *d = &g_array_index (dets, TpDetection, k);
        const TpLutTag *t = tp_lut_find (lut, d->id);
        double want[4][2];
        tp_camera_project (&cam, &truth, &t->corners[0][0], 4, &want[0][0]);
        if (v == 1) {
          memcpy (d->corners, tags[k].corners, sizeof d->corners);
          assert_true (tp_quad_homography ((const double (*)[2]) d->corners, d->H));
          assert_true (tp_quad_center ((const double (*)[2]) d->corners, d->center));
        }
        for (int c = 0; c < 4; c++)
          res->worst_corner_px[v] = MAX (res->worst_corner_px[v],
              hypot (d->corners[c][0] - want[c][0], d->corners[c][1] - want[c][1]));
      }
      tp_joint_params_init (&jp);
      assert_true (tp_pnp_solve_joint (TP_SOLVER_SQPNP, &cam, lut, &jp,
              (const TpDetection *) dets->data, (int) dets->len, &out, NULL, &error));
      for (int a = 0; a < 2; a++)
        res->worst_xy_um[v] = MAX (res->worst_xy_um[v],
            1e3 * fabs (out.array_in_camera.t[a] - truth.t[a]));
      res->worst_z_um[v] = MAX (res->worst_z_um[v],
          1e3 * fabs (out.array_in_camera.t[2] - truth.t[2]));
      print_message ("  pose %d, %s: z %+.3f um\n", i, v ? "the fit" : "the detector",
          1e3 * (out.array_in_camera.t[2] - truth.t[2]));
    }
  }
  tp_detector_free (det);
  g_array_unref (dets);
  g_free (img);
  tp_lut_free (lut);
}

/* @clipped: the detector alone must be many times further off (it is the fit that does it). */
static void
check (const char *name, double exposure, int blur_cells, double max_corner_px,
    double max_xy_um, double max_z_um, gboolean clipped)
{
  Result r;

  measure (exposure, blur_cells, &r);
  print_message ("%s: worst corner %.4f px (detector %.4f), x/y %.4f um (%.4f), z %.3f um "
      "(%.3f)\n", name, r.worst_corner_px[1], r.worst_corner_px[0], r.worst_xy_um[1],
      r.worst_xy_um[0], r.worst_z_um[1], r.worst_z_um[0]);
  if (r.worst_corner_px[1] > max_corner_px || r.worst_xy_um[1] > max_xy_um
      || r.worst_z_um[1] > max_z_um)
    fail_msg ("%s: corner %.4f px (limit %g), x/y %.4f um (limit %g), z %.3f um (limit %g)",
        name, r.worst_corner_px[1], max_corner_px, r.worst_xy_um[1], max_xy_um,
        r.worst_z_um[1], max_z_um);
  if (clipped)
    assert_true (r.worst_z_um[0] > 4.0 * r.worst_z_um[1]);
}

/* Limits ≤ 3× the measured worst over the 6 poses (corner px, x/y µm, z µm; the detector's in
 * brackets), 2026-12-25, the curvature weight 5:
 *   x2               0.018  0.024  0.22   (0.21  0.46  9.5)
 *   x4               0.045  0.056  0.30   (0.15  0.32  8.1)
 *   x2, optics blur  0.011  0.013  0.15   (0.10  0.23  5.5)
 *   x4, optics blur  0.039  0.080  0.21   (0.16  0.33  5.0)
 *   x1               0.042  0.054  0.26   (0.013 0.014 0.17)  no clipping: the fit is not for it
 * With the weight 10: 0.013 0.017 0.22, 0.037 0.051 0.44, 0.009 0.010 0.14, 0.039 0.079 0.19,
 * 0.027 0.031 0.23; 5 lowers the bias it puts on z (test-imaging's x2 square 0.53 → 0.40 µm;
 * without noise, its worst pose −0.32 → −0.14 µm) at some cost in x/y noise. */
#define PROFILE_TEST(fn, ...) static void fn (void **state) { check (__VA_ARGS__); }

/* name, exposure, blur cells; limits: corner px, x/y µm, z µm; whether the frame clips */
PROFILE_TEST (test_exposure_2, "x2", 2.0, 1, 0.04, 0.05, 0.6, TRUE)
PROFILE_TEST (test_exposure_4, "x4", 4.0, 1, 0.1, 0.15, 0.85, TRUE)
PROFILE_TEST (test_optics_2, "x2, optics blur", 2.0, 2, 0.027, 0.03, 0.4, TRUE)
PROFILE_TEST (test_optics_4, "x4, optics blur", 4.0, 2, 0.1, 0.2, 0.5, TRUE)
PROFILE_TEST (test_unclipped, "x1", 1.0, 1, 0.08, 0.09, 0.6, FALSE)

/* Renders the 3 head-on poses below at @exposure, turned @rz_deg about the axis, with noise
 * seeds @seed + i, into 8-bit frames (@bits 0) or 16-bit ones of @bits, through @det, whose
 * profile fit must have run when @fitted; the joint SQPnP pose's worst x/y and z errors (µm)
 * into @worst_xy_um and @worst_z_um. */
static void
run_poses (TpDetector *det, const TpCamera *cam, const TpLut *lut, double exposure,
    double rz_deg, int bits, guint32 seed, gboolean fitted, double *worst_xy_um,
    double *worst_z_um)
{
  static const double off[3][3] = { { 0.1, -0.13, 0.3 }, { 0.23, 0.05, 0.5 }, { -0.31, -0.27, 0.2 } };
  GError *error = NULL;
  guint16 *img = g_malloc (sizeof (guint16) * CROP_PX * CROP_PX);   /* or 8-bit pixels */
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));

  *worst_xy_um = *worst_z_um = 0.0;
  for (int i = 0; i < 3; i++) {
    TpPose truth;
    TpRenderParams rp;
    TpDetectorStats st;
    TpJointParams jp;
    TpJointPose out;
    tp_pose_from_xyz_euler_deg (-1.85 + off[i][0], -1.85 + off[i][1],
        TP_H811_HOME_DISTANCE_MM + off[i][2], 0, 0, rz_deg, &truth);
    tp_render_params_init (&rp);
    rp.exposure = exposure;
    rp.noise_sigma = 2.0;
    rp.seed = seed + i;
    if (bits == 0) {
      assert_true (tp_render (lut, cam, &truth, &rp, (guint8 *) img, CROP_PX, &error));
      assert_true (tp_detector_detect (det, (const guint8 *) img, CROP_PX, CROP_PX, CROP_PX,
              dets, NULL, &error));
    } else {
      assert_true (tp_render_u16 (lut, cam, &truth, &rp, bits, img, 2 * CROP_PX, &error));
      assert_true (tp_detector_detect_u16 (det, img, CROP_PX, CROP_PX, 2 * CROP_PX, bits, dets,
              NULL, &error));
    }
    assert_int_equal (dets->len, 4);
    tp_detector_get_stats (det, &st);
    assert_int_equal (st.profile_fitted, fitted);
    tp_joint_params_init (&jp);
    assert_true (tp_pnp_solve_joint (TP_SOLVER_SQPNP, cam, lut, &jp,
            (const TpDetection *) dets->data, (int) dets->len, &out, NULL, &error));
    for (int a = 0; a < 2; a++)
      *worst_xy_um = MAX (*worst_xy_um, 1e3 * fabs (out.array_in_camera.t[a] - truth.t[a]));
    *worst_z_um = MAX (*worst_z_um, 1e3 * fabs (out.array_in_camera.t[2] - truth.t[2]));
  }
  g_array_unref (dets);
  g_free (img);
}

/* Through the detector (TpDetectorParams.fit_profile, the default): the fit runs on clipped
 * frames whose tag edges cross fewer than 16 px of rows or columns (0° and 1°; 3°: 23.6 px)
 * and gives its corners to the joint solve; it does not run where nothing clips. */
static void
test_through_detector (void **state)
{
  /* limits ≤ 3× the worst measured, x/y and z µm (2026-12-25: 0.030 / 0.145, 0.0063 / 0.049,
   * 0.0060 / 0.086, 0.0085 / 0.094) */
  static const struct { double exposure, rz; gboolean fits; double max_xy, max_z; } cases[] = {
    { 2.0, 0.0, TRUE, 0.075, 0.4 }, { 1.0, 0.0, FALSE, 0.016, 0.15 },
    { 2.0, 1.0, TRUE, 0.015, 0.25 }, { 2.0, 3.0, FALSE, 0.021, 0.27 },
  };
  TpDetectorParams dp;
  TpCamera cam;
  TpLut *lut = load_crop (&cam);

  tp_detector_params_init (&dp);
  assert_true (dp.fit_profile);   /* the default */
  for (guint c = 0; c < G_N_ELEMENTS (cases); c++) {
    TpDetector *det = new_detector (NULL, TRUE);
    double worst_xy, worst_z;
    run_poses (det, &cam, lut, cases[c].exposure, cases[c].rz, 0, 300, cases[c].fits, &worst_xy,
        &worst_z);
    print_message ("exposure x%g, rz %g°: fitted %d, worst x/y %.4f um, z %.3f um\n",
        cases[c].exposure, cases[c].rz, cases[c].fits, worst_xy, worst_z);
    if (worst_xy > cases[c].max_xy || worst_z > cases[c].max_z)
      fail_msg ("x%g, rz %g°: x/y %.4f um (limit %g), z %.3f um (limit %g)", cases[c].exposure,
          cases[c].rz, worst_xy, cases[c].max_xy, worst_z, cases[c].max_z);
    tp_detector_free (det);
  }
  tp_lut_free (lut);
}

/* One small tag square to the sensor (tests/test-element-apriltagdetect.c's frame: a 20 mm tag
 * at 100 mm, 15.0 px modules, so each axis's boundaries sit at two sub-pixel phases) at ×2,
 * without noise and with 2 DN. The start profile binned from such pixels was a staircase; its
 * curvature penalty drove the first step and threw the corners 1e11 px away on 4 of 6
 * noise-free poses, and the fit said it converged. Measured worst of 3 poses, 2026-12-25:
 * 0.0041 px without noise, 0.0150 px with (the edge fit alone 0.074). */
static void
test_one_tag (void **state)
{
  const double noise[2] = { 0.0, 2.0 }, limit_px[2] = { 0.012, 0.035 };
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 20.0, 2.0, 42, &error);
  TpCamera cam;
  guint8 *img = g_malloc (320 * 240);
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpDetector *det = new_detector (NULL, FALSE);   /* the start: the edge fit's corners */

  g_assert_no_error (error);
  tp_camera_init_pinhole (&cam, 320, 240, 600, 600, 159.5, 119.5);
  for (int v = 0; v < 2; v++) {
    double worst = 0.0, worst_start = 0.0;
    for (int i = 0; i < 3; i++) {
      TpPose truth;
      TpRenderParams rp;
      TpProfileTag tag;
      TpProfileStats st;
      guint8 modules[TP_REFINE_MAX_MODULES];
      const TpDetection *d;
      double want[4][2];
      tp_pose_from_xyz_euler_deg (0.5 + 0.01 * i, -0.3 + 0.007 * i, 100, 0, 0, 0, &truth);
      tp_render_params_init (&rp);
      rp.exposure = 2.0;
      rp.noise_sigma = noise[v];
      rp.seed = 10 + i;
      assert_true (tp_render (lut, &cam, &truth, &rp, img, 320, &error));
      assert_true (tp_detector_detect (det, img, 320, 240, 320, dets, NULL, &error));
      assert_int_equal (dets->len, 1);
      d = &g_array_index (dets, TpDetection, 0);
      memcpy (tag.corners, d->corners, sizeof tag.corners);
      assert_true (tp_refine_modules_for ("tag36h11", d->id, modules, &tag.width_at_border));
      tag.modules = modules;
      if (!tp_profile_fit (img, 320, 240, 320, 0, NULL, &tag, 1, &st, &error))
        fail_msg ("noise %g, pose %d: %s", noise[v], i, error->message);
      /* the boundaries' phases leave most of the pixel unseen */
      assert_true (st.phase_gap_px >= 0.5);
      tp_camera_project (&cam, &truth, &tp_lut_find (lut, d->id)->corners[0][0], 4, &want[0][0]);
      for (int c = 0; c < 4; c++) {
        worst = MAX (worst, hypot (tag.corners[c][0] - want[c][0], tag.corners[c][1] - want[c][1]));
        worst_start = MAX (worst_start, hypot (d->corners[c][0] - want[c][0],
                d->corners[c][1] - want[c][1]));
      }
    }
    print_message ("one tag, noise %g DN: worst corner %.4f px (the edge fit %.4f)\n", noise[v],
        worst, worst_start);
    if (worst > limit_px[v])
      fail_msg ("noise %g DN: corner %.4f px (limit %g)", noise[v], worst, limit_px[v]);
  }
  tp_detector_free (det);
  g_array_unref (dets);
  g_free (img);
  tp_lut_free (lut);
}

/* A drawn tag: pixels black or white by which module their centre falls in, 15.37 px modules,
 * as tagpose-arraydoc's and OpenCV's drawings are. Its edges are steps: the profile has no
 * width to fit, the cost is flat along the geometry, and the fit wanders (here 0.62 px; on
 * tagpose-arraydoc's H-811 drawing it moved corners 0.41 px with a 27 DN residual before the
 * fit checked its residual against 5 % of the edges' contrast: tests/test-arraydoc.c). The
 * detector must keep the edge fit's corners, exactly those it gives with fit_profile off. */
static void
test_drawn_tag (void **state)
{
  const int size = 200;
  const double module_px = 15.37, origin = 38.6;   /* the black border's outer edge, px */
  GError *error = NULL;
  guint8 modules[TP_REFINE_MAX_MODULES], *img = g_malloc (size * size);
  GArray *dets[2] = { g_array_new (FALSE, FALSE, sizeof (TpDetection)),
    g_array_new (FALSE, FALSE, sizeof (TpDetection)) };
  int w;

  assert_true (tp_refine_modules_for ("tag36h11", 42, modules, &w));
  for (int y = 0; y < size; y++)
    for (int x = 0; x < size; x++) {
      const int mx = (int) floor ((x + 0.5 - origin) / module_px);
      const int my = (int) floor ((y + 0.5 - origin) / module_px);
      const gboolean inside = mx >= 0 && my >= 0 && mx < w && my < w;
      img[y * size + x] = !inside || modules[my * w + mx] ? 255 : 0;
    }
  for (int v = 0; v < 2; v++) {
    TpDetector *det = new_detector (NULL, v == 1);
    TpDetectorStats st;
    assert_true (tp_detector_detect (det, img, size, size, size, dets[v], NULL, &error));
    assert_int_equal (dets[v]->len, 1);
    tp_detector_get_stats (det, &st);
    assert_false (st.profile_fitted);
    tp_detector_free (det);
  }
  {
    const TpDetection *off = &g_array_index (dets[0], TpDetection, 0);
    const TpDetection *on = &g_array_index (dets[1], TpDetection, 0);
    /* over-exposed by the warning's measure (its white is at 255), square to the sensor: the
     * detector tried the fit */
    assert_true (on->saturated_fraction > TP_DETECT_OVEREXPOSED_FRACTION);
    assert_true (tp_quad_axis_sweep_px (on->corners) < 1.0);
    assert_memory_equal (on->corners, off->corners, sizeof on->corners);
  }
  g_array_unref (dets[0]);
  g_array_unref (dets[1]);
  g_free (img);
}

/* Through the detector with the fit and without it (the edge fit alone), ×2 square to the
 * sensor, 3 poses, the crop's camera @cam (its lens, if any, given to the detector), 8-bit
 * frames (@bits 0) or 16-bit ones of @bits: the fit must run, be within @max_xy_um and
 * @max_z_um, and many times nearer the truth in z than the edge fit. */
static void
check_against_edge_fit (const char *name, const TpCamera *cam, const TpLut *lut, int bits,
    guint32 seed, double max_xy_um, double max_z_um)
{
  double worst_xy[2], worst_z[2];

  for (int v = 0; v < 2; v++) {
    TpDetector *det = new_detector (cam, v == 1);
    run_poses (det, cam, lut, 2.0, 0.0, bits, seed, v == 1, &worst_xy[v], &worst_z[v]);
    tp_detector_free (det);
  }
  print_message ("%s: worst x/y %.4f um, z %.3f um (the edge fit alone %.4f, %.3f um)\n", name,
      worst_xy[1], worst_z[1], worst_xy[0], worst_z[0]);
  if (worst_xy[1] > max_xy_um || worst_z[1] > max_z_um)
    fail_msg ("%s: x/y %.4f um (limit %g), z %.3f um (limit %g)", name, worst_xy[1], max_xy_um,
        worst_z[1], max_z_um);
  assert_true (worst_z[0] > 4.0 * worst_z[1]);
}

/* The lens: a crop whose camera has strong radial and some tangential distortion (k1 −5, p1
 * 0.001: a tag's edges bow by ~0.2 px, its corners move by ~3 px), given to the detector: the
 * boundaries are straight in ideal pixels, the profile is in image pixels. Measured,
 * 2026-12-25: x/y 0.0024 µm, z 0.090 µm (the edge fit alone 0.18, 4.3 µm); with the lens left
 * out of the fit, the fit is refused. */
static void
test_lens (void **state)
{
  TpCamera cam;
  TpLut *lut = load_crop (&cam);

  cam.n_dist = 5;
  cam.dist[0] = -5.0;
  cam.dist[2] = 0.001;
  check_against_edge_fit ("lens", &cam, lut, 0, 400, 0.007, 0.27);
  tp_lut_free (lut);
}

/* 12-bit frames (tp_detector_detect_u16): the fit reads the 16-bit pixels. Measured,
 * 2026-12-25: x/y 0.021 µm, z 0.096 µm (the edge fit alone 0.39, 9.4 µm). */
static void
test_u16 (void **state)
{
  TpCamera cam;
  TpLut *lut = load_crop (&cam);

  check_against_edge_fit ("12-bit", &cam, lut, 12, 500, 0.06, 0.28);
  tp_lut_free (lut);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_exposure_2),
    cmocka_unit_test (test_exposure_4),
    cmocka_unit_test (test_optics_2),
    cmocka_unit_test (test_optics_4),
    cmocka_unit_test (test_unclipped),
    cmocka_unit_test (test_through_detector),
    cmocka_unit_test (test_one_tag),
    cmocka_unit_test (test_drawn_tag),
    cmocka_unit_test (test_lens),
    cmocka_unit_test (test_u16),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
