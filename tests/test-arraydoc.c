/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-arraydoc.c — printable drawings of tag arrays: the tool reproduces data/h811.lut, the
 * vector files have the page's physical size, and a raster of the same drawing shows the
 * family's bits where the LUT puts the tags, which libapriltag then finds there. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <sys/wait.h>
#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagStandard41h12.h>

#include "tp-test-util.h"
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-arraydoc.h>
#include <tagpose/tp-detect.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-lut.h>

#define H811_NAME "H-811 9x9 tag36h11 (Schempp & Schulz 2022)"
#define MODULE_PX 5.0              /* raster resolution in the tests: px per module */
/* libapriltag's corners on a sharp image whose edges run along the pixel rows and columns
 * scatter by 0.2 px RMS, 0.07 px outwards on average (docs/TOOLS.md, test-render), up to
 * 0.32 px here; the drawing's own position is checked to 0.005 px by assert_ink_moments. */
#define CORNER_MAX_PX 0.35
/* Ink over a tag vs its filled modules. cairo's coverage is exact across pixel-aligned edges
 * but for the A8 levels (1/255 per edge pixel: 7e-4 of the area at most here); sloped edges are sampled on sub-pixel rows, which moves even a plain
 * rectangle's centroid by up to 0.03 px (measured with cairo 1.16 at 7.5° to 45°). */
#define INK_AREA_REL 1e-3
#define INK_CENTROID_ALIGNED_PX 0.005
#define INK_CENTROID_SLOPED_PX 0.05
/* A tick's centre on a row of the raster: cairo's coverage is exact to 1/256 px across, the
 * A8 levels to 1/255. */
#define TICK_CENTROID_PX 0.01

/* The families the tests draw. */
typedef struct {
  const char *name;
  apriltag_family_t *(*create) (void);
  void (*destroy) (apriltag_family_t *family);
} Family;

static const Family families[] = {
  { "tag36h11", tag36h11_create, tag36h11_destroy },
  { "tag16h5", tag16h5_create, tag16h5_destroy },
  { "tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy },
  { "tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy },
};

static const Family *
family_of (const TpLut *lut)
{
  for (guint i = 0; i < G_N_ELEMENTS (families); i++)
    if (strcmp (families[i].name, lut->family) == 0)
      return &families[i];
  fail_msg ("family %s not in the test's table", lut->family);
  return NULL;
}

static TpLut *
load_h811 (void)
{
  GError *error = NULL;
  char *path = tp_test_data_path ("h811.lut");
  TpLut *lut = tp_lut_load (path, &error);
  g_assert_no_error (error);
  g_free (path);
  return lut;
}

static TpLut *
grid (const char *family, int rows, int cols, double size, double gap, int first_id)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid (family, "mm", rows, cols, size, gap, first_id, &error);
  g_assert_no_error (error);
  return lut;
}

static char *
read_file (const char *path, gsize *length)
{
  GError *error = NULL;
  char *text = NULL;
  assert_true (g_file_get_contents (path, &text, length, &error));
  g_assert_no_error (error);
  return text;
}

/* Page position (mm) of array point (x, y) in LUT units. */
static void
to_page (const TpArrayDocLayout *L, double x, double y, double out[2])
{
  out[0] = L->origin[0] + x * L->mm_per_unit;
  out[1] = L->origin[1] + y * L->mm_per_unit;
}

/* Every module centre of every tag in @img (drawn at @ppm) is 0 where apriltag_to_image is
 * black and 255 where it is white, or the reverse if @inverted. */
static void
assert_modules_match (const TpLut *lut, const TpArrayDocLayout *L, const guint8 *img, int w,
    int h, double ppm, gboolean inverted)
{
  const Family *fam = family_of (lut);
  apriltag_family_t *family = fam->create ();
  int n = family->total_width, checked = 0;

  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    double module = tag->size / family->width_at_border;
    image_u8_t *im = apriltag_to_image (family, tag->id);
    for (int r = 0; r < n; r++)
      for (int c = 0; c < n; c++) {
        double local[3] = { (c + 0.5 - 0.5 * n) * module, (r + 0.5 - 0.5 * n) * module, 0.0 };
        double a[3], page[2];
        gboolean black = im->buf[r * im->stride + c] < 128;
        int u, v;
        tp_pose_apply (&tag->tag_in_array, local, a);
        to_page (L, a[0], a[1], page);
        u = (int) floor (page[0] * ppm);
        v = (int) floor (page[1] * ppm);
        assert_in_range (u, 0, w - 1);
        assert_in_range (v, 0, h - 1);
        if (img[(gsize) v * w + u] != ((black != inverted) ? 0 : 255))
          fail_msg ("tag %d module (row %d, col %d): %d, want %s", tag->id, r, c,
              img[(gsize) v * w + u], black ? "black" : "white");
        checked++;
      }
    free (im->buf);
    free (im);
  }
  assert_int_equal (checked, n * n * (int) tp_lut_size (lut));
  fam->destroy (family);
}

/* The ink over each tag's square has the area and centroid of its filled modules (black, or
 * white if @inverted): the drawing's scale and position, free of any detector's bias. Needs
 * a page without id labels. */
