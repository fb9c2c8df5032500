/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-plot.h — small line plots as images (cairo): axes with nice-number ticks, labels, title,
 * legend. Enough for a measurement series (the paper's Fig. 18), nothing more.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>

G_BEGIN_DECLS

/* One polyline. Plain value type; the arrays and the label are borrowed. */
typedef struct {
  const double *x;      /* n abscissae, or NULL for 0, 1, ..., n - 1 */
  const double *y;      /* n ordinates; a non-finite value leaves a gap in the line */
  int n;
  double rgb[3];        /* colour, each 0..1 */
  double line_width;    /* px; <= 0 gives 1.5 */
  const char *label;    /* legend entry (UTF-8), NULL for none */
} TpPlotSeries;

/* Figure settings. Plain value type; strings borrowed, UTF-8, NULL for none. */
typedef struct {
  int width, height;    /* image size, px, default 1200 × 700, each at least 200 */
  const char *title;
  const char *x_label;
  const char *y_label;
} TpPlotParams;

/* Fills @p with the defaults noted above. */
TP_API void tp_plot_params_init (TpPlotParams *p);

/* Where a drawn plot put its data: the axis ranges (data units) and the plot area (px, image
 * coordinates, y down). Plain value type. */
typedef struct {
  double x_min, x_max, y_min, y_max;
  double left, top, right, bottom;
} TpPlotFrame;

/* Image position (px) of the data point (@x, @y) in @frame. */
TP_API void tp_plot_frame_to_pixel (const TpPlotFrame *frame, double x, double y, double *px,
    double *py);

/* Ticks for the range [@lo, @hi] (@lo < @hi): the smallest step of 1, 2 or 5 times a power of ten
 * giving at most @max_ticks (>= 2) ticks at multiples of the step within the range. Writes the
 * first tick and the step; returns the number of ticks (>= 1 unless the range is empty). */
TP_API int tp_plot_nice_ticks (double lo, double hi, int max_ticks, double *first, double *step);

/* Draws @n_series series (n_series >= 1; together at least one finite point) into a new RGB
 * image of @params' size: 3 bytes per pixel (R, G, B), rows of 3·width bytes, g_free() it.
 * @frame (may be NULL) receives the layout. NULL with TAGPOSE_ERROR_INVALID_ARG on bad input. */
TP_API guint8 *tp_plot_render_rgb (const TpPlotParams *params, const TpPlotSeries *series,
    int n_series, TpPlotFrame *frame, GError **error);

/* The same plot written as a PNG file at @path (TAGPOSE_ERROR_IO naming @path when it cannot be
 * written). */
TP_API gboolean tp_plot_write_png (const char *path, const TpPlotParams *params,
    const TpPlotSeries *series, int n_series, GError **error);

G_END_DECLS
