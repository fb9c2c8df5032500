/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-fusion.c — MAD outlier rejection, weighted pose mean, rotation mean, moving average. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tp-fusion.h>

#define SIGMA_MM 1e-3    /* per-tag translation noise, mm */
#define SIGMA_RAD 2e-5   /* per-tag rotation noise per axis, rad */

static double
gauss (GRand *rng)
{
  double u = 1.0 - g_rand_double (rng), v = g_rand_double (rng);
  return sqrt (-2.0 * log (u)) * cos (2.0 * G_PI * v);
}

/* @truth moved by Gaussian noise: translation σ @st, rotation vector σ @sr per axis. */
static void
noisy_pose (GRand *rng, const TpPose *truth, double st, double sr, TpPose *out)
{
  double r[3] = { sr * gauss (rng), sr * gauss (rng), sr * gauss (rng) };
  TpPose d;
  tp_pose_identity (&d);
  tp_rot_from_rvec (r, d.R);
  tp_pose_compose (truth, &d, out);
  for (int k = 0; k < 3; k++)
    out->t[k] = truth->t[k] + st * gauss (rng);
}

static void
tag_at (TpTagPose *tp, int id, const TpPose *array_in_camera)
{
  memset (tp, 0, sizeof *tp);
  tp->tag_id = id;
  tp->array_in_camera = *array_in_camera;
  tp->tag_in_camera = *array_in_camera;
  tp->rms_px = 0.05 + 0.01 * id;
  tp->weight = 1.0;
}

/* Rotation by @angle about @axis (need not be unit). */
static void
rot_axis_angle (double ax, double ay, double az, double angle, double R[9])
{
  double n = sqrt (ax * ax + ay * ay + az * az);
  double r[3] = { ax / n * angle, ay / n * angle, az / n * angle };
  tp_rot_from_rvec (r, R);
}

static double
trans_error (const TpPose *a, const TpPose *b)
{
  double d2 = 0.0;
  for (int k = 0; k < 3; k++)
    d2 += (a->t[k] - b->t[k]) * (a->t[k] - b->t[k]);
  return sqrt (d2);
}

static void
test_params_defaults (void **state)
{
  TpFusionParams p;
  memset (&p, 0x55, sizeof p);
  tp_fusion_params_init (&p);
  assert_true (p.mad_threshold == 3.0 && p.mad_floor_mm == 1e-4 && p.mad_floor_rad == 1e-6);
  assert_int_equal (p.weighting, TP_WEIGHT_NONE);
  assert_true (p.center_m == -0.4 && p.center_wmax == 1.0 && p.cx == 0.0 && p.cy == 0.0);
  assert_int_equal (p.min_tags, 1);
}

/* 9 noisy tags, tag 2 off by 0.05 mm in y, tag 6 tilted by 1 mrad: both are rejected in every
 * trial, good tags at the rate expected of the MAD, and the fused pose is within the noise of
 * the truth. */
static void
test_gross_outliers_rejected (void **state)
{
  GRand *rng = g_rand_new_with_seed (21);
  TpFusionParams params;
  TpPose truth;
  int false_rejections = 0, trials = 200;

  tp_fusion_params_init (&params);
  tp_pose_from_xyz_euler_deg (3.0, -4.0, 48.0, 4.0, -6.0, 15.0, &truth);
  for (int trial = 0; trial < trials; trial++) {
    TpTagPose tags[9];
    gboolean inlier[9];
    TpFusedPose fused;
    for (int i = 0; i < 9; i++) {
      TpPose p;
      noisy_pose (rng, &truth, SIGMA_MM, SIGMA_RAD, &p);
      if (i == 2)
        p.t[1] += 0.05;
      if (i == 6) {
        double Rt[9];
        TpPose tilt;
        tp_pose_identity (&tilt);
        rot_axis_angle (1, 1, 0, 1e-3, Rt);
        memcpy (tilt.R, Rt, sizeof Rt);
        tp_pose_compose (&p, &tilt, &p);
      }
      tag_at (&tags[i], i, &p);
    }
    tp_fuse (&params, tags, 9, &fused, inlier);
    assert_true (fused.valid);
    assert_false (inlier[2]);
    assert_false (inlier[6]);
    for (int i = 0; i < 9; i++)
      false_rejections += i != 2 && i != 6 && !inlier[i];
    assert_int_equal (fused.n_used + fused.n_rejected, 9);
    {
      int used = 0;
      double rms = 0.0;
      for (int i = 0; i < 9; i++)
        if (inlier[i]) {
          used++;
          rms += tags[i].rms_px;
        }
      assert_int_equal (fused.n_used, used);
      assert_true (fabs (fused.rms_px - rms / used) < 1e-15);
      /* 5σ of the mean of `used` tags (3-D translation: σ·√3) */
      assert_true (trans_error (&fused.array_in_camera, &truth) < 5 * SIGMA_MM * sqrt (3.0 / used));
      assert_true (tp_rot_angle_between (fused.array_in_camera.R, truth.R)
          < 5 * SIGMA_RAD * sqrt (3.0 / used));
    }
  }
  /* The MAD of few samples underestimates σ: a 3-scaled-MAD cut on 9 Gaussian samples rejects
   * ~3.6 % per component (simulated), ~18 % of good tags over six components. */
  assert_true (false_rejections < trials * 7 * 0.22);
  g_rand_free (rng);
}

