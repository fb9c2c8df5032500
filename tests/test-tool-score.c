/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-tool-score.c — tagpose-score as a command: rows matched by frame whatever their order,
 * frames twice refused naming file, line and frame, a torn last line (posesink killed mid-row)
 * dropped with a warning, NUL bytes refused. And tagpose-steps, the other tool reading pose
 * tables, on a torn last line.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <glib/gstdio.h>

#include <tagpose/tagpose.h>

#include "tp-test-util.h"

#define N_FRAMES 10

typedef struct {
  char *dir;
  char *measured;         /* path of the measured table */
  char *truth;            /* path of the truth table */
} Fixture;

static int
setup (void **state)
{
  Fixture *f = g_new0 (Fixture, 1);
  f->dir = tp_test_tmpdir ();
  f->measured = g_build_filename (f->dir, "measured.csv", NULL);
  f->truth = g_build_filename (f->dir, "truth.csv", NULL);
  *state = f;
  return 0;
}

static int
teardown (void **state)
{
  Fixture *f = *state;
  tp_test_rmtree (f->dir);
  g_free (f->dir);
  g_free (f->measured);
  g_free (f->truth);
  g_free (f);
  return 0;
}

/* The truth of frame @frame: a pose about home that moves with the frame. */
static TpPoseRow
truth_row (guint64 frame)
{
  TpPoseRow row = { .frame = frame, .pts_ns = -1, .tags_used = 81, .valid = TRUE,
    .rms_px = NAN };
  tp_pose_from_xyz_euler_deg (0.5 * frame, -0.25, 73.173, 0.1 * frame, 0, 2.0, &row.pose);
  return row;
}

/* The measurement of frame @frame: the truth off by @frame µm in x and @frame micro-degrees
 * in rz. */
static TpPoseRow
measured_row (guint64 frame)
{
  TpPoseRow row = truth_row (frame);
  tp_pose_from_xyz_euler_deg (0.5 * frame + 1e-3 * frame, -0.25, 73.173, 0.1 * frame, 0,
      2.0 + 1e-6 * frame, &row.pose);
  row.tags_used = 80;
  return row;
}

/* Writes the rows of @frames (n of them) made by @make to @path, CSV with header. */
static void
write_rows (const char *path, TpPoseRow (*make) (guint64), const guint64 *frames, guint n,
    const char *tail)
{
  GString *s = g_string_new (tp_pose_csv_header ());
  GError *error = NULL;

  g_string_append_c (s, '\n');
  for (guint i = 0; i < n; i++) {
    TpPoseRow row = make (frames[i]);
    tp_pose_row_to_csv (&row, s);
  }
  if (tail != NULL)
    g_string_append (s, tail);
  g_file_set_contents (path, s->str, s->len, &error);
  g_assert_no_error (error);
  g_string_free (s, TRUE);
}

static int
run_score (const char *measured, const char *truth, const char *option, char **out,
    char **err)
{
  const char *args[] = { option ? option : measured, option ? measured : truth,
    option ? truth : NULL, NULL };
  return tp_test_run_tool ("tagpose-score", args, out, err);
}

/* The per-frame line of @frame in @out: its dx (µm) and drz (degrees). */
static void
frame_errors (const char *out, guint64 frame, double *dx_um, double *drz_deg)
{
  char **lines = g_strsplit (out, "\n", -1);
  gboolean found = FALSE;

  for (char **l = lines; *l != NULL && !found; l++) {
    guint64 f;
    int tags;
    double e[6];
    if (sscanf (*l, "%" G_GUINT64_FORMAT " %d %lf %lf %lf %lf %lf %lf", &f, &tags, &e[0], &e[1],
            &e[2], &e[3], &e[4], &e[5]) == 8 && f == frame) {
      *dx_um = e[0];
      *drz_deg = e[5];
      found = TRUE;
    }
  }
  g_strfreev (lines);
  if (!found)
    fail_msg ("no line for frame %" G_GUINT64_FORMAT " in:\n%s", frame, out);
}