static void
assert_ink_moments (const TpLut *lut, const TpArrayDocLayout *L, const guint8 *img, int w,
    int h, double ppm, gboolean inverted)
{
  const Family *fam = family_of (lut);
  apriltag_family_t *family = fam->create ();
  int n = family->total_width;

  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *tag = tp_lut_get (lut, i);
    double module = tag->size / family->width_at_border, half = 0.5 * n * module;
    double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };
    double want_area = 0.0, want[2] = { 0.0, 0.0 }, area = 0.0, moment[2] = { 0.0, 0.0 };
    image_u8_t *im = apriltag_to_image (family, tag->id);

    for (int k = 0; k < 4; k++) {
      double local[3] = { (k & 1) ? half : -half, (k & 2) ? half : -half, 0.0 }, a[3], page[2];
      tp_pose_apply (&tag->tag_in_array, local, a);
      to_page (L, a[0], a[1], page);
      for (int j = 0; j < 2; j++) {
        lo[j] = MIN (lo[j], page[j] * ppm);
        hi[j] = MAX (hi[j], page[j] * ppm);
      }
    }
    for (int r = 0; r < n; r++)
      for (int c = 0; c < n; c++) {
        double local[3] = { (c + 0.5 - 0.5 * n) * module, (r + 0.5 - 0.5 * n) * module, 0.0 };
        double a[3], page[2];
        if ((im->buf[r * im->stride + c] < 128) == inverted)
          continue;
        tp_pose_apply (&tag->tag_in_array, local, a);
        to_page (L, a[0], a[1], page);
        want_area += 1.0;
        want[0] += page[0] * ppm;
        want[1] += page[1] * ppm;
      }
    want[0] /= want_area;
    want[1] /= want_area;
    want_area *= pow (module * L->mm_per_unit * ppm, 2);
    for (int v = (int) floor (lo[1]); v < (int) ceil (hi[1]); v++)
      for (int u = (int) floor (lo[0]); u < (int) ceil (hi[0]); u++) {
        double ink = (255 - img[(gsize) v * w + u]) / 255.0;
        area += ink;
        moment[0] += ink * (u + 0.5);
        moment[1] += ink * (v + 0.5);
      }
    if (fabs (area / want_area - 1.0) > INK_AREA_REL
        || hypot (moment[0] / area - want[0], moment[1] / area - want[1])
        > (tag->tag_in_array.R[1] == 0.0 ? INK_CENTROID_ALIGNED_PX : INK_CENTROID_SLOPED_PX))
      fail_msg ("tag %d: ink area %.2f px² at (%.4f, %.4f), want %.2f at (%.4f, %.4f)",
          tag->id, area, moment[0] / area, moment[1] / area, want_area, want[0], want[1]);
    free (im->buf);
    free (im);
  }
  fam->destroy (family);
}

/* libapriltag finds every tag of @lut in @img (drawn at @ppm) once, its corners where the
 * LUT puts them, and nothing else. */
static void
assert_detected (const TpLut *lut, const TpArrayDocLayout *L, const guint8 *img, int w, int h,
    double ppm)
{
  GError *error = NULL;
  TpDetectorParams params;
  TpDetector *det;
  GArray *found = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  double worst = 0.0;

  tp_detector_params_init (&params);
  params.family = lut->family;
  params.quad_decimate = 1.0;
  params.max_hamming = MIN (1, tp_detector_max_hamming_for (lut->family));
  det = tp_detector_new (&params, &error);
  g_assert_no_error (error);
  assert_true (tp_detector_detect (det, img, w, h, w, found, NULL, &error));
  g_assert_no_error (error);

  assert_int_equal (found->len, tp_lut_size (lut));
  for (guint i = 0; i < found->len; i++) {
    const TpDetection *d = &g_array_index (found, TpDetection, i);
    const TpLutTag *tag = tp_lut_find (lut, d->id);
    if (tag == NULL)
      fail_msg ("detected tag %d is not in the LUT", d->id);
    assert_int_equal (d->hamming, 0);
    for (guint j = 0; j < i; j++)
      assert_int_not_equal (g_array_index (found, TpDetection, j).id, d->id);
    for (int k = 0; k < 4; k++) {
      double page[2];
      to_page (L, tag->corners[k][0], tag->corners[k][1], page);
      /* OpenCV's pixel centres are at integers: device coordinate − 0.5. */
      worst = MAX (worst, hypot (d->corners[k][0] - (page[0] * ppm - 0.5),
              d->corners[k][1] - (page[1] * ppm - 0.5)));
    }
  }
  if (worst > CORNER_MAX_PX)
    fail_msg ("a corner is %.3f px from where the LUT puts it", worst);
  g_array_unref (found);
  tp_detector_free (det);
}

/* Draws @lut with @options at MODULE_PX px per module (of its first tag) and checks modules
 * and detection; with @inverted the drawing is inverted back, as black foil under a laser. */
static void
check_drawing (const TpLut *lut, const TpArrayDocOptions *options)
{
  GError *error = NULL;
  TpArrayDocLayout L;
  const Family *fam = family_of (lut);
  apriltag_family_t *family = fam->create ();
  double ppm = MODULE_PX * family->width_at_border / tp_lut_get (lut, 0)->size
      / lut->unit_in_mm;
  int w = 0, h = 0;
  guint8 *img;

  fam->destroy (family);
  assert_true (tp_arraydoc_layout (lut, options, &L, &error));
  g_assert_no_error (error);
  img = tp_arraydoc_render_gray8 (lut, options, ppm, &w, &h, &error);
  g_assert_no_error (error);
  assert_non_null (img);
  assert_int_equal (w, (int) ceil (L.width * ppm));
  assert_int_equal (h, (int) ceil (L.height * ppm));
  assert_modules_match (lut, &L, img, w, h, ppm, options->invert);
  if (!options->label_ids)
    assert_ink_moments (lut, &L, img, w, h, ppm, options->invert);
  if (options->invert)
    for (gsize i = 0; i < (gsize) w * h; i++)
      img[i] = 255 - img[i];
  assert_detected (lut, &L, img, w, h, ppm);
  g_free (img);
}

