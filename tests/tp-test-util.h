/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-test-util.h — small helpers shared by the cmocka tests. */
#pragma once

#include <glib.h>

/* The bound on every wait for an event in the tests (EOS, an error message, a frame): it only
 * stops a hung test, far above any real delay on a loaded machine or under the sanitizers.
 * Seconds. No test passes or fails by how fast the machine is. */
#define TP_TEST_HANG_GUARD_S 600

/* Fails the running cmocka test unless |@a - @b| <= @tol, comparing as doubles (cmocka 1.1's
 * cmocka 1.1's float assertion casts to float and also passes within FLT_EPSILON relative). A NaN on
 * either side fails; equal infinities pass. The failure names both expressions and values
 * (%.17g), the difference, the tolerance, and the caller's file and line. */
#define assert_double_near(a, b, tol) \
  tp_test_assert_double_near ((a), (b), (tol), #a, #b, __FILE__, __LINE__)

void tp_test_assert_double_near (double a, double b, double tol, const char *a_expr,
    const char *b_expr, const char *file, int line);

/* Absolute path of a file in data/ (TAGPOSE_DATA_DIR). g_free() the result. */
char *tp_test_data_path (const char *name);

/* A fresh temporary directory for this test binary; removed by tp_test_rmtree(). */
char *tp_test_tmpdir (void);

/* Recursively removes @dir (a directory made by tp_test_tmpdir). */
void tp_test_rmtree (const char *dir);

/* Errors of detected or refined corners against the projected truth. Plain value type. */
typedef struct {
  double max;             /* largest error, px */
  double sum_sq;          /* sum of squared errors, px² */
  double sum[2];          /* sum of the error vectors, px */
  double sum_radial;      /* sum of the errors along centre -> corner (tag scale), px */
  int n;                  /* corners added */
} CornerStats;

/* Adds the four corners @got (px) of one tag against @want (px, the truth). */
void tp_test_corner_stats_add (CornerStats *s, const double got[4][2], const double want[4][2]);

/* RMS of the corner error distances, px. */
double tp_test_corner_stats_rms (const CornerStats *s);

/* Mean error vector component @axis (0 = u, 1 = v), px. */
double tp_test_corner_stats_mean (const CornerStats *s, int axis);

/* Mean error along centre -> corner (positive: the quad came out too big), px. */
double tp_test_corner_stats_radial (const CornerStats *s);

/* Prints "@what: N corners, max, RMS, mean, mean radial" with cmocka's print_message. */
void tp_test_corner_stats_print (const char *what, const CornerStats *s);

/* Runs the tool @name of the build (TAGPOSE_TOOLS_DIR) with @args (NULL-terminated), under
 * TP_TEST_HANG_GUARD_S; returns its exit status and its standard output and error in *@out
 * and *@err (g_free them). Fails the test when the tool cannot run or does not exit normally. */
int tp_test_run_tool (const char *name, const char *const *args, char **out, char **err);
