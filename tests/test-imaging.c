/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-imaging.c — poses under real imaging (issue 8): over-exposure with clipping, gamma,
 * vignetting, defocus and glare, at the paper's geometry (the H-811 camera's focal length at
 * the home distance, a 1600 × 1600 px crop of its sensor that sees the 2 × 2 tags around the
 * array's (1.85, 1.85) mm), through tp_detector (corner fit with the bloom correction) and the
 * joint SQPnP solve. Every condition is rendered at the same random poses (x, y ±0.3 mm, z ±1 mm,
 * rx, ry ±3°, rz ±10°; four conditions at poses square to the sensor, two of them turned 1°,
 * where the detector fits the frame's clipped edge profile) with 2 DN of
 * noise; each asserts a limit near what was measured (≤ 3×), and that without the bloom
 * correction the error is many times larger where the response is not linear. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#define CROP_PX 1600
#define N_POSES 3

/* One imaging condition and its limits: worst |error| over the poses, µm. */
typedef struct {
  const char *name;
  double exposure, gamma, vignetting, blur_px, glare;
  double max_xy_um, max_z_um;
  double min_uncorrected_z_um;   /* without the bloom correction at least this (0: no claim) */
  gboolean square;      /* FALSE: the random poses; TRUE: poses square to the sensor (rx = ry
                           = 0) turned ±turned_deg about the optical axis (docs/REFINEMENT.md,
                           "Edges along the pixel axes": there the detector fits the frame's
                           clipped edge profile) */
  double turned_deg;
} Condition;

typedef struct {
  TpLut *lut;
  TpCamera cam;
  TpPose poses[N_POSES];
  double square[N_POSES][3];   /* x, y, z of the poses square to the sensor, mm */
} Fixture;

static int
setup (void **state)
{
  Fixture *fx = g_new0 (Fixture, 1);
  GError *error = NULL;
  char *lut_path = tp_test_data_path ("h811.lut");
  GRand *rng = g_rand_new_with_seed (8);

  fx->lut = tp_lut_load (lut_path, &error);
  g_assert_no_error (error);
  g_free (lut_path);
  tp_camera_init_pinhole (&fx->cam, CROP_PX, CROP_PX, TP_H811_FX_PX, TP_H811_FX_PX,
      0.5 * (CROP_PX - 1), 0.5 * (CROP_PX - 1));
  for (int i = 0; i < N_POSES; i++) {
    double v[6];
    for (int k = 0; k < 6; k++)
      v[k] = g_rand_double_range (rng, -1, 1);
    tp_pose_from_xyz_euler_deg (-1.85 + 0.3 * v[0], -1.85 + 0.3 * v[1],
        TP_H811_HOME_DISTANCE_MM + v[2], 3 * v[3], 3 * v[4], 10 * v[5], &fx->poses[i]);
    fx->square[i][0] = -1.85 + 0.3 * v[0];
    fx->square[i][1] = -1.85 + 0.3 * v[1];
    fx->square[i][2] = TP_H811_HOME_DISTANCE_MM + v[2];
  }
  g_rand_free (rng);
  *state = fx;
  return 0;
}

static int
teardown (void **state)
{
  Fixture *fx = *state;
  tp_lut_free (fx->lut);
  g_free (fx);
  return 0;
}

/* Worst |error| in x, y (max of the two) and z over the poses, µm, with (index 1) and
 * without (index 0) the bloom correction, each frame rendered once. */
static void
measure (const Fixture *fx, const Condition *c, double xy_um[2], double z_um[2])
{
  GError *error = NULL;
  TpDetector *det[2];
  TpRenderParams rp;
  TpJointParams jp;
  guint8 *img = g_malloc (CROP_PX * CROP_PX);
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));

  for (int k = 0; k < 2; k++) {
    TpDetectorParams dp;
    tp_detector_params_init (&dp);
    dp.correct_bloom = k == 1;
    det[k] = tp_detector_new (&dp, &error);
    g_assert_no_error (error);
    xy_um[k] = z_um[k] = 0.0;
  }
  tp_joint_params_init (&jp);
  for (int i = 0; i < N_POSES; i++) {
    TpPose truth = fx->poses[i];
    if (c->square)
      tp_pose_from_xyz_euler_deg (fx->square[i][0], fx->square[i][1], fx->square[i][2], 0, 0,
          i % 2 == 0 ? c->turned_deg : -c->turned_deg, &truth);
    tp_render_params_init (&rp);
    rp.exposure = c->exposure;
    rp.gamma = c->gamma;
    rp.vignetting = c->vignetting;
    rp.blur_sigma_px = c->blur_px;
    rp.glare = c->glare;
    rp.noise_sigma = 2.0;
    rp.seed = 100 + i;
    assert_true (tp_render (fx->lut, &fx->cam, &truth, &rp, img, CROP_PX, &error));
    for (int k = 0; k < 2; k++) {
      TpJointPose out;
      assert_true (tp_detector_detect (det[k], img, CROP_PX, CROP_PX, CROP_PX, dets, NULL, &error));
      g_assert_no_error (error);
      if (dets->len < 3)
        fail_msg ("%s, pose %d: %u tags seen, the crop should see 4", c->name, i, dets->len);
      if (!tp_pnp_solve_joint (TP_SOLVER_SQPNP, &fx->cam, fx->lut, &jp,
              (const TpDetection *) dets->data, (int) dets->len, &out, NULL, &error))
        fail_msg ("%s, pose %d: %s", c->name, i, error ? error->message : "no pose");
      for (int a = 0; a < 2; a++)
        xy_um[k] = MAX (xy_um[k], 1e3 * fabs (out.array_in_camera.t[a] - truth.t[a]));
      z_um[k] = MAX (z_um[k], 1e3 * fabs (out.array_in_camera.t[2] - truth.t[2]));
    }
  }
  g_array_unref (dets);
  for (int k = 0; k < 2; k++)
    tp_detector_free (det[k]);
  g_free (img);
}

