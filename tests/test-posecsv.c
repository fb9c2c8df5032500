/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-posecsv.c — pose table rows (CSV, JSON lines) and the CSV loader. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tp-error.h>
#include <tagpose/tp-posecsv.h>

#define HEADER "frame,pts_ns,tags_used,tags_rejected,x,y,z,rx,ry,rz,qw,qx,qy,qz,rms_px"

typedef struct {
  char *dir;
  char *path;
} Fixture;

static int
setup (void **state)
{
  Fixture *f = g_new0 (Fixture, 1);
  f->dir = tp_test_tmpdir ();
  f->path = g_build_filename (f->dir, "poses.csv", NULL);
  *state = f;
  return 0;
}

static int
teardown (void **state)
{
  Fixture *f = *state;
  tp_test_rmtree (f->dir);
  g_free (f->dir);
  g_free (f->path);
  g_free (f);
  return 0;
}

static void
write_file (const char *path, const char *text)
{
  GError *error = NULL;
  g_file_set_contents (path, text, -1, &error);
  g_assert_no_error (error);
}

static TpPoseRow
example_row (void)
{
  TpPoseRow row = { .frame = 7, .pts_ns = 700000000, .tags_used = 4, .tags_rejected = 1,
    .valid = TRUE, .rms_px = 0.0375 };
  tp_pose_from_xyz_euler_deg (1.5, -2.25, 48.0, 0.0, 0.0, 90.0, &row.pose);
  return row;
}

static void
test_header (void **state)
{
  assert_string_equal (tp_pose_csv_header (), HEADER);
}

static void
test_row_without_pose (void **state)
{
  TpPoseRow row = { .frame = 3, .pts_ns = 300000000, .valid = FALSE, .rms_px = NAN };
  GString *s = g_string_new (NULL);

  tp_pose_row_to_csv (&row, s);
  assert_string_equal (s->str, "3,300000000,0,0,,,,,,,,,,,\n");
  g_string_truncate (s, 0);
  tp_pose_row_to_json (&row, s);
  assert_string_equal (s->str, "{\"frame\":3,\"pts_ns\":300000000,\"tags_used\":0,"
      "\"tags_rejected\":0,\"x\":null,\"y\":null,\"z\":null,\"rx\":null,\"ry\":null,"
      "\"rz\":null,\"qw\":null,\"qx\":null,\"qy\":null,\"qz\":null,\"rms_px\":null}\n");
  /* no timestamp, but an RMS */
  row.pts_ns = -1;
  row.rms_px = 2.5;
  g_string_truncate (s, 0);
  tp_pose_row_to_csv (&row, s);
  assert_string_equal (s->str, "3,,0,0,,,,,,,,,,,2.500000\n");
  g_string_free (s, TRUE);
}

static void
test_row_with_pose (void **state)
{
  TpPoseRow row = example_row ();
  GString *s = g_string_new (NULL);

  /* 90° about z: q = (√½, 0, 0, √½); zeros are printed unsigned */
  tp_pose_row_to_csv (&row, s);
  assert_string_equal (s->str, "7,700000000,4,1,1.500000000,-2.250000000,48.000000000,"
      "0.000000000,0.000000000,90.000000000,0.707106781187,0.000000000000,0.000000000000,"
      "0.707106781187,0.037500\n");
  g_string_truncate (s, 0);
  tp_pose_row_to_json (&row, s);
  assert_string_equal (s->str, "{\"frame\":7,\"pts_ns\":700000000,\"tags_used\":4,"
      "\"tags_rejected\":1,\"x\":1.500000000,\"y\":-2.250000000,\"z\":48.000000000,"
      "\"rx\":0.000000000,\"ry\":0.000000000,\"rz\":90.000000000,\"qw\":0.707106781187,"
      "\"qx\":0.000000000000,\"qy\":0.000000000000,\"qz\":0.707106781187,\"rms_px\":0.037500}\n");
  g_string_free (s, TRUE);
}