/* 4 consistent tags and 3 wild ones (43 %): the reference rotation must come from the 4. */
static void
test_outlier_minority_in_rotation (void **state)
{
  GRand *rng = g_rand_new_with_seed (22);
  TpFusionParams params;
  TpPose truth;
  TpTagPose tags[7];
  gboolean inlier[7];
  TpFusedPose fused;

  tp_fusion_params_init (&params);
  tp_pose_from_xyz_euler_deg (0.0, 0.0, 50.0, 170.0, 0.0, -30.0, &truth);
  for (int i = 0; i < 7; i++) {
    TpPose p;
    noisy_pose (rng, &truth, SIGMA_MM, SIGMA_RAD, &p);
    if (i >= 4) {
      /* flipped solutions and a wrong tag: large rotations, same translation */
      double R[9];
      TpPose d;
      tp_pose_identity (&d);
      rot_axis_angle (i == 4, i == 5, 1.0, 0.2 * i, R);
      memcpy (d.R, R, sizeof R);
      tp_pose_compose (&p, &d, &p);
    }
    tag_at (&tags[i], i, &p);
  }
  tp_fuse (&params, tags, 7, &fused, inlier);
  for (int i = 0; i < 7; i++)
    assert_int_equal (inlier[i], i < 4);
  assert_true (fused.valid && fused.n_used == 4 && fused.n_rejected == 3);
  assert_true (tp_rot_angle_between (fused.array_in_camera.R, truth.R) < 5 * SIGMA_RAD);
  g_rand_free (rng);
}

static void
test_threshold_zero_disables (void **state)
{
  TpFusionParams params;
  TpTagPose tags[5];
  gboolean inlier[5];
  TpFusedPose fused;
  TpPose p;

  tp_fusion_params_init (&params);
  params.mad_threshold = 0.0;
  for (int i = 0; i < 5; i++) {
    tp_pose_from_xyz_euler_deg (i == 4 ? 10.0 : 0.0, 0, 40, 0, 0, 0, &p);
    tag_at (&tags[i], i, &p);
  }
  tp_fuse (&params, tags, 5, &fused, inlier);
  assert_true (fused.valid && fused.n_used == 5 && fused.n_rejected == 0);
  for (int i = 0; i < 5; i++)
    assert_true (inlier[i]);
  assert_true (fabs (fused.array_in_camera.t[0] - 2.0) < 1e-15);
  /* with the default threshold the 10 mm tag goes */
  tp_fusion_params_init (&params);
  tp_fuse (&params, tags, 5, &fused, inlier);
  assert_true (fused.n_used == 4 && !inlier[4]);
  assert_true (fabs (fused.array_in_camera.t[0]) < 1e-15);
}

