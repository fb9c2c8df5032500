/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-arraydoc.c — printable drawings of a tag array: SVG, PDF and PNG through cairo.
 *
 * One drawing function, with user space in page millimetres, serves every output: the vector
 * surfaces scale it to points, the raster to pixels. Each tag is one path, the outline of its
 * filled modules traced on the module grid: an edge between two filled modules is never part of
 * it, so no viewer, printer or laser can show a seam there. Module (col, row) of
 * apriltag_to_image() sits at tag-frame x = (col − total_width/2)·module, y likewise, mapped
 * through the tag's pose and projected onto the array plane, exactly where tp_render puts it.
 * Texts are outlines (cairo_text_path), so laser software sees nothing but filled paths; glyph
 * metrics are unhinted so that the layout and every surface agree.
 */
#include <tagpose/tp-arraydoc.h>

#include <math.h>
#include <string.h>

#include <apriltag/apriltag.h>
#include <cairo.h>
#include <cairo-pdf.h>
#include <cairo-svg.h>

#include <tagpose/tp-error.h>
#include "tp-family.h"
#include "tp-maths.h"
#include <tagpose/tp-render.h>

#define PT_PER_MM (72.0 / 25.4)
#define DEFAULT_PX_PER_MM (600.0 / 25.4)
#define MAX_TILT_DEG 1.0
#define MAX_LENGTH_MM 1000.0      /* bound on margin, scale bar and label height */
#define MAX_RASTER_SIDE 32767     /* cairo's image surface limit, px */
#define OVERLAP_TOLERANCE_MM 1e-6
#define FONT_FAMILY "sans-serif"
/* Text metrics are measured at this scale (px per mm), where FreeType's 1/64 px steps vanish. */
#define MEASURE_PX_PER_MM 100.0

/* Page furniture, mm. */
#define CAPTION_GAP 5.0           /* the array (and its labels) to the scale bar's ticks */
#define BAR_THICKNESS 0.3
#define TICK_WIDTH 0.1
#define TICK_MAJOR 2.0
#define TICK_MINOR 1.0
#define SCALE_FONT 2.0
#define SCALE_LABEL_GAP 0.6       /* bar to its labels */
#define TITLE_FONT 3.0
#define INFO_FONT 1.8
#define LINE_GAP 1.5              /* between the blocks of the caption */
/* Id labels: ink starts this many label heights below the tag's square; the automatic font
 * size is the smallest space below a square over LABEL_FILL. */
#define LABEL_GAP 0.2
#define LABEL_FILL 1.5
#define MIN_AUTO_LABEL_MM 0.01

/* One tag on the page, in array millimetres (array coordinates · mm per unit). */
typedef struct {
  const TpLutTag *tag;
  cairo_matrix_t to_mm;   /* module coordinates (col, row from the square's corner) -> mm */
  double square[4][2];    /* corners of the total-width square */
  double content[4][2];   /* corners of the square holding the tag's non-white modules */
  double box[4];          /* bounding box of @square: xmin, ymin, xmax, ymax */
  char label[16];
} DocTag;

typedef struct {
  TpArrayDocOptions opt;
  TpArrayDocLayout layout;
  const TpFamily *entry;
  apriltag_family_t *family;
  GArray *tags;           /* DocTag */
  char *title;            /* NULL for none */
  char *info;
  char *bar_label;        /* "10 mm" */
  double content[4];      /* bounding box of squares and labels, array mm */
  double title_top, info_top;   /* page mm */
} Doc;

void
tp_arraydoc_options_init (TpArrayDocOptions *options)
{
  options->title = NULL;
  options->invert = FALSE;
  options->label_ids = FALSE;
  options->label_height = 0.0;
  options->margin = 10.0;
  options->scale_bar = 10.0;
  options->px_per_mm = DEFAULT_PX_PER_MM;
}