/* Measured rows in another order than the truth, one frame not measured, one measured that
 * has no truth: each truth frame is scored against its own measurement. */
static void
test_matches_by_frame (void **state)
{
  Fixture *f = *state;
  const guint64 truth_frames[N_FRAMES] = { 7, 2, 9, 0, 4, 1, 8, 3, 6, 5 };
  const guint64 measured_frames[] = { 0, 1, 2, 4, 5, 6, 7, 8, 9, 123 };   /* no 3 */
  char *out = NULL, *err = NULL;

  write_rows (f->truth, truth_row, truth_frames, N_FRAMES, NULL);
  write_rows (f->measured, measured_row, measured_frames, G_N_ELEMENTS (measured_frames), NULL);
  assert_int_equal (run_score (f->measured, f->truth, NULL, &out, &err), 0);
  for (guint i = 0; i < N_FRAMES; i++) {
    double dx = NAN, drz = NAN;
    if (truth_frames[i] == 3)
      continue;
    frame_errors (out, truth_frames[i], &dx, &drz);
    /* printed with 4 and 6 decimals */
    assert_double_near (dx, (double) truth_frames[i], 1e-4);
    assert_double_near (drz, 1e-6 * truth_frames[i], 1.5e-6);
  }
  if (strstr (out, "     3    0   no pose") == NULL)
    fail_msg ("frame 3 is not reported without a pose:\n%s", out);
  assert_non_null (strstr (out, "scored 9 of 10 frames, 1 without pose"));
  g_free (out);
  g_free (err);

  /* with a limit, the missing frame fails the run */
  assert_int_equal (run_score (f->measured, f->truth, "--max-xy-um=100", &out, &err), 1);
  g_free (out);
  g_free (err);
}

/* A frame twice in either file is bad input (exit 2), naming the file, both lines and the
 * frame. */
static void
test_duplicate_frames (void **state)
{
  Fixture *f = *state;
  const guint64 frames[N_FRAMES] = { 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 };
  const guint64 twice[] = { 0, 1, 2, 3, 2, 5 };
  char *out = NULL, *err = NULL, *want;

  write_rows (f->truth, truth_row, frames, N_FRAMES, NULL);
  write_rows (f->measured, measured_row, twice, G_N_ELEMENTS (twice), NULL);
  assert_int_equal (run_score (f->measured, f->truth, NULL, &out, &err), 2);
  want = g_strdup_printf ("%s:6: frame 2 again (first on line 4)", f->measured);
  if (strstr (err, want) == NULL)
    fail_msg ("stderr does not say '%s':\n%s", want, err);
  g_free (want);
  g_free (out);
  g_free (err);

  write_rows (f->measured, measured_row, frames, N_FRAMES, NULL);
  write_rows (f->truth, truth_row, twice, G_N_ELEMENTS (twice), NULL);
  assert_int_equal (run_score (f->measured, f->truth, NULL, &out, &err), 2);
  want = g_strdup_printf ("%s:6: frame 2 again (first on line 4)", f->truth);
  if (strstr (err, want) == NULL)
    fail_msg ("stderr does not say '%s':\n%s", want, err);
  g_free (want);
  g_free (out);
  g_free (err);
}

/* A measured table whose last row was cut short (the pose sink killed or out of disk in the
 * middle of it): the rows before it are scored, the torn one dropped with a warning naming
 * file and line; the old tagpose-score refused the whole file. */
static void
test_torn_last_line (void **state)
{
  Fixture *f = *state;
  const guint64 frames[N_FRAMES] = { 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 };
  char *out = NULL, *err = NULL, *want;

  write_rows (f->truth, truth_row, frames, N_FRAMES, NULL);
  write_rows (f->measured, measured_row, frames, N_FRAMES - 1, "9,,80,0,4.509000000,-0.25");
  assert_int_equal (run_score (f->measured, f->truth, NULL, &out, &err), 0);
  want = g_strdup_printf ("tagpose-score: warning: %s:11: ", f->measured);
  if (strstr (err, want) == NULL || strstr (err, "dropped") == NULL)
    fail_msg ("stderr does not warn '%s...dropped':\n%s", want, err);
  assert_non_null (strstr (out, "scored 9 of 10 frames, 1 without pose"));
  g_free (want);
  g_free (out);
  g_free (err);
}

