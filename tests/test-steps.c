/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-steps.c — minimal incremental motion (paper §5.3): the formulas on hand-made series, the
 * staircase positions, the plateau finder, the tool's errors, and rendered staircases of 0.5 µm in
 * x and 15 µm in z measured by the real pipeline (tagpose-render, then apriltagdetect ! pnp !
 * madfuse ! posesink in this process, then tagpose-steps).
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <gst/gst.h>

#include "tp-test-util.h"
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-posecsv.h>
#include <tagpose/tp-steps.h>

#define EPS 1e-12

/* ---- hand-made series ---- */

static void
test_axes (void **state)
{
  TpStepsAxis axis = TP_STEPS_AXIS_X;
  TpPose pose;
  const double expected[6] = { 1.0, -2.0, 73.0, 10.0, -20.0, 30.0 };

  assert_true (tp_steps_axis_from_name ("RZ", &axis));
  assert_int_equal (axis, TP_STEPS_AXIS_RZ);
  assert_true (tp_steps_axis_from_name ("y", &axis));
  assert_int_equal (axis, TP_STEPS_AXIS_Y);
  assert_false (tp_steps_axis_from_name ("w", &axis));
  assert_false (tp_steps_axis_from_name ("", &axis));
  assert_false (tp_steps_axis_from_name (NULL, &axis));
  assert_string_equal (tp_steps_axis_name (TP_STEPS_AXIS_RX), "rx");
  assert_false (tp_steps_axis_is_rotation (TP_STEPS_AXIS_Z));
  assert_true (tp_steps_axis_is_rotation (TP_STEPS_AXIS_RX));

  tp_pose_from_xyz_euler_deg (1.0, -2.0, 73.0, 10.0, -20.0, 30.0, &pose);
  for (int a = 0; a < 6; a++)
    assert_double_near (tp_steps_axis_value (&pose, (TpStepsAxis) a), expected[a], 1e-9);
}

/* One step forward and back (n = 1: 3 positions, 2 steps), S = 1:
 *   position 0: 0.9, 1.1        mean 1.0  N_0 = sqrt ((0.01 + 0.01) / 1)        = 0.141421...
 *   position 1: 2.0, 2.2, 2.4   mean 2.2  N_1 = sqrt ((0.04 + 0 + 0.04) / 2)    = 0.2
 *   position 2: 1.1, 1.3        mean 1.2  N_2 = 0.141421...
 *   S_1 = 1.2, S_2 = -1.0; S_M = (1.2 + 1.0) / 2 = 1.1; δ = (1.1 - 1) / 1 = 0.1
 *   S_std = sqrt (((1.2 - 1.1)² + (1.0 - 1.1)²) / (2·1 - 1)) = sqrt (0.02) = 0.141421...
 *   N_max = 0.2 at position 1
 *   target fit: levels 0, 1, 0 against the means: covariance > 0, direction +1,
 *   offset = mean (means) - S · mean (levels) = 4.4/3 - 1/3 = 3.4/3 */
static const double hand_x[7] = { 0.9, 1.1, 2.0, 2.2, 2.4, 1.1, 1.3 };
static const TpStepsPlateau hand_p[3] = { { 0, 2, 0 }, { 2, 3, 1 }, { 5, 2, 0 } };

static void
test_evaluate_by_hand (void **state)
{
  GError *error = NULL;
  TpStepsResult *r = tp_steps_evaluate (hand_x, NULL, 7, 8, hand_p, 3, 1.0, &error);

  g_assert_no_error (error);
  assert_int_equal (r->n_positions, 3);
  assert_int_equal (r->n_steps, 2);
  assert_double_near (r->mean[0], 1.0, EPS);
  assert_double_near (r->mean[1], 2.2, EPS);
  assert_double_near (r->mean[2], 1.2, EPS);
  assert_double_near (r->noise[0], sqrt (0.02), EPS);
  assert_double_near (r->noise[1], 0.2, EPS);
  assert_double_near (r->noise[2], sqrt (0.02), EPS);
  assert_int_equal (r->count[1], 3);
  assert_double_near (r->step_size[0], 1.2, EPS);
  assert_double_near (r->step_size[1], -1.0, EPS);
  assert_double_near (r->s_mean, 1.1, EPS);
  assert_double_near (r->delta, 0.1, EPS);
  assert_double_near (r->s_std, sqrt (0.02), EPS);
  assert_double_near (r->n_max, 0.2, EPS);
  assert_int_equal (r->n_max_position, 1);
  assert_double_near (r->direction, 1.0, 0.0);
  assert_double_near (r->offset, 3.4 / 3.0, EPS);
  /* no moving average given: no MAVG figures */
  assert_true (isnan (r->mavg_noise[0]) && isnan (r->mavg_n_max));
  tp_steps_result_free (r);
}

/* n = 2 (5 positions, 4 steps), S = 2, means 0, 1, 3, 0, -2: |S_i| = 1, 2, 3, 2, S_M = 2,
 * δ = 0, S_std = sqrt ((1 + 0 + 1 + 0) / (2·2 - 1)) = sqrt (2/3) = 0.8165 (with 1/(2n) it would
 * be 0.7071). Each position: mean ± 0.1 (N = sqrt (0.02)), position 2: ± 0.3 (N = sqrt (0.18)).
 * Levels 0, 1, 2, 1, 0 rise with the means: direction +1, offset = 0.4 - 2 · 0.8 = -1.2. */