/* The H-811 array, with and without id labels, plain and inverted. */
static void
test_h811_drawing (void **state)
{
  TpLut *lut = load_h811 ();
  TpArrayDocOptions options;

  tp_arraydoc_options_init (&options);
  check_drawing (lut, &options);
  options.label_ids = TRUE;
  check_drawing (lut, &options);
  options.invert = TRUE;
  check_drawing (lut, &options);
  tp_lut_free (lut);
}

/* Tags at any in-plane angle and off the grid, a nearly flat one, and a µm LUT. */
static void
test_posed_tags (void **state)
{
  GError *error = NULL;
  const double poses[][6] = {
    { 0, 0, 0, 0, 0, 0 }, { 6, 0, 0, 0, 0, 30 }, { 12.5, 1, 0, 0, 0, 90 },
    { 0, 6.5, 0, 0, 0, 180 }, { 6.3, 6, 0.05, 0.4, -0.6, -45 }, { 13, 7, 0, 0, 0, 7.5 },
  };
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error), *lut_um;
  TpArrayDocOptions options;

  g_assert_no_error (error);
  for (guint i = 0; i < G_N_ELEMENTS (poses); i++) {
    TpPose pose;
    tp_pose_from_xyz_euler_deg (poses[i][0], poses[i][1], poses[i][2], poses[i][3],
        poses[i][4], poses[i][5], &pose);
    assert_true (tp_lut_add_tag (lut, 100 + 7 * i, 2.4 + 0.2 * i, &pose, 1.0, &error));
  }
  tp_arraydoc_options_init (&options);
  check_drawing (lut, &options);
  options.label_ids = TRUE;
  check_drawing (lut, &options);

  /* The same array in µm draws the same page. */
  lut_um = tp_lut_new ("tag36h11", "um", &error);
  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *t = tp_lut_get (lut, i);
    TpPose pose = t->tag_in_array;
    for (int k = 0; k < 3; k++)
      pose.t[k] *= 1000.0;
    assert_true (tp_lut_add_tag (lut_um, t->id, 1000.0 * t->size, &pose, 1.0, &error));
  }
  g_assert_no_error (error);
  {
    TpArrayDocLayout a, b;
    int wa, ha, wb, hb;
    guint8 *ia = tp_arraydoc_render_gray8 (lut, &options, 10.0, &wa, &ha, &error);
    guint8 *ib = tp_arraydoc_render_gray8 (lut_um, &options, 10.0, &wb, &hb, &error);
    g_assert_no_error (error);
    assert_true (tp_arraydoc_layout (lut, &options, &a, &error));
    assert_true (tp_arraydoc_layout (lut_um, &options, &b, &error));
    assert_double_near (b.mm_per_unit, 1e-3, 1e-15);
    assert_double_near (a.width, b.width, 1e-9);
    assert_double_near (a.height, b.height, 1e-9);
    assert_int_equal (wa, wb);
    assert_int_equal (ha, hb);
    assert_memory_equal (ia, ib, (gsize) wa * ha);
    g_free (ia);
    g_free (ib);
  }
  tp_lut_free (lut_um);
  tp_lut_free (lut);
}

/* Families with other layouts: a small one, and reversed borders with data bits out to the
 * square's edge (they need a gap of twice their outer ring). */
static void
test_other_families (void **state)
{
  TpArrayDocOptions options;
  TpLut *lut;

  tp_arraydoc_options_init (&options);
  lut = grid ("tag16h5", 3, 4, 3.0, 1.5, 10);
  check_drawing (lut, &options);
  tp_lut_free (lut);
  lut = grid ("tagStandard41h12", 3, 3, 2.5, 2.0, 500);
  check_drawing (lut, &options);
  options.invert = TRUE;
  check_drawing (lut, &options);
  tp_lut_free (lut);

  /* tagCircle21h7: apriltag_to_image's corner cells are black, as tp_render draws them. */
  {
    GError *error = NULL;
    TpArrayDocLayout L;
    int w, h;
    guint8 *img;
    lut = grid ("tagCircle21h7", 2, 3, 2.5, 2.0, 3);
    options.invert = FALSE;
    img = tp_arraydoc_render_gray8 (lut, &options, 10.0, &w, &h, &error);
    g_assert_no_error (error);
    assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
    assert_modules_match (lut, &L, img, w, h, 10.0, FALSE);
    g_free (img);
    tp_lut_free (lut);
  }
}

/* Page geometry: where the array and the scale bar land, and the ticks 1 mm apart. */
static void
test_layout_and_scale_bar (void **state)
{
  GError *error = NULL;
  TpLut *lut = grid ("tag36h11", 3, 20, 2.4, 1.3, 0);
  TpArrayDocOptions options;
  TpArrayDocLayout L;
  const double ppm = 16.0, square = 2.4 * 10 / 8, pitch = 3.7;
  double content_w = 19 * pitch + square, content_h = 2 * pitch + square;
  int w, h, row, ticks = 0;
  guint8 *img;

  tp_arraydoc_options_init (&options);
  options.margin = 7.0;
  options.scale_bar = 12.5;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  g_assert_no_error (error);
  /* The array's squares start at the margin; this array is wider than the caption. */
  assert_double_near (L.origin[0], 7.0 + 0.5 * content_w, 1e-9);
  assert_double_near (L.origin[1], 7.0 + 0.5 * content_h, 1e-9);
  assert_double_near (L.width, content_w + 14.0, 1e-9);
  assert_double_near (L.scale_bar[1], 7.0 + content_h + 5.0 + 2.0, 1e-9);
  assert_true (L.scale_bar[0] >= 7.0 && L.scale_bar[0] < 9.0);
  assert_true (L.height > L.scale_bar[1] + 7.0);
  assert_double_near (L.mm_per_unit, 1.0, 0.0);
  assert_double_near (L.label_height, 0.0, 0.0);

  /* A row 0.65 mm above the bar's bottom edge crosses every tick and nothing else: ticks at
   * 0, 1, ..., 12 and 12.5 mm. A tick's edges follow from the coverage of its end pixels (it
   * is wider than a pixel). */
  img = tp_arraydoc_render_gray8 (lut, &options, ppm, &w, &h, &error);
  g_assert_no_error (error);
  row = (int) floor ((L.scale_bar[1] - 0.65) * ppm);
  for (int u = 1; u < w; u++) {
    const guint8 *line = &img[(gsize) row * w];
    if (line[u] < 255 && line[u - 1] == 255) {
      int last = u;
      double left, right, expected = L.scale_bar[0] + (ticks < 13 ? ticks : 12.5);
      while (line[last + 1] < 255)
        last++;
      left = u + 1 - (255 - line[u]) / 255.0;
      right = last + (255 - line[last]) / 255.0;
      assert_true (ticks < 14);
      if (fabs (0.5 * (left + right) - expected * ppm) > TICK_CENTROID_PX)
        fail_msg ("tick %d at %.4f px, want %.4f", ticks, 0.5 * (left + right),
            expected * ppm);
      assert_double_near (right - left, 0.1 * ppm, 2 * TICK_CENTROID_PX);
      ticks++;
    }
  }
  assert_int_equal (ticks, 14);
  g_free (img);
  tp_lut_free (lut);
}