static void
check (void **state, const Condition *c)
{
  const Fixture *fx = *state;
  double xy_um[2], z_um[2], xy, z, xy0, z0;

  measure (fx, c, xy_um, z_um);
  xy = xy_um[1];
  z = z_um[1];
  xy0 = xy_um[0];
  z0 = z_um[0];
  print_message ("%-15s worst x/y %.4f um, z %.3f um (without the bloom correction %.4f, %.3f um)\n",
      c->name, xy, z, xy0, z0);
  if (xy > c->max_xy_um || z > c->max_z_um)
    fail_msg ("%s: x/y %.4f um (limit %g), z %.3f um (limit %g)", c->name, xy, c->max_xy_um, z,
        c->max_z_um);
  if (z0 < c->min_uncorrected_z_um)
    fail_msg ("%s: without the correction z is off by only %.3f um: the condition does not "
        "test it", c->name, z0);
}

/* Limits: ≤ 3× the measured worst error. */
#define CONDITION_TEST(fn, ...) \
  static void fn (void **state) { static const Condition c = { __VA_ARGS__ }; check (state, &c); }

/* name, exposure, gamma, vignetting, blur px, glare; limits x/y, z µm; least z error without
 * the correction. Measured (worst over the poses, x/y and z µm; z without the correction;
 * 2026-12-25):
 *   ideal            0.021  0.148   (0.34)
 *   exposure x0.5    0.047  0.309   (0.70)
 *   exposure x2      0.013  0.122   (62.4)
 *   exposure x4      0.017  0.126   (118.5)
 *   gamma 0.45       0.028  0.335   (26.4)
 *   gamma 2.2        0.024  0.262   (43.9)
 *   vignetting 40%   0.028  0.346   (0.27)
 *   defocus 2 px     0.027  0.155   (0.38)
 *   defocus 2 px x2  0.016  0.127   (146.9)
 *   glare 10%        0.023  0.172   (1.54)
 *   exposure x8      0.039  0.272   (177.5)
 *   defocus 1.5 x8   0.036  0.461   (325.5)
 *   defocus 0.6 px   0.022  0.144   (0.31)
 *   defocus 4 px     0.039  0.227   (0.54)
 *   x2, square       0.011  0.395   (60.4)   the edge fit alone 0.345 / 7.8
 *   x4, square       0.011  0.227   (119.6)  the edge fit alone 0.288 / 7.4
 *   x2, turned 1°    0.0049 0.045   (62.8)   the edge fit alone 0.021 / 0.274
 *   x4, turned 1°    0.0040 0.112   (119.2)  the edge fit alone 0.026 / 0.243
 * (square and turned: the detector's profile fit, 2026-12-25, fourth session; the edge fit
 * alone is TpDetectorParams.fit_profile off) */