static void
test_evaluate_sample_deviation_of_2n_steps (void **state)
{
  const double x[10] = { -0.1, 0.1, 0.9, 1.1, 2.7, 3.3, -0.1, 0.1, -2.1, -1.9 };
  const TpStepsPlateau p[5] = { { 0, 2, 0 }, { 2, 2, 1 }, { 4, 2, 2 }, { 6, 2, 1 }, { 8, 2, 0 } };
  GError *error = NULL;
  TpStepsResult *r = tp_steps_evaluate (x, NULL, 10, 1, p, 5, 2.0, &error);

  g_assert_no_error (error);
  assert_int_equal (r->n_steps, 4);
  assert_double_near (r->s_mean, 2.0, EPS);
  assert_double_near (r->delta, 0.0, EPS);
  assert_double_near (r->s_std, sqrt (2.0 / 3.0), EPS);
  assert_double_near (r->n_max, sqrt (0.18), EPS);
  assert_int_equal (r->n_max_position, 2);
  assert_double_near (r->offset, -1.2, EPS);
  assert_double_near (r->direction, 1.0, 0.0);
  tp_steps_result_free (r);
}

/* A staircase going down: the fitted target runs the other way. Means 5, 4, 5 for levels
 * 0, 1, 0: direction -1, offset = 14/3 + 1 · 1/3 = 5. */
static void
test_evaluate_direction (void **state)
{
  const double x[6] = { 5, 5, 4, 4, 5, 5 };
  const TpStepsPlateau p[3] = { { 0, 2, 0 }, { 2, 2, 1 }, { 4, 2, 0 } };
  TpStepsResult *r = tp_steps_evaluate (x, NULL, 6, 1, p, 3, 1.0, NULL);

  assert_non_null (r);
  assert_double_near (r->direction, -1.0, 0.0);
  assert_double_near (r->offset, 5.0, EPS);
  assert_double_near (r->delta, 0.0, EPS);
  assert_double_near (r->n_max, 0.0, 0.0);
  tp_steps_result_free (r);
}

/* MAVG(2) over three positions of 4 samples: x = 0 0 0 0 | 10 12 14 12 | 0 0 0 0, its trailing
 * mean over 2 samples 0 0 0 0 | 5 11 13 13 | 6 0 0 0. Only samples whose window lies inside a
 * position count (all but each position's first): position 1 gives 11, 13, 13: mean 37/3,
 * deviations -4/3, 2/3, 2/3, N = sqrt ((16 + 4 + 4) / 9 / 2) = sqrt (4/3); the others 0.
 * Raw N_1 = sqrt ((4 + 0 + 4 + 0) / 3) = sqrt (8/3). With a window of 4 only one sample per
 * position is settled: no MAVG figure. */
static void
test_evaluate_moving_average (void **state)
{
  const double x[12] = { 0, 0, 0, 0, 10, 12, 14, 12, 0, 0, 0, 0 };
  const double m[12] = { 0, 0, 0, 0, 5, 11, 13, 13, 6, 0, 0, 0 };
  const TpStepsPlateau p[3] = { { 0, 4, 0 }, { 4, 4, 1 }, { 8, 4, 0 } };
  TpStepsResult *r = tp_steps_evaluate (x, m, 12, 2, p, 3, 12.0, NULL);

  assert_non_null (r);
  assert_double_near (r->noise[1], sqrt (8.0 / 3.0), EPS);
  assert_double_near (r->mavg_noise[0], 0.0, EPS);
  assert_double_near (r->mavg_noise[1], sqrt (4.0 / 3.0), EPS);
  assert_double_near (r->mavg_noise[2], 0.0, EPS);
  assert_double_near (r->mavg_n_max, sqrt (4.0 / 3.0), EPS);
  assert_int_equal (r->window, 2);
  tp_steps_result_free (r);

  r = tp_steps_evaluate (x, m, 12, 4, p, 3, 12.0, NULL);
  assert_non_null (r);
  assert_true (isnan (r->mavg_noise[1]));
  assert_true (isnan (r->mavg_n_max));
  tp_steps_result_free (r);
}

