/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-plot.c — line plots drawn with cairo (toy text API), to RGB memory or PNG. */
#include <tagpose/tp-plot.h>
#include <tagpose/tp-error.h>

#include <cairo.h>
#include <math.h>
#include <string.h>

#define FONT_FACE "DejaVu Sans"
#define TITLE_PX 18.0
#define LABEL_PX 15.0
#define TICK_PX 13.0
#define TICK_LEN 6.0
#define LEGEND_LINE 32.0
#define PAD 10.0

void
tp_plot_params_init (TpPlotParams *p)
{
  memset (p, 0, sizeof (*p));
  p->width = 1200;
  p->height = 700;
}

void
tp_plot_frame_to_pixel (const TpPlotFrame *frame, double x, double y, double *px, double *py)
{
  *px = frame->left + (x - frame->x_min) / (frame->x_max - frame->x_min)
      * (frame->right - frame->left);
  *py = frame->bottom - (y - frame->y_min) / (frame->y_max - frame->y_min)
      * (frame->bottom - frame->top);
}

/* Number of multiples of @step in [@lo, @hi], the first one in @first. The small slack keeps
 * ticks at the ends of a range that is itself a multiple of the step. */
static int
count_multiples (double lo, double hi, double step, double *first)
{
  double k0 = ceil (lo / step - 1e-9), k1 = floor (hi / step + 1e-9);
  *first = k0 * step;
  return k1 >= k0 ? (int) (k1 - k0) + 1 : 0;
}

int
tp_plot_nice_ticks (double lo, double hi, int max_ticks, double *first, double *step)
{
  static const double mantissas[] = { 1.0, 2.0, 5.0, 10.0 };
  double decade;
  int count = 0;

  g_return_val_if_fail (hi > lo && max_ticks >= 2, 0);
  decade = pow (10.0, floor (log10 ((hi - lo) / max_ticks)));
  for (guint i = 0; i < G_N_ELEMENTS (mantissas); i++) {
    *step = mantissas[i] * decade;
    count = count_multiples (lo, hi, *step, first);
    if (count <= max_ticks)
      break;
  }
  return count;
}

/* Tick label of @v for ticks @step apart: just enough decimals, no "-0". */
static void
format_tick (double v, double step, char *buf, gsize len)
{
  char fmt[16];
  int decimals = step >= 1.0 ? 0 : (int) ceil (-log10 (step) - 1e-9);

  if (fabs (v) < 1e-6 * step)
    v = 0.0;
  g_snprintf (fmt, sizeof (fmt), "%%.%df", decimals);
  g_ascii_formatd (buf, len, fmt, v);
}

/* Ranges of the finite points of all series; FALSE if there are none. */
static gboolean
data_extent (const TpPlotSeries *series, int n_series, double ext[4])
{
  gboolean any = FALSE;

  ext[0] = ext[2] = INFINITY;
  ext[1] = ext[3] = -INFINITY;
  for (int s = 0; s < n_series; s++)
    for (int i = 0; i < series[s].n; i++) {
      double x = series[s].x ? series[s].x[i] : i, y = series[s].y[i];
      if (!isfinite (x) || !isfinite (y))
        continue;
      ext[0] = MIN (ext[0], x);
      ext[1] = MAX (ext[1], x);
      ext[2] = MIN (ext[2], y);
      ext[3] = MAX (ext[3], y);
      any = TRUE;
    }
  return any;
}

/* Widens [*lo, *hi] by @margin of its width, or to a unit-sized range around a single value. */
static void
pad_range (double *lo, double *hi, double margin)
{
  double w = *hi - *lo;
  if (w <= 1e-12 * MAX (fabs (*lo), fabs (*hi))) {
    double half = *lo != 0.0 ? 0.01 * fabs (*lo) : 0.5;
    *lo -= half;
    *hi += half;
    return;
  }
  *lo -= margin * w;
  *hi += margin * w;
}

static double
text_width (cairo_t *cr, const char *text)
{
  cairo_text_extents_t te;
  cairo_text_extents (cr, text, &te);
  return te.x_advance;
}

