/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-detect.c — the libapriltag wrapper: parity with libapriltag, border drop, families. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <tagpose/tagpose.h>
#include <tagpose/tp-h811.h>
#include "tp-test-util.h"
#include <tagpose/tagpose-sim.h>

/* A small camera looking at 10 mm tags from 100 mm: tags ~60 px wide. */
#define IMG_W 320
#define IMG_H 240

#define assert_error(err, dom, c) do { \
    if ((err) == NULL || (err)->domain != (dom) || (err)->code != (c)) \
      fail_msg ("expected error code %d, got %s", (int) (c), \
          (err) ? (err)->message : "no error"); \
  } while (0)

static void
small_camera (TpCamera *cam)
{
  tp_camera_init_pinhole (cam, IMG_W, IMG_H, 600, 600, 159.5, 119.5);
}

/* Renders a 1×@cols grid of 10 mm @family tags (ids from 3, 4 mm gaps) at x offset @x_mm,
 * 100 mm away, slightly tilted, into @img (row stride @stride). */
static void
render_tags (const char *family, int cols, double x_mm, guint8 *img, int stride)
{
  TpCamera cam;
  TpRenderParams rp;
  TpPose pose;
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid (family, "mm", 1, cols, 10, 4, 3, &error);

  assert_non_null (lut);
  small_camera (&cam);
  tp_render_params_init (&rp);
  tp_pose_from_xyz_euler_deg (x_mm, 0, 100, 3, -4, 7, &pose);
  assert_true (tp_render (lut, &cam, &pose, &rp, img, stride, &error));
  assert_null (error);
  tp_lut_free (lut);
}

/* True corners of tag @id of render_tags' 2-tag tag36h11 grid at @x_mm. */
static void
true_corners (int id, double x_mm, double corners[4][2])
{
  TpCamera cam;
  TpPose pose;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 2, 10, 4, 3, NULL);
  small_camera (&cam);
  tp_pose_from_xyz_euler_deg (x_mm, 0, 100, 3, -4, 7, &pose);
  tp_camera_project (&cam, &pose, tp_lut_find (lut, id)->corners[0], 4, corners[0]);
  tp_lut_free (lut);
}

static GArray *
new_detections (void)
{
  return g_array_new (FALSE, FALSE, sizeof (TpDetection));
}

/* Detects with libapriltag directly, with the settings of @p, on a private copy of @img
 * (libapriltag may blur its input in place). */
static zarray_t *
direct_detect (const TpDetectorParams *p, const guint8 *img, apriltag_detector_t **td_out,
    apriltag_family_t **fam_out)
{
  apriltag_detector_t *td = apriltag_detector_create ();
  apriltag_family_t *fam = tag36h11_create ();
  guint8 *copy = g_memdup2 (img, IMG_W * IMG_H);
  image_u8_t im = { .width = IMG_W, .height = IMG_H, .stride = IMG_W, .buf = copy };

  apriltag_detector_add_family_bits (td, fam, p->max_hamming);
  td->quad_decimate = p->quad_decimate;
  td->quad_sigma = p->quad_sigma;
  td->nthreads = p->nthreads > 0 ? p->nthreads : 1;   /* as tp_detector does */
  td->refine_edges = p->refine_edges;
  td->decode_sharpening = p->decode_sharpening;
  zarray_t *found = apriltag_detector_detect (td, &im);
  g_free (copy);
  *td_out = td;
  *fam_out = fam;
  return found;
}

/* ---- parity with libapriltag ------------------------------------------------------------ */