static void
assert_evaluate_fails (const double *x, int n, int window, const TpStepsPlateau *p, int n_p,
    double step)
{
  GError *error = NULL;
  assert_null (tp_steps_evaluate (x, NULL, n, window, p, n_p, step, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
}

static void
test_evaluate_bad_input (void **state)
{
  const TpStepsPlateau one_sample[3] = { { 0, 2, 0 }, { 2, 1, 1 }, { 3, 2, 0 } };
  const TpStepsPlateau overlapping[3] = { { 0, 3, 0 }, { 2, 3, 1 }, { 5, 2, 0 } };
  const TpStepsPlateau outside[3] = { { 0, 2, 0 }, { 2, 3, 1 }, { 5, 3, 0 } };

  assert_evaluate_fails (hand_x, 7, 1, hand_p, 2, 1.0);        /* 2 positions: 1 step */
  assert_evaluate_fails (hand_x, 7, 1, one_sample, 3, 1.0);
  assert_evaluate_fails (hand_x, 7, 1, overlapping, 3, 1.0);
  assert_evaluate_fails (hand_x, 7, 1, outside, 3, 1.0);
  assert_evaluate_fails (hand_x, 7, 1, hand_p, 3, 0.0);
  assert_evaluate_fails (hand_x, 7, 1, hand_p, 3, -1.0);
  assert_evaluate_fails (hand_x, 7, 1, hand_p, 3, NAN);
  assert_evaluate_fails (hand_x, 7, 0, hand_p, 3, 1.0);
  assert_evaluate_fails (NULL, 7, 1, hand_p, 3, 1.0);
  assert_evaluate_fails (hand_x, 7, 1, NULL, 3, 1.0);
}

/* The hand result: |δ| = 0.1, S_std = 0.1414 = 14.1 % of S, N_max = 0.2 = 20 % of S. */
static void
test_judge (void **state)
{
  TpStepsResult *r = tp_steps_evaluate (hand_x, NULL, 7, 1, hand_p, 3, 1.0, NULL);
  TpStepsLimits l;
  TpStepsVerdict v;

  tp_steps_limits_init (&l);
  assert_double_near (l.delta, 0.20, 0.0);
  assert_double_near (l.s_std, 0.25, 0.0);
  assert_double_near (l.n_max, 0.25, 0.0);
  assert_true (tp_steps_judge (r, &l, &v));
  assert_true (v.delta_ok && v.s_std_ok && v.n_max_ok && v.passed);

  l = (TpStepsLimits) { 0.05, 0.25, 0.25 };
  assert_false (tp_steps_judge (r, &l, &v));
  assert_true (!v.delta_ok && v.s_std_ok && v.n_max_ok && !v.passed);
  l = (TpStepsLimits) { 0.20, 0.14, 0.25 };
  assert_false (tp_steps_judge (r, &l, &v));
  assert_true (v.delta_ok && !v.s_std_ok && v.n_max_ok);
  l = (TpStepsLimits) { 0.20, 0.25, 0.19 };
  assert_false (tp_steps_judge (r, &l, &v));
  assert_true (v.delta_ok && v.s_std_ok && !v.n_max_ok);
  tp_steps_result_free (r);
}

static TpPoseRow
row_x (guint64 frame, double x, gboolean valid)
{
  TpPoseRow row = { .frame = frame, .pts_ns = -1, .valid = valid, .rms_px = NAN };
  tp_pose_from_xyz_euler_deg (x, 0.0, 73.0, 0.0, 0.0, 0.0, &row.pose);
  return row;
}

/* Rows x = 1, (none), 3, 2, 6 with a window of 2: samples 1, 3, 2, 6 from rows 0, 2, 3, 4,
 * moving average 1, 2, 2.5, 4 (the row without a pose is skipped, as madfuse does). Angles
 * across ±180° are unwrapped: rz 179.5, -179.5, -179 reads 179.5, 180.5, 181, its moving
 * average 179.5, 180, 180.75. */
static void
test_series (void **state)
{
  GArray *rows = g_array_new (FALSE, FALSE, sizeof (TpPoseRow));
  const double xs[5] = { 1, 0, 3, 2, 6 };
  const double rz[3] = { 179.5, -179.5, -179.0 };
  const double rz_unwrapped[3] = { 179.5, 180.5, 181.0 }, rz_mavg[3] = { 179.5, 180.0, 180.75 };
  const double values[4] = { 1, 3, 2, 6 }, mavg[4] = { 1, 2, 2.5, 4 };
  const guint row_index[4] = { 0, 2, 3, 4 };
  TpStepsSeries *s;

  for (int i = 0; i < 5; i++) {
    TpPoseRow row = row_x (i, xs[i], i != 1);
    g_array_append_val (rows, row);
  }
  s = tp_steps_series_new (rows, TP_STEPS_AXIS_X, 2);
  assert_int_equal (s->n, 4);
  assert_int_equal (s->n_rows, 5);
  assert_int_equal (s->window, 2);
  for (int k = 0; k < 4; k++) {
    assert_double_near (s->value[k], values[k], EPS);
    assert_double_near (s->mavg[k], mavg[k], EPS);
    assert_int_equal (s->row[k], row_index[k]);
  }
  tp_steps_series_free (s);

  g_array_set_size (rows, 0);
  for (int i = 0; i < 3; i++) {
    TpPoseRow row = row_x (i, 0.0, TRUE);
    tp_pose_from_xyz_euler_deg (0.0, 0.0, 73.0, 0.0, 0.0, rz[i], &row.pose);
    g_array_append_val (rows, row);
  }
  s = tp_steps_series_new (rows, TP_STEPS_AXIS_RZ, 2);
  for (int k = 0; k < 3; k++) {
    assert_double_near (s->value[k], rz_unwrapped[k], 1e-9);
    assert_double_near (s->mavg[k], rz_mavg[k], 1e-9);
  }
  tp_steps_series_free (s);
  g_array_unref (rows);
}

/* 1 step forward and back, 3 images per position = 9 rows; row 4 has no pose. Position 0 is
 * rows 0-2 = samples 0-2, position 1 rows 3-5 = samples 3, 4 (rows 3 and 5), position 2 rows
 * 6-8 = samples 5-7. */
static void
test_plateaus_staircase (void **state)
{
  GArray *rows = g_array_new (FALSE, FALSE, sizeof (TpPoseRow));
  const TpStepsPlateau expected[3] = { { 0, 3, 0 }, { 3, 2, 1 }, { 5, 3, 0 } };
  TpStepsSeries *s;
  GArray *p;
  GError *error = NULL;

  for (int i = 0; i < 9; i++) {
    TpPoseRow row = row_x (i, i / 3 == 1 ? 0.001 : 0.0, i != 4);
    g_array_append_val (rows, row);
  }
  s = tp_steps_series_new (rows, TP_STEPS_AXIS_X, 1);
  p = tp_steps_plateaus_staircase (s, 1, 3, &error);
  g_assert_no_error (error);
  assert_int_equal (p->len, 3);
  for (int j = 0; j < 3; j++) {
    const TpStepsPlateau *q = &g_array_index (p, TpStepsPlateau, j);
    assert_int_equal (q->first, expected[j].first);
    assert_int_equal (q->count, expected[j].count);
    assert_int_equal (q->level, expected[j].level);
  }
  g_array_unref (p);

  /* 9 rows are not 2 steps (5 positions) of 3, nor 1 step of 4 */
  assert_null (tp_steps_plateaus_staircase (s, 2, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  assert_non_null (strstr (error->message, "9 rows"));
  g_clear_error (&error);
  assert_null (tp_steps_plateaus_staircase (s, 1, 4, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_null (tp_steps_plateaus_staircase (s, 0, 9, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  tp_steps_series_free (s);

  /* a position left with one pose */
  g_array_index (rows, TpPoseRow, 3).valid = FALSE;
  s = tp_steps_series_new (rows, TP_STEPS_AXIS_X, 1);
  assert_null (tp_steps_plateaus_staircase (s, 1, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  assert_non_null (strstr (error->message, "position 1"));
  g_clear_error (&error);
  tp_steps_series_free (s);
  g_array_unref (rows);
}

/* Differences of 0 1 0 1 0 1 0 are ±1: median 0, MAD 1, σ = 1.4826 / √2. With a jump,
 * 0 1 0 1 0 1 0 100 101 100: differences sorted -1 ×4, 1 ×4, 100, median 1; |d - 1| sorted
 * 0 ×4, 2 ×4, 99, MAD 2: σ = 2 · 1.4826 / √2, the jump barely matters. */
static void
test_noise_estimate (void **state)
{
  const double a[7] = { 0, 1, 0, 1, 0, 1, 0 };
  const double b[10] = { 0, 1, 0, 1, 0, 1, 0, 100, 101, 100 };

  assert_double_near (tp_steps_noise_estimate (a, 7), 1.4826 / G_SQRT2, EPS);
  assert_double_near (tp_steps_noise_estimate (b, 10), 2 * 1.4826 / G_SQRT2, EPS);
  assert_double_near (tp_steps_noise_estimate (a, 2), 0.0, 0.0);
}

/* A staircase of @n_levels positions of @len samples each, level · @step + N(0, @sigma²)
 * (Box–Muller over a seeded GRand). g_free() the result. */
static double *
synthetic_staircase (const int *levels, int n_levels, int len, double step, double sigma,
    guint32 seed)
{
  GRand *rng = g_rand_new_with_seed (seed);
  double *x = g_new (double, n_levels * len);

  for (int k = 0; k < n_levels * len; k++) {
    double u1 = g_rand_double (rng), u2 = g_rand_double (rng);
    double gauss = sqrt (-2.0 * log (1.0 - u1)) * cos (2.0 * G_PI * u2);
    x[k] = 73.0 + levels[k / len] * step + sigma * gauss;
  }
  g_rand_free (rng);
  return x;
}

/* The found plateaus must be @n_levels pieces of @len samples with @levels, each boundary
 * within @slack samples. */
static void
assert_plateaus (GArray *p, const int *levels, int n_levels, int len, int slack)
{
  assert_non_null (p);
  assert_int_equal (p->len, n_levels);
  for (int j = 0; j < n_levels; j++) {
    const TpStepsPlateau *q = &g_array_index (p, TpStepsPlateau, j);
    assert_int_equal (q->level, levels[j]);
    assert_true (abs (q->first - j * len) <= slack);
    assert_true (abs (q->first + q->count - (j + 1) * len) <= slack);
  }
}

static void
test_find_plateaus (void **state)
{
  const int up_down[7] = { 0, 1, 2, 3, 2, 1, 0 };
  const int down_up[5] = { 0, -1, -2, -1, 0 };
  GError *error = NULL;
  double *x;
  GArray *p;

  /* noiseless (identical frames): exact */
  x = synthetic_staircase (up_down, 7, 4, 0.0005, 0.0, 1);
  p = tp_steps_find_plateaus (x, 28, 3, &error);
  g_assert_no_error (error);
  assert_plateaus (p, up_down, 7, 4, 0);
  g_array_unref (p);
  g_free (x);

  /* S = 10 σ, 20 samples per position: exact */
  x = synthetic_staircase (up_down, 7, 20, 0.0005, 0.00005, 2);
  p = tp_steps_find_plateaus (x, 140, 3, &error);
  g_assert_no_error (error);
  assert_plateaus (p, up_down, 7, 20, 0);
  g_array_unref (p);
  g_free (x);

  /* S = σ, invisible sample by sample, but 100 samples per position carry it */
  x = synthetic_staircase (up_down, 7, 100, 0.0005, 0.0005, 3);
  p = tp_steps_find_plateaus (x, 700, 3, &error);
  g_assert_no_error (error);
  assert_plateaus (p, up_down, 7, 100, 8);
  g_array_unref (p);
  g_free (x);

  /* down first: the levels follow the measured direction */
  x = synthetic_staircase (down_up, 5, 10, 1.0, 0.05, 4);
  p = tp_steps_find_plateaus (x, 50, 3, &error);
  g_assert_no_error (error);
  assert_plateaus (p, down_up, 5, 10, 0);
  g_array_unref (p);

  /* one sample off by 5 σ is not a plateau of its own */
  x[15] += 0.25;
  p = tp_steps_find_plateaus (x, 50, 3, &error);
  g_assert_no_error (error);
  assert_plateaus (p, down_up, 5, 10, 0);
  g_array_unref (p);
  g_free (x);
}

static void
test_find_plateaus_none (void **state)
{
  const int flat[1] = { 0 };
  const double constant[9] = { 2, 2, 2, 2, 2, 2, 2, 2, 2 };
  const double with_nan[9] = { 0, 0, 0, 1, NAN, 1, 0, 0, 0 };
  GError *error = NULL;
  double *x = synthetic_staircase (flat, 1, 500, 0.0, 1.0, 5);

  /* pure noise */
  assert_null (tp_steps_find_plateaus (x, 500, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND);
  g_clear_error (&error);
  g_free (x);
  assert_null (tp_steps_find_plateaus (constant, 9, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND);
  g_clear_error (&error);
  /* too short for 3 plateaus of 3 */
  assert_null (tp_steps_find_plateaus (hand_x, 7, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND);
  g_clear_error (&error);
  assert_null (tp_steps_find_plateaus (with_nan, 9, 3, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_null (tp_steps_find_plateaus (constant, 9, 1, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
}

/* ---- the tool ---- */

/* Runs the built tool @name with @args (NULL-terminated); returns its exit status and, if
 * asked, its output (g_free). */
static int
run_program (const char *program, const char *const *args, char **out, char **err)
{
  GPtrArray *argv = g_ptr_array_new ();
  char *stdout_text = NULL, *stderr_text = NULL;
  GError *error = NULL;
  int wait_status = -1, status;

  g_ptr_array_add (argv, (gpointer) program);
  for (int i = 0; args[i] != NULL; i++)
    g_ptr_array_add (argv, (gpointer) args[i]);
  g_ptr_array_add (argv, NULL);
  assert_true (g_spawn_sync (NULL, (char **) argv->pdata, NULL, G_SPAWN_SEARCH_PATH, NULL, NULL,
          &stdout_text, &stderr_text, &wait_status, &error));
  g_assert_no_error (error);
  if (g_spawn_check_wait_status (wait_status, &error)) {
    status = 0;
  } else {
    assert_true (error->domain == G_SPAWN_EXIT_ERROR);
    status = error->code;
    g_clear_error (&error);
  }
  if (status != 0 && out == NULL && err == NULL)
    print_message ("%s: status %d\n%s%s", program, status, stdout_text, stderr_text);
  if (out != NULL)
    *out = stdout_text;
  else
    g_free (stdout_text);
  if (err != NULL)
    *err = stderr_text;
  else
    g_free (stderr_text);
  g_ptr_array_unref (argv);
  return status;
}

static char *
tool_path (const char *name)
{
  const char *tools = g_getenv ("TAGPOSE_TOOLS_DIR");
  return g_build_filename (tools ? tools : "tools", name, NULL);
}

static int
run_steps_tool (const char *const *args, char **out, char **err)
{
  char *tool = tool_path ("tagpose-steps");
  int status = run_program (tool, args, out, err);
  g_free (tool);
  return status;
}

/* Exit 2 and a message naming the option or file at fault. */
static void
assert_tool_refuses (const char *const *args, const char *what)
{
  char *err = NULL;
  assert_int_equal (run_steps_tool (args, NULL, &err), 2);
  if (strstr (err, what) == NULL)
    fail_msg ("expected '%s' in: %s", what, err);
  g_free (err);
}

static void
test_tool_errors (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *csv = g_build_filename (dir, "poses.csv", NULL);
  char *missing = g_build_filename (dir, "missing.csv", NULL);
  GString *text = g_string_new (tp_pose_csv_header ());
  GError *error = NULL;

  g_string_append_c (text, '\n');
  for (int i = 0; i < 9; i++) {
    TpPoseRow row = row_x (i, i / 3 == 1 ? 0.0005 : 0.0, TRUE);
    tp_pose_row_to_csv (&row, text);
  }
  assert_true (g_file_set_contents (csv, text->str, -1, &error));
  g_string_free (text, TRUE);

  assert_tool_refuses ((const char *[]) { "-s", "0.5um", "-n", "1", "-i", "3", csv, NULL },
      "--axis");
  assert_tool_refuses ((const char *[]) { "-a", "q", "-s", "0.5um", "-n", "1", "-i", "3", csv,
          NULL }, "--axis");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-n", "1", "-i", "3", csv, NULL },
      "--step");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5deg", "-n", "1", "-i", "3", csv,
          NULL }, "--step");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5furlong", "-n", "1", "-i", "3",
          csv, NULL }, "--step");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "-1", "-n", "1", "-i", "3", csv,
          NULL }, "--step");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", csv, NULL }, "--steps");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-f", "-n", "1", csv,
          NULL }, "--find-plateaus");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "1", "-i", "3",
          "--limits", "20,25", csv, NULL }, "--limits");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "1", "-i", "3",
          "-w", "0", csv, NULL }, "--window");
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "1", "-i", "3",
          missing, NULL }, missing);
  /* 9 rows are not 2 steps forward and back of 3 images */
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "2", "-i", "3", csv,
          NULL }, csv);
  assert_tool_refuses ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "1", "-i", "3", csv,
          csv, NULL }, "POSES.csv");

  /* the good case: 3 noiseless positions 0, 0.5, 0 µm pass, exactly */
  {
    char *out = NULL;
    assert_int_equal (run_steps_tool ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "1",
                "-i", "3", csv, NULL }, &out, NULL), 0);
    assert_non_null (strstr (out, "verdict: PASS"));
    assert_non_null (strstr (out, "0.00%"));
    g_free (out);
    /* the same table scored as 0.4 µm steps: δ = 25 % */
    assert_int_equal (run_steps_tool ((const char *[]) { "-a", "x", "-s", "0.0004", "-n", "1",
                "-i", "3", csv, NULL }, &out, NULL), 1);
    assert_non_null (strstr (out, "25.00%"));
    assert_non_null (strstr (out, "verdict: FAIL"));
    g_free (out);
  }
  tp_test_rmtree (dir);
  g_free (missing);
  g_free (csv);
  g_free (dir);
}

