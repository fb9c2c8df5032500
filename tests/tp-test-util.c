/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-test-util.c — small helpers shared by the cmocka tests. */
#include "tp-test-util.h"

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <glib/gstdio.h>
#include <math.h>
#include <stdio.h>
#include <sys/wait.h>
#include <unistd.h>

void
tp_test_assert_double_near (double a, double b, double tol, const char *a_expr,
    const char *b_expr, const char *file, int line)
{
  if (a == b || fabs (a - b) <= tol)
    return;
  print_error ("ERROR: %s = %.17g, %s = %.17g: |difference| %.17g, tolerance %.17g\n",
      a_expr, a, b_expr, b, fabs (a - b), tol);
  _fail (file, line);
}

char *
tp_test_data_path (const char *name)
{
  const char *dir = g_getenv ("TAGPOSE_DATA_DIR");
  return g_build_filename (dir ? dir : "data", name, NULL);
}

char *
tp_test_tmpdir (void)
{
  GError *error = NULL;
  char *dir = g_dir_make_tmp ("tagpose-test-XXXXXX", &error);
  g_assert_no_error (error);
  return dir;
}

void
tp_test_rmtree (const char *dir)
{
  GDir *d = g_dir_open (dir, 0, NULL);
  const char *name;
  if (d == NULL)
    return;
  while ((name = g_dir_read_name (d)) != NULL) {
    char *path = g_build_filename (dir, name, NULL);
    if (g_file_test (path, G_FILE_TEST_IS_DIR))
      tp_test_rmtree (path);
    else
      g_unlink (path);
    g_free (path);
  }
  g_dir_close (d);
  g_rmdir (dir);
}

void
tp_test_corner_stats_add (CornerStats *s, const double got[4][2], const double want[4][2])
{
  double centre[2] = { 0, 0 };
  for (int c = 0; c < 4; c++) {
    centre[0] += 0.25 * want[c][0];
    centre[1] += 0.25 * want[c][1];
  }
  for (int c = 0; c < 4; c++) {
    double du = got[c][0] - want[c][0], dv = got[c][1] - want[c][1];
    double ru = want[c][0] - centre[0], rv = want[c][1] - centre[1];
    double e = hypot (du, dv);
    s->max = MAX (s->max, e);
    s->sum_sq += e * e;
    s->sum[0] += du;
    s->sum[1] += dv;
    s->sum_radial += (du * ru + dv * rv) / hypot (ru, rv);
    s->n++;
  }
}

double
tp_test_corner_stats_rms (const CornerStats *s)
{
  return sqrt (s->sum_sq / MAX (s->n, 1));
}

double
tp_test_corner_stats_mean (const CornerStats *s, int axis)
{
  return s->sum[axis] / MAX (s->n, 1);
}

double
tp_test_corner_stats_radial (const CornerStats *s)
{
  return s->sum_radial / MAX (s->n, 1);
}

void
tp_test_corner_stats_print (const char *what, const CornerStats *s)
{
  /* cmocka's print_message is a macro over printf */
  printf ("%s: %d corners, max %.4f px, RMS %.4f px, mean (%+.4f, %+.4f) px, mean radial "
      "%+.4f px\n", what, s->n, s->max, tp_test_corner_stats_rms (s),
      tp_test_corner_stats_mean (s, 0), tp_test_corner_stats_mean (s, 1),
      tp_test_corner_stats_radial (s));
}

/* In the child before exec: a pending alarm survives exec and kills a hung tool. */
static void
hang_guard (gpointer data)
{
  alarm (TP_TEST_HANG_GUARD_S);
}

int
tp_test_run_tool (const char *name, const char *const *args, char **out, char **err)
{
  const char *dir = g_getenv ("TAGPOSE_TOOLS_DIR");
  GPtrArray *argv = g_ptr_array_new_with_free_func (g_free);
  GError *error = NULL;
  int wait_status = -1;

  g_ptr_array_add (argv, g_build_filename (dir ? dir : "tools", name, NULL));
  for (const char *const *a = args; *a != NULL; a++)
    g_ptr_array_add (argv, g_strdup (*a));
  g_ptr_array_add (argv, NULL);
  if (!g_spawn_sync (NULL, (char **) argv->pdata, NULL, G_SPAWN_DEFAULT, hang_guard, NULL,
          out, err, &wait_status, &error))
    fail_msg ("cannot run %s: %s", (char *) argv->pdata[0], error->message);
  g_ptr_array_unref (argv);
  if (!WIFEXITED (wait_status))
    fail_msg ("%s did not exit (wait status 0x%x); stderr: %s", name, wait_status, *err);
  return WEXITSTATUS (wait_status);
}