/* Unhinted black fills in @cr, so that layout and output measure text alike. */
static void
setup_context (cairo_t *cr)
{
  cairo_font_options_t *fo = cairo_font_options_create ();
  cairo_font_options_set_hint_style (fo, CAIRO_HINT_STYLE_NONE);
  cairo_font_options_set_hint_metrics (fo, CAIRO_HINT_METRICS_OFF);
  cairo_set_font_options (cr, fo);
  cairo_font_options_destroy (fo);
  cairo_select_font_face (cr, FONT_FAMILY, CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_source_rgb (cr, 0.0, 0.0, 0.0);
  cairo_set_fill_rule (cr, CAIRO_FILL_RULE_WINDING);
}

/* Ink extents of @text at font size @size (user units). */
static void
text_ink (cairo_t *cr, const char *text, double size, cairo_text_extents_t *ink)
{
  cairo_set_font_size (cr, size);
  cairo_text_extents (cr, text, ink);
}

/* Adds @text's outline to the path, its ink's top edge at @top and its left edge (or its
 * centre, if @centred) at @x. */
static void
text_path_at (cairo_t *cr, const char *text, double size, double x, double top,
    gboolean centred)
{
  cairo_text_extents_t ink;
  text_ink (cr, text, size, &ink);
  cairo_move_to (cr, x - (centred ? 0.5 * ink.width : 0.0) - ink.x_bearing, top - ink.y_bearing);
  cairo_text_path (cr, text);
}

static void
box_add (double box[4], double x, double y)
{
  box[0] = MIN (box[0], x);
  box[1] = MIN (box[1], y);
  box[2] = MAX (box[2], x);
  box[3] = MAX (box[3], y);
}

static gboolean
boxes_overlap (const double a[4], const double b[4])
{
  return a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
}

/* TRUE when the convex quads @p and @q share area (separating axis test on their edges). */
static gboolean
quads_overlap (const double p[4][2], const double q[4][2])
{
  const double (*quads[2])[2] = { p, q };
  for (int k = 0; k < 2; k++)
    for (int e = 0; e < 4; e++) {
      const double *a = quads[k][e], *b = quads[k][(e + 1) % 4];
      double nx = a[1] - b[1], ny = b[0] - a[0], len = hypot (nx, ny);
      double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };
      for (int j = 0; j < 2; j++)
        for (int i = 0; i < 4; i++) {
          double s = (quads[j][i][0] * nx + quads[j][i][1] * ny) / len;
          lo[j] = MIN (lo[j], s);
          hi[j] = MAX (hi[j], s);
        }
      if (hi[0] <= lo[1] + OVERLAP_TOLERANCE_MM || hi[1] <= lo[0] + OVERLAP_TOLERANCE_MM)
        return FALSE;
    }
  return TRUE;
}

static gboolean
check_length (const char *name, double value, gboolean zero_ok, GError **error)
{
  if ((value > 0.0 || (zero_ok && value == 0.0)) && value <= MAX_LENGTH_MM)
    return TRUE;
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
      "array drawing: %s must be in %s0, %g] mm (got %g)", name, zero_ok ? "[" : "(",
      MAX_LENGTH_MM, value);
  return FALSE;
}

/* Places @lut's tag @lt: its module-to-mm map and squares. */
static gboolean
place_tag (const TpLut *lut, const apriltag_family_t *family, const TpLutTag *lt, DocTag *dt,
    GError **error)
{
  const double *R = lt->tag_in_array.R, *t = lt->tag_in_array.t;
  double k = lut->unit_in_mm, n = family->total_width;
  double module = lt->size / family->width_at_border;
  /* Non-reversed families keep a white ring outside the black border; reversed ones put data
   * bits out to the square's edge. */
  double rim = family->reversed_border ? 0.0 : 0.5 * (n - family->width_at_border);
  const double unit_square[4][2] = { { 0, 0 }, { 1, 0 }, { 1, 1 }, { 0, 1 } };

  if (lt->id < 0 || (guint32) lt->id >= family->ncodes) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "array drawing: tag id %d is not in family %s (ids 0..%u)", lt->id, family->name,
        family->ncodes - 1);
    return FALSE;
  }
  if (!tp_maths_pose_is_finite (&lt->tag_in_array) || !(lt->size > 0.0 && isfinite (lt->size))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "array drawing: tag %d has a non-finite pose or size", lt->id);
    return FALSE;
  }
  /* R[8] is the cosine between the tag's normal and the array's. */
  if (R[8] < cos (MAX_TILT_DEG * G_PI / 180.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "array drawing: tag %d is tilted %.3g° out of the array plane (at most %g° can be "
        "printed flat)", lt->id, acos (CLAMP (R[8], -1.0, 1.0)) * 180.0 / G_PI, MAX_TILT_DEG);
    return FALSE;
  }

  dt->tag = lt;
  cairo_matrix_init (&dt->to_mm, R[0] * module * k, R[3] * module * k, R[1] * module * k,
      R[4] * module * k, (t[0] - 0.5 * n * module * (R[0] + R[1])) * k,
      (t[1] - 0.5 * n * module * (R[3] + R[4])) * k);
  dt->box[0] = dt->box[1] = INFINITY;
  dt->box[2] = dt->box[3] = -INFINITY;
  for (int i = 0; i < 4; i++) {
    dt->square[i][0] = n * unit_square[i][0];
    dt->square[i][1] = n * unit_square[i][1];
    cairo_matrix_transform_point (&dt->to_mm, &dt->square[i][0], &dt->square[i][1]);
    dt->content[i][0] = rim + (n - 2.0 * rim) * unit_square[i][0];
    dt->content[i][1] = rim + (n - 2.0 * rim) * unit_square[i][1];
    cairo_matrix_transform_point (&dt->to_mm, &dt->content[i][0], &dt->content[i][1]);
    box_add (dt->box, dt->square[i][0], dt->square[i][1]);
  }
  g_snprintf (dt->label, sizeof dt->label, "%d", lt->id);
  return TRUE;
}