static void
test_round_trip (void **state)
{
  Fixture *f = *state;
  GRand *rng = g_rand_new_with_seed (11);
  GString *s = g_string_new (HEADER "\n");
  TpPoseRow rows[200];
  GError *error = NULL;
  GArray *back;

  for (int i = 0; i < 200; i++) {
    TpPoseRow *r = &rows[i];
    memset (r, 0, sizeof *r);
    r->frame = G_MAXUINT64 - 1000 + i;
    r->pts_ns = i % 7 == 0 ? -1 : (gint64) i * 33333333 + (G_GINT64_CONSTANT (1) << 40);
    r->tags_used = i % 10;
    r->tags_rejected = i % 3;
    r->valid = i % 5 != 0;
    r->rms_px = i % 4 == 0 ? NAN : g_rand_double_range (rng, 0, 3);
    tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -1000, 1000),
        g_rand_double_range (rng, -1000, 1000), g_rand_double_range (rng, 0, 1000),
        g_rand_double_range (rng, -180, 180), g_rand_double_range (rng, -90, 90),
        g_rand_double_range (rng, -180, 180), &r->pose);
    tp_pose_row_to_csv (r, s);
  }
  write_file (f->path, s->str);
  back = tp_pose_csv_load (f->path, &error);
  g_assert_no_error (error);
  assert_int_equal (back->len, 200);
  for (int i = 0; i < 200; i++) {
    const TpPoseRow *a = &rows[i], *b = &g_array_index (back, TpPoseRow, i);
    assert_true (a->frame == b->frame);
    assert_true (a->pts_ns == b->pts_ns);
    assert_int_equal (a->tags_used, b->tags_used);
    assert_int_equal (a->tags_rejected, b->tags_rejected);
    assert_int_equal (a->valid, b->valid);
    if (isnan (a->rms_px))
      assert_true (isnan (b->rms_px));
    else
      assert_true (fabs (a->rms_px - b->rms_px) <= 5e-7);
    if (a->valid) {
      /* translation to 1e-9 mm printing: better than a nanometre (1e-6 mm) by far */
      for (int k = 0; k < 3; k++)
        assert_true (fabs (a->pose.t[k] - b->pose.t[k]) <= 5.1e-10);
      /* rotation from the 12-decimal quaternion: ~1e-12 rad, far below a micro-degree */
      assert_true (tp_rot_angle_between (a->pose.R, b->pose.R) < 5e-12);
    } else {
      TpPose id;
      tp_pose_identity (&id);
      assert_memory_equal (&b->pose, &id, sizeof id);
    }
  }
  g_array_unref (back);
  g_string_free (s, TRUE);
  g_rand_free (rng);
}

static void
test_load_euler_only_crlf (void **state)
{
  Fixture *f = *state;
  GError *error = NULL;
  GArray *rows;
  const TpPoseRow *r;
  double xyz[3], e[3];

  /* header with trailing spaces, CRLF, fields with blanks, blank last lines */
  write_file (f->path, HEADER "  \r\n"
      "12, 5 ,2,0,0.25,-0.5,40,10.5,-3.25,45,,,,,0.1\r\n"
      "13,6,0,0,,,,,,,,,,,\r\n"
      "\r\n\n");
  rows = tp_pose_csv_load (f->path, &error);
  g_assert_no_error (error);
  assert_int_equal (rows->len, 2);
  r = &g_array_index (rows, TpPoseRow, 0);
  assert_true (r->frame == 12 && r->pts_ns == 5 && r->tags_used == 2 && r->valid);
  tp_pose_to_xyz_euler_deg (&r->pose, xyz, e);
  assert_true (xyz[0] == 0.25 && xyz[1] == -0.5 && xyz[2] == 40.0);
  assert_true (fabs (e[0] - 10.5) < 1e-12 && fabs (e[1] + 3.25) < 1e-12
      && fabs (e[2] - 45.0) < 1e-12);
  assert_true (r->rms_px == 0.1);
  r = &g_array_index (rows, TpPoseRow, 1);
  assert_true (r->frame == 13 && !r->valid && isnan (r->rms_px));
  g_array_unref (rows);

  /* a header alone is an empty table */
  write_file (f->path, HEADER "\n");
  rows = tp_pose_csv_load (f->path, &error);
  g_assert_no_error (error);
  assert_int_equal (rows->len, 0);
  g_array_unref (rows);
}