/* ---- rendered staircases through the real pipeline ---- */

#define STEPS 3
#define IMAGES 5
#define WINDOW 4
#define N_FRAMES ((2 * STEPS + 1) * IMAGES)

/* One rendered and measured staircase. */
typedef struct {
  const char *axis;
  const char *step_mm;
  char *dir;
  char *poses;      /* the pipeline's CSV */
  char *truth;      /* tagpose-render's truth.csv */
} Run;

/* The command line that renders a staircase about the home pose (the array centred and square
 * to the camera, as in the paper) with sensor noise through the paper's camera. g_strfreev(). */
static char **
render_command (const Run *run)
{
  char *lut = tp_test_data_path ("h811.lut"), *camera = tp_test_data_path ("h811-camera.yml");
  char *tool = tool_path ("tagpose-render");
  char *staircase = g_strdup_printf ("%s,%s,%d,%d", run->axis, run->step_mm, STEPS, IMAGES);
  GStrvBuilder *b = g_strv_builder_new ();
  char **argv;

  g_strv_builder_add_many (b, tool, "--out-dir", run->dir, "--lut", lut, "--camera", camera,
      "--noise", "2", "--quiet", "--staircase", staircase, NULL);
  argv = g_strv_builder_end (b);
  g_strv_builder_unref (b);
  g_free (staircase);
  g_free (tool);
  g_free (camera);
  g_free (lut);
  return argv;
}