static void
test_mad_floor (void **state)
{
  /* noise-free tags: the MAD is 0, so the floor (1e-4 mm · 3) decides */
  TpFusionParams params;
  TpTagPose tags[5];
  gboolean inlier[5];
  TpFusedPose fused;
  double offsets[] = { 2.9e-4, 3.1e-4 };

  tp_fusion_params_init (&params);
  for (unsigned o = 0; o < G_N_ELEMENTS (offsets); o++) {
    for (int i = 0; i < 5; i++) {
      TpPose p;
      tp_pose_from_xyz_euler_deg (1.0, 2.0, i == 0 ? 40.0 + offsets[o] : 40.0, 1, 2, 3, &p);
      tag_at (&tags[i], i, &p);
    }
    tp_fuse (&params, tags, 5, &fused, inlier);
    assert_int_equal (inlier[0], offsets[o] < 3e-4);
    for (int i = 1; i < 5; i++)
      assert_true (inlier[i]);
  }
  /* the same for rotations with the 1e-6 rad floor */
  for (unsigned o = 0; o < 2; o++) {
    for (int i = 0; i < 5; i++) {
      TpPose p;
      double R[9];
      tp_pose_from_xyz_euler_deg (1.0, 2.0, 40.0, 1, 2, 3, &p);
      if (i == 0) {
        TpPose d;
        tp_pose_identity (&d);
        rot_axis_angle (0, 1, 0, o == 0 ? 2.9e-6 : 3.1e-6, R);
        memcpy (d.R, R, sizeof R);
        tp_pose_compose (&p, &d, &p);
      }
      tag_at (&tags[i], i, &p);
    }
    tp_fuse (&params, tags, 5, &fused, inlier);
    assert_int_equal (inlier[0], o == 0);
  }
}

static void
test_two_tags_never_rejected (void **state)
{
  TpFusionParams params;
  TpTagPose tags[2];
  gboolean inlier[2];
  TpFusedPose fused;
  TpPose p;

  tp_fusion_params_init (&params);
  params.mad_threshold = 0.1;   /* even a tiny threshold cannot pick one of two */
  tp_pose_from_xyz_euler_deg (0, 0, 40, 0, 0, 0, &p);
  tag_at (&tags[0], 0, &p);
  tp_pose_from_xyz_euler_deg (5, 0, 40, 0, 0, 20, &p);
  tag_at (&tags[1], 1, &p);
  tp_fuse (&params, tags, 2, &fused, inlier);
  assert_true (fused.valid && fused.n_used == 2 && inlier[0] && inlier[1]);
  assert_true (fabs (fused.array_in_camera.t[0] - 2.5) < 1e-15);
  {
    double e[3];
    tp_pose_to_xyz_euler_deg (&fused.array_in_camera, NULL, e);
    assert_true (fabs (e[2] - 10.0) < 1e-12);
  }
}

static void
test_weights_lut (void **state)
{
  TpFusionParams params;
  TpTagPose tags[2];
  TpFusedPose fused;
  TpPose p;
  double R[9], want;

  tp_fusion_params_init (&params);
  params.weighting = TP_WEIGHT_LUT;
  tp_pose_from_xyz_euler_deg (0, 0, 40, 0, 0, 0, &p);
  tag_at (&tags[0], 0, &p);
  tags[0].weight = 3.0;
  tp_pose_identity (&p);
  p.t[0] = 1.0;
  p.t[2] = 40.0;
  rot_axis_angle (0, 0, 1, 0.1, p.R);
  tag_at (&tags[1], 1, &p);
  tags[1].weight = 1.0;
  tp_fuse (&params, tags, 2, &fused, NULL);
  assert_true (fabs (fused.array_in_camera.t[0] - 0.25) < 1e-15);
  /* chordal mean of rotations about one axis: the angle of Σ w (cos θ, sin θ) */
  want = atan2 (0.25 * sin (0.1), 0.75 + 0.25 * cos (0.1));
  rot_axis_angle (0, 0, 1, want, R);
  assert_true (tp_rot_angle_between (fused.array_in_camera.R, R) < 1e-15);
  assert_true (fabs (want - 0.025) < 1e-4);
  /* weight 0 is floored at 1e-3: the tag still counts, barely */
  tags[1].weight = 0.0;
  tp_fuse (&params, tags, 2, &fused, NULL);
  assert_true (fabs (fused.array_in_camera.t[0] - 1e-3 / 3.001) < 1e-15);
  /* TP_WEIGHT_NONE ignores the LUT weights */
  params.weighting = TP_WEIGHT_NONE;
  tp_fuse (&params, tags, 2, &fused, NULL);
  assert_true (fabs (fused.array_in_camera.t[0] - 0.5) < 1e-15);
}