/* A NUL byte is bad input naming file and line (the old reader dropped the rows after it). */
static void
test_nul_byte (void **state)
{
  Fixture *f = *state;
  const guint64 frames[N_FRAMES] = { 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 };
  char *out = NULL, *err = NULL, *contents = NULL, *want;
  gsize len;
  GError *error = NULL;

  write_rows (f->truth, truth_row, frames, N_FRAMES, NULL);
  write_rows (f->measured, measured_row, frames, N_FRAMES, NULL);
  g_file_get_contents (f->measured, &contents, &len, &error);
  g_assert_no_error (error);
  *strstr (contents, "\n3,") = '\0';   /* the end of line 4 */
  g_file_set_contents (f->measured, contents, len, &error);
  g_assert_no_error (error);
  assert_int_equal (run_score (f->measured, f->truth, NULL, &out, &err), 2);
  want = g_strdup_printf ("%s:4: NUL byte", f->measured);
  if (strstr (err, want) == NULL)
    fail_msg ("stderr does not say '%s':\n%s", want, err);
  g_free (want);
  g_free (contents);
  g_free (out);
  g_free (err);
}

/* The x staircase of frame @frame for tagpose-steps --steps 1 --images 3: levels 0, 1, 0 of
 * 0.5 µm, a little scatter. */
static TpPoseRow
staircase_row (guint64 frame)
{
  TpPoseRow row = truth_row (frame);
  int level = frame / 3 == 1;
  tp_pose_from_xyz_euler_deg (0.0005 * level + 1e-5 * (frame % 3), -0.25, 73.173, 0, 0, 2.0,
      &row.pose);
  return row;
}

/* tagpose-steps reads the rows before a torn last line, warns naming file and line and scores
 * the staircase; the old tool refused the file (exit 2). */
static void
test_steps_torn_last_line (void **state)
{
  Fixture *f = *state;
  const guint64 frames[9] = { 0, 1, 2, 3, 4, 5, 6, 7, 8 };
  const char *dir = g_getenv ("TAGPOSE_TOOLS_DIR");
  char *tool = g_build_filename (dir ? dir : "tools", "tagpose-steps", NULL);
  const char *args[] = { "--axis", "x", "--step", "0.5um", "--steps", "1", "--images", "3",
    f->measured, NULL };
  char *out = NULL, *err = NULL, *want;
  gboolean built = g_file_test (tool, G_FILE_TEST_IS_EXECUTABLE);
  int status;

  g_free (tool);
  if (!built) {
    printf ("tagpose-steps is not built (-Devaluation): skipped\n");
    skip ();
  }
  write_rows (f->measured, staircase_row, frames, 9, "9,,81,0,0.00");
  status = tp_test_run_tool ("tagpose-steps", args, &out, &err);
  if (status == 2)
    fail_msg ("tagpose-steps refused the table:\n%s", err);
  want = g_strdup_printf ("tagpose-steps: warning: %s:11: ", f->measured);
  if (strstr (err, want) == NULL || strstr (err, "dropped") == NULL)
    fail_msg ("stderr does not warn '%s...dropped':\n%s", want, err);
  assert_non_null (strstr (out, "9 rows, 9 with a pose"));
  g_free (want);
  g_free (out);
  g_free (err);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown (test_matches_by_frame, setup, teardown),
    cmocka_unit_test_setup_teardown (test_duplicate_frames, setup, teardown),
    cmocka_unit_test_setup_teardown (test_torn_last_line, setup, teardown),
    cmocka_unit_test_setup_teardown (test_nul_byte, setup, teardown),
    cmocka_unit_test_setup_teardown (test_steps_torn_last_line, setup, teardown),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
