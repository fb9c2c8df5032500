/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-plot.c — line plots: nice ticks, layout, pixels of the drawn series, PNG output. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-plot.h>

static void
assert_ticks (double lo, double hi, int max_ticks, int count, double first, double step)
{
  double got_first = NAN, got_step = NAN;
  int got = tp_plot_nice_ticks (lo, hi, max_ticks, &got_first, &got_step);
  assert_int_equal (got, count);
  assert_double_near (got_step, step, 1e-12 * step);
  assert_double_near (got_first, first, 1e-9 * step);
}

static void
test_nice_ticks (void **state)
{
  /* [0, 10], 5 at most: step 1 gives 11, 2 gives 6, 5 gives 0, 5, 10 */
  assert_ticks (0.0, 10.0, 5, 3, 0.0, 5.0);
  /* step 1 for 11 ticks when allowed */
  assert_ticks (0.0, 10.0, 11, 11, 0.0, 1.0);
  /* [-0.23, 1.37], 6: (1.6/6 -> decade 0.1) 0.1 gives 16, 0.2 gives -0.2..1.2 = 8, 0.5 gives
   * 0, 0.5, 1 */
  assert_ticks (-0.23, 1.37, 6, 3, 0.0, 0.5);
  /* [0.0012, 0.0049], 4: 1e-4 38, 2e-4 19, 5e-4 7, 1e-3 gives 0.002, 0.003, 0.004 */
  assert_ticks (0.0012, 0.0049, 4, 3, 0.002, 0.001);
  /* far from zero: [73145.1, 73145.9], 5: 0.1 gives 9, 0.2 gives 73145.2 .. 73145.8 = 4 */
  assert_ticks (73145.1, 73145.9, 5, 4, 73145.2, 0.2);
  /* negative: [-7, -3], 3: 1 gives 5, 2 gives -6, -4 */
  assert_ticks (-7.0, -3.0, 3, 2, -6.0, 2.0);
}

/* The pixel of @rgb (width @w) at image position (@px, @py). */
static const guint8 *
pixel (const guint8 *rgb, int w, double px, double py)
{
  return rgb + 3 * ((gsize) floor (py) * w + (gsize) floor (px));
}

static gboolean
is_red (const guint8 *p)
{
  return p[0] > 150 && p[1] < 100 && p[2] < 100;
}

static gboolean
is_blue (const guint8 *p)
{
  return p[2] > 150 && p[0] < 100 && p[1] < 120;
}

static gboolean
is_white (const guint8 *p)
{
  return p[0] > 240 && p[1] > 240 && p[2] > 240;
}

/* Two horizontal lines: red at y = 1 (with a gap at x = 5), blue at y = 3 from x = 0 to 10. */
static const double red_y[11] = { 1, 1, 1, 1, 1, NAN, 1, 1, 1, 1, 1 };
static const double blue_y[2] = { 3, 3 };
static const double blue_x[2] = { 0, 10 };

static void
two_lines (TpPlotSeries series[2])
{
  memset (series, 0, 2 * sizeof (TpPlotSeries));
  series[0] = (TpPlotSeries) { .x = NULL, .y = red_y, .n = 11, .rgb = { 1, 0, 0 },
    .line_width = 3, .label = "red" };
  series[1] = (TpPlotSeries) { .x = blue_x, .y = blue_y, .n = 2, .rgb = { 0, 0, 1 },
    .line_width = 3, .label = "blue" };
}