/* Runs the @n commands @argvs side by side (the renders of x and z take one core each) and
 * waits for all; each must exit 0. */
static void
run_side_by_side (char **const *argvs, int n)
{
  GPid pids[4];
  GError *error = NULL;

  g_assert (n <= 4);
  for (int i = 0; i < n; i++) {
    assert_true (g_spawn_async (NULL, argvs[i], NULL,
            G_SPAWN_SEARCH_PATH | G_SPAWN_DO_NOT_REAP_CHILD, NULL, NULL, &pids[i], &error));
    g_assert_no_error (error);
  }
  for (int i = 0; i < n; i++) {
    int wait_status = -1;
    g_assert_cmpint (waitpid (pids[i], &wait_status, 0), ==, pids[i]);
    g_spawn_close_pid (pids[i]);
    if (!g_spawn_check_wait_status (wait_status, &error))
      fail_msg ("%s: %s", argvs[i][0], error->message);
  }
}

/* Starts multifilesrc ! pngdec ! apriltagdetect ! pnp mode=joint solver=sqpnp ! madfuse !
 * posesink on the frames of @run. */
static GstElement *
start_pipeline (const Run *run)
{
  char *lut = tp_test_data_path ("h811.lut"), *camera = tp_test_data_path ("h811-camera.yml");
  char *desc = g_strdup_printf ("multifilesrc location=\"%s/frame-%%05d.png\" index=0 "
      "stop-index=%d caps=image/png,framerate=10/1 ! pngdec ! video/x-raw,format=GRAY8 "
      "! apriltagdetect ! pnp tag-lut=\"%s\" camera=\"%s\" mode=joint solver=sqpnp "
      "! madfuse ! posesink location=\"%s\"", run->dir, N_FRAMES - 1, lut, camera, run->poses);
  GError *error = NULL;
  GstElement *pipeline = gst_parse_launch (desc, &error);

  g_assert_no_error (error);
  g_assert_cmpint (gst_element_set_state (pipeline, GST_STATE_PLAYING), !=,
      GST_STATE_CHANGE_FAILURE);
  g_free (desc);
  g_free (camera);
  g_free (lut);
  return pipeline;
}

