/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-tool-bench.c — tagpose-bench as a command, on the smallest workload it takes: 2 static
 * and 3 moving frames of a 612×512 camera (the paper's camera scaled by 1/4, so the tags look as
 * large in the field of view), one quad-decimate, a 4-frame soak. It must exit 0 and print, for
 * every sequence and configuration in order, its figures, finite and positive (or "-" where a
 * row has none), tracking only with the defaults, then the soak's line. Nothing is asserted on
 * speed. Bad options exit 2 naming the option.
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

/* A finite number >= 0, or fails. */
static double
non_negative (const char *text, const char *what, const char *line)
{
  char *end;
  double v = g_ascii_strtod (text, &end);
  if (end == text || *end != '\0' || !isfinite (v) || !(v >= 0.0))
    fail_msg ("%s '%s' is not a finite number >= 0 in '%s'", what, text, line);
  return v;
}

static const char *const columns[] = {
  "sequence", "config", "tags", "tracked", "lib_fps", "lib_cpu", "detect_ms", "fit_ms",
  "solve_ms", "fuse_ms", "err_xy_um", "err_z_um", "pipe_fps", "pipe_cpu", "lat_ms", "lat_max",
};

static void
test_smallest_run (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *camera = write_small_camera (dir, 4);
  char *camera_arg = g_strconcat ("--camera=", camera, NULL);
  const char *args[] = { "--frames=2", "--moving-frames=3", "--qd=2", "--soak-frames=4",
    "--solver=epnp", "--mode=per-tag", "--min-seconds=0", camera_arg, NULL };
  const char *const sequences[] = { "static", "moving" };
  const char *const configs[] = { "apriltag-qd2", "qd2", "auto", "defaults", "qd2-nt1" };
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
  assert_string_equal (lines[i], "rendering 2 static and 3 moving frames 612x512 ...");
  assert_true (++i < n && g_str_has_prefix (lines[i], "static: random poses"));
  assert_true (++i < n && g_str_has_prefix (lines[i], "pnp solver=epnp mode=per-tag; nthreads 0"));
  assert_true (++i < n && g_str_has_prefix (lines[i], "library and pipeline: steady state (the "
          "first frame left out) over whole passes of each sequence for at least 0 s"));
  assert_true (++i < n);
  char **fields = g_regex_split_simple ("\\s+", g_strstrip (lines[i]), 0, 0);
  assert_int_equal (g_strv_length (fields), G_N_ELEMENTS (columns));
  for (guint k = 0; k < G_N_ELEMENTS (columns); k++)
    assert_string_equal (fields[k], columns[k]);
  g_strfreev (fields);

  /* One row per sequence and configuration, in order; libapriltag's has no pipeline, no
   * stages after its search, no poses. */
  for (guint s = 0; s < G_N_ELEMENTS (sequences); s++)
    for (guint c = 0; c < G_N_ELEMENTS (configs); c++) {
      const gboolean bare = c == 0;
      assert_true (++i < n);
      char **cells = g_regex_split_simple ("\\s+", g_strstrip (lines[i]), 0, 0);
      if (g_strv_length (cells) != G_N_ELEMENTS (columns))
        fail_msg ("row '%s': expected %u fields", lines[i], (guint) G_N_ELEMENTS (columns));
      assert_string_equal (cells[0], sequences[s]);
      assert_string_equal (cells[1], configs[c]);
      for (guint k = 2; k < G_N_ELEMENTS (columns); k++) {
        if (bare && (k == 3 || k >= 7)) {
          assert_string_equal (cells[k], "-");
          continue;
        }
        if (k == 3) {
          /* The share of tracked frames: none but with the defaults. */
          assert_true (g_str_has_suffix (cells[k], "%"));
          cells[k][strlen (cells[k]) - 1] = '\0';
          double share = non_negative (cells[k], columns[k], lines[i]);
          assert_true (share <= 100.0);
          if (c != 3)
            assert_true (share == 0.0);
        } else if (k == 9 || k == 10 || k == 11 || (k == 6 && c == 3))
          /* fusion, errors: may round to 0; the defaults' search: none when every frame after
           * the first is tracked */
          non_negative (cells[k], columns[k], lines[i]);
        else
          positive (cells[k], columns[k], lines[i]);
      }
      g_strfreev (cells);
    }
  /* The soak, then nothing. */
  assert_true (++i < n);
  if (!g_str_has_prefix (lines[i], "soak: defaults, moving sequence cycled, 4 frames: ")
      || strstr (lines[i], "MB after 4 frames") == NULL || strstr (lines[i], "nan") != NULL)
    fail_msg ("soak line '%s'", lines[i]);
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
    { { "--qd=0", NULL }, "--qd" },
    { { "--qd=2.5", NULL }, "--qd" },
    { { "--nt=x", NULL }, "--nt" },
    { { "--nt=-1", NULL }, "--nt" },
    { { "--speed=0", NULL }, "--speed" },
    { { "--moving-frames=1", NULL }, "--moving-frames" },
    { { "--soak-frames=1", NULL }, "--soak-frames" },
    { { "--min-seconds=-1", NULL }, "--min-seconds" },
    { { "--mode=both", NULL }, "--mode" },
    { { "--solver=none", NULL }, "--solver" },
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