/* Shows @text with its reference point placed by the fractions @ax (0 left .. 1 right) and @ay
 * (0 top .. 1 baseline-bottom) of its box at (@x, @y). */
static void
show_text_at (cairo_t *cr, const char *text, double x, double y, double ax, double ay)
{
  cairo_text_extents_t te;
  cairo_font_extents_t fe;

  cairo_text_extents (cr, text, &te);
  cairo_font_extents (cr, &fe);
  cairo_move_to (cr, x - ax * te.x_advance, y + (1.0 - ay) * fe.ascent * 0.75);
  cairo_show_text (cr, text);
}

static void
stroke_series (cairo_t *cr, const TpPlotFrame *f, const TpPlotSeries *s)
{
  gboolean pen_down = FALSE;

  cairo_set_source_rgb (cr, s->rgb[0], s->rgb[1], s->rgb[2]);
  cairo_set_line_width (cr, s->line_width > 0.0 ? s->line_width : 1.5);
  cairo_set_line_join (cr, CAIRO_LINE_JOIN_ROUND);
  cairo_set_line_cap (cr, CAIRO_LINE_CAP_ROUND);
  for (int i = 0; i < s->n; i++) {
    double x = s->x ? s->x[i] : i, y = s->y[i], px, py;
    if (!isfinite (x) || !isfinite (y)) {
      pen_down = FALSE;
      continue;
    }
    tp_plot_frame_to_pixel (f, x, y, &px, &py);
    if (pen_down)
      cairo_line_to (cr, px, py);
    else
      cairo_move_to (cr, px, py);
    pen_down = TRUE;
  }
  cairo_stroke (cr);
}

/* Points of all series inside the pixel rectangle (@x0, @y0, @w, @h). */
static int
points_inside (const TpPlotFrame *f, const TpPlotSeries *series, int n_series, double x0,
    double y0, double w, double h)
{
  int count = 0;
  for (int s = 0; s < n_series; s++)
    for (int i = 0; i < series[s].n; i++) {
      double px, py;
      tp_plot_frame_to_pixel (f, series[s].x ? series[s].x[i] : i, series[s].y[i], &px, &py);
      count += px >= x0 && px <= x0 + w && py >= y0 && py <= y0 + h;
    }
  return count;
}

/* The legend in the plot-area corner that hides the fewest data points. */
static void
draw_legend (cairo_t *cr, const TpPlotFrame *f, const TpPlotSeries *series, int n_series)
{
  double line_h = LABEL_PX * 1.5, w = 0.0, h, best_x = 0, best_y = 0;
  int n_entries = 0, best = G_MAXINT;

  cairo_set_font_size (cr, LABEL_PX);
  for (int s = 0; s < n_series; s++)
    if (series[s].label != NULL) {
      w = MAX (w, text_width (cr, series[s].label));
      n_entries++;
    }
  if (n_entries == 0)
    return;
  w += LEGEND_LINE + 3 * PAD;
  h = n_entries * line_h + PAD;
  for (int corner = 0; corner < 4; corner++) {
    double x = corner % 2 ? f->right - PAD - w : f->left + PAD;
    double y = corner < 2 ? f->top + PAD : f->bottom - PAD - h;
    int hidden = points_inside (f, series, n_series, x, y, w, h);
    /* top right first, as is usual, when corners tie */
    if (hidden < best || (hidden == best && corner == 1)) {
      best = hidden;
      best_x = x;
      best_y = y;
    }
  }
  cairo_rectangle (cr, best_x, best_y, w, h);
  cairo_set_source_rgba (cr, 1, 1, 1, 0.85);
  cairo_fill_preserve (cr);
  cairo_set_source_rgb (cr, 0.6, 0.6, 0.6);
  cairo_set_line_width (cr, 1.0);
  cairo_stroke (cr);
  for (int s = 0, k = 0; s < n_series; s++) {
    double y;
    if (series[s].label == NULL)
      continue;
    y = best_y + PAD / 2 + (k++ + 0.5) * line_h;
    cairo_set_source_rgb (cr, series[s].rgb[0], series[s].rgb[1], series[s].rgb[2]);
    cairo_set_line_width (cr, MAX (series[s].line_width, 2.0));
    cairo_move_to (cr, best_x + PAD, y);
    cairo_line_to (cr, best_x + PAD + LEGEND_LINE, y);
    cairo_stroke (cr);
    cairo_set_source_rgb (cr, 0, 0, 0);
    show_text_at (cr, series[s].label, best_x + 2 * PAD + LEGEND_LINE, y, 0.0, 0.5);
  }
}