/* Fails if one tag's non-white modules reach into another tag's square. */
static gboolean
check_overlaps (const GArray *tags, GError **error)
{
  for (guint i = 0; i < tags->len; i++)
    for (guint j = i + 1; j < tags->len; j++) {
      const DocTag *a = &g_array_index (tags, DocTag, i), *b = &g_array_index (tags, DocTag, j);
      if (boxes_overlap (a->box, b->box)
          && (quads_overlap (a->content, b->square) || quads_overlap (b->content, a->square))) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
            "array drawing: tags %d and %d overlap (the modules of one reach into the other's "
            "square, white border included)", a->tag->id, b->tag->id);
        return FALSE;
      }
    }
  return TRUE;
}

/* The label font size that fits the smallest space below a tag's square, mm; 0 if none. */
static double
auto_label_height (const GArray *tags)
{
  double clearance = INFINITY, smallest_square = INFINITY;
  for (guint i = 0; i < tags->len; i++) {
    const DocTag *a = &g_array_index (tags, DocTag, i);
    smallest_square = MIN (smallest_square, a->box[2] - a->box[0]);
    for (guint j = 0; j < tags->len; j++) {
      const DocTag *b = &g_array_index (tags, DocTag, j);
      if (j != i && b->box[0] < a->box[2] && a->box[0] < b->box[2]
          && b->box[1] >= a->box[3] - OVERLAP_TOLERANCE_MM)
        clearance = MIN (clearance, MAX (b->box[1] - a->box[3], 0.0));
    }
  }
  return MIN (clearance / LABEL_FILL, 0.25 * smallest_square);
}

/* "2.4" or "2.4 to 3": the range of the tags' black squares, mm. */
static char *
size_range_text (const TpLut *lut)
{
  double lo = INFINITY, hi = -INFINITY;
  char a[G_ASCII_DTOSTR_BUF_SIZE], b[G_ASCII_DTOSTR_BUF_SIZE];
  for (guint i = 0; i < tp_lut_size (lut); i++) {
    lo = MIN (lo, tp_lut_get (lut, i)->size * lut->unit_in_mm);
    hi = MAX (hi, tp_lut_get (lut, i)->size * lut->unit_in_mm);
  }
  g_ascii_formatd (a, sizeof a, "%.6g", lo);
  g_ascii_formatd (b, sizeof b, "%.6g", hi);
  return strcmp (a, b) == 0 ? g_strdup (a) : g_strdup_printf ("%s to %s", a, b);
}