static void
test_render_layout_and_pixels (void **state)
{
  TpPlotParams params;
  TpPlotSeries series[2];
  TpPlotFrame f;
  GError *error = NULL;
  guint8 *rgb;
  double px, py;

  tp_plot_params_init (&params);
  assert_int_equal (params.width, 1200);
  assert_int_equal (params.height, 700);
  params.width = 600;
  params.height = 400;
  params.title = "Two lines";
  params.x_label = "index";
  params.y_label = "value";
  two_lines (series);
  rgb = tp_plot_render_rgb (&params, series, 2, &f, &error);
  g_assert_no_error (error);
  assert_non_null (rgb);

  /* x spans the data exactly, y the data [1, 3] padded by 5 % of 2 each side */
  assert_double_near (f.x_min, 0.0, 1e-12);
  assert_double_near (f.x_max, 10.0, 1e-12);
  assert_double_near (f.y_min, 0.9, 1e-12);
  assert_double_near (f.y_max, 3.1, 1e-12);
  assert_true (f.left > 20 && f.left < f.right && f.right < 600);
  assert_true (f.top > 20 && f.top < f.bottom && f.bottom < 400);
  tp_plot_frame_to_pixel (&f, f.x_min, f.y_min, &px, &py);
  assert_double_near (px, f.left, 1e-9);
  assert_double_near (py, f.bottom, 1e-9);
  tp_plot_frame_to_pixel (&f, f.x_max, f.y_max, &px, &py);
  assert_double_near (px, f.right, 1e-9);
  assert_double_near (py, f.top, 1e-9);

  /* the lines where the frame puts them; the gap around the NaN at x = 5 stays empty */
  tp_plot_frame_to_pixel (&f, 2.5, 1.0, &px, &py);
  assert_true (is_red (pixel (rgb, 600, px, py)));
  tp_plot_frame_to_pixel (&f, 7.5, 1.0, &px, &py);
  assert_true (is_red (pixel (rgb, 600, px, py)));
  tp_plot_frame_to_pixel (&f, 5.0, 1.0, &px, &py);
  assert_false (is_red (pixel (rgb, 600, px, py)));
  tp_plot_frame_to_pixel (&f, 2.5, 3.0, &px, &py);
  assert_true (is_blue (pixel (rgb, 600, px, py)));
  /* between them: background or a grey grid line, no colour */
  tp_plot_frame_to_pixel (&f, 2.55, 2.05, &px, &py);
  {
    const guint8 *p = pixel (rgb, 600, px, py);
    assert_true (p[0] == p[1] && p[1] == p[2] && p[0] > 200);
  }
  /* the margins carry text: some dark pixels left of the axis (tick labels, y label) */
  {
    int dark = 0;
    for (int r = (int) f.top; r < (int) f.bottom; r++)
      for (int c = 0; c < (int) f.left - 8; c++)   /* left of the tick marks */
        dark += pixel (rgb, 600, c, r)[0] < 100;
    assert_true (dark > 50);
  }
  /* outside the frame, right margin, mid-height: untouched */
  assert_true (is_white (pixel (rgb, 600, f.right + 5, (f.top + f.bottom) / 2)));
  g_free (rgb);
}

static void
test_write_png (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "plot.png", NULL);
  char *bad = g_build_filename (dir, "no-such-dir", "plot.png", NULL);
  TpPlotParams params;
  TpPlotSeries series[2];
  TpPlotFrame f;
  GError *error = NULL;
  guint8 *grey, *rgb;
  int w = 0, h = 0;
  double px, py;

  tp_plot_params_init (&params);
  two_lines (series);
  assert_true (tp_plot_write_png (path, &params, series, 2, &error));
  g_assert_no_error (error);
  grey = tp_read_png_gray8 (path, &w, &h, &error);
  g_assert_no_error (error);
  assert_int_equal (w, 1200);
  assert_int_equal (h, 700);
  /* the file holds the same picture as the memory rendering */
  rgb = tp_plot_render_rgb (&params, series, 2, &f, &error);
  g_assert_no_error (error);
  tp_plot_frame_to_pixel (&f, 2.5, 1.0, &px, &py);
  assert_true (is_red (pixel (rgb, w, px, py)));
  assert_true (grey[(int) py * w + (int) px] < 150);
  assert_true (grey[(int) py * w + w - 3] > 240);
  g_free (grey);
  g_free (rgb);

  assert_false (tp_plot_write_png (bad, &params, series, 2, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO);
  assert_non_null (strstr (error->message, bad));
  g_clear_error (&error);

  tp_test_rmtree (dir);
  g_free (bad);
  g_free (path);
  g_free (dir);
}

static void
test_bad_input (void **state)
{
  TpPlotParams params;
  TpPlotSeries series[2];
  const double nans[2] = { NAN, INFINITY };
  TpPlotSeries empty = { .y = nans, .n = 2 };
  TpPlotSeries no_data = { .y = NULL, .n = 3 };
  GError *error = NULL;

  tp_plot_params_init (&params);
  two_lines (series);
  assert_null (tp_plot_render_rgb (&params, series, 0, NULL, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_null (tp_plot_render_rgb (&params, &empty, 1, NULL, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_null (tp_plot_render_rgb (&params, &no_data, 1, NULL, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  params.width = 100;
  assert_null (tp_plot_render_rgb (&params, series, 2, NULL, &error));
  g_assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
}

static void
test_single_value_range (void **state)
{
  /* one point: both ranges widen around it instead of collapsing */
  const double y[1] = { 5.0 };
  TpPlotSeries s = { .y = y, .n = 1, .rgb = { 0, 0, 0 } };
  TpPlotParams params;
  TpPlotFrame f;
  GError *error = NULL;
  guint8 *rgb;

  tp_plot_params_init (&params);
  rgb = tp_plot_render_rgb (&params, &s, 1, &f, &error);
  g_assert_no_error (error);
  assert_double_near (f.x_min, -0.5, 1e-12);
  assert_double_near (f.x_max, 0.5, 1e-12);
  assert_double_near (f.y_min, 4.95, 1e-12);
  assert_double_near (f.y_max, 5.05, 1e-12);
  g_free (rgb);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_nice_ticks),
    cmocka_unit_test (test_render_layout_and_pixels),
    cmocka_unit_test (test_write_png),
    cmocka_unit_test (test_bad_input),
    cmocka_unit_test (test_single_value_range),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