static void
test_parity (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H), *saved = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  const struct {
    double qd, sigma;
    gboolean refine;
    int nt;
  } settings[] = {
    { 2, 0, TRUE, 1 }, { 1, 0, TRUE, 1 }, { 1, 0.8, TRUE, 1 }, { 1, -0.8, FALSE, 2 },
    { 1.5, 0, FALSE, 1 }, { 3, 0.6, TRUE, 2 },
  };

  render_tags ("tag36h11", 2, -7, img, IMG_W);
  memcpy (saved, img, IMG_W * IMG_H);
  for (guint k = 0; k < G_N_ELEMENTS (settings); k++) {
    TpDetectorParams p;
    GError *error = NULL;
    apriltag_detector_t *td;
    apriltag_family_t *fam;
    int n_dropped = -1;

    tp_detector_params_init (&p);
    p.quad_decimate = settings[k].qd;
    p.quad_sigma = settings[k].sigma;
    p.refine_edges = settings[k].refine;
    p.nthreads = settings[k].nt;
    p.refine_corners = FALSE;   /* parity is with libapriltag's own corners */
    TpDetector *det = tp_detector_new (&p, &error);
    assert_null (error);
    assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, &error));
    assert_null (error);
    assert_int_equal (n_dropped, 0);
    /* The borrowed frame is not touched, even when libapriltag would blur it in place. */
    assert_memory_equal (img, saved, IMG_W * IMG_H);

    zarray_t *found = direct_detect (&p, img, &td, &fam);
    assert_int_equal (out->len, zarray_size (found));
    assert_int_equal (out->len, 2);
    for (int i = 0; i < zarray_size (found); i++) {
      apriltag_detection_t *ad;
      const TpDetection *d = NULL;
      zarray_get (found, i, &ad);
      for (guint j = 0; j < out->len; j++)
        if (g_array_index (out, TpDetection, j).id == ad->id)
          d = &g_array_index (out, TpDetection, j);
      assert_non_null (d);
      assert_int_equal (d->hamming, ad->hamming);
      assert_true (d->decision_margin == ad->decision_margin);
      for (int c = 0; c < 4; c++) {
        assert_double_near (d->corners[c][0], ad->p[c][0] - 0.5, 1e-9);
        assert_double_near (d->corners[c][1], ad->p[c][1] - 0.5, 1e-9);
      }
      assert_double_near (d->center[0], ad->c[0] - 0.5, 1e-9);
      assert_double_near (d->center[1], ad->c[1] - 0.5, 1e-9);
      /* IMG_H maps the tag square to OpenCV pixels: corner c at (∓1, ±1) as libapriltag orders
       * them, the centre at (0, 0). */
      static const double sq[5][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 }, { 0, 0 } };
      for (int c = 0; c < 5; c++) {
        const double *h = d->H;
        double w = h[6] * sq[c][0] + h[7] * sq[c][1] + h[8];
        double u = (h[0] * sq[c][0] + h[1] * sq[c][1] + h[2]) / w;
        double v = (h[3] * sq[c][0] + h[4] * sq[c][1] + h[5]) / w;
        const double *want = c < 4 ? d->corners[c] : d->center;
        assert_double_near (u, want[0], 1e-9);
        assert_double_near (v, want[1], 1e-9);
      }
    }
    apriltag_detections_destroy (found);
    apriltag_detector_destroy (td);
    tag36h11_destroy (fam);
    tp_detector_free (det);
  }
  g_free (img);
  g_free (saved);
  g_array_free (out, TRUE);
}

/* The corners are where the tags are: libapriltag's within a tenth of a pixel of the projected
 * corners, and after tagpose's edge fit within a hundredth (the renderer is area-exact). */
static void
check_corners_accurate (gboolean refine, double tolerance_px)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  TpDetectorParams p;
  TpDetector *det;

  tp_detector_params_init (&p);
  p.quad_decimate = 1;
  p.refine_corners = refine;
  det = tp_detector_new (&p, NULL);
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);
  for (guint i = 0; i < out->len; i++) {
    const TpDetection *d = &g_array_index (out, TpDetection, i);
    double want[4][2];
    true_corners (d->id, -7, want);
    assert_int_equal (d->refined, refine);
    for (int c = 0; c < 4; c++)
      assert_true (hypot (d->corners[c][0] - want[c][0], d->corners[c][1] - want[c][1]) < tolerance_px);
  }
  tp_detector_free (det);
  g_free (img);
  g_array_free (out, TRUE);
}

static void
test_corners_accurate (void **state)
{
  check_corners_accurate (FALSE, 0.1);
}

static void
test_corners_refined (void **state)
{
  check_corners_accurate (TRUE, 0.01);
}

/* A row stride wider than the image detects the same tags; padding is not read as image. */
static void
test_stride (void **state)
{
  const int stride = IMG_W + 13;
  guint8 *img = g_malloc (IMG_W * IMG_H), *padded = g_malloc (stride * IMG_H);
  GArray *a = new_detections (), *b = new_detections ();
  TpDetectorParams p;

  tp_detector_params_init (&p);
  p.quad_decimate = 2;   /* auto would search the two frames at different decimations */
  p.tracking = FALSE;    /* both frames searched */
  TpDetector *det = tp_detector_new (&p, NULL);
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  memset (padded, 0, stride * IMG_H);
  for (int y = 0; y < IMG_H; y++)
    memcpy (padded + y * stride, img + y * IMG_W, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, a, NULL, NULL));
  assert_true (tp_detector_detect (det, padded, IMG_W, IMG_H, stride, b, NULL, NULL));
  assert_int_equal (a->len, 2);
  assert_int_equal (a->len, b->len);
  for (guint i = 0; i < a->len; i++) {
    /* field by field: the struct has padding bytes that are not part of the result */
    const TpDetection *da = &g_array_index (a, TpDetection, i), *db = &g_array_index (b, TpDetection, i);
    assert_int_equal (da->id, db->id);
    assert_int_equal (da->hamming, db->hamming);
    assert_true (da->decision_margin == db->decision_margin);
    assert_memory_equal (da->center, db->center, sizeof da->center);
    assert_memory_equal (da->corners, db->corners, sizeof da->corners);
    assert_memory_equal (da->H, db->H, sizeof da->H);
  }
  tp_detector_free (det);
  g_free (img);
  g_free (padded);
  g_array_free (a, TRUE);
  g_array_free (b, TRUE);
}

/* ---- border ------------------------------------------------------------------------------ */

/* A tag cut by the left image edge: libapriltag still decodes it but fits its cut side to the
 * edge, corners pixels off; the detector drops and counts it. (Decoded with libapriltag's
 * refine_edges, which runs when the corners are not fitted: from its unrefined quad it does not
 * decode this tag.) */
