/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-tool-bench.c — tagpose-bench as a command, on the smallest workload it takes: 2 frames of
 * a 612×512 camera (the paper's camera scaled by 1/4, so the tags look as large in the field of
 * view), two quad-decimate and two thread counts. It must exit 0 and print, for every
 * configuration in order, tags per frame and the frames per second of bare libapriltag and of
 * the pipeline, finite and positive. Nothing is asserted on speed. Bad options exit 2 naming the
 * option.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <glib.h>

#include "tp-test-util.h"

/* Runs tagpose-bench with @args (NULL-terminated); see tp_test_run_tool(). */
static int
run_bench (const char *const *args, char **out, char **err)
{
  return tp_test_run_tool ("tagpose-bench", args, out, err);
}

/* The paper's camera (data/h811-camera.yml) with width, height and the camera matrix scaled by
 * 1/@div, written to @dir. g_free() the path. */
static char *
write_small_camera (const char *dir, int div)
{
  char *path = g_build_filename (dir, "small-camera.yml", NULL);
  char *text = g_strdup_printf ("%%YAML:1.0\n---\n"
      "image_width: %d\nimage_height: %d\n"
      "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ %.17g, 0., %.17g, 0., %.17g, %.17g, 0., 0., 1. ]\n"
      "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
      "   data: [ 0., 0., 0., 0., 0. ]\n",
      2448 / div, 2048 / div, 13742.116 / div, 1224.0 / div, 13742.116 / div, 1024.0 / div);
  GError *error = NULL;
  if (!g_file_set_contents (path, text, -1, &error))
    fail_msg ("%s: %s", path, error->message);
  g_free (text);
  return path;
}

/* A finite, positive number, or fails. */
static double
positive (const char *text, const char *what, const char *line)
{
  char *end;
  double v = g_ascii_strtod (text, &end);
  if (end == text || *end != '\0' || !isfinite (v) || !(v > 0.0))
    fail_msg ("%s '%s' is not a finite positive number in '%s'", what, text, line);
  return v;
}

static void
test_smallest_run (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *camera = write_small_camera (dir, 4);
  char *camera_arg = g_strconcat ("--camera=", camera, NULL);
  const char *args[] = { "--frames=2", "--qd=1,2", "--nt=1,2", "--solver=epnp",
    "--mode=per-tag", camera_arg, NULL };
  const double qd[] = { 1, 1, 2, 2 };
  const int nt[] = { 1, 2, 1, 2 };
  char *out = NULL, *err = NULL;

  int status = run_bench (args, &out, &err);
  print_message ("%s%s", out, err);
  assert_int_equal (status, 0);

  char **lines = g_strsplit (out, "\n", -1);
  guint n = g_strv_length (lines), i = 0;
  /* What it renders and measures, then the table. */
  while (i < n && !g_str_has_prefix (lines[i], "rendering "))
    i++;
  assert_true (i < n);
  assert_string_equal (lines[i], "rendering 2 frames 612x512 ...");
  assert_true (++i < n);
  assert_string_equal (lines[i], "2 frames per measurement, pnp solver=epnp mode=per-tag");
  assert_true (++i < n);
  char **fields = g_regex_split_simple ("\\s+", g_strstrip (lines[i]), 0, 0);
  char *header = g_strjoinv (" ", fields);
  assert_string_equal (header, "QD NT tags/frame libapriltag_fps pipeline_fps");
  g_free (header);
  g_strfreev (fields);

  /* One row per configuration, QD outer and NT inner, in the order given. */
  for (guint c = 0; c < G_N_ELEMENTS (qd); c++) {
    assert_true (++i < n);
    char **cells = g_regex_split_simple ("\\s+", g_strstrip (lines[i]), 0, 0);
    if (g_strv_length (cells) != 5)
      fail_msg ("row '%s': expected 5 fields", lines[i]);
    assert_double_near (positive (cells[0], "QD", lines[i]), qd[c], 0.0);
    assert_int_equal ((int) positive (cells[1], "NT", lines[i]), nt[c]);
    positive (cells[2], "tags/frame", lines[i]);
    positive (cells[3], "libapriltag_fps", lines[i]);
    positive (cells[4], "pipeline_fps", lines[i]);
    g_strfreev (cells);
  }
  /* Nothing after the table. */
  while (++i < n)
    assert_string_equal (g_strstrip (lines[i]), "");

  g_strfreev (lines);
  g_free (out);
  g_free (err);
  g_free (camera_arg);
  g_free (camera);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* Bad options: exit status 2 before any work, the option named on stderr. */
static void
test_bad_options (void **state)
{
  static const struct {
    const char *args[3];
    const char *option;
  } cases[] = {
    { { "--frames=1", NULL }, "--frames" },
    { { "--frames=two", NULL }, "--frames" },
    { { "--qd=0.5", NULL }, "--qd" },
    { { "--qd=2,", NULL }, "--qd" },
    { { "--nt=1,x", NULL }, "--nt" },
    { { "--no-such-option", NULL }, "--no-such-option" },
  };

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *out = NULL, *err = NULL;
    int status = run_bench (cases[i].args, &out, &err);
    if (status != 2 || strstr (err, cases[i].option) == NULL || strstr (out, "rendering") != NULL)
      fail_msg ("%s: exit %d (want 2), stderr '%s' (want it to name %s), stdout '%s'",
          cases[i].args[0], status, err, cases[i].option, out);
    g_free (out);
    g_free (err);
  }
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_smallest_run),
    cmocka_unit_test (test_bad_options),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