/* Labels, content box, caption and page size, measuring text on @cr (user space mm). */
static gboolean
lay_out (Doc *doc, const TpLut *lut, cairo_t *cr, GError **error)
{
  TpArrayDocLayout *L = &doc->layout;
  const double margin = doc->opt.margin;
  cairo_text_extents_t zero, end, title, info;
  double x0, yb, width, bottom;

  doc->content[0] = doc->content[1] = INFINITY;
  doc->content[2] = doc->content[3] = -INFINITY;
  L->label_height = 0.0;
  if (doc->opt.label_ids) {
    L->label_height = doc->opt.label_height;
    if (L->label_height == 0.0)
      L->label_height = auto_label_height (doc->tags);
    if (!(L->label_height >= MIN_AUTO_LABEL_MM)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "array drawing: no space below the tags for id labels (give a label height)");
      return FALSE;
    }
  }
  for (guint i = 0; i < doc->tags->len; i++) {
    const DocTag *dt = &g_array_index (doc->tags, DocTag, i);
    box_add (doc->content, dt->box[0], dt->box[1]);
    box_add (doc->content, dt->box[2], dt->box[3]);
    if (doc->opt.label_ids) {
      cairo_text_extents_t ink;
      double cx = 0.5 * (dt->box[0] + dt->box[2]);
      double top = dt->box[3] + LABEL_GAP * L->label_height;
      text_ink (cr, dt->label, L->label_height, &ink);
      box_add (doc->content, cx - 0.5 * ink.width, top);
      box_add (doc->content, cx + 0.5 * ink.width, top + ink.height);
    }
  }

  L->mm_per_unit = lut->unit_in_mm;
  L->origin[0] = margin - doc->content[0];
  L->origin[1] = margin - doc->content[1];

  /* The caption, left-aligned under the array: scale bar, title, info. */
  text_ink (cr, "0", SCALE_FONT, &zero);
  text_ink (cr, doc->bar_label, SCALE_FONT, &end);
  x0 = margin + MAX (0.5 * TICK_WIDTH, 0.5 * zero.width);
  yb = margin + (doc->content[3] - doc->content[1]) + CAPTION_GAP + TICK_MAJOR;
  L->scale_bar[0] = x0;
  L->scale_bar[1] = yb;
  width = MAX (doc->content[2] - doc->content[0],
      x0 - margin + doc->opt.scale_bar + MAX (0.5 * TICK_WIDTH, 0.5 * end.width));
  bottom = yb + SCALE_LABEL_GAP + MAX (zero.height, end.height);
  if (doc->title != NULL) {
    text_ink (cr, doc->title, TITLE_FONT, &title);
    doc->title_top = bottom + LINE_GAP;
    bottom = doc->title_top + title.height;
    width = MAX (width, title.width);
  }
  text_ink (cr, doc->info, INFO_FONT, &info);
  doc->info_top = bottom + LINE_GAP;
  bottom = doc->info_top + info.height;
  width = MAX (width, info.width);

  L->width = width + 2.0 * margin;
  L->height = bottom + margin;
  return TRUE;
}

static void
doc_clear (Doc *doc)
{
  if (doc->family != NULL)
    doc->entry->destroy (doc->family);
  if (doc->tags != NULL)
    g_array_unref (doc->tags);
  g_free (doc->title);
  g_free (doc->info);
  g_free (doc->bar_label);
}

/* Checks the arguments and lays out the page of @lut. */
static gboolean
doc_init (Doc *doc, const TpLut *lut, const TpArrayDocOptions *options, GError **error)
{
  const char *title;
  char length[G_ASCII_DTOSTR_BUF_SIZE], *sizes;
  cairo_surface_t *scratch;
  cairo_t *cr;
  gboolean ok;

  memset (doc, 0, sizeof *doc);
  if (options != NULL)
    doc->opt = *options;
  else
    tp_arraydoc_options_init (&doc->opt);
  if (lut == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "array drawing: no LUT given");
    return FALSE;
  }
  if (!check_length ("the margin", doc->opt.margin, TRUE, error)
      || !check_length ("the scale bar", doc->opt.scale_bar, FALSE, error)
      || !check_length ("the label height", doc->opt.label_height, TRUE, error))
    return FALSE;
  if (tp_lut_size (lut) == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "array drawing: the LUT has no tags");
    return FALSE;
  }
  doc->entry = tp_family_find (lut->family);
  if (doc->entry == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND,
        "array drawing: unknown AprilTag family '%s'", lut->family ? lut->family : "(none)");
    return FALSE;
  }
  doc->family = doc->entry->create ();
  doc->tags = g_array_sized_new (FALSE, TRUE, sizeof (DocTag), tp_lut_size (lut));
  g_array_set_size (doc->tags, tp_lut_size (lut));
  for (guint i = 0; i < tp_lut_size (lut); i++)
    if (!place_tag (lut, doc->family, tp_lut_get (lut, i),
            &g_array_index (doc->tags, DocTag, i), error))
      return FALSE;
  if (!check_overlaps (doc->tags, error))
    return FALSE;

  title = doc->opt.title != NULL ? doc->opt.title : lut->name;
  doc->title = title != NULL && *title != '\0' ? g_strdup (title) : NULL;
  sizes = size_range_text (lut);
  doc->info = g_strdup_printf ("%s, %u tags, black square %s mm%s, print at 100 %%",
      doc->family->name, tp_lut_size (lut), sizes, doc->opt.invert ? ", inverted" : "");
  g_free (sizes);
  g_ascii_formatd (length, sizeof length, "%.6g", doc->opt.scale_bar);
  doc->bar_label = g_strdup_printf ("%s mm", length);

  scratch = cairo_image_surface_create (CAIRO_FORMAT_A8, 1, 1);
  cr = cairo_create (scratch);
  setup_context (cr);
  cairo_scale (cr, MEASURE_PX_PER_MM, MEASURE_PX_PER_MM);
  ok = lay_out (doc, lut, cr, error);
  cairo_destroy (cr);
  cairo_surface_destroy (scratch);
  return ok;
}