/* Waits for @pipeline's end of stream (an error fails the test) and frees it. */
static void
finish_pipeline (GstElement *pipeline)
{
  GstBus *bus = gst_element_get_bus (pipeline);
  GstMessage *msg = gst_bus_timed_pop_filtered (bus, TP_TEST_HANG_GUARD_S * GST_SECOND,
      GST_MESSAGE_EOS | GST_MESSAGE_ERROR);
  GError *error = NULL;

  assert_non_null (msg);
  if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR) {
    gst_message_parse_error (msg, &error, NULL);
    fail_msg ("pipeline error: %s", error->message);
  }
  gst_message_unref (msg);
  gst_object_unref (bus);
  gst_element_set_state (pipeline, GST_STATE_NULL);
  gst_object_unref (pipeline);
}

/* Group setup: renders and measures the 0.5 µm x and the 15 µm z staircase, side by side. */
static int
measure_staircases (void **state)
{
  Run *runs = g_new0 (Run, 2);
  char **render[2];
  GstElement *pipelines[2];

  *state = runs;   /* freed by remove_staircases, even when this fails */
  runs[0].axis = "x";
  runs[0].step_mm = "0.0005";
  runs[1].axis = "z";
  runs[1].step_mm = "0.015";
  for (int i = 0; i < 2; i++) {
    runs[i].dir = tp_test_tmpdir ();
    runs[i].poses = g_build_filename (runs[i].dir, "poses.csv", NULL);
    runs[i].truth = g_build_filename (runs[i].dir, "truth.csv", NULL);
    render[i] = render_command (&runs[i]);
  }
  run_side_by_side (render, 2);
  for (int i = 0; i < 2; i++) {
    g_strfreev (render[i]);
    pipelines[i] = start_pipeline (&runs[i]);
  }
  for (int i = 0; i < 2; i++)
    finish_pipeline (pipelines[i]);
  return 0;
}