static void
test_border_drop (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  TpDetectorParams p;
  apriltag_detector_t *td;
  apriltag_family_t *fam;
  double want[4][2], worst = 0;
  int n_dropped = -1;

  tp_detector_params_init (&p);
  p.quad_decimate = 1;
  p.refine_corners = FALSE;
  render_tags ("tag36h11", 2, -14.75, img, IMG_W);
  true_corners (3, -14.75, want);
  assert_true (want[0][0] < -4);   /* corner 0 lies off the image */

  zarray_t *found = direct_detect (&p, img, &td, &fam);
  for (int i = 0; i < zarray_size (found); i++) {
    apriltag_detection_t *ad;
    zarray_get (found, i, &ad);
    if (ad->id != 3)
      continue;
    for (int c = 0; c < 4; c++)
      worst = MAX (worst, hypot (ad->p[c][0] - 0.5 - want[c][0], ad->p[c][1] - 0.5 - want[c][1]));
  }
  print_message ("cut tag: libapriltag's corners up to %.2f px off\n", worst);
  assert_true (worst > 2);
  apriltag_detections_destroy (found);
  apriltag_detector_destroy (td);
  tag36h11_destroy (fam);

  TpDetector *det = tp_detector_new (&p, NULL);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, NULL));
  assert_int_equal (n_dropped, 1);
  assert_int_equal (out->len, 1);
  assert_int_equal (g_array_index (out, TpDetection, 0).id, 4);

  /* Even without a border margin the cut tag stays out: its quiet zone is off the image. */
  p.border_px = 0;
  assert_true (tp_detector_set_params (det, &p, NULL));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, NULL));
  assert_int_equal (n_dropped, 1);
  assert_int_equal (out->len, 1);
  tp_detector_free (det);
  g_free (img);
  g_array_free (out, TRUE);
}

/* Nearest distance of the tag's quiet zone (the tag square scaled by total_width /
 * width_at_border = 10/8 for tag36h11) to the left edge of the pixel grid (-0.5 px). */
static double
quiet_zone_left_edge (const TpDetection *d)
{
  const double k = 10.0 / 8.0, square[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };
  double edge = INFINITY;
  for (int c = 0; c < 4; c++) {
    double x = k * square[c][0], y = k * square[c][1];
    double w = d->H[6] * x + d->H[7] * y + d->H[8];
    edge = MIN (edge, (d->H[0] * x + d->H[1] * y + d->H[2]) / w + 0.5);
  }
  return edge;
}

/* The margin is the distance from the tag's quiet zone (which lies outside its corners) to the
 * outer edge of the pixel grid (-0.5 px). */
static void
test_border_threshold (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  TpDetectorParams p;
  double edge = INFINITY;
  int n_dropped;

  tp_detector_params_init (&p);
  p.quad_decimate = 1;
  p.border_px = 0;
  p.refine_corners = FALSE;   /* the check uses libapriltag's homography, the one reported here */
  render_tags ("tag36h11", 2, -12.25, img, IMG_W);   /* tag 3's quiet zone ~3 px from the edge */
  TpDetector *det = tp_detector_new (&p, NULL);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);
  for (guint i = 0; i < out->len; i++)
    edge = MIN (edge, quiet_zone_left_edge (&g_array_index (out, TpDetection, i)));
  print_message ("quiet zone %.3f px from the edge\n", edge);
  assert_true (edge > 1 && edge < 6);

  p.border_px = edge + 0.01;
  assert_true (tp_detector_set_params (det, &p, NULL));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, NULL));
  assert_int_equal (n_dropped, 1);
  assert_int_equal (out->len, 1);
  p.border_px = edge - 0.01;
  assert_true (tp_detector_set_params (det, &p, NULL));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, NULL));
  assert_int_equal (n_dropped, 0);
  assert_int_equal (out->len, 2);
  tp_detector_free (det);
  g_free (img);
  g_array_free (out, TRUE);
}

/* Detections below the minimum decision margin are dropped (not counted as border drops). */
static void
test_min_margin (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  TpDetectorParams p;
  float lowest = INFINITY;
  int n_dropped;

  tp_detector_params_init (&p);
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  TpDetector *det = tp_detector_new (&p, NULL);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);
  for (guint i = 0; i < out->len; i++)
    lowest = MIN (lowest, g_array_index (out, TpDetection, i).decision_margin);
  assert_true (lowest > 10);
  p.min_margin = lowest + 0.5;
  assert_true (tp_detector_set_params (det, &p, NULL));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, &n_dropped, NULL));
  assert_int_equal (out->len, 1);
  assert_int_equal (n_dropped, 0);
  tp_detector_free (det);
  g_free (img);
  g_array_free (out, TRUE);
}

/* ---- families ---------------------------------------------------------------------------- */

/* Every family name creates its family: a rendered tag of that family is found. */
static void
test_all_families (void **state)
{
  const char *const *names = tp_detector_family_names ();
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  int n = 0;

  for (; names[n] != NULL; n++) {
    TpDetectorParams p;
    GError *error = NULL;
    tp_detector_params_init (&p);
    p.family = names[n];
    p.max_hamming = 0;   /* the big families' hamming-2 tables take gigabytes */
    p.quad_decimate = 1;
    TpDetector *det = tp_detector_new (&p, &error);
    assert_null (error);
    render_tags (names[n], 1, 0, img, IMG_W);
    assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, &error));
    if (out->len != 1 || g_array_index (out, TpDetection, 0).id != 3)
      fail_msg ("%s: %u detections", names[n], out->len);
    assert_string_equal (tp_detector_get_params (det)->family, names[n]);
    tp_detector_free (det);
  }
  assert_int_equal (n, 9);
  g_free (img);
  g_array_free (out, TRUE);
}