enum { EAST, SOUTH, WEST, NORTH };
static const int step_x[4] = { 1, 0, -1, 0 }, step_y[4] = { 0, 1, 0, -1 };

/* The edge leaving a vertex with outgoing edges @mask after arriving along @dir: the right
 * turn first, so that two filled cells meeting at a corner keep separate outlines. */
static int
next_edge (guint8 mask, int dir)
{
  int right = (dir + 1) % 4, left = (dir + 3) % 4;
  return (mask & (1 << right)) ? right : (mask & (1 << dir)) ? dir : left;
}

/* Adds to @cr's path the outline of the filled cells of the n×n grid @filled (row-major), with
 * (col, row) mapped through @to_mm. Every loop keeps the filled cells on its right, so holes
 * wind against their outer loop and both fill rules fill exactly the cells. */
static void
path_cells_outline (cairo_t *cr, const gboolean *filled, int n, const cairo_matrix_t *to_mm)
{
  int nv = n + 1;
  guint8 *edges = g_new0 (guint8, nv * nv), *untraced;

#define FILLED(r, c) ((r) >= 0 && (c) >= 0 && (r) < n && (c) < n && filled[(r) * n + (c)])
  /* A filled cell's sides that border no filled cell, clockwise on the page (y down). */
  for (int r = 0; r < n; r++)
    for (int c = 0; c < n; c++) {
      if (!FILLED (r, c))
        continue;
      if (!FILLED (r - 1, c))
        edges[r * nv + c] |= 1 << EAST;
      if (!FILLED (r, c + 1))
        edges[r * nv + c + 1] |= 1 << SOUTH;
      if (!FILLED (r + 1, c))
        edges[(r + 1) * nv + c + 1] |= 1 << WEST;
      if (!FILLED (r, c - 1))
        edges[(r + 1) * nv + c] |= 1 << NORTH;
    }
#undef FILLED

  untraced = g_memdup2 (edges, nv * nv);
  for (int v = 0; v < nv * nv; v++)
    while (untraced[v] != 0) {
      int x0 = v % nv, y0 = v / nv, x = x0, y = y0;
      int dir0 = g_bit_nth_lsf (untraced[v], -1), dir = dir0;
      gboolean first = TRUE;
      /* Each incoming edge has one outgoing edge (next_edge), so the walk returns to the
       * start just before it would take the first edge again. */
      do {
        int next;
        untraced[y * nv + x] &= ~(1 << dir);
        x += step_x[dir];
        y += step_y[dir];
        next = next_edge (edges[y * nv + x], dir);
        if (next != dir) {
          double px = x, py = y;
          cairo_matrix_transform_point (to_mm, &px, &py);
          if (first)
            cairo_move_to (cr, px, py);
          else
            cairo_line_to (cr, px, py);
          first = FALSE;
        }
        dir = next;
      } while (!(x == x0 && y == y0 && dir == dir0));
      cairo_close_path (cr);
    }
  g_free (untraced);
  g_free (edges);
}

/* Fills the tag's ink: its black modules, or its white ones when inverting. */
static void
draw_tag (cairo_t *cr, const Doc *doc, const DocTag *dt)
{
  int n = doc->family->total_width;
  image_u8_t *im = apriltag_to_image (doc->family, dt->tag->id);
  gboolean *filled = g_new (gboolean, n * n);

  for (int r = 0; r < n; r++)
    for (int c = 0; c < n; c++)
      filled[r * n + c] = (im->buf[r * im->stride + c] < 128) != doc->opt.invert;
  free (im->buf);
  free (im);
  cairo_new_path (cr);
  path_cells_outline (cr, filled, n, &dt->to_mm);
  cairo_fill (cr);
  g_free (filled);
}