static void
test_load_prefers_quaternion (void **state)
{
  Fixture *f = *state;
  GError *error = NULL;
  GArray *rows;
  double Rz90[9] = { 0, -1, 0, 1, 0, 0, 0, 0, 1 };

  /* Euler says identity, the quaternion 90° about z: the quaternion wins */
  write_file (f->path, HEADER "\n1,,1,0,0,0,0,0,0,0,0.707106781187,0,0,0.707106781187,\n");
  rows = tp_pose_csv_load (f->path, &error);
  g_assert_no_error (error);
  assert_int_equal (rows->len, 1);
  for (int i = 0; i < 9; i++)
    assert_true (fabs (g_array_index (rows, TpPoseRow, 0).pose.R[i] - Rz90[i]) < 1e-12);
  g_array_unref (rows);
}

static void
expect_parse_error (const char *path, const char *text, const char *line, const char *what)
{
  GError *error = NULL;
  char *prefix = g_strdup_printf ("%s:%s: ", path, line);
  GArray *rows;

  write_file (path, text);
  rows = tp_pose_csv_load (path, &error);
  assert_null (rows);
  assert_non_null (error);
  if (!g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE) || !g_str_has_prefix (error->message, prefix)
      || strstr (error->message, what) == NULL)
    fail_msg ("unexpected error '%s' for:\n%s", error->message, text);
  g_error_free (error);
  g_free (prefix);
}

static void
test_load_malformed (void **state)
{
  Fixture *f = *state;
  const char *good = "1,2,3,0,1,2,3,0,0,0,1,0,0,0,0.5\n";
  char *text;

  expect_parse_error (f->path, "", "1", "header");
  expect_parse_error (f->path, "frame,pts_ns,x\n", "1", "header");
  expect_parse_error (f->path, HEADER ",extra\n", "1", "header");
  /* line numbers count blank lines */
  text = g_strconcat (HEADER "\n", good, "\n", "1,2,3,0,1,2,3,0,0,0,1,0,0,0\n", NULL);
  expect_parse_error (f->path, text, "4", "expected 15 comma-separated fields, found 14");
  g_free (text);
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,0,0,0,1,0,0,0,0.5,9\n", "2", "found 16");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,abc,3,0,0,0,1,0,0,0,0.5\n", "2",
      "y: 'abc' is not a finite number");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,0,0,0,1,0,0,0,0.5x\n", "2", "rms_px");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,nan,0,0,0,1,0,0,0,0.5\n", "2", "z: 'nan'");
  expect_parse_error (f->path, HEADER "\n-1,2,3,0,1,2,3,0,0,0,1,0,0,0,0.5\n", "2", "frame");
  expect_parse_error (f->path, HEADER "\n1,2,-3,0,1,2,3,0,0,0,1,0,0,0,0.5\n", "2", "tags_used");
  expect_parse_error (f->path, HEADER "\n1,2,3,1.5,1,2,3,0,0,0,1,0,0,0,0.5\n", "2",
      "tags_rejected");
  expect_parse_error (f->path, HEADER "\n1,x,3,0,1,2,3,0,0,0,1,0,0,0,0.5\n", "2", "pts_ns");
  /* incomplete poses */
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,,3,0,0,0,1,0,0,0,0.5\n", "2", "x, y, z");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,,,,0,0,0,1,0,0,0,0.5\n", "2", "x, y, z");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,0,,0,,,,,0.5\n", "2", "rx, ry, rz");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,,,,1,0,0,,0.5\n", "2", "qw, qx");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,,,,,,,,0.5\n", "2", "a pose needs");
  expect_parse_error (f->path, HEADER "\n1,2,3,0,1,2,3,,,,0.5,0,0,0,0.5\n", "2",
      "quaternion norm 0.5");
}

static void
test_load_missing_file (void **state)
{
  Fixture *f = *state;
  GError *error = NULL;
  char *path = g_build_filename (f->dir, "absent.csv", NULL);
  assert_null (tp_pose_csv_load (path, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_true (g_str_has_prefix (error->message, path));
  g_error_free (error);
  g_free (path);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_header),
    cmocka_unit_test (test_row_without_pose),
    cmocka_unit_test (test_row_with_pose),
    cmocka_unit_test_setup_teardown (test_round_trip, setup, teardown),
    cmocka_unit_test_setup_teardown (test_load_euler_only_crlf, setup, teardown),
    cmocka_unit_test_setup_teardown (test_load_prefers_quaternion, setup, teardown),
    cmocka_unit_test_setup_teardown (test_load_malformed, setup, teardown),
    cmocka_unit_test_setup_teardown (test_load_missing_file, setup, teardown),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
