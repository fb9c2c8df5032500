/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-trajectory.c — staircases, sines, random poses and pose lists (tp-trajectory.h). */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#include "tp-test-util.h"

static const double base[TP_N_AXES] = { 0.25, -0.5, 73.0, 1.0, -2.0, 15.0 };

/* @pose split into x, y, z, rx, ry, rz (degrees). */
static void
pose_params (const TpPose *pose, double p[TP_N_AXES])
{
  tp_pose_to_xyz_euler_deg (pose, p, p + 3);
}

/* @pose is @expect within 1e-9 (length unit) and 1e-7 degrees. */
static void
assert_pose_params (const TpPose *pose, const double expect[TP_N_AXES])
{
  double p[TP_N_AXES];

  pose_params (pose, p);
  for (int i = 0; i < TP_N_AXES; i++)
    if (!(fabs (p[i] - expect[i]) <= (i < 3 ? 1e-9 : 1e-7)))
      fail_msg ("%s = %.12g, expected %.12g", tp_axis_name (i), p[i], expect[i]);
}

/* @t failed with @code and a message holding @fragment; clears *@error. */
static void
expect_error (TpTrajectory *t, GError **error, int code, const char *fragment)
{
  assert_null (t);
  assert_non_null (*error);
  assert_int_equal ((*error)->code, code);
  if (strstr ((*error)->message, fragment) == NULL)
    fail_msg ("'%s' does not mention '%s'", (*error)->message, fragment);
  g_clear_error (error);
}

static void
test_axes (void **state)
{
  const char *names[] = { "x", "y", "z", "rx", "ry", "rz" };
  TpAxis axis;

  for (int i = 0; i < TP_N_AXES; i++) {
    assert_true (tp_axis_from_name (names[i], &axis));
    assert_int_equal (axis, i);
    assert_string_equal (tp_axis_name (axis), names[i]);
  }
  assert_true (tp_axis_from_name ("RZ", &axis));
  assert_int_equal (axis, TP_AXIS_RZ);
  assert_false (tp_axis_from_name ("w", &axis));
  assert_false (tp_axis_from_name ("", &axis));
  assert_false (tp_axis_from_name (NULL, &axis));
}

static void
test_pose_params_parse (void **state)
{
  double p[TP_N_AXES];
  GError *error = NULL;
  const double mm[TP_N_AXES] = { 1.5, -2.0, 73.25, 0.5, -1.0, 30.0 };
  const double um[TP_N_AXES] = { 1500.0, -2000.0, 73250.0, 0.5, -1.0, 30.0 };
  const char *bad[] = { "1,2,3,4,5", "1,2,3,4,5,6,7", "1,2,x,4,5,6", "1,2,,4,5,6", "nan,0,0,0,0,0",
    "1,2,3,4,5,inf", "" };

  assert_true (tp_pose_params_parse (" 1.5, -2, 73.25 ,0.5,-1,30", 1.0, p, &error));
  g_assert_no_error (error);
  assert_memory_equal (p, mm, sizeof p);
  /* A µm LUT: lengths scale, angles do not. */
  assert_true (tp_pose_params_parse ("1.5,-2,73.25,0.5,-1,30", 0.001, p, &error));
  for (int i = 0; i < TP_N_AXES; i++)
    assert_true (fabs (p[i] - um[i]) < 1e-9);
  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    assert_false (tp_pose_params_parse (bad[i], 1.0, p, &error));
    assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
    assert_non_null (strstr (error->message, bad[i]));
    g_clear_error (&error);
  }
  assert_false (tp_pose_params_parse ("0,0,0,0,0,0", 0.0, p, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
}

static void
test_static (void **state)
{
  GError *error = NULL;
  TpTrajectory *t = tp_trajectory_new_static (base, &error);

  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (t), 1);
  assert_int_equal (tp_trajectory_get_n_positions (t), 1);
  assert_int_equal (tp_trajectory_get_frames_per_position (t), 1);
  /* Any frame number shows the one pose. */
  assert_pose_params (tp_trajectory_pose_at (t, 0), base);
  assert_pose_params (tp_trajectory_pose_at (t, G_MAXUINT64), base);
  tp_trajectory_free (t);
}