static void
test_family_switch (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *out = new_detections ();
  TpDetectorParams p;
  GError *error = NULL;
  char *name = g_strdup ("tag25h9");

  tp_detector_params_init (&p);
  TpDetector *det = tp_detector_new (&p, &error);
  render_tags ("tag25h9", 2, -7, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 0);

  /* The detector keeps its own copy of the family name. */
  p.family = name;
  p.quad_decimate = 1;
  assert_true (tp_detector_set_params (det, &p, &error));
  g_free (name);
  assert_string_equal (tp_detector_get_params (det)->family, "tag25h9");
  assert_true (tp_detector_get_params (det)->quad_decimate == 1);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);

  /* An unknown family fails and leaves the settings as they were. */
  p.family = "tag99h1";
  p.quad_decimate = 3;
  assert_false (tp_detector_set_params (det, &p, &error));
  assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND);
  assert_non_null (strstr (error->message, "tag99h1"));
  g_clear_error (&error);
  assert_string_equal (tp_detector_get_params (det)->family, "tag25h9");
  assert_true (tp_detector_get_params (det)->quad_decimate == 1);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);

  /* Numeric changes keep the family; a different max hamming still finds the tags. */
  p.family = "tag25h9";
  p.max_hamming = 1;
  p.decode_sharpening = 0.5;
  assert_true (tp_detector_set_params (det, &p, &error));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 2);
  assert_int_equal (tp_detector_get_params (det)->max_hamming, 1);

  /* And back. */
  p.family = "tag36h11";
  assert_true (tp_detector_set_params (det, &p, &error));
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, out, NULL, NULL));
  assert_int_equal (out->len, 0);
  tp_detector_free (det);
  g_free (img);
  g_array_free (out, TRUE);
}

/* ---- settings and bad input -------------------------------------------------------------- */

/* Detects @img (w × h) @n_frames times with auto decimation; returns the effective decimation
 * of the last frame and leaves its detections in @out. */
static double
detect_auto (const guint8 *img, int w, int h, int n_frames, GArray *out)
{
  GError *error = NULL;
  TpDetectorParams p;
  TpDetector *det;
  double qd;

  tp_detector_params_init (&p);
  assert_true (p.quad_decimate == 0.0);
  p.tracking = FALSE;   /* every frame searched: the decimation it chose */
  det = tp_detector_new (&p, &error);
  g_assert_no_error (error);
  for (int f = 0; f < n_frames; f++)
    assert_true (tp_detector_detect (det, img, w, h, w, out, NULL, &error));
  qd = tp_detector_get_effective_quad_decimate (det);
  tp_detector_free (det);
  return qd;
}

/* Auto decimation chooses as documented: the smallest module over TP_DETECT_AUTO_MODULE_PX,
 * 1.5 or whole, at most TP_DETECT_AUTO_MAX_QD; the first frame searches coarse to fine. Corners
 * are those of a fine search (they are refined at full resolution). */
static void
test_auto_decimation (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *fine = new_detections (), *dets = new_detections ();
  GError *error = NULL;
  TpDetectorParams p;
  TpDetector *det;
  double module;

  /* Small tags: 10 mm at 100 mm through f = 600 px, 60 px, 7.5 px modules: 7.5 / 4 -> 1.5. */
  render_tags ("tag36h11", 2, 0, img, IMG_W);
  tp_detector_params_init (&p);
  p.quad_decimate = 1;
  det = tp_detector_new (&p, &error);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, fine, NULL, &error));
  tp_detector_free (det);
  assert_int_equal (fine->len, 2);
  module = hypot (g_array_index (fine, TpDetection, 0).corners[1][0]
      - g_array_index (fine, TpDetection, 0).corners[0][0],
      g_array_index (fine, TpDetection, 0).corners[1][1]
      - g_array_index (fine, TpDetection, 0).corners[0][1]) / 8;
  print_message ("module %.2f px\n", module);
  assert_true (module / TP_DETECT_AUTO_MODULE_PX >= 1.5 && module / TP_DETECT_AUTO_MODULE_PX < 2);
  assert_double_near (detect_auto (img, IMG_W, IMG_H, 2, dets), 1.5, 0);
  assert_int_equal (dets->len, fine->len);
  for (guint i = 0; i < dets->len; i++)
    for (int c = 0; c < 4; c++)
      for (int a = 0; a < 2; a++)
        assert_double_near (g_array_index (dets, TpDetection, i).corners[c][a],
            g_array_index (fine, TpDetection, i).corners[c][a], 2e-3);
  g_free (img);

  /* The paper's set-up: 2.4 mm tags at the home distance, ~56 px modules: 14. */
  {
    char *lut_path = tp_test_data_path ("h811.lut"), *cam_path = tp_test_data_path ("h811-camera.yml");
    TpLut *lut = tp_lut_load (lut_path, &error);
    TpCamera cam;
    TpRenderParams rp;
    TpPose pose;
    guint8 *big;

    assert_true (tp_camera_load (cam_path, &cam, &error));
    big = g_malloc ((gsize) cam.width * cam.height);
    tp_render_params_init (&rp);
    tp_pose_from_xyz_euler_deg (0.3, -0.2, TP_H811_HOME_DISTANCE_MM, 1, -1, 4, &pose);
    assert_true (tp_render (lut, &cam, &pose, &rp, big, cam.width, &error));
    assert_double_near (detect_auto (big, cam.width, cam.height, 2, dets), 14, 0);
    assert_true (dets->len >= 6);
    g_free (big);
    tp_lut_free (lut);
    g_free (lut_path);
    g_free (cam_path);
  }
  g_array_unref (fine);
  g_array_unref (dets);
}