static void
test_weights_center (void **state)
{
  TpFusionParams params;
  TpTagPose tags[3];
  TpFusedPose fused;
  TpPose p;

  tp_fusion_params_init (&params);
  params.weighting = TP_WEIGHT_CENTER;
  params.mad_threshold = 0.0;
  params.cx = 1224.0;
  params.cy = 1024.0;
  /* at the centre w = w_max = 1; at (2cx, 2cy) w = -0.4·2 + 1 = 0.2; at (5cx, cy) w = -5.4 -> 1e-3 */
  tp_pose_from_xyz_euler_deg (0, 0, 40, 0, 0, 0, &p);
  tag_at (&tags[0], 0, &p);
  tags[0].center_px[0] = 1224.0;
  tags[0].center_px[1] = 1024.0;
  p.t[0] = 1.0;
  tag_at (&tags[1], 1, &p);
  tags[1].center_px[0] = 2448.0;
  tags[1].center_px[1] = 2048.0;
  p.t[0] = 100.0;
  tag_at (&tags[2], 2, &p);
  tags[2].center_px[0] = 5 * 1224.0;
  tags[2].center_px[1] = 1024.0;
  tp_fuse (&params, tags, 3, &fused, NULL);
  assert_true (fabs (fused.array_in_camera.t[0] - (0.2 * 1.0 + 1e-3 * 100.0) / 1.201) < 1e-14);
  /* no optical centre: equal weights */
  params.cx = 0.0;
  tp_fuse (&params, tags, 3, &fused, NULL);
  assert_true (fabs (fused.array_in_camera.t[0] - 101.0 / 3.0) < 1e-13);
}

/* Four tags a few micrometres apart at centres 0.3-1.2 optical-centre radii away (d² >= 0.09),
 * fused with @params. */
static void
fuse_four (const TpFusionParams *params, TpFusedPose *fused)
{
  static const double um[4][3] = { {1, -2, 3}, {-2, 1, -1}, {3, 2, 0}, {0, -1, 2} };
  static const double centre[4][2] = { {1.3, 1}, {1, 0.5}, {2.2, 1}, {0.4, 1.4} };
  TpTagPose tags[4];
  TpPose p;

  for (int i = 0; i < 4; i++) {
    tp_pose_from_xyz_euler_deg (0.5 + um[i][0] * 1e-3, -0.3 + um[i][1] * 1e-3,
        73.173 + um[i][2] * 1e-3, 0.2 * i, -0.1, 1.0, &p);
    tag_at (&tags[i], i, &p);
    tags[i].center_px[0] = centre[i][0] * params->cx;
    tags[i].center_px[1] = centre[i][1] * params->cy;
    tags[i].weight = params->weighting == TP_WEIGHT_LUT ? (i + 1) * params->center_wmax : 1.0;
  }
  tp_fuse (params, tags, 4, fused, NULL);
}

/* Issue 10.5: extreme weights (center-m = 1e308, LUT weights of 1e308) overflowed the weighted
 * sums to a valid pose with z = inf. Only the weights' ratios matter: the pose must be finite
 * and equal (1e-9 mm, 1e-12 rad) to one with moderate weights of the same ratios. */
static void
test_extreme_weights (void **state)
{
  TpFusionParams params;
  TpFusedPose want, got;
  /* {m, w_max} pairs giving the same ratios: m·d² alone (w_max 0), and all floored at 1e-3
   * (every d² >= 0.09, so m <= -1e6 leaves only the floor). */
  const double cases[][4] = {
    { 1.0, 0.0, 1e308, 0.0 },
    { 1.0, 0.0, G_MAXDOUBLE, 0.0 },
    { -1e6, 1.0, -1e308, 1.0 },
    { -1e6, 1.0, -G_MAXDOUBLE, 1e6 },
  };

  tp_fusion_params_init (&params);
  params.mad_threshold = 0.0;
  params.cx = 1224.0;
  params.cy = 1024.0;
  params.weighting = TP_WEIGHT_CENTER;
  for (guint c = 0; c < G_N_ELEMENTS (cases); c++) {
    params.center_m = cases[c][0];
    params.center_wmax = cases[c][1];
    fuse_four (&params, &want);
    params.center_m = cases[c][2];
    params.center_wmax = cases[c][3];
    fuse_four (&params, &got);
    assert_true (want.valid && got.valid);
    for (int k = 0; k < 3; k++) {
      assert_true (isfinite (got.array_in_camera.t[k]));
      assert_double_near (got.array_in_camera.t[k], want.array_in_camera.t[k], 1e-9);
    }
    assert_true (tp_rot_angle_between (got.array_in_camera.R, want.array_in_camera.R) < 1e-12);
  }
  /* The floored case is the plain mean. */
  params.weighting = TP_WEIGHT_NONE;
  fuse_four (&params, &want);
  for (int k = 0; k < 3; k++)
    assert_double_near (got.array_in_camera.t[k], want.array_in_camera.t[k], 1e-12);

  /* LUT weights 1, 2, 3, 4 against 4e307 times as much (finite, their sum overflows). */
  params.weighting = TP_WEIGHT_LUT;
  params.center_wmax = 1.0;
  fuse_four (&params, &want);
  params.center_wmax = 4e307;
  fuse_four (&params, &got);
  assert_true (got.valid);
  for (int k = 0; k < 3; k++)
    assert_double_near (got.array_in_camera.t[k], want.array_in_camera.t[k], 1e-9);
  assert_true (tp_rot_angle_between (got.array_in_camera.R, want.array_in_camera.R) < 1e-12);
}