/* The paper's §5.3: STEPS forward, STEPS back, 2·STEPS + 1 positions of FRAMES frames. */
static void
test_staircase (void **state)
{
  GError *error = NULL;
  const guint steps = 3, frames = 4;
  const int expected_steps[] = { 0, 1, 2, 3, 2, 1, 0 };
  TpTrajectory *t;

  for (int axis = 0; axis < TP_N_AXES; axis++) {
    const double step = axis < 3 ? 0.0005 : 0.02;
    t = tp_trajectory_new_staircase (base, axis, step, steps, frames, &error);
    g_assert_no_error (error);
    assert_int_equal (tp_trajectory_get_n_positions (t), 2 * steps + 1);
    assert_int_equal (tp_trajectory_get_frames_per_position (t), frames);
    assert_int_equal (tp_trajectory_get_length (t), (2 * steps + 1) * frames);
    for (guint64 f = 0; f < 2 * tp_trajectory_get_length (t); f++) {
      guint position = tp_trajectory_position_of_frame (t, f);
      double expect[TP_N_AXES];
      memcpy (expect, base, sizeof expect);
      expect[axis] += expected_steps[(f / frames) % (2 * steps + 1)] * step;
      assert_int_equal (position, (f / frames) % (2 * steps + 1));
      assert_pose_params (tp_trajectory_pose_at (t, f), expect);
      assert_ptr_equal (tp_trajectory_pose_at (t, f), tp_trajectory_get_position (t, position));
    }
    tp_trajectory_free (t);
  }

  /* No steps: the base alone. */
  t = tp_trajectory_new_staircase (base, TP_AXIS_X, 1.0, 0, 2, &error);
  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (t), 2);
  assert_pose_params (tp_trajectory_pose_at (t, 1), base);
  tp_trajectory_free (t);

  expect_error (tp_trajectory_new_staircase (base, TP_AXIS_X, 1.0, 2, 0, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "frame");
  expect_error (tp_trajectory_new_staircase (base, TP_AXIS_X, NAN, 2, 1, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "step");
  expect_error (tp_trajectory_new_staircase (base, TP_N_AXES, 1.0, 2, 1, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "axis");
}

static void
test_sine (void **state)
{
  GError *error = NULL;
  const guint period = 8;
  TpTrajectory *t = tp_trajectory_new_sine (base, TP_AXIS_RZ, 0.5, period, &error);

  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (t), period);
  assert_int_equal (tp_trajectory_get_n_positions (t), period);
  for (guint64 f = 0; f < 3 * period; f++) {
    double expect[TP_N_AXES];
    memcpy (expect, base, sizeof expect);
    expect[TP_AXIS_RZ] += 0.5 * sin (2.0 * G_PI * (f % period) / period);
    assert_pose_params (tp_trajectory_pose_at (t, f), expect);
  }
  /* A quarter period in: the full amplitude. */
  {
    double p[TP_N_AXES];
    pose_params (tp_trajectory_pose_at (t, period / 4), p);
    assert_true (fabs (p[TP_AXIS_RZ] - (base[TP_AXIS_RZ] + 0.5)) < 1e-9);
  }
  tp_trajectory_free (t);

  expect_error (tp_trajectory_new_sine (base, TP_AXIS_X, 1.0, 1, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "period");
  expect_error (tp_trajectory_new_sine (base, TP_AXIS_X, INFINITY, 10, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "amplitude");
}

/* Uniform in base ± range, reproducible from the seed, different for another seed. */
static void
test_random (void **state)
{
  const double range[TP_N_AXES] = { 5.0, 5.0, 2.0, 5.0, 5.0, 20.0 };
  const double zero[TP_N_AXES] = { 0 };
  GError *error = NULL;
  TpTrajectory *a = tp_trajectory_new_random (base, range, 200, 7, &error);
  TpTrajectory *b = tp_trajectory_new_random (base, range, 200, 7, &error);
  TpTrajectory *c = tp_trajectory_new_random (base, range, 200, 8, &error);
  TpTrajectory *flat = tp_trajectory_new_random (base, zero, 3, 7, &error);
  double lo[TP_N_AXES], hi[TP_N_AXES];

  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (a), 200);
  for (int k = 0; k < TP_N_AXES; k++) {
    lo[k] = INFINITY;
    hi[k] = -INFINITY;
  }
  for (guint i = 0; i < 200; i++) {
    double p[TP_N_AXES];
    pose_params (tp_trajectory_get_position (a, i), p);
    for (int k = 0; k < TP_N_AXES; k++) {
      assert_true (fabs (p[k] - base[k]) <= range[k] + 1e-9);
      lo[k] = MIN (lo[k], p[k] - base[k]);
      hi[k] = MAX (hi[k], p[k] - base[k]);
    }
    assert_memory_equal (tp_trajectory_get_position (a, i), tp_trajectory_get_position (b, i),
        sizeof (TpPose));
  }
  /* 200 draws cover most of each range. */
  for (int k = 0; k < TP_N_AXES; k++)
    assert_true (lo[k] < -0.8 * range[k] && hi[k] > 0.8 * range[k]);
  assert_true (memcmp (tp_trajectory_get_position (a, 0), tp_trajectory_get_position (c, 0),
          sizeof (TpPose)) != 0);
  assert_pose_params (tp_trajectory_get_position (flat, 2), base);

  expect_error (tp_trajectory_new_random (base, range, 0, 7, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "random");
  {
    double negative[TP_N_AXES] = { 1, 1, -1, 1, 1, 1 };
    expect_error (tp_trajectory_new_random (base, negative, 3, 7, &error), &error,
        TAGPOSE_ERROR_INVALID_ARG, "range of z");
  }
  tp_trajectory_free (a);
  tp_trajectory_free (b);
  tp_trajectory_free (c);
  tp_trajectory_free (flat);
}

static void
test_new_from_poses (void **state)
{
  GError *error = NULL;
  TpPose poses[2];
  TpTrajectory *t;

  tp_pose_from_xyz_euler_deg (1, 2, 3, 4, 5, 6, &poses[0]);
  tp_pose_from_xyz_euler_deg (-1, -2, 30, -4, -5, -6, &poses[1]);
  t = tp_trajectory_new (poses, 2, 3, &error);
  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (t), 6);
  assert_memory_equal (tp_trajectory_pose_at (t, 2), &poses[0], sizeof (TpPose));
  assert_memory_equal (tp_trajectory_pose_at (t, 3), &poses[1], sizeof (TpPose));
  assert_memory_equal (tp_trajectory_pose_at (t, 6), &poses[0], sizeof (TpPose));
  tp_trajectory_free (t);

  expect_error (tp_trajectory_new (poses, 0, 1, &error), &error, TAGPOSE_ERROR_INVALID_ARG, "pose");
  expect_error (tp_trajectory_new (poses, 2, 0, &error), &error, TAGPOSE_ERROR_INVALID_ARG,
      "frames");
  poses[1].t[2] = NAN;
  expect_error (tp_trajectory_new (poses, 2, 1, &error), &error, TAGPOSE_ERROR_INVALID_ARG,
      "pose 1");
  {
    double bad[TP_N_AXES] = { 0, 0, INFINITY, 0, 0, 0 };
    expect_error (tp_trajectory_new_static (bad, &error), &error, TAGPOSE_ERROR_INVALID_ARG,
        "pose z");
  }
  tp_trajectory_free (NULL);
}

/* The specs of the tools' options; lengths in mm converted to the LUT unit. */
static void
test_parse_specs (void **state)
{
  GError *error = NULL;
  TpTrajectory *t;
  double p[TP_N_AXES];
  const char *bad_stairs[] = { "x,1,2", "x,1,2,3,4", "w,1,2,3", "x,a,2,3", "x,1,-1,3",
    "x,1,2,0", "x,1,100001,1", "x,nan,2,3" };
  const char *bad_sines[] = { "x,1", "q,1,10", "x,1,1", "x,b,10", "x,1,10.5" };

  /* 0.5 µm steps in x against a µm LUT: 0.5 LUT units. */
  t = tp_trajectory_parse_staircase ("X, 0.0005, 2, 3", base, 0.001, &error);
  g_assert_no_error (error);
  assert_int_equal (tp_trajectory_get_length (t), 15);
  pose_params (tp_trajectory_pose_at (t, 6), p);
  assert_true (fabs (p[0] - (base[0] + 1.0)) < 1e-9);
  tp_trajectory_free (t);
  /* Angles stay in degrees. */
  t = tp_trajectory_parse_staircase ("rz,0.02,1,1", base, 0.001, &error);
  g_assert_no_error (error);
  pose_params (tp_trajectory_pose_at (t, 1), p);
  assert_true (fabs (p[5] - (base[5] + 0.02)) < 1e-9);
  tp_trajectory_free (t);

  t = tp_trajectory_parse_sine ("z,0.1,4", base, 1.0, &error);
  g_assert_no_error (error);
  pose_params (tp_trajectory_pose_at (t, 1), p);
  assert_true (fabs (p[2] - (base[2] + 0.1)) < 1e-9);
  tp_trajectory_free (t);

  for (guint i = 0; i < G_N_ELEMENTS (bad_stairs); i++) {
    expect_error (tp_trajectory_parse_staircase (bad_stairs[i], base, 1.0, &error), &error,
        TAGPOSE_ERROR_INVALID_ARG, bad_stairs[i]);
  }
  for (guint i = 0; i < G_N_ELEMENTS (bad_sines); i++) {
    expect_error (tp_trajectory_parse_sine (bad_sines[i], base, 1.0, &error), &error,
        TAGPOSE_ERROR_INVALID_ARG, bad_sines[i]);
  }
  expect_error (tp_trajectory_parse_sine ("x,1,10", base, -1.0, &error), &error,
      TAGPOSE_ERROR_INVALID_ARG, "unit");
}

/* A posesink CSV: rows with a pose, one frame each; rows without are skipped and counted. */
static void
test_load (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "poses.csv", NULL);
  char *empty = g_build_filename (dir, "empty.csv", NULL);
  char *missing = g_build_filename (dir, "missing.csv", NULL);
  GString *csv = g_string_new (tp_pose_csv_header ());
  TpPoseRow row = { .pts_ns = -1, .valid = TRUE, .rms_px = NAN };
  TpTrajectory *t;
  guint skipped = 0;

  g_string_append_c (csv, '\n');
  for (int i = 0; i < 4; i++) {
    row.frame = i;
    row.valid = i != 1;
    tp_pose_from_xyz_euler_deg (i, -i, 70 + i, 0.5 * i, 0, 10 * i, &row.pose);
    tp_pose_row_to_csv (&row, csv);
  }
  assert_true (g_file_set_contents (path, csv->str, -1, NULL));
  t = tp_trajectory_load (path, &skipped, &error);
  g_assert_no_error (error);
  assert_int_equal (skipped, 1);
  assert_int_equal (tp_trajectory_get_length (t), 3);
  {
    const double expect[TP_N_AXES] = { 2, -2, 72, 1, 0, 20 };
    assert_pose_params (tp_trajectory_pose_at (t, 1), expect);
  }
  tp_trajectory_free (t);

  /* Only rows without a pose. */
  g_string_truncate (csv, 0);
  g_string_append_printf (csv, "%s\n", tp_pose_csv_header ());
  row.valid = FALSE;
  tp_pose_row_to_csv (&row, csv);
  assert_true (g_file_set_contents (empty, csv->str, -1, NULL));
  expect_error (tp_trajectory_load (empty, NULL, &error), &error, TAGPOSE_ERROR_NOT_FOUND, empty);
  expect_error (tp_trajectory_load (missing, NULL, &error), &error, TAGPOSE_ERROR_IO, missing);

  g_string_free (csv, TRUE);
  g_free (path);
  g_free (empty);
  g_free (missing);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* The truth row: the pose, the timestamp, and the tags the camera sees whole. */
static void
test_truth_row (void **state)
{
  GError *error = NULL;
  char *lut_path = tp_test_data_path ("h811.lut");
  char *cam_path = tp_test_data_path ("h811-camera.yml");
  TpLut *lut = tp_lut_load (lut_path, &error);
  const double home[TP_N_AXES] = { 0, 0, TP_H811_HOME_DISTANCE_MM, 0, 0, 0 };
  TpTrajectory *t = tp_trajectory_new_staircase (home, TP_AXIS_Z, 200.0, 1, 1, &error);
  TpCamera cam, corner;
  TpPoseRow row;

  g_assert_no_error (error);
  assert_true (tp_camera_load (cam_path, &cam, &error));
  tp_trajectory_truth_row (t, 0, 12345, lut, &cam, &row);
  assert_int_equal (row.frame, 0);
  assert_int_equal (row.pts_ns, 12345);
  assert_true (row.valid);
  assert_int_equal (row.tags_rejected, 0);
  assert_true (row.rms_px == 0.0);
  assert_memory_equal (&row.pose, tp_trajectory_pose_at (t, 0), sizeof (TpPose));
  /* At home the 13 mm view holds the 3 × 3 tags around the centre (3.7 mm pitch). */
  assert_int_equal (row.tags_used, 9);
  /* 200 mm further the whole 9 × 9 array (32 mm) is in view. */
  tp_trajectory_truth_row (t, 1, 0, lut, &cam, &row);
  assert_int_equal (row.frame, 1);
  assert_int_equal (row.tags_used, 81);
  /* A 64 × 64 px region in a corner of the sensor sees no tag whole. */
  corner = cam;
  corner.width = corner.height = 64;
  tp_trajectory_truth_row (t, 0, 0, lut, &corner, &row);
  assert_int_equal (row.tags_used, 0);

  tp_trajectory_free (t);
  tp_lut_free (lut);
  g_free (lut_path);
  g_free (cam_path);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_axes),
    cmocka_unit_test (test_pose_params_parse),
    cmocka_unit_test (test_static),
    cmocka_unit_test (test_staircase),
    cmocka_unit_test (test_sine),
    cmocka_unit_test (test_random),
    cmocka_unit_test (test_new_from_poses),
    cmocka_unit_test (test_parse_specs),
    cmocka_unit_test (test_load),
    cmocka_unit_test (test_truth_row),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