/* Auto decimation searches a frame with fewer tags than the last again at half the decimation
 * when one may have been missed, but not when the missing ones left the view: cut by the border
 * (found and dropped), or gone where the motion of the tags still seen puts them. */
static void
test_auto_research (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *dets = new_detections ();
  GError *error = NULL;
  TpDetectorParams p;
  TpDetector *det;
  TpDetectorStats st;
  int n_dropped;

  tp_detector_params_init (&p);
  p.tracking = FALSE;
  det = tp_detector_new (&p, &error);
  g_assert_no_error (error);
  /* Both tags (ids 3, 4), then the array 19.5 mm to the right: tag 4 cut by the right edge. */
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, &n_dropped, &error));
  assert_int_equal (dets->len, 2);
  render_tags ("tag36h11", 2, 12.5, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, &n_dropped, &error));
  tp_detector_get_stats (det, &st);
  assert_int_equal (dets->len, 1);
  assert_int_equal (n_dropped, 1);
  assert_int_equal (st.n_searches, 1);
  /* Back, then 32 mm on: tag 4 wholly out of the view, where tag 3's shift puts it. */
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, NULL, &error));
  assert_int_equal (dets->len, 2);
  render_tags ("tag36h11", 2, 25, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, &n_dropped, &error));
  tp_detector_get_stats (det, &st);
  assert_int_equal (dets->len, 1);
  assert_int_equal (n_dropped, 0);
  assert_int_equal (st.n_searches, 1);
  /* Back, then tag 4 gone in the middle of the view (covered): searched again. */
  render_tags ("tag36h11", 2, -7, img, IMG_W);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, NULL, &error));
  assert_int_equal (dets->len, 2);
  render_tags ("tag36h11", 1, -14, img, IMG_W);   /* a 1×1 grid: tag 3 alone, where it was */
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, dets, &n_dropped, &error));
  tp_detector_get_stats (det, &st);
  assert_int_equal (dets->len, 1);
  assert_int_equal (st.n_searches, 2);
  g_assert_no_error (error);
  tp_detector_free (det);
  g_array_unref (dets);
  g_free (img);
}

/* The corner fits run on several threads: the same detections, bit for bit, as on one. */
static void
test_threads_same_result (void **state)
{
  guint8 *img = g_malloc (IMG_W * IMG_H);
  GArray *one = new_detections (), *many = new_detections ();
  GError *error = NULL;
  TpDetectorParams p;
  TpDetector *det;

  render_tags ("tag36h11", 2, 0, img, IMG_W);
  for (int k = 0; k < 2; k++) {
    tp_detector_params_init (&p);
    p.quad_decimate = 1;
    p.nthreads = k == 0 ? 1 : 4;
    det = tp_detector_new (&p, &error);
    g_assert_no_error (error);
    assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, k == 0 ? one : many, NULL,
            &error));
    tp_detector_free (det);
  }
  assert_int_equal (one->len, 2);
  assert_int_equal (many->len, one->len);
  for (guint i = 0; i < one->len; i++) {
    const TpDetection *a = &g_array_index (one, TpDetection, i), *b = NULL;
    for (guint j = 0; j < many->len; j++)
      if (g_array_index (many, TpDetection, j).id == a->id)
        b = &g_array_index (many, TpDetection, j);
    assert_non_null (b);
    assert_true (a->refined && b->refined);
    assert_memory_equal (a->corners, b->corners, sizeof a->corners);
    assert_true (a->bloom_px == b->bloom_px);
  }
  g_array_unref (one);
  g_array_unref (many);
  g_free (img);
}

static void
test_params_init (void **state)
{
  TpDetectorParams p;
  tp_detector_params_init (&p);
  assert_string_equal (p.family, "tag36h11");
  assert_true (p.quad_decimate == 0 && p.nthreads == 0 && p.quad_sigma == 0);
  assert_int_equal (tp_detector_threads (&p), (int) g_get_num_processors ());
  assert_true (p.refine_edges && p.decode_sharpening == 0.25 && p.max_hamming == 2);
  assert_true (p.min_margin == 0 && p.border_px == 4);
}