/* Bar and ticks (every mm, every 10 mm beyond 50 mm; long ticks every fifth and at the end),
 * the zero point at (x0, yb). */
static void
path_scale_bar (cairo_t *cr, double x0, double yb, double length)
{
  double step = length <= 50.0 ? 1.0 : 10.0;
  int n = (int) floor (length / step + 1e-9);

  cairo_rectangle (cr, x0 - 0.5 * TICK_WIDTH, yb - BAR_THICKNESS, length + TICK_WIDTH,
      BAR_THICKNESS);
  for (int i = 0; i <= n; i++) {
    double h = (i % 5 == 0 || (i == n && n * step > length - 1e-9)) ? TICK_MAJOR : TICK_MINOR;
    cairo_rectangle (cr, x0 + i * step - 0.5 * TICK_WIDTH, yb - h, TICK_WIDTH, h);
  }
  if (n * step < length - 1e-9)
    cairo_rectangle (cr, x0 + length - 0.5 * TICK_WIDTH, yb - TICK_MAJOR, TICK_WIDTH,
        TICK_MAJOR);
}

/* Draws the page onto @cr, whose user space must be page millimetres. */
static void
draw_page (cairo_t *cr, const Doc *doc)
{
  const TpArrayDocLayout *L = &doc->layout;
  double x0 = L->scale_bar[0], yb = L->scale_bar[1];

  setup_context (cr);
  cairo_save (cr);
  cairo_translate (cr, L->origin[0], L->origin[1]);
  for (guint i = 0; i < doc->tags->len; i++)
    draw_tag (cr, doc, &g_array_index (doc->tags, DocTag, i));
  if (doc->opt.label_ids) {
    cairo_new_path (cr);
    for (guint i = 0; i < doc->tags->len; i++) {
      const DocTag *dt = &g_array_index (doc->tags, DocTag, i);
      text_path_at (cr, dt->label, L->label_height, 0.5 * (dt->box[0] + dt->box[2]),
          dt->box[3] + LABEL_GAP * L->label_height, TRUE);
    }
    cairo_fill (cr);
  }
  cairo_restore (cr);

  cairo_new_path (cr);
  path_scale_bar (cr, x0, yb, doc->opt.scale_bar);
  text_path_at (cr, "0", SCALE_FONT, x0, yb + SCALE_LABEL_GAP, TRUE);
  text_path_at (cr, doc->bar_label, SCALE_FONT, x0 + doc->opt.scale_bar,
      yb + SCALE_LABEL_GAP, TRUE);
  if (doc->title != NULL)
    text_path_at (cr, doc->title, TITLE_FONT, doc->opt.margin, doc->title_top, FALSE);
  text_path_at (cr, doc->info, INFO_FONT, doc->opt.margin, doc->info_top, FALSE);
  cairo_fill (cr);
}

gboolean
tp_arraydoc_layout (const TpLut *lut, const TpArrayDocOptions *options,
    TpArrayDocLayout *layout, GError **error)
{
  Doc doc;
  gboolean ok = doc_init (&doc, lut, options, error);
  if (ok)
    *layout = doc.layout;
  doc_clear (&doc);
  return ok;
}