/* A tag pose with a NaN or infinite entry is an outlier, never part of the mean; a fused pose
 * that is not finite is never valid. */
static void
test_non_finite_poses (void **state)
{
  TpFusionParams params;
  TpTagPose tags[5];
  TpFusedPose fused;
  gboolean inlier[5];
  TpPose p;

  tp_fusion_params_init (&params);
  tp_pose_from_xyz_euler_deg (1, 2, 40, 0, 0, 0, &p);
  for (int i = 0; i < 5; i++)
    tag_at (&tags[i], i, &p);
  tags[1].array_in_camera.t[2] = INFINITY;
  tags[3].array_in_camera.R[4] = NAN;
  for (int mad = 0; mad < 2; mad++) {
    params.mad_threshold = mad ? 3.0 : 0.0;
    tp_fuse (&params, tags, 5, &fused, inlier);
    assert_true (fused.valid);
    assert_int_equal (fused.n_used, 3);
    assert_int_equal (fused.n_rejected, 2);
    for (int i = 0; i < 5; i++)
      assert_int_equal (inlier[i], i != 1 && i != 3);
    assert_double_near (fused.array_in_camera.t[2], 40.0, 1e-12);
  }
  /* Only non-finite poses: no pose. */
  tp_fuse (&params, tags + 1, 1, &fused, inlier);
  assert_false (fused.valid);
  assert_false (inlier[0]);
  for (int k = 0; k < 3; k++)
    assert_true (isfinite (fused.array_in_camera.t[k]));
}

static void
test_min_tags_and_empty (void **state)
{
  TpFusionParams params;
  TpTagPose tags[3];
  TpFusedPose fused;
  TpPose p, id;

  tp_pose_identity (&id);
  tp_fusion_params_init (&params);
  tp_fuse (&params, tags, 0, &fused, NULL);
  assert_false (fused.valid);
  assert_true (fused.n_used == 0 && fused.n_rejected == 0 && isnan (fused.rms_px));
  assert_memory_equal (&fused.array_in_camera, &id, sizeof id);

  tp_pose_from_xyz_euler_deg (1, 2, 40, 0, 0, 0, &p);
  for (int i = 0; i < 3; i++)
    tag_at (&tags[i], i, &p);
  params.min_tags = 4;
  tp_fuse (&params, tags, 3, &fused, NULL);
  assert_false (fused.valid);
  assert_int_equal (fused.n_used, 3);
  assert_memory_equal (&fused.array_in_camera, &id, sizeof id);
  params.min_tags = 3;
  tp_fuse (&params, tags, 3, &fused, NULL);
  assert_true (fused.valid);
  assert_true (fabs (fused.array_in_camera.t[1] - 2.0) < 1e-15);
  /* min_tags 0 still needs one tag */
  params.min_tags = 0;
  tp_fuse (&params, tags, 0, &fused, NULL);
  assert_false (fused.valid);
}