/* Ticks and grid lines of one axis; @vertical for the y axis. */
static void
draw_axis (cairo_t *cr, const TpPlotFrame *f, gboolean vertical, int max_ticks)
{
  double lo = vertical ? f->y_min : f->x_min, hi = vertical ? f->y_max : f->x_max;
  double first, step;
  int n = tp_plot_nice_ticks (lo, hi, max_ticks, &first, &step);

  cairo_set_font_size (cr, TICK_PX);
  for (int k = 0; k < n; k++) {
    double v = first + k * step, px, py;
    char label[64];
    tp_plot_frame_to_pixel (f, vertical ? f->x_min : v, vertical ? v : f->y_min, &px, &py);
    /* grid line, snapped to the pixel grid */
    cairo_set_source_rgb (cr, 0.88, 0.88, 0.88);
    cairo_set_line_width (cr, 1.0);
    if (vertical) {
      py = floor (py) + 0.5;
      cairo_move_to (cr, f->left, py);
      cairo_line_to (cr, f->right, py);
    } else {
      px = floor (px) + 0.5;
      cairo_move_to (cr, px, f->top);
      cairo_line_to (cr, px, f->bottom);
    }
    cairo_stroke (cr);
    cairo_set_source_rgb (cr, 0, 0, 0);
    if (vertical) {
      cairo_move_to (cr, f->left - TICK_LEN, py);
      cairo_line_to (cr, f->left, py);
    } else {
      cairo_move_to (cr, px, f->bottom);
      cairo_line_to (cr, px, f->bottom + TICK_LEN);
    }
    cairo_stroke (cr);
    format_tick (v, step, label, sizeof (label));
    if (vertical)
      show_text_at (cr, label, f->left - TICK_LEN - 4, py, 1.0, 0.5);
    else
      show_text_at (cr, label, px, f->bottom + TICK_LEN + 4, 0.5, 0.0);
  }
}

/* Widest y tick label, px, at the tick font size. */
static double
y_labels_width (cairo_t *cr, double lo, double hi, int max_ticks)
{
  double first, step, w = 0.0;
  int n = tp_plot_nice_ticks (lo, hi, max_ticks, &first, &step);

  cairo_set_font_size (cr, TICK_PX);
  for (int k = 0; k < n; k++) {
    char label[64];
    format_tick (first + k * step, step, label, sizeof (label));
    w = MAX (w, text_width (cr, label));
  }
  return w;
}