static void
test_bad_params (void **state)
{
  TpDetectorParams p;
  GError *error = NULL;
  const struct {
    int field;
    double value;
  } bad[] = {
    { 0, 0.5 }, { 0, -1 }, { 0, 2.5 }, { 0, 1.3 }, { 0, 257 }, { 0, 1e9 }, { 0, INFINITY }, { 1, -1 },
    { 1, 257 },
    { 2, NAN }, { 3, -0.1 }, { 4, 4 }, { 4, -1 }, { 5, NAN }, { 6, -1 }, { 6, INFINITY },
  };

  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    tp_detector_params_init (&p);
    switch (bad[i].field) {
      case 0: p.quad_decimate = bad[i].value; break;
      case 1: p.nthreads = (int) bad[i].value; break;
      case 2: p.quad_sigma = bad[i].value; break;
      case 3: p.decode_sharpening = bad[i].value; break;
      case 4: p.max_hamming = (int) bad[i].value; break;
      case 5: p.min_margin = bad[i].value; break;
      case 6: p.border_px = bad[i].value; break;
    }
    assert_null (tp_detector_new (&p, &error));
    assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
    g_clear_error (&error);
  }
  tp_detector_params_init (&p);
  p.family = NULL;
  assert_null (tp_detector_new (&p, &error));
  assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND);
  g_clear_error (&error);
}

static void
test_bad_image (void **state)
{
  TpDetectorParams p;
  GError *error = NULL;
  guint8 img[16 * 16];
  GArray *out = new_detections ();
  TpDetection junk = { .id = 1 };
  int n_dropped = 7;

  memset (img, 255, sizeof img);
  tp_detector_params_init (&p);
  TpDetector *det = tp_detector_new (&p, &error);
  assert_non_null (det);

  const struct {
    const guint8 *data;
    int w, h, stride;
  } bad[] = {
    { NULL, 16, 16, 16 }, { img, 7, 16, 16 }, { img, 16, 7, 16 }, { img, 16, 16, 15 },
  };
  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    g_array_append_val (out, junk);
    assert_false (tp_detector_detect (det, bad[i].data, bad[i].w, bad[i].h, bad[i].stride, out,
            &n_dropped, &error));
    assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
    g_clear_error (&error);
    assert_int_equal (out->len, 0);
    assert_int_equal (n_dropped, 0);
  }
  /* The smallest image accepted; nothing in it. */
  assert_true (tp_detector_detect (det, img, 8, 8, 16, out, NULL, &error));
  assert_null (error);
  assert_int_equal (out->len, 0);
  tp_detector_free (det);

  /* What libapriltag's quad search cannot take is refused before it sees it (it crashed at
   * 16×16 px and quad-decimate 8, and aborted at a height of 65536 and quad-decimate 2); the
   * sizes at the edges pass. */
  const struct {
    int w, h;
    double qd;
    gboolean ok;
  } sizes[] = {
    { 16, 16, 8, FALSE }, { 16, 16, 4, TRUE }, { 2448, 2048, 256, TRUE },
    { 64, 65536, 2, FALSE }, { 64, 65535, 2, FALSE }, { 64, 65533, 2, TRUE },
    { 64, 65536, 4, TRUE },
    { 9, 49152, 1.5, FALSE }, { 9, 49151, 1.5, TRUE }, { 24, 24, 8, FALSE },
    { 25, 25, 8, TRUE },
  };
  guint8 *tall = g_malloc0 (2448 * 2048);   /* the largest frame below (5 MB) */
  for (guint i = 0; i < G_N_ELEMENTS (sizes); i++) {
    tp_detector_params_init (&p);
    p.quad_decimate = sizes[i].qd;
    det = tp_detector_new (&p, &error);
    assert_non_null (det);
    if (tp_detector_detect (det, tall, sizes[i].w, sizes[i].h, sizes[i].w, out, NULL, &error)
        != sizes[i].ok)
      fail_msg ("%d×%d at quad-decimate %g: expected %s (%s)", sizes[i].w, sizes[i].h,
          sizes[i].qd, sizes[i].ok ? "detection" : "refusal", error ? error->message : "");
    if (!sizes[i].ok) {
      assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
      assert_non_null (strstr (error->message, "quad-decimate"));
      g_clear_error (&error);
    }
    tp_detector_free (det);
  }
  g_free (tall);
  tp_detector_free (NULL);
  g_array_free (out, TRUE);
}

/* libapriltag's decode table is bounded: too large a max-hamming for a big family is refused
 * with a message naming the setting, and the advertised limit works. */
static void
test_hamming_budget (void **state)
{
  TpDetectorParams p;
  GError *error = NULL;

  assert_int_equal (tp_detector_max_hamming_for ("tag36h11"), 2);
  assert_int_equal (tp_detector_max_hamming_for ("tagCircle49h12"), 1);
  assert_int_equal (tp_detector_max_hamming_for ("tagStandard52h13"), 1);
  assert_int_equal (tp_detector_max_hamming_for ("no-such-family"), -1);

  tp_detector_params_init (&p);
  p.family = "tagCircle49h12";
  p.max_hamming = 2;
  assert_null (tp_detector_new (&p, &error));
  assert_non_null (error);
  assert_non_null (strstr (error->message, "max-hamming: 2 for tagCircle49h12"));
  assert_non_null (strstr (error->message, "use at most 1"));
  g_clear_error (&error);

  p.max_hamming = 1;
  TpDetector *det = tp_detector_new (&p, &error);
  assert_non_null (det);
  assert_null (error);
  tp_detector_free (det);
}

/* ---- 16-bit frames ---------------------------------------------------------------------- */

/* The two-tag scene of render_tags at @x_mm rendered with @rp at @bits (0: 8-bit) into @img
 * (stride = width). */