static void
test_rot_mean_identical_and_equal_weights (void **state)
{
  GRand *rng = g_rand_new_with_seed (23);
  double Rs[4 * 9], R[9], w[4] = { 1, 1, 1, 1 }, R2[9];
  TpPose truth;

  tp_pose_from_xyz_euler_deg (0, 0, 0, 33, -12, 150, &truth);
  for (int i = 0; i < 4; i++)
    memcpy (Rs + 9 * i, truth.R, sizeof truth.R);
  tp_rot_mean (Rs, NULL, 4, R);
  assert_true (tp_rot_angle_between (R, truth.R) < 1e-15);
  /* NULL weights are equal weights */
  for (int i = 0; i < 4; i++) {
    TpPose p;
    noisy_pose (rng, &truth, 0, 0.05, &p);
    memcpy (Rs + 9 * i, p.R, sizeof p.R);
  }
  tp_rot_mean (Rs, NULL, 4, R);
  tp_rot_mean (Rs, w, 4, R2);
  assert_true (tp_rot_angle_between (R, R2) < 1e-15);
  /* no rotations: identity */
  tp_rot_mean (Rs, NULL, 0, R);
  assert_true (R[0] == 1.0 && R[4] == 1.0 && R[8] == 1.0 && R[1] == 0.0);
  g_rand_free (rng);
}

/* The mean is (to second order) the point where the rotation vectors of R^T·R_i balance. */
static void
test_rot_mean_balances (void **state)
{
  GRand *rng = g_rand_new_with_seed (24);
  const double spread = 0.01;
  for (int trial = 0; trial < 50; trial++) {
    double Rs[8 * 9], w[8], R[9], sum[3] = { 0, 0, 0 }, wsum = 0.0;
    double Rtrue[9];
    TpPose truth;
    tp_rot_from_quat ((double[4]) { gauss (rng), gauss (rng), gauss (rng), gauss (rng) }, Rtrue);
    tp_pose_identity (&truth);
    memcpy (truth.R, Rtrue, sizeof Rtrue);
    for (int i = 0; i < 8; i++) {
      TpPose p;
      noisy_pose (rng, &truth, 0, spread, &p);
      memcpy (Rs + 9 * i, p.R, sizeof p.R);
      w[i] = 0.5 + g_rand_double (rng);
      wsum += w[i];
    }
    tp_rot_mean (Rs, w, 8, R);
    for (int i = 0; i < 8; i++) {
      TpPose a, b, rel;
      double r[3];
      tp_pose_identity (&a);
      tp_pose_identity (&b);
      memcpy (a.R, R, sizeof R);
      memcpy (b.R, Rs + 9 * i, 9 * sizeof (double));
      tp_pose_invert (&a, &a);
      tp_pose_compose (&a, &b, &rel);
      tp_rot_to_rvec (rel.R, r);
      for (int k = 0; k < 3; k++)
        sum[k] += w[i] * r[k];
    }
    /* each rotation vector is ~spread; their weighted mean vanishes up to O(spread³) */
    for (int k = 0; k < 3; k++)
      assert_true (fabs (sum[k] / wsum) < 20 * spread * spread * spread);
  }
  g_rand_free (rng);
}

/* Rotations close to 180°: their w >= 0 quaternions are near ±(0, axis), signs flip across
 * 180°, and a naive quaternion average would cancel. */
static void
test_rot_mean_near_half_turn (void **state)
{
  GRand *rng = g_rand_new_with_seed (25);
  double Rs[2 * 9], R[9], Rpi[9], q[4];

  rot_axis_angle (0, 0, 1, G_PI - 0.02, Rs);
  rot_axis_angle (0, 0, 1, -(G_PI - 0.02), Rs + 9);
  tp_rot_to_quat (Rs, q);
  assert_true (q[3] > 0.99);
  tp_rot_to_quat (Rs + 9, q);
  assert_true (q[3] < -0.99);
  rot_axis_angle (0, 0, 1, G_PI, Rpi);
  tp_rot_mean (Rs, NULL, 2, R);
  assert_true (tp_rot_angle_between (R, Rpi) < 1e-14);

  /* a cloud of 40 rotations spread by 3° around a half turn about a tilted axis */
  {
    double cloud[40 * 9];
    TpPose centre, p;
    tp_pose_identity (&centre);
    rot_axis_angle (0.3, -0.2, 1.0, G_PI, centre.R);
    for (int i = 0; i < 40; i++) {
      noisy_pose (rng, &centre, 0, 3.0 * G_PI / 180.0, &p);
      memcpy (cloud + 9 * i, p.R, sizeof p.R);
    }
    tp_rot_mean (cloud, NULL, 40, R);
    /* the mean of 40 samples of σ = 3° per axis is within 5σ/√40 ≈ 2.4° */
    assert_true (tp_rot_angle_between (R, centre.R) < 5 * 3.0 * G_PI / 180.0 / sqrt (40.0));
  }
  g_rand_free (rng);
}