/* Id labels: sized to the space below the tags, drawn there, and not on any module. */
static void
test_labels (void **state)
{
  GError *error = NULL;
  TpLut *lut = load_h811 ();
  TpArrayDocOptions options;
  TpArrayDocLayout L;
  const double ppm = 20.0;
  int w, h;
  guint8 *plain, *labelled;

  tp_arraydoc_options_init (&options);
  plain = tp_arraydoc_render_gray8 (lut, &options, ppm, &w, &h, &error);
  options.label_ids = TRUE;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  g_assert_no_error (error);
  /* 0.7 mm between the squares (pitch 3.7, squares 3.0): font size 0.7 / 1.5. */
  assert_double_near (L.label_height, 0.7 / 1.5, 1e-9);
  labelled = tp_arraydoc_render_gray8 (lut, &options, ppm, &w, &h, &error);
  g_assert_no_error (error);

  /* Under each tag of the top row (squares end 1.5 mm below the centre), between the squares:
   * ink with labels, paper without. */
  for (int c = 0; c < 9; c++) {
    double page[2];
    int ink_plain = 0, ink_labelled = 0;
    to_page (&L, (c - 4) * 3.7, -4 * 3.7 + 1.5, page);
    for (int v = (int) ceil (page[1] * ppm); v < (int) floor ((page[1] + 0.7) * ppm); v++)
      for (int u = (int) ((page[0] - 1.0) * ppm); u < (int) ((page[0] + 1.0) * ppm); u++) {
        ink_plain += plain[(gsize) v * w + u] < 255;
        ink_labelled += labelled[(gsize) v * w + u] < 255;
      }
    assert_int_equal (ink_plain, 0);
    assert_true (ink_labelled > 10);
  }
  g_free (plain);
  g_free (labelled);

  /* Touching squares leave no room for automatic labels; a given size is drawn. */
  tp_lut_free (lut);
  lut = grid ("tag36h11", 2, 2, 2.4, 0.6, 0);
  assert_false (tp_arraydoc_layout (lut, &options, &L, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  assert_non_null (strstr (error->message, "label"));
  g_clear_error (&error);
  options.label_height = 0.5;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  assert_double_near (L.label_height, 0.5, 0.0);
  /* A single row has nothing below: a quarter of the square. */
  tp_lut_free (lut);
  lut = grid ("tag36h11", 1, 3, 2.4, 1.3, 0);
  options.label_height = 0.0;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  assert_double_near (L.label_height, 0.75, 1e-12);
  tp_lut_free (lut);
}

/* Value of the attribute @name="..." in @text, and its unit suffix. */
static double
svg_length (const char *text, const char *name, char unit[4])
{
  char *key = g_strdup_printf (" %s=\"", name);
  const char *p = strstr (text, key);
  char *end;
  double value;
  int k = 0;

  assert_non_null (p);
  p += strlen (key);
  value = g_ascii_strtod (p, &end);
  assert_true (end > p);
  while (k < 3 && g_ascii_isalpha (end[k])) {
    unit[k] = end[k];
    k++;
  }
  unit[k] = '\0';
  assert_int_equal (end[k], '"');
  g_free (key);
  return value;
}

/* The SVG says its size in points (1/72 in), and its user unit is a point. */
static void
assert_svg_size (const char *path, const TpArrayDocLayout *L)
{
  gsize length;
  char *text = read_file (path, &length), unit[4];
  double w = svg_length (text, "width", unit), h, vb[4];
  const char *viewbox = strstr (text, "viewBox=\"");

  assert_string_equal (unit, "pt");
  h = svg_length (text, "height", unit);
  assert_string_equal (unit, "pt");
  assert_double_near (w * 25.4 / 72.0, L->width, 1e-5);
  assert_double_near (h * 25.4 / 72.0, L->height, 1e-5);
  assert_non_null (viewbox);
  assert_int_equal (sscanf (viewbox, "viewBox=\"%lf %lf %lf %lf\"", &vb[0], &vb[1], &vb[2],
          &vb[3]), 4);
  assert_double_near (vb[0], 0.0, 0.0);
  assert_double_near (vb[1], 0.0, 0.0);
  assert_double_near (vb[2], w, 1e-9);
  assert_double_near (vb[3], h, 1e-9);
  /* Outlines only: no text elements, no strokes. */
  assert_null (strstr (text, "<text"));
  assert_null (strstr (text, "stroke-width"));
  g_free (text);
}

/* The first @needle in the @length bytes at @data, or NULL. */
static const char *
find_bytes (const char *data, gsize length, const char *needle)
{
  gsize n = strlen (needle);
  for (gsize i = 0; i + n <= length; i++)
    if (memcmp (data + i, needle, n) == 0)
      return data + i;
  return NULL;
}

/* The PDF's one page has a MediaBox of the page's size in points. */
static void
assert_pdf_size (const char *path, const TpArrayDocLayout *L)
{
  gsize length;
  char *data = read_file (path, &length);
  const char *box = find_bytes (data, length, "/MediaBox");
  double b[4];

  assert_memory_equal (data, "%PDF-", 5);
  assert_non_null (box);
  assert_int_equal (sscanf (box, "/MediaBox [ %lf %lf %lf %lf ]", &b[0], &b[1], &b[2], &b[3]),
      4);
  assert_null (find_bytes (box + 1, length - (box + 1 - data), "/MediaBox"));
  assert_double_near (b[0], 0.0, 0.0);
  assert_double_near (b[1], 0.0, 0.0);
  assert_double_near (b[2] * 25.4 / 72.0, L->width, 1e-5);
  assert_double_near (b[3] * 25.4 / 72.0, L->height, 1e-5);
  g_free (data);
}

/* Corners of the outline of the cells of @family's tag @id that are black (or white if
 * @inverted): vertices of the module lattice with one or three of their four cells filled,
 * two for two diagonal ones. */
static int
outline_corners (apriltag_family_t *family, int id, gboolean inverted)
{
  image_u8_t *im = apriltag_to_image (family, id);
  int n = family->total_width, corners = 0;
#define CELL(r, c) ((r) >= 0 && (c) >= 0 && (r) < n && (c) < n \
      && (im->buf[(r) * im->stride + (c)] < 128) != inverted)
  for (int y = 0; y <= n; y++)
    for (int x = 0; x <= n; x++) {
      int nw = CELL (y - 1, x - 1), ne = CELL (y - 1, x), sw = CELL (y, x - 1), se = CELL (y, x);
      int filled = nw + ne + sw + se;
      corners += filled == 1 || filled == 3 ? 1 : filled == 2 && nw == se ? 2 : 0;
    }
#undef CELL
  free (im->buf);
  free (im);
  return corners;
}

/* The SVG holds one path per tag, in LUT order, made of straight lines whose vertices are
 * exactly the corners of the tag's filled cells' outline: modules merged, no inner edges;
 * then one path for the ids (if any) and one for scale bar and caption. */
static void
assert_svg_paths (const char *path, const TpLut *lut, gboolean inverted, gboolean labels)
{
  gsize length;
  char *text = read_file (path, &length);
  const Family *fam = family_of (lut);
  apriltag_family_t *family = fam->create ();
  const char *p = text;
  guint n_paths = 0;

  while ((p = strstr (p, "<path ")) != NULL) {
    const char *d = strstr (p, " d=\"");
    char *data, **tokens;
    int vertices = 0;
    assert_non_null (d);
    d += 4;
    data = g_strndup (d, strchr (d, '"') - d);
    tokens = g_strsplit (data, " ", -1);
    for (int i = 0; tokens[i] != NULL; i++) {
      if (n_paths < tp_lut_size (lut)) {
        assert_true (strcmp (tokens[i], "C") != 0);
        vertices += strcmp (tokens[i], "L") == 0 || strcmp (tokens[i], "Z") == 0;
      }
    }
    if (n_paths < tp_lut_size (lut))
      assert_int_equal (vertices,
          outline_corners (family, tp_lut_get (lut, n_paths)->id, inverted));
    g_strfreev (tokens);
    g_free (data);
    n_paths++;
    p = d;
  }
  assert_int_equal (n_paths, tp_lut_size (lut) + (labels ? 2 : 1));
  fam->destroy (family);
  g_free (text);
}

/* Runs tagpose-array with @args (NULL-terminated); returns its exit status, its standard
 * error in *err if @err is not NULL. */
static int
run_tool (const char *const *args, char **err)
{
  const char *tools = g_getenv ("TAGPOSE_TOOLS_DIR");
  char *tool = g_build_filename (tools ? tools : "tools", "tagpose-array", NULL);
  GPtrArray *argv = g_ptr_array_new ();
  GError *error = NULL;
  char *err_text = NULL;
  int status = -1;

  g_ptr_array_add (argv, tool);
  for (int i = 0; args[i] != NULL; i++)
    g_ptr_array_add (argv, (char *) args[i]);
  g_ptr_array_add (argv, NULL);
  assert_true (g_spawn_sync (NULL, (char **) argv->pdata, NULL, G_SPAWN_STDOUT_TO_DEV_NULL,
          NULL, NULL, NULL, &err_text, &status, &error));
  g_assert_no_error (error);
  g_ptr_array_free (argv, TRUE);
  g_free (tool);
  if (err != NULL)
    *err = err_text;
  else
    g_free (err_text);
  return WIFEXITED (status) ? WEXITSTATUS (status) : -1;
}

/* The paper's array from the tool: data/h811.lut byte for byte, and SVG, PDF and PNG pages
 * of the right size. */
static void
test_tool_h811 (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *lut_path = g_build_filename (dir, "h811.lut", NULL);
  char *svg_path = g_build_filename (dir, "h811.svg", NULL);
  char *pdf_path = g_build_filename (dir, "h811.PDF", NULL);
  char *png_path = g_build_filename (dir, "h811.png", NULL);
  char *data_path = tp_test_data_path ("h811.lut");
  const char *const args[] = {
    "--rows", "9", "--cols", "9", "--size", "2.4", "--gap", "1.3", "--family", "tag36h11",
    "--first-id", "0", "--unit", "mm", "--name", H811_NAME, "--lut", lut_path,
    "-o", svg_path, "--output", pdf_path, "-o", png_path, "--dpi", "254", "--ids", NULL
  };
  char *made, *expected;
  gsize made_len, expected_len;
  TpLut *lut;
  TpArrayDocOptions options;
  TpArrayDocLayout L;
  guint8 *png, *drawn;
  int w, h, dw, dh;

  assert_int_equal (run_tool (args, NULL), 0);
  made = read_file (lut_path, &made_len);
  expected = read_file (data_path, &expected_len);
  assert_int_equal (made_len, expected_len);
  assert_memory_equal (made, expected, expected_len);

  lut = tp_lut_load (lut_path, &error);
  g_assert_no_error (error);
  tp_arraydoc_options_init (&options);
  options.label_ids = TRUE;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  assert_svg_size (svg_path, &L);
  assert_svg_paths (svg_path, lut, FALSE, TRUE);
  assert_pdf_size (pdf_path, &L);
  /* The PNG is the library's raster at 254 dpi (10 px per mm). */
  png = tp_read_png_gray8 (png_path, &w, &h, &error);
  g_assert_no_error (error);
  drawn = tp_arraydoc_render_gray8 (lut, &options, 254.0 / 25.4, &dw, &dh, &error);
  g_assert_no_error (error);
  assert_int_equal (w, dw);
  assert_int_equal (h, dh);
  assert_memory_equal (png, drawn, (gsize) w * h);

  g_free (png);
  g_free (drawn);
  g_free (made);
  g_free (expected);
  tp_lut_free (lut);
  g_free (data_path);
  g_free (lut_path);
  g_free (svg_path);
  g_free (pdf_path);
  g_free (png_path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* tp_arraydoc_write's files: the size in each format, the options honoured, and files that
 * cannot be written. */
static void
test_write (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *svg = g_build_filename (dir, "a.svg", NULL);
  char *pdf = g_build_filename (dir, "a.pdf", NULL);
  char *txt = g_build_filename (dir, "a.txt", NULL);
  char *bare = g_build_filename (dir, "svg", NULL);
  TpLut *lut = grid ("tag36h11", 2, 3, 5.0, 2.0, 7);
  TpArrayDocOptions options;
  TpArrayDocLayout L;
  const char *const unwritable[] = { "/nonexistent-dir/a.svg", "/nonexistent-dir/a.pdf",
    "/nonexistent-dir/a.png" };

  tp_arraydoc_options_init (&options);
  options.title = "Bench array, rev. B";
  options.margin = 0.0;
  assert_true (tp_arraydoc_layout (lut, &options, &L, &error));
  assert_true (tp_arraydoc_write (lut, svg, &options, &error));
  assert_true (tp_arraydoc_write (lut, pdf, &options, &error));
  g_assert_no_error (error);
  assert_svg_size (svg, &L);
  assert_svg_paths (svg, lut, FALSE, FALSE);
  assert_pdf_size (pdf, &L);
  options.invert = TRUE;
  assert_true (tp_arraydoc_write (lut, svg, &options, &error));
  g_assert_no_error (error);
  assert_svg_paths (svg, lut, TRUE, FALSE);
  /* Default options (NULL) and a title from the LUT. */
  lut->name = g_strdup ("named");
  assert_true (tp_arraydoc_write (lut, svg, NULL, &error));
  assert_true (tp_arraydoc_layout (lut, NULL, &L, &error));
  g_assert_no_error (error);
  assert_svg_size (svg, &L);

  assert_false (tp_arraydoc_format_supported (txt));
  assert_false (tp_arraydoc_format_supported (bare));
  assert_false (tp_arraydoc_format_supported (NULL));
  assert_true (tp_arraydoc_format_supported ("x.Svg"));
  assert_false (tp_arraydoc_write (lut, txt, NULL, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  assert_non_null (strstr (error->message, txt));
  g_clear_error (&error);
  assert_false (tp_arraydoc_write (lut, bare, NULL, &error));
  assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
  g_clear_error (&error);
  assert_false (g_file_test (txt, G_FILE_TEST_EXISTS));
  for (guint i = 0; i < G_N_ELEMENTS (unwritable); i++) {
    assert_false (tp_arraydoc_write (lut, unwritable[i], NULL, &error));
    assert_int_equal (error->code, TAGPOSE_ERROR_IO);
    assert_non_null (strstr (error->message, unwritable[i]));
    g_clear_error (&error);
  }

  tp_lut_free (lut);
  g_free (svg);
  g_free (pdf);
  g_free (txt);
  g_free (bare);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
assert_layout_fails (const TpLut *lut, const TpArrayDocOptions *options, int code,
    const char *fragment)
{
  GError *error = NULL;
  TpArrayDocLayout L;
  int w = -1, h = -1;

  assert_false (tp_arraydoc_layout (lut, options, &L, &error));
  assert_int_equal (error->code, code);
  if (strstr (error->message, fragment) == NULL)
    fail_msg ("'%s' does not mention '%s'", error->message, fragment);
  g_clear_error (&error);
  assert_null (tp_arraydoc_render_gray8 (lut, options, 10.0, &w, &h, &error));
  assert_int_equal (error->code, code);
  g_clear_error (&error);
}

/* Bad LUTs and bad options. */
static void
test_bad_input (void **state)
{
  GError *error = NULL;
  TpArrayDocOptions options;
  TpArrayDocLayout layout;
  TpLut *lut = grid ("tag36h11", 2, 2, 2.4, 1.3, 0), *empty, *bad;
  TpPose pose;
  const double bad_lengths[] = { -1.0, NAN, INFINITY, 1001.0 };
  int w, h;

  tp_arraydoc_options_init (&options);
  assert_layout_fails (NULL, &options, TAGPOSE_ERROR_INVALID_ARG, "LUT");
  empty = tp_lut_new ("tag36h11", "mm", &error);
  assert_layout_fails (empty, &options, TAGPOSE_ERROR_NOT_FOUND, "no tags");
  g_free (empty->family);
  empty->family = g_strdup ("tag99h1");
  tp_pose_identity (&pose);
  assert_true (tp_lut_add_tag (empty, 0, 1.0, &pose, 1.0, &error));
  assert_layout_fails (empty, &options, TAGPOSE_ERROR_NOT_FOUND, "tag99h1");
  tp_lut_free (empty);

  /* tag16h5 has 30 codes: tp_lut_new_grid refuses a 6×6 grid, a hand-built TpLut can hold
   * one. */
  assert_null (tp_lut_new_grid ("tag16h5", "mm", 6, 6, 2.0, 1.0, 0, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  g_clear_error (&error);
  bad = grid ("tag16h5", 5, 6, 2.0, 1.0, 0);
  g_array_index (bad->tags, TpLutTag, 29).id = 30;
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "30 is not in family tag16h5");
  tp_lut_free (bad);

  /* Neighbours' black squares closer than the white ring (1 module = 0.3 mm) of tag36h11, and
   * reversed-border squares that overlap at all. */
  bad = grid ("tag36h11", 2, 2, 2.4, 0.29, 0);
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "overlap");
  tp_lut_free (bad);
  bad = grid ("tag36h11", 2, 2, 2.4, 0.3, 0);
  assert_true (tp_arraydoc_layout (bad, &options, &layout, &error));
  g_assert_no_error (error);
  tp_lut_free (bad);
  bad = grid ("tagStandard41h12", 1, 2, 2.5, 1.99, 0);
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "overlap");
  tp_lut_free (bad);
  /* A tag turned by 45° next to a straight one: their bounding boxes overlap, their squares
   * do not; moved closer, its white ring holds the other's black corner. */
  for (int close = 0; close < 2; close++) {
    bad = tp_lut_new ("tag36h11", "mm", &error);
    tp_pose_from_xyz_euler_deg (0, 0, 0, 0, 0, 45, &pose);
    assert_true (tp_lut_add_tag (bad, 1, 2.4, &pose, 1.0, &error));
    tp_pose_from_xyz_euler_deg (close ? 2.6 : 3.3, close ? 0.0 : 3.3, 0, 0, 0, 0, &pose);
    assert_true (tp_lut_add_tag (bad, 2, 2.4, &pose, 1.0, &error));
    if (close)
      assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "tags 1 and 2 overlap");
    else
      assert_true (tp_arraydoc_layout (bad, &options, &layout, &error));
    g_assert_no_error (error);
    tp_lut_free (bad);
  }

  /* Tilted out of the plane, turned over, not finite. */
  bad = tp_lut_new ("tag36h11", "mm", &error);
  tp_pose_from_xyz_euler_deg (0, 0, 0, 1.2, 0, 0, &pose);
  assert_true (tp_lut_add_tag (bad, 3, 2.4, &pose, 1.0, &error));
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "tilted");
  tp_lut_free (bad);
  bad = tp_lut_new ("tag36h11", "mm", &error);
  tp_pose_from_xyz_euler_deg (0, 0, 0, 180, 0, 0, &pose);
  assert_true (tp_lut_add_tag (bad, 3, 2.4, &pose, 1.0, &error));
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "tilted 180");
  g_array_index (bad->tags, TpLutTag, 0).tag_in_array.t[0] = NAN;
  assert_layout_fails (bad, &options, TAGPOSE_ERROR_INVALID_ARG, "non-finite");
  tp_lut_free (bad);

  for (guint i = 0; i < G_N_ELEMENTS (bad_lengths); i++) {
    tp_arraydoc_options_init (&options);
    options.margin = bad_lengths[i];
    assert_layout_fails (lut, &options, TAGPOSE_ERROR_INVALID_ARG, "margin");
    tp_arraydoc_options_init (&options);
    options.scale_bar = bad_lengths[i];
    assert_layout_fails (lut, &options, TAGPOSE_ERROR_INVALID_ARG, "scale bar");
    tp_arraydoc_options_init (&options);
    options.label_height = bad_lengths[i];
    assert_layout_fails (lut, &options, TAGPOSE_ERROR_INVALID_ARG, "label height");
  }
  tp_arraydoc_options_init (&options);
  options.scale_bar = 0.0;
  assert_layout_fails (lut, &options, TAGPOSE_ERROR_INVALID_ARG, "scale bar");

  /* Resolutions: none, not a number, more than cairo can hold. */
  tp_arraydoc_options_init (&options);
  {
    const double bad_ppm[] = { 0.0, -5.0, NAN, INFINITY, 1000.0 };
    for (guint i = 0; i < G_N_ELEMENTS (bad_ppm); i++) {
      assert_null (tp_arraydoc_render_gray8 (lut, &options, bad_ppm[i], &w, &h, &error));
      assert_int_equal (error->code, TAGPOSE_ERROR_INVALID_ARG);
      g_clear_error (&error);
    }
  }
  tp_lut_free (lut);
}

/* The tool's argument checks: exit 2 and a message naming the option; 1 when writing fails. */
static void
test_tool_bad_arguments (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *out = g_build_filename (dir, "a.svg", NULL);
  char *lut_out = g_build_filename (dir, "a.lut", NULL);
  char *missing = g_build_filename (dir, "missing.lut", NULL);
#define GRID "--rows", "2", "--cols", "2", "--size", "2.4", "--gap", "1.3"
  struct {
    const char *args[16];
    int status;
    const char *fragment;
  } cases[] = {
    { { "--cols", "2", "--size", "2.4", "--gap", "1", "-o", out, NULL }, 2, "--rows" },
    { { "--rows", "2", "--size", "2.4", "--gap", "1", "-o", out, NULL }, 2, "--cols" },
    { { "--rows", "2", "--cols", "2", "--gap", "1", "-o", out, NULL }, 2, "--size" },
    { { "--rows", "2", "--cols", "2", "--size", "-2", "--gap", "1", "-o", out, NULL }, 2,
      "--size" },
    { { "--rows", "2", "--cols", "2", "--size", "2.4", "-o", out, NULL }, 2, "--gap" },
    { { "--rows", "2", "--cols", "2", "--size", "2.4", "--gap", "nan", "-o", out, NULL }, 2,
      "--gap" },
    { { "--rows", "x", GRID, "-o", out, NULL }, 2, "--rows" },
    { { GRID, "--first-id", "-1", "-o", out, NULL }, 2, "--first-id" },
    { { GRID, "--family", "tag99h1", "-o", out, NULL }, 2, "--family" },
    { { GRID, "--unit", "cm", "-o", out, NULL }, 2, "--unit" },
    { { GRID, NULL }, 2, "--output" },
    { { GRID, "-o", lut_out, NULL }, 2, "a.lut" },
    { { GRID, "-o", out, "--dpi", "0", NULL }, 2, "--dpi" },
    { { GRID, "-o", out, "--margin", "-3", NULL }, 2, "margin" },
    { { GRID, "-o", out, "--scale-bar", "0", NULL }, 2, "scale bar" },
    { { GRID, "--family", "tag16h5", "--first-id", "28", "-o", out, NULL }, 2, "tag16h5" },
    { { "--rows", "2", "--cols", "2", "--size", "2.4", "--gap", "0.1", "-o", out, NULL }, 2,
      "overlap" },
    { { GRID, "--input", missing, "-o", out, NULL }, 2, "--input" },
    { { "--input", missing, "-o", out, NULL }, 2, missing },
    { { GRID, "-o", out, "extra", NULL }, 2, "unexpected" },
    { { GRID, "--lut", "/nonexistent-dir/a.lut", NULL }, 1, "--lut" },
    { { GRID, "-o", "/nonexistent-dir/a.pdf", NULL }, 1, "/nonexistent-dir/a.pdf" },
  };
#undef GRID

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *err = NULL;
    int status = run_tool (cases[i].args, &err);
    if (status != cases[i].status || strstr (err, cases[i].fragment) == NULL)
      fail_msg ("case %u: exit %d, want %d with '%s'; stderr: %s", i, status, cases[i].status,
          cases[i].fragment, err);
    g_free (err);
  }
  {
    const char *const help[] = { "--help", NULL };
    assert_int_equal (run_tool (help, NULL), 0);
  }
  assert_false (g_file_test (out, G_FILE_TEST_EXISTS));
  g_free (out);
  g_free (lut_out);
  g_free (missing);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* --input draws an existing LUT, keeping its poses. */
static void
test_tool_input (void **state)
{
  GError *error = NULL;
  char *dir = tp_test_tmpdir ();
  char *in = g_build_filename (dir, "in.lut", NULL);
  char *copy = g_build_filename (dir, "copy.lut", NULL);
  char *png = g_build_filename (dir, "in.png", NULL);
  const char *const args[] = { "--input", in, "--lut", copy, "-o", png, "--dpi", "127",
    "--invert", "--margin", "3", "--scale-bar", "20", "--title", "rotated", "-q", NULL };
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error), *back;
  TpArrayDocOptions options;
  TpPose pose;
  guint8 *img, *drawn;
  int w, h, dw, dh;
  char *a, *b;
  gsize la, lb;

  tp_pose_from_xyz_euler_deg (0, 0, 0, 0, 0, 20, &pose);
  assert_true (tp_lut_add_tag (lut, 5, 3.0, &pose, 1.0, &error));
  tp_pose_from_xyz_euler_deg (6, 0, 0, 0, 0, -70, &pose);
  assert_true (tp_lut_add_tag (lut, 9, 3.0, &pose, 2.0, &error));
  assert_true (tp_lut_save (lut, in, &error));
  g_assert_no_error (error);

  assert_int_equal (run_tool (args, NULL), 0);
  a = read_file (in, &la);
  b = read_file (copy, &lb);
  assert_int_equal (la, lb);
  assert_memory_equal (a, b, la);
  back = tp_lut_load (in, &error);
  g_assert_no_error (error);
  tp_arraydoc_options_init (&options);
  options.invert = TRUE;
  options.margin = 3.0;
  options.scale_bar = 20.0;
  options.title = "rotated";
  img = tp_read_png_gray8 (png, &w, &h, &error);
  g_assert_no_error (error);
  drawn = tp_arraydoc_render_gray8 (back, &options, 127.0 / 25.4, &dw, &dh, &error);
  g_assert_no_error (error);
  assert_int_equal (w, dw);
  assert_int_equal (h, dh);
  assert_memory_equal (img, drawn, (gsize) w * h);

  g_free (img);
  g_free (drawn);
  g_free (a);
  g_free (b);
  tp_lut_free (back);
  tp_lut_free (lut);
  g_free (in);
  g_free (copy);
  g_free (png);
  tp_test_rmtree (dir);
  g_free (dir);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_h811_drawing),
    cmocka_unit_test (test_posed_tags),
    cmocka_unit_test (test_other_families),
    cmocka_unit_test (test_layout_and_scale_bar),
    cmocka_unit_test (test_labels),
    cmocka_unit_test (test_write),
    cmocka_unit_test (test_bad_input),
    cmocka_unit_test (test_tool_h811),
    cmocka_unit_test (test_tool_input),
    cmocka_unit_test (test_tool_bad_arguments),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