static int
remove_staircases (void **state)
{
  Run *runs = *state;
  for (int i = 0; runs != NULL && i < 2; i++) {
    if (runs[i].dir != NULL)
      tp_test_rmtree (runs[i].dir);
    g_free (runs[i].dir);
    g_free (runs[i].poses);
    g_free (runs[i].truth);
  }
  g_free (runs);
  return 0;
}

/* Evaluates @csv as the described staircase along @axis with step @step (table units). */
static TpStepsResult *
evaluate_csv (const char *csv, TpStepsAxis axis, double step, GArray **plateaus_out)
{
  GError *error = NULL;
  GArray *rows = tp_pose_csv_load (csv, &error);
  TpStepsSeries *s;
  GArray *p;
  TpStepsResult *r;

  g_assert_no_error (error);
  assert_int_equal (rows->len, N_FRAMES);
  s = tp_steps_series_new (rows, axis, WINDOW);
  assert_int_equal (s->n, N_FRAMES);          /* every frame has a pose */
  p = tp_steps_plateaus_staircase (s, STEPS, IMAGES, &error);
  g_assert_no_error (error);
  r = tp_steps_evaluate (s->value, s->mavg, s->n, s->window, (TpStepsPlateau *) p->data, p->len,
      step, &error);
  g_assert_no_error (error);
  if (plateaus_out != NULL) {
    /* the plateau finder sees the same positions in the measured series */
    GArray *found = tp_steps_find_plateaus (s->value, s->n, 3, &error);
    g_assert_no_error (error);
    assert_int_equal (found->len, p->len);
    for (guint j = 0; j < p->len; j++) {
      assert_int_equal (g_array_index (found, TpStepsPlateau, j).first,
          g_array_index (p, TpStepsPlateau, j).first);
      assert_int_equal (g_array_index (found, TpStepsPlateau, j).count,
          g_array_index (p, TpStepsPlateau, j).count);
      assert_int_equal (g_array_index (found, TpStepsPlateau, j).level,
          g_array_index (p, TpStepsPlateau, j).level);
    }
    g_array_unref (found);
    *plateaus_out = p;
  } else {
    g_array_unref (p);
  }
  tp_steps_series_free (s);
  g_array_unref (rows);
  return r;
}

static void
print_result (const char *what, const TpStepsResult *r, double scale)
{
  print_message ("%s: |delta| %.2f %%, 4*S_std %.4g, 4*N_max %.4g, MAVG(%d) %.4g\n", what,
      100 * fabs (r->delta), 4 * r->s_std * scale, 4 * r->n_max * scale, r->window,
      4 * r->mavg_n_max * scale);
}

/* The ground truth of the staircase scores perfectly: the chain from render to evaluation
 * holds the step exactly. */
static void
assert_truth_exact (const Run *run, TpStepsAxis axis, double step)
{
  TpStepsResult *r = evaluate_csv (run->truth, axis, step, NULL);
  assert_double_near (r->delta, 0.0, 1e-6);
  assert_double_near (r->s_std, 0.0, 1e-6 * step);
  assert_double_near (r->n_max, 0.0, 1e-12 * step);
  tp_steps_result_free (r);
}