/* The whole plot on a new RGB24 surface, or NULL with @error. */
static cairo_surface_t *
draw_plot (const TpPlotParams *p, const TpPlotSeries *series, int n_series, TpPlotFrame *out,
    GError **error)
{
  cairo_surface_t *surface;
  cairo_t *cr;
  TpPlotFrame f;
  double ext[4];
  int x_ticks, y_ticks;

  if (p->width < 200 || p->height < 200 || p->width > 20000 || p->height > 20000) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "plot size %d × %d px out of range (200..20000)", p->width, p->height);
    return NULL;
  }
  if (n_series < 1 || series == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "no series to plot");
    return NULL;
  }
  for (int s = 0; s < n_series; s++)
    if (series[s].n < 0 || (series[s].n > 0 && series[s].y == NULL)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "plot series %d has no data", s);
      return NULL;
    }
  if (!data_extent (series, n_series, ext)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "no finite point to plot");
    return NULL;
  }
  pad_range (&ext[0], &ext[1], 0.0);
  pad_range (&ext[2], &ext[3], 0.05);
  f.x_min = ext[0];
  f.x_max = ext[1];
  f.y_min = ext[2];
  f.y_max = ext[3];

  surface = cairo_image_surface_create (CAIRO_FORMAT_RGB24, p->width, p->height);
  cr = cairo_create (surface);
  cairo_select_font_face (cr, FONT_FACE, CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_source_rgb (cr, 1, 1, 1);
  cairo_paint (cr);

  y_ticks = MAX (2, (p->height - 120) / 60);
  x_ticks = MAX (2, (p->width - 160) / 110);
  f.left = PAD + (p->y_label ? LABEL_PX + PAD : 0.0)
      + y_labels_width (cr, f.y_min, f.y_max, y_ticks) + TICK_LEN + 6;
  f.right = p->width - 2 * PAD;
  f.top = p->title ? 2 * PAD + TITLE_PX : 2 * PAD;
  f.bottom = p->height - (PAD + TICK_LEN + 4 + TICK_PX + (p->x_label ? PAD + LABEL_PX : 0.0)
      + PAD);

  draw_axis (cr, &f, FALSE, x_ticks);
  draw_axis (cr, &f, TRUE, y_ticks);

  cairo_save (cr);
  cairo_rectangle (cr, f.left, f.top, f.right - f.left, f.bottom - f.top);
  cairo_clip (cr);
  for (int s = 0; s < n_series; s++)
    stroke_series (cr, &f, &series[s]);
  cairo_restore (cr);

  cairo_set_source_rgb (cr, 0, 0, 0);
  cairo_set_line_width (cr, 1.0);
  cairo_rectangle (cr, floor (f.left) + 0.5, floor (f.top) + 0.5,
      floor (f.right) - floor (f.left), floor (f.bottom) - floor (f.top));
  cairo_stroke (cr);

  cairo_set_font_size (cr, LABEL_PX);
  if (p->x_label)
    show_text_at (cr, p->x_label, (f.left + f.right) / 2, p->height - PAD, 0.5, 1.0);
  if (p->y_label) {
    cairo_save (cr);
    cairo_translate (cr, PAD, (f.top + f.bottom) / 2);
    cairo_rotate (cr, -G_PI / 2);
    show_text_at (cr, p->y_label, 0, 0, 0.5, 0.0);
    cairo_restore (cr);
  }
  if (p->title) {
    cairo_set_font_size (cr, TITLE_PX);
    show_text_at (cr, p->title, (f.left + f.right) / 2, PAD, 0.5, 0.0);
  }
  draw_legend (cr, &f, series, n_series);

  cairo_destroy (cr);
  cairo_surface_flush (surface);
  if (out != NULL)
    *out = f;
  return surface;
}

guint8 *
tp_plot_render_rgb (const TpPlotParams *params, const TpPlotSeries *series, int n_series,
    TpPlotFrame *frame, GError **error)
{
  cairo_surface_t *surface = draw_plot (params, series, n_series, frame, error);
  const guint8 *data;
  guint8 *rgb;
  int stride;

  if (surface == NULL)
    return NULL;
  data = cairo_image_surface_get_data (surface);
  stride = cairo_image_surface_get_stride (surface);
  rgb = g_malloc ((gsize) 3 * params->width * params->height);
  for (int r = 0; r < params->height; r++) {
    const guint32 *src = (const guint32 *) (data + (gsize) r * stride);
    guint8 *dst = rgb + (gsize) 3 * params->width * r;
    for (int c = 0; c < params->width; c++) {
      /* RGB24: native-endian 0x00RRGGBB */
      dst[3 * c] = (src[c] >> 16) & 0xff;
      dst[3 * c + 1] = (src[c] >> 8) & 0xff;
      dst[3 * c + 2] = src[c] & 0xff;
    }
  }
  cairo_surface_destroy (surface);
  return rgb;
}

gboolean
tp_plot_write_png (const char *path, const TpPlotParams *params, const TpPlotSeries *series,
    int n_series, GError **error)
{
  cairo_surface_t *surface = draw_plot (params, series, n_series, NULL, error);
  cairo_status_t status;

  if (surface == NULL)
    return FALSE;
  status = cairo_surface_write_to_png (surface, path);
  cairo_surface_destroy (surface);
  if (status != CAIRO_STATUS_SUCCESS) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: cannot write the PNG: %s", path,
        cairo_status_to_string (status));
    return FALSE;
  }
  return TRUE;
}