/* The page of @doc as 8-bit grey at @px_per_mm; g_malloc'd, stride = *width. */
static guint8 *
rasterise_doc (const Doc *doc, double px_per_mm, int *width, int *height, GError **error)
{
  double w = ceil (doc->layout.width * px_per_mm), h = ceil (doc->layout.height * px_per_mm);
  cairo_surface_t *surface;
  cairo_t *cr;
  const guint8 *alpha;
  guint8 *out;
  int stride;

  if (!(px_per_mm > 0.0 && w <= MAX_RASTER_SIDE && h <= MAX_RASTER_SIDE)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "array drawing: %g px per mm gives no raster of at most %d px a side for a %.1f × "
        "%.1f mm page", px_per_mm, MAX_RASTER_SIDE, doc->layout.width, doc->layout.height);
    return NULL;
  }
  surface = cairo_image_surface_create (CAIRO_FORMAT_A8, (int) w, (int) h);
  cr = cairo_create (surface);
  cairo_scale (cr, px_per_mm, px_per_mm);
  draw_page (cr, doc);
  cairo_destroy (cr);
  cairo_surface_flush (surface);
  if (cairo_surface_status (surface) != CAIRO_STATUS_SUCCESS) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "array drawing: cairo: %s",
        cairo_status_to_string (cairo_surface_status (surface)));
    cairo_surface_destroy (surface);
    return NULL;
  }
  alpha = cairo_image_surface_get_data (surface);
  stride = cairo_image_surface_get_stride (surface);
  *width = (int) w;
  *height = (int) h;
  out = g_malloc ((gsize) *width * *height);
  for (int j = 0; j < *height; j++)
    for (int i = 0; i < *width; i++)
      out[(gsize) j * *width + i] = 255 - alpha[(gsize) j * stride + i];
  cairo_surface_destroy (surface);
  return out;
}

guint8 *
tp_arraydoc_render_gray8 (const TpLut *lut, const TpArrayDocOptions *options,
    double px_per_mm, int *width, int *height, GError **error)
{
  Doc doc;
  guint8 *out = NULL;
  if (doc_init (&doc, lut, options, error))
    out = rasterise_doc (&doc, px_per_mm, width, height, error);
  doc_clear (&doc);
  return out;
}

/* The page as SVG or PDF, in points. */
static gboolean
write_vector (const Doc *doc, const char *path, gboolean pdf, GError **error)
{
  double w = doc->layout.width * PT_PER_MM, h = doc->layout.height * PT_PER_MM;
  cairo_surface_t *surface;
  cairo_status_t status;
  cairo_t *cr;

  if (pdf) {
    surface = cairo_pdf_surface_create (path, w, h);
    if (doc->title != NULL)
      cairo_pdf_surface_set_metadata (surface, CAIRO_PDF_METADATA_TITLE, doc->title);
    cairo_pdf_surface_set_metadata (surface, CAIRO_PDF_METADATA_CREATOR, "libtagpose");
  } else {
    surface = cairo_svg_surface_create (path, w, h);
    /* width="…pt": the unit cairo 1.16 defaults to, but later versions do not. */
    cairo_svg_surface_set_document_unit (surface, CAIRO_SVG_UNIT_PT);
  }
  cr = cairo_create (surface);
  cairo_scale (cr, PT_PER_MM, PT_PER_MM);
  draw_page (cr, doc);
  cairo_destroy (cr);
  cairo_surface_finish (surface);
  status = cairo_surface_status (surface);
  cairo_surface_destroy (surface);
  if (status != CAIRO_STATUS_SUCCESS) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "cannot write %s: %s", path,
        cairo_status_to_string (status));
    return FALSE;
  }
  return TRUE;
}

/* The lower-case extension of @path, "" if none; g_free() it. */
static char *
path_extension (const char *path)
{
  const char *dot = path != NULL ? strrchr (path, '.') : NULL;
  return g_ascii_strdown (dot != NULL ? dot + 1 : "", -1);
}

gboolean
tp_arraydoc_format_supported (const char *path)
{
  char *ext = path_extension (path);
  gboolean known = strcmp (ext, "svg") == 0 || strcmp (ext, "pdf") == 0
      || strcmp (ext, "png") == 0;
  g_free (ext);
  return known;
}

gboolean
tp_arraydoc_write (const TpLut *lut, const char *path, const TpArrayDocOptions *options,
    GError **error)
{
  char *ext;
  gboolean ok = FALSE;
  Doc doc;

  if (!tp_arraydoc_format_supported (path)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "array drawing: %s: unknown format (the name must end in .svg, .pdf or .png)",
        path != NULL ? path : "(no file)");
    return FALSE;
  }
  ext = path_extension (path);
  if (doc_init (&doc, lut, options, error)) {
    if (strcmp (ext, "png") == 0) {
      int w, h;
      guint8 *gray = rasterise_doc (&doc, doc.opt.px_per_mm, &w, &h, error);
      ok = gray != NULL && tp_write_png_gray8 (path, gray, w, h, w, error);
      g_free (gray);
    } else {
      ok = write_vector (&doc, path, strcmp (ext, "pdf") == 0, error);
    }
  }
  doc_clear (&doc);
  g_free (ext);
  return ok;
}