static void
render_tags_with (const TpRenderParams *rp, double x_mm, int bits, gpointer img)
{
  TpCamera cam;
  TpPose pose;
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 2, 10, 4, 3, &error);

  assert_non_null (lut);
  small_camera (&cam);
  tp_pose_from_xyz_euler_deg (x_mm, 0, 100, 3, -4, 7, &pose);
  if (bits == 0)
    assert_true (tp_render (lut, &cam, &pose, rp, img, IMG_W, &error));
  else
    assert_true (tp_render_u16 (lut, &cam, &pose, rp, bits, img, 2 * IMG_W, &error));
  g_assert_no_error (error);
  tp_lut_free (lut);
}

/* An 8-bit frame widened to 16 bits (v·257 at 16 significant bits, or v at 8; rows padded with
 * 0xffff) is detected exactly as the 8-bit frame: the quad search's 8-bit image is the frame
 * itself, and the corner fits read the same levels. */
static void
test_u16_parity (void **state)
{
  const int bits[] = { 16, 8 }, stride = IMG_W + 5;
  guint8 *img = g_malloc (IMG_W * IMG_H);
  guint16 *wide = g_new (guint16, (gsize) stride * IMG_H);
  GArray *want = new_detections (), *got = new_detections ();
  TpRenderParams rp;
  TpDetectorParams p;
  GError *error = NULL;
  TpDetector *det;

  tp_render_params_init (&rp);
  rp.noise_sigma = 1.0;
  render_tags_with (&rp, -7, 0, img);
  tp_detector_params_init (&p);
  det = tp_detector_new (&p, &error);
  assert_true (tp_detector_detect (det, img, IMG_W, IMG_H, IMG_W, want, NULL, &error));
  g_assert_no_error (error);
  assert_int_equal (want->len, 2);
  for (guint b = 0; b < G_N_ELEMENTS (bits); b++) {
    for (int v = 0; v < IMG_H; v++)
      for (int u = 0; u < stride; u++)
        wide[v * stride + u] = u < IMG_W ? img[v * IMG_W + u] * (bits[b] == 16 ? 257 : 1) : 0xffff;
    /* A fresh detector: the auto decimation starts the same way. */
    tp_detector_free (det);
    det = tp_detector_new (&p, &error);
    assert_true (tp_detector_detect_u16 (det, wide, IMG_W, IMG_H, 2 * stride, bits[b], got, NULL,
            &error));
    g_assert_no_error (error);
    assert_int_equal (got->len, want->len);
    for (guint i = 0; i < got->len; i++) {
      const TpDetection *a = &g_array_index (got, TpDetection, i);
      const TpDetection *e = &g_array_index (want, TpDetection, i);
      assert_int_equal (a->id, e->id);
      assert_true (a->refined && e->refined);
      assert_true (a->decision_margin == e->decision_margin);
      assert_true (a->saturated_fraction == e->saturated_fraction);
      assert_double_near (a->bloom_px, e->bloom_px, 1e-9);
      for (int c = 0; c < 4; c++)
        for (int k = 0; k < 2; k++)
          assert_double_near (a->corners[c][k], e->corners[c][k], 1e-9);
    }
  }
  tp_detector_free (det);
  g_array_unref (want);
  g_array_unref (got);
  g_free (wide);
  g_free (img);
}

/* The whole detector on low-contrast renders (20 DN on the 8-bit scale, no noise) at 16 and
 * 8 bits: the same tags, and the 16-bit corners at least as close to the truth (both tags at
 * four offsets). Over-exposed 12-bit frames count their clipped pixels at 4095, as 8-bit ones
 * at 255. */