CONDITION_TEST (test_ideal, "ideal", 1, 1, 0, 0.8, 0, 0.05, 0.4, 0)
CONDITION_TEST (test_exposure_half, "exposure x0.5", 0.5, 1, 0, 0.8, 0, 0.1, 0.8, 0)
CONDITION_TEST (test_exposure_2, "exposure x2", 2, 1, 0, 0.8, 0, 0.037, 0.2, 20)
CONDITION_TEST (test_exposure_4, "exposure x4", 4, 1, 0, 0.8, 0, 0.05, 0.37, 40)
CONDITION_TEST (test_gamma_045, "gamma 0.45", 1, 0.45, 0, 0.8, 0, 0.07, 0.9, 9)
CONDITION_TEST (test_gamma_22, "gamma 2.2", 1, 2.2, 0, 0.8, 0, 0.06, 0.75, 15)
CONDITION_TEST (test_vignetting, "vignetting 40%", 1, 1, 0.4, 0.8, 0, 0.06, 0.8, 0)
CONDITION_TEST (test_defocus_2, "defocus 2 px", 1, 1, 0, 2, 0, 0.07, 0.4, 0)
CONDITION_TEST (test_defocus_clipped, "defocus 2 px x2", 2, 1, 0, 2, 0, 0.04, 0.3, 50)
CONDITION_TEST (test_glare, "glare 10%", 1, 1, 0, 0.8, 0.1, 0.06, 0.5, 0)
CONDITION_TEST (test_exposure_8, "exposure x8", 8, 1, 0, 0.8, 0, 0.1, 0.8, 60)
CONDITION_TEST (test_defocus_x8, "defocus 1.5 x8", 8, 1, 0, 1.5, 0, 0.1, 1.3, 60)
CONDITION_TEST (test_defocus_06, "defocus 0.6 px", 1, 1, 0, 0.6, 0, 0.06, 0.4, 0)
CONDITION_TEST (test_defocus_4, "defocus 4 px", 1, 1, 0, 4, 0, 0.1, 0.6, 0)
/* Square to the sensor, and turned 1° about the optical axis: clipped edges along the pixel
 * axes, where the detector fits the frame's clipped edge profile. */
CONDITION_TEST (test_square_x2, "x2, square", 2, 1, 0, 0.8, 0, 0.03, 1.1, 20, TRUE, 0.0)
CONDITION_TEST (test_square_x4, "x4, square", 4, 1, 0, 0.8, 0, 0.03, 0.6, 40, TRUE, 0.0)
CONDITION_TEST (test_square_turned_x2, "x2, turned 1°", 2, 1, 0, 0.8, 0, 0.014, 0.13, 20, TRUE,
    1.0)
CONDITION_TEST (test_square_turned_x4, "x4, turned 1°", 4, 1, 0, 0.8, 0, 0.012, 0.33, 40, TRUE,
    1.0)

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_ideal),
    cmocka_unit_test (test_exposure_half),
    cmocka_unit_test (test_exposure_2),
    cmocka_unit_test (test_exposure_4),
    cmocka_unit_test (test_gamma_045),
    cmocka_unit_test (test_gamma_22),
    cmocka_unit_test (test_vignetting),
    cmocka_unit_test (test_defocus_2),
    cmocka_unit_test (test_defocus_clipped),
    cmocka_unit_test (test_glare),
    cmocka_unit_test (test_exposure_8),
    cmocka_unit_test (test_defocus_x8),
    cmocka_unit_test (test_defocus_06),
    cmocka_unit_test (test_defocus_4),
    cmocka_unit_test (test_square_x2),
    cmocka_unit_test (test_square_x4),
    cmocka_unit_test (test_square_turned_x2),
    cmocka_unit_test (test_square_turned_x4),
  };
  return cmocka_run_group_tests (tests, setup, teardown);
}