/* Fig. 18 (a), Table 1: 0.5 µm steps in x are resolved: |δ| 3.67 %, 4·S_std 0.38 µm (S_std
 * 19 % of S). Rendered frames lack the rig's vibration, so their noise (N_max) is far below the
 * paper's and passes too (the paper's own 4·N_max, 1.93 µm, fails criterion 3). Scored along z
 * (which did not move) or against a wrong step, the same table fails. */
static void
test_pipeline_x_half_micron (void **state)
{
  const Run *run = &((Run *) *state)[0];
  TpStepsLimits limits;
  TpStepsVerdict v;
  GArray *p = NULL;
  TpStepsResult *r;
  char *plot = g_build_filename (run->dir, "x.png", NULL), *out = NULL;
  guint8 *png;
  int w = 0, h = 0;
  GError *error = NULL;

  tp_steps_limits_init (&limits);
  assert_truth_exact (run, TP_STEPS_AXIS_X, 0.0005);

  r = evaluate_csv (run->poses, TP_STEPS_AXIS_X, 0.0005, &p);
  print_result ("x 0.5 um", r, 1000);
  assert_true (tp_steps_judge (r, &limits, &v));
  assert_true (isfinite (r->mavg_n_max) && r->mavg_n_max < r->n_max);
  tp_steps_result_free (r);
  g_array_unref (p);

  r = evaluate_csv (run->poses, TP_STEPS_AXIS_Z, 0.0005, NULL);
  print_result ("z of the x staircase, 0.5 um", r, 1000);
  assert_false (tp_steps_judge (r, &limits, &v));
  tp_steps_result_free (r);
  r = evaluate_csv (run->poses, TP_STEPS_AXIS_X, 0.0001, NULL);
  assert_false (tp_steps_judge (r, &limits, &v));
  assert_false (v.delta_ok);
  tp_steps_result_free (r);

  /* the tool agrees, and draws the plot */
  assert_int_equal (run_steps_tool ((const char *[]) { "-a", "x", "-s", "0.5um", "-n", "3",
              "-i", "5", "-w", "4", "--plot", plot, run->poses, NULL }, &out, NULL), 0);
  assert_non_null (strstr (out, "verdict: PASS"));
  g_free (out);
  png = tp_read_png_gray8 (plot, &w, &h, &error);
  g_assert_no_error (error);
  assert_int_equal (w, 1200);
  assert_int_equal (h, 700);
  g_free (png);
  assert_int_equal (run_steps_tool ((const char *[]) { "-a", "x", "-s", "0.5um", "-f",
              run->poses, NULL }, NULL, NULL), 0);
  assert_int_equal (run_steps_tool ((const char *[]) { "-a", "z", "-s", "0.5um", "-n", "3",
              "-i", "5", run->poses, NULL }, &out, NULL), 1);
  assert_non_null (strstr (out, "verdict: FAIL"));
  g_free (out);
  g_free (plot);
}

/* Fig. 18 (e), Table 1: 15 µm steps in z are the smallest the paper resolves: |δ| 11.08 %,
 * 4·S_std 7.01 µm (S_std 11.7 % of S). The rendered staircase passes all three criteria; x,
 * which did not move, fails as a staircase of 15 µm. */
static void
test_pipeline_z_15_micron (void **state)
{
  const Run *run = &((Run *) *state)[1];
  TpStepsLimits limits;
  TpStepsVerdict v;
  GArray *p = NULL;
  TpStepsResult *r;

  tp_steps_limits_init (&limits);
  assert_truth_exact (run, TP_STEPS_AXIS_Z, 0.015);
  r = evaluate_csv (run->poses, TP_STEPS_AXIS_Z, 0.015, &p);
  print_result ("z 15 um", r, 1000);
  assert_true (tp_steps_judge (r, &limits, &v));
  tp_steps_result_free (r);
  g_array_unref (p);
  r = evaluate_csv (run->poses, TP_STEPS_AXIS_X, 0.015, NULL);
  assert_false (tp_steps_judge (r, &limits, &v));
  assert_false (v.delta_ok);
  tp_steps_result_free (r);
}

int
main (int argc, char **argv)
{
  const struct CMUnitTest unit_tests[] = {
    cmocka_unit_test (test_axes),
    cmocka_unit_test (test_evaluate_by_hand),
    cmocka_unit_test (test_evaluate_sample_deviation_of_2n_steps),
    cmocka_unit_test (test_evaluate_direction),
    cmocka_unit_test (test_evaluate_moving_average),
    cmocka_unit_test (test_evaluate_bad_input),
    cmocka_unit_test (test_judge),
    cmocka_unit_test (test_series),
    cmocka_unit_test (test_plateaus_staircase),
    cmocka_unit_test (test_noise_estimate),
    cmocka_unit_test (test_find_plateaus),
    cmocka_unit_test (test_find_plateaus_none),
    cmocka_unit_test (test_tool_errors),
  };
  const struct CMUnitTest pipeline_tests[] = {
    cmocka_unit_test (test_pipeline_x_half_micron),
    cmocka_unit_test (test_pipeline_z_15_micron),
  };
  int failed;

  gst_init (&argc, &argv);
  failed = cmocka_run_group_tests_name ("formulas", unit_tests, NULL, NULL);
  return failed + cmocka_run_group_tests_name ("pipeline", pipeline_tests, measure_staircases,
      remove_staircases);
}