static void
test_fuse_near_half_turn (void **state)
{
  /* the array seen upside down (rx ≈ 180°): noise flips quaternion signs between tags */
  GRand *rng = g_rand_new_with_seed (26);
  TpFusionParams params;
  TpTagPose tags[6];
  gboolean inlier[6];
  TpFusedPose fused;
  TpPose truth;
  int pos = 0, neg = 0;

  tp_fusion_params_init (&params);
  tp_pose_from_xyz_euler_deg (0, 0, 45, 180.0, 0, 0, &truth);
  for (int i = 0; i < 6; i++) {
    TpPose p;
    double q[4];
    noisy_pose (rng, &truth, SIGMA_MM, 1e-3, &p);
    tp_rot_to_quat (p.R, q);
    pos += q[1] > 0;
    neg += q[1] < 0;
    tag_at (&tags[i], i, &p);
  }
  assert_true (pos > 0 && neg > 0);
  tp_fuse (&params, tags, 6, &fused, inlier);
  /* a wrong reference or sign handling would reject the tags of one sign: half of them */
  assert_true (fused.valid && fused.n_used > 3);
  assert_true (tp_rot_angle_between (fused.array_in_camera.R, truth.R)
      < 5 * 1e-3 * sqrt (3.0 / fused.n_used));
  g_rand_free (rng);
}

static void
test_mavg (void **state)
{
  TpMovingAverage *m = tp_mavg_new (3);
  double xs[] = { 1, 2, 3, 4, 10 }, want[] = { 1, 1.5, 2, 3, 17.0 / 3 };
  TpPose p, out;

  for (unsigned i = 0; i < G_N_ELEMENTS (xs); i++) {
    tp_pose_identity (&p);
    p.t[0] = xs[i];
    p.t[2] = 40.0;
    /* rotations about z by 0.01·x rad: same-axis chordal mean */
    rot_axis_angle (0, 0, 1, 0.01 * xs[i], p.R);
    tp_mavg_push (m, &p, &out);
    assert_true (fabs (out.t[0] - want[i]) < 1e-14);
    assert_true (fabs (out.t[2] - 40.0) < 1e-14);
    {
      double s = 0.0, c = 0.0, R[9];
      unsigned first = i >= 2 ? i - 2 : 0;
      for (unsigned j = first; j <= i; j++) {
        s += sin (0.01 * xs[j]);
        c += cos (0.01 * xs[j]);
      }
      rot_axis_angle (0, 0, 1, atan2 (s, c), R);
      assert_true (tp_rot_angle_between (out.R, R) < 1e-15 * 4);
    }
  }
  /* after a reset the history is gone; @out may alias @in */
  tp_mavg_reset (m);
  tp_pose_from_xyz_euler_deg (7, 0, 0, 0, 0, 0, &p);
  tp_mavg_push (m, &p, &p);
  assert_true (fabs (p.t[0] - 7.0) < 1e-15);
  tp_mavg_free (m);

  /* window 1 passes through */
  m = tp_mavg_new (1);
  for (int i = 0; i < 3; i++) {
    tp_pose_from_xyz_euler_deg (i, -i, 40, 10 * i, 5, -3 * i, &p);
    tp_mavg_push (m, &p, &out);
    assert_true (trans_error (&p, &out) == 0.0);
    assert_true (tp_rot_angle_between (p.R, out.R) < 1e-15);
  }
  tp_mavg_free (m);
  tp_mavg_free (NULL);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_params_defaults),
    cmocka_unit_test (test_gross_outliers_rejected),
    cmocka_unit_test (test_outlier_minority_in_rotation),
    cmocka_unit_test (test_threshold_zero_disables),
    cmocka_unit_test (test_mad_floor),
    cmocka_unit_test (test_two_tags_never_rejected),
    cmocka_unit_test (test_weights_lut),
    cmocka_unit_test (test_weights_center),
    cmocka_unit_test (test_extreme_weights),
    cmocka_unit_test (test_non_finite_poses),
    cmocka_unit_test (test_min_tags_and_empty),
    cmocka_unit_test (test_rot_mean_identical_and_equal_weights),
    cmocka_unit_test (test_rot_mean_balances),
    cmocka_unit_test (test_rot_mean_near_half_turn),
    cmocka_unit_test (test_fuse_near_half_turn),
    cmocka_unit_test (test_mavg),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