#define DETECT_U16_LOW_CONTRAST_RMS_PX 0.002   /* measured 0.0007 px (8 bits: 0.0057 px) */
static void
test_u16_low_contrast_and_saturation (void **state)
{
  const double offsets[] = { -7.0, -3.3, 1.9, 6.1 };
  guint8 *img8 = g_malloc (IMG_W * IMG_H);
  guint16 *img16 = g_new (guint16, IMG_W * IMG_H);
  GArray *d8 = new_detections (), *d16 = new_detections ();
  CornerStats s8 = { 0 }, s16 = { 0 };
  TpRenderParams rp;
  TpDetectorParams p;
  GError *error = NULL;
  TpDetector *det;

  tp_detector_params_init (&p);
  det = tp_detector_new (&p, &error);
  tp_render_params_init (&rp);
  rp.white = 130.0;
  rp.black = 110.0;
  rp.background = 125.0;
  for (guint i = 0; i < G_N_ELEMENTS (offsets); i++) {
    render_tags_with (&rp, offsets[i], 0, img8);
    render_tags_with (&rp, offsets[i], 16, img16);
    assert_true (tp_detector_detect (det, img8, IMG_W, IMG_H, IMG_W, d8, NULL, &error));
    assert_true (tp_detector_detect_u16 (det, img16, IMG_W, IMG_H, 2 * IMG_W, 16, d16, NULL,
            &error));
    g_assert_no_error (error);
    assert_int_equal (d8->len, 2);
    assert_int_equal (d16->len, 2);
    for (guint k = 0; k < 2; k++) {
      const TpDetection *a = &g_array_index (d8, TpDetection, k);
      const TpDetection *b = &g_array_index (d16, TpDetection, k);
      double want[4][2];
      assert_int_equal (a->id, b->id);
      assert_true (a->refined && b->refined);
      true_corners (a->id, offsets[i], want);
      tp_test_corner_stats_add (&s8, a->corners, (const double (*)[2]) want);
      tp_test_corner_stats_add (&s16, b->corners, (const double (*)[2]) want);
    }
  }
  tp_test_corner_stats_print ("detector, 20 DN of contrast, 8 bits", &s8);
  tp_test_corner_stats_print ("detector, 20 DN of contrast, 16 bits", &s16);
  assert_true (tp_test_corner_stats_rms (&s16) <= tp_test_corner_stats_rms (&s8));
  assert_true (tp_test_corner_stats_rms (&s16) < DETECT_U16_LOW_CONTRAST_RMS_PX);

  /* Exposure ×1.5: the white ring clips, at 255 in 8 bits and at 4095 in 12. */
  tp_render_params_init (&rp);
  rp.exposure = 1.5;
  render_tags_with (&rp, -7, 0, img8);
  render_tags_with (&rp, -7, 12, img16);
  assert_true (tp_detector_detect (det, img8, IMG_W, IMG_H, IMG_W, d8, NULL, &error));
  assert_true (tp_detector_detect_u16 (det, img16, IMG_W, IMG_H, 2 * IMG_W, 12, d16, NULL,
          &error));
  g_assert_no_error (error);
  assert_int_equal (d8->len, 2);
  assert_int_equal (d16->len, 2);
  for (guint k = 0; k < 2; k++) {
    float f8 = g_array_index (d8, TpDetection, k).saturated_fraction;
    float f12 = g_array_index (d16, TpDetection, k).saturated_fraction;
    print_message ("exposure 1.5, tag %u: saturated %.4f (8 bits), %.4f (12 bits)\n", k, f8,
        f12);
    assert_true (f8 > 0.2f);
    assert_double_near (f12, f8, 0.003);   /* measured 0.0009 apart */
  }
  /* Read as 16 bits, the same 12-bit frame does not clip. */
  assert_true (tp_detector_detect_u16 (det, img16, IMG_W, IMG_H, 2 * IMG_W, 16, d16, NULL,
          &error));
  for (guint k = 0; k < d16->len; k++)
    assert_true (g_array_index (d16, TpDetection, k).saturated_fraction == 0.0f);

  tp_detector_free (det);
  g_array_unref (d8);
  g_array_unref (d16);
  g_free (img8);
  g_free (img16);
}

/* Bad 16-bit frames are refused, the output cleared. */
static void
test_u16_bad_image (void **state)
{
  TpDetectorParams p;
  GError *error = NULL;
  guint16 img[17 * 16];
  GArray *out = new_detections ();
  TpDetection junk = { .id = 1 };
  int n_dropped = 7;
  TpDetector *det;

  memset (img, 0x7f, sizeof img);
  tp_detector_params_init (&p);
  det = tp_detector_new (&p, &error);
  const struct {
    const guint8 *data;
    int w, h, stride, bits;
  } bad[] = {
    { NULL, 16, 16, 32, 16 }, { (const guint8 *) img, 7, 16, 32, 16 },
    { (const guint8 *) img, 16, 16, 31, 16 }, { (const guint8 *) img, 16, 16, 33, 16 },
    { (const guint8 *) img + 1, 16, 16, 32, 16 }, { (const guint8 *) img, 16, 16, 32, 0 },
    { (const guint8 *) img, 16, 16, 32, 17 },
  };
  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    g_array_append_val (out, junk);
    assert_false (tp_detector_detect_u16 (det, (const guint16 *) (gconstpointer) bad[i].data,
            bad[i].w, bad[i].h, bad[i].stride, bad[i].bits, out, &n_dropped, &error));
    assert_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG);
    g_clear_error (&error);
    assert_int_equal (out->len, 0);
    assert_int_equal (n_dropped, 0);
  }
  /* The smallest frame, a padded stride: nothing in it. */
  assert_true (tp_detector_detect_u16 (det, img, 8, 8, 34, 12, out, NULL, &error));
  assert_null (error);
  assert_int_equal (out->len, 0);
  tp_detector_free (det);
  g_array_unref (out);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_parity),
    cmocka_unit_test (test_corners_accurate),
    cmocka_unit_test (test_corners_refined),
    cmocka_unit_test (test_stride),
    cmocka_unit_test (test_hamming_budget),
    cmocka_unit_test (test_border_drop),
    cmocka_unit_test (test_border_threshold),
    cmocka_unit_test (test_min_margin),
    cmocka_unit_test (test_all_families),
    cmocka_unit_test (test_family_switch),
    cmocka_unit_test (test_auto_research),
    cmocka_unit_test (test_threads_same_result),
    cmocka_unit_test (test_auto_decimation),
    cmocka_unit_test (test_params_init),
    cmocka_unit_test (test_bad_params),
    cmocka_unit_test (test_bad_image),
    cmocka_unit_test (test_u16_parity),
    cmocka_unit_test (test_u16_low_contrast_and_saturation),
    cmocka_unit_test (test_u16_bad_image),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
