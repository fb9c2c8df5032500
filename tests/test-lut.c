/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-lut.c — tag look-up tables: grids, corner fits, loading, saving. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <errno.h>
#include <math.h>
#include <string.h>

#include <glib/gstdio.h>

#include "tp-test-util.h"
#include <tagpose/tp-error.h>
#include <tagpose/tp-lut.h>

#define DEG (G_PI / 180.0)


static void
assert_poses_near (const TpPose *a, const TpPose *b, double tol_t, double tol_R)
{
  for (int i = 0; i < 3; i++)
    assert_double_near (a->t[i], b->t[i], tol_t);
  for (int i = 0; i < 9; i++)
    assert_double_near (a->R[i], b->R[i], tol_R);
}

/* Tolerances of a tag comparison: position, rotation matrix entries, size, corners. */
typedef struct {
  double t, R, size, corners;
} TagTolerance;

static void
assert_tags_near (const TpLutTag *a, const TpLutTag *b, const TagTolerance *tol)
{
  assert_int_equal (a->id, b->id);
  assert_int_equal (a->from_corners, b->from_corners);
  assert_double_near (a->size, b->size, tol->size);
  assert_double_near (a->weight, b->weight, 0);
  assert_poses_near (&a->tag_in_array, &b->tag_in_array, tol->t, tol->R);
  for (int c = 0; c < 4; c++)
    for (int k = 0; k < 3; k++)
      assert_double_near (a->corners[c][k], b->corners[c][k], tol->corners);
}

static void
assert_luts_near (const TpLut *a, const TpLut *b, const TagTolerance *tol)
{
  assert_string_equal (a->family, b->family);
  assert_string_equal (a->unit, b->unit);
  assert_double_near (a->unit_in_mm, b->unit_in_mm, 0);
  assert_true (g_strcmp0 (a->name, b->name) == 0);
  assert_int_equal (tp_lut_size (a), tp_lut_size (b));
  for (guint i = 0; i < tp_lut_size (a); i++)
    assert_tags_near (tp_lut_get (a, i), tp_lut_get (b, i), tol);
}

static void
test_corner_local (void **state)
{
  const double expected[4][2] = { { -1.2, 1.2 }, { 1.2, 1.2 }, { 1.2, -1.2 }, { -1.2, -1.2 } };
  for (int i = 0; i < 4; i++) {
    double c[3];
    tp_tag_corner_local (2.4, i, c);
    assert_double_near (c[0], expected[i][0], 1e-15);
    assert_double_near (c[1], expected[i][1], 1e-15);
    assert_double_near (c[2], 0, 0);
  }
}

static void
test_grid_h811 (void **state)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 9, 9, 2.4, 1.3, 0, &error);
  const TpLutTag *t40, *t0, *t1, *t9, *t80;

  assert_non_null (lut);
  assert_null (error);
  assert_int_equal (tp_lut_size (lut), 81);
  assert_string_equal (lut->family, "tag36h11");
  assert_string_equal (lut->unit, "mm");
  assert_double_near (lut->unit_in_mm, 1, 0);

  for (int id = 0; id < 81; id++) {
    const TpLutTag *t = tp_lut_find (lut, id);
    int r = id / 9, c = id % 9;
    assert_non_null (t);
    assert_ptr_equal (t, tp_lut_get (lut, id));   /* row-major order */
    assert_int_equal (t->id, id);
    assert_double_near (t->size, 2.4, 0);
    assert_double_near (t->weight, 1, 0);
    assert_false (t->from_corners);
    assert_double_near (t->tag_in_array.t[0], (c - 4) * 3.7, 1e-12);
    assert_double_near (t->tag_in_array.t[1], (r - 4) * 3.7, 1e-12);
    assert_double_near (t->tag_in_array.t[2], 0, 0);
    for (int i = 0; i < 9; i++)
      assert_double_near (t->tag_in_array.R[i], i % 4 == 0 ? 1 : 0, 0);
  }
  assert_null (tp_lut_find (lut, 81));
  assert_null (tp_lut_find (lut, -1));

  /* The origin is the centre of tag 40; tag 1 is right of tag 0, tag 9 below it. */
  t40 = tp_lut_find (lut, 40);
  t0 = tp_lut_find (lut, 0);
  t1 = tp_lut_find (lut, 1);
  t9 = tp_lut_find (lut, 9);
  t80 = tp_lut_find (lut, 80);
  assert_double_near (t40->corners[0][0], -1.2, 1e-15);
  assert_double_near (t40->corners[0][1], 1.2, 1e-15);
  assert_double_near (t40->corners[2][0], 1.2, 1e-15);
  assert_double_near (t40->corners[2][1], -1.2, 1e-15);
  assert_double_near (t1->tag_in_array.t[0] - t0->tag_in_array.t[0], 3.7, 1e-12);
  assert_double_near (t9->tag_in_array.t[1] - t0->tag_in_array.t[1], 3.7, 1e-12);
  assert_double_near (t0->corners[3][0], -14.8 - 1.2, 1e-12);
  assert_double_near (t0->corners[3][1], -14.8 - 1.2, 1e-12);
  assert_double_near (t80->corners[1][0], 14.8 + 1.2, 1e-12);
  assert_double_near (t80->corners[1][1], 14.8 + 1.2, 1e-12);
  tp_lut_free (lut);
}

static void
test_grid_even_and_first_id (void **state)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new_grid ("tag16h5", "um", 2, 3, 100, 50, 7, &error);

  assert_non_null (lut);
  assert_double_near (lut->unit_in_mm, 1e-3, 0);
  assert_int_equal (tp_lut_size (lut), 6);
  assert_null (tp_lut_find (lut, 6));
  /* Tag (1, 2) is id 7 + 1·3 + 2 at x = (2 - 1)·150, y = (1 - 0.5)·150. */
  assert_double_near (tp_lut_find (lut, 12)->tag_in_array.t[0], 150, 1e-12);
  assert_double_near (tp_lut_find (lut, 12)->tag_in_array.t[1], 75, 1e-12);
  assert_double_near (tp_lut_find (lut, 7)->tag_in_array.t[0], -150, 1e-12);
  assert_double_near (tp_lut_find (lut, 7)->tag_in_array.t[1], -75, 1e-12);
  tp_lut_free (lut);
}

static void
test_grid_errors (void **state)
{
  static const struct {
    const char *family, *unit;
    int rows, cols;
    double size, gap;
    int first_id;
  } bad[] = {
    { "tag36h11", "mm", 0, 9, 2.4, 1.3, 0 },
    { "tag36h11", "mm", 9, -1, 2.4, 1.3, 0 },
    { "tag36h11", "mm", 9, 9, 0, 1.3, 0 },
    { "tag36h11", "mm", 9, 9, -2.4, 1.3, 0 },
    { "tag36h11", "mm", 9, 9, 2.4, -0.1, 0 },
    { "tag36h11", "mm", 9, 9, 2.4, 1.3, -1 },
    { "tag36h11", "mm", 2, 2, 2.4, 1.3, G_MAXINT - 2 },
    { "tag36h12", "mm", 9, 9, 2.4, 1.3, 0 },
    { "tag36h11", "cm", 9, 9, 2.4, 1.3, 0 },
    { "tag16h5", "mm", 6, 6, 2.4, 1.3, 0 },        /* ids up to 35, the family has 30 */
    { "tag36h11", "mm", 1, 2, 2.4, 1.3, 586 },
    { "tag36h11", "m", 3, 3, 5, 3, 0 },            /* corners at ±10.5 m */
  };
  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    GError *error = NULL;
    TpLut *lut = tp_lut_new_grid (bad[i].family, bad[i].unit, bad[i].rows, bad[i].cols,
        bad[i].size, bad[i].gap, bad[i].first_id, &error);
    if (lut != NULL)
      fail_msg ("case %u accepted", i);
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
    g_error_free (error);
  }
}

static void
test_new_errors (void **state)
{
  GError *error = NULL;

  assert_null (tp_lut_new ("tag36h9", "mm", &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  assert_non_null (strstr (error->message, "tag36h9"));
  assert_non_null (strstr (error->message, "tagStandard52h13"));
  g_clear_error (&error);
  assert_null (tp_lut_new ("tag36h11", "ft", &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  assert_non_null (strstr (error->message, "'ft'"));
  g_clear_error (&error);
  assert_null (tp_lut_new (NULL, "mm", &error));
  g_clear_error (&error);

  /* All nine families of libapriltag are accepted, with all four units. */
  {
    const char *families[] = { "tag16h5", "tag25h9", "tag36h10", "tag36h11", "tagCircle21h7",
      "tagCircle49h12", "tagCustom48h12", "tagStandard41h12", "tagStandard52h13" };
    const char *units[] = { "mm", "um", "m", "in" };
    const double in_mm[] = { 1, 1e-3, 1e3, 25.4 };
    for (guint f = 0; f < G_N_ELEMENTS (families); f++)
      for (guint u = 0; u < G_N_ELEMENTS (units); u++) {
        TpLut *lut = tp_lut_new (families[f], units[u], &error);
        assert_non_null (lut);
        assert_double_near (lut->unit_in_mm, in_mm[u], 0);
        assert_int_equal (tp_lut_size (lut), 0);
        tp_lut_free (lut);
      }
  }
}

static void
test_add_tag (void **state)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
  TpPose pose;
  const TpLutTag *t;

  /* Rotated 90° about z and moved: corner 0 (-1, +1, 0) -> (-1, -1, 0) + (10, 20, 3). */
  tp_pose_from_xyz_euler_deg (10, 20, 3, 0, 0, 90, &pose);
  assert_true (tp_lut_add_tag (lut, 5, 2.0, &pose, 0.5, &error));
  t = tp_lut_find (lut, 5);
  assert_double_near (t->corners[0][0], 9, 1e-12);
  assert_double_near (t->corners[0][1], 19, 1e-12);
  assert_double_near (t->corners[0][2], 3, 1e-12);
  assert_double_near (t->corners[1][0], 9, 1e-12);    /* (+1, +1) -> (-1, +1) */
  assert_double_near (t->corners[1][1], 21, 1e-12);
  assert_double_near (t->weight, 0.5, 0);

  assert_false (tp_lut_add_tag (lut, 5, 2.0, &pose, 1, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  assert_non_null (strstr (error->message, "duplicate tag id 5"));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, -2, 2.0, &pose, 1, &error));
  assert_non_null (strstr (error->message, "negative tag id"));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, 6, 0, &pose, 1, &error));
  assert_non_null (strstr (error->message, "size must be positive"));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, 6, NAN, &pose, 1, &error));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, 6, 2, &pose, 0, &error));
  assert_non_null (strstr (error->message, "weight must be positive"));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, 6, 2, &pose, -1, &error));
  g_clear_error (&error);
  assert_int_equal (tp_lut_size (lut), 1);
  tp_lut_free (lut);
}

/* The corners of a square of edge @size at @pose. */
static void
square_corners (double size, const TpPose *pose, double c[4][3])
{
  for (int i = 0; i < 4; i++) {
    double local[3];
    tp_tag_corner_local (size, i, local);
    tp_pose_apply (pose, local, c[i]);
  }
}

/* Sum of squared distances between the square of edge @size at @pose and @c. */
static double
fit_cost (const TpPose *pose, double size, const double c[4][3])
{
  double cost = 0.0;
  for (int i = 0; i < 4; i++) {
    double local[3], fitted[3];
    tp_tag_corner_local (size, i, local);
    tp_pose_apply (pose, local, fitted);
    for (int k = 0; k < 3; k++)
      cost += (fitted[k] - c[i][k]) * (fitted[k] - c[i][k]);
  }
  return cost;
}

static void
test_add_tag_corners_exact (void **state)
{
  static const double poses[][6] = {
    { 0, 0, 0, 0, 0, 0 },
    { 1.5, -2.25, 0.125, 0, 0, 90 },
    { -3, 4, 5, 10, -20, 30 },
    { 0, 0, 0, 180, 0, 0 },
    { 0, 0, 0, 0, 180, 0 },
    { 7, 8, 9, 179, 89, -179 },
    { 7, 8, 9, -45, 60, 135 },
  };
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);

  for (guint i = 0; i < G_N_ELEMENTS (poses); i++) {
    TpPose pose;
    double c[4][3];
    const TpLutTag *t;

    tp_pose_from_xyz_euler_deg (poses[i][0], poses[i][1], poses[i][2], poses[i][3],
        poses[i][4], poses[i][5], &pose);
    square_corners (2.4, &pose, c);
    if (!tp_lut_add_tag_corners (lut, i, (const double (*)[3]) c, 2.0, &error))
      fail_msg ("pose %u: %s", i, error->message);
    t = tp_lut_find (lut, i);
    assert_true (t->from_corners);
    assert_double_near (t->size, 2.4, 1e-12);
    assert_double_near (t->weight, 2.0, 0);
    assert_poses_near (&t->tag_in_array, &pose, 1e-12, 1e-12);
    assert_memory_equal (t->corners, c, sizeof (c));   /* measured corners are kept */
  }
  tp_lut_free (lut);
}

/* Measured (noisy) corners: the fit is the least-squares optimum, so no small rotation or
 * shift of it lowers the summed squared corner error, and the size is the mean edge. */
static void
test_add_tag_corners_least_squares (void **state)
{
  GRand *rng = g_rand_new_with_seed (3);
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);

  for (int k = 0; k < 50; k++) {
    TpPose pose;
    double c[4][3], mean_edge = 0.0, cost;
    const TpLutTag *t;

    tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -10, 10),
        g_rand_double_range (rng, -10, 10), g_rand_double_range (rng, -1, 1),
        g_rand_double_range (rng, -180, 180), g_rand_double_range (rng, -80, 80),
        g_rand_double_range (rng, -180, 180), &pose);
    square_corners (2.4, &pose, c);
    for (int i = 0; i < 4; i++)
      for (int a = 0; a < 3; a++)
        c[i][a] += g_rand_double_range (rng, -0.01, 0.01);
    for (int i = 0; i < 4; i++) {
      double d[3];
      for (int a = 0; a < 3; a++)
        d[a] = c[(i + 1) % 4][a] - c[i][a];
      mean_edge += sqrt (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / 4;
    }

    assert_true (tp_lut_add_tag_corners (lut, k, (const double (*)[3]) c, 1, &error));
    t = tp_lut_find (lut, k);
    assert_double_near (t->size, mean_edge, 1e-12);
    /* Close to the truth (noise 0.01 over a lever of 1.2). */
    assert_poses_near (&t->tag_in_array, &pose, 0.02, 0.03);

    cost = fit_cost (&t->tag_in_array, t->size, c);
    for (int axis = 0; axis < 6; axis++)
      for (int sign = -1; sign <= 1; sign += 2) {
        TpPose nudged = t->tag_in_array;
        if (axis < 3) {
          /* A small rotation about the tag centre: fit ∘ rotation. */
          TpPose rotation = { .t = { 0 } };
          double r[3] = { 0 };
          r[axis] = sign * 1e-4;
          tp_rot_from_rvec (r, rotation.R);
          tp_pose_compose (&t->tag_in_array, &rotation, &nudged);
        } else {
          nudged.t[axis - 3] += sign * 1e-4;
        }
        assert_true (fit_cost (&nudged, t->size, c) > cost);
      }
  }
  g_rand_free (rng);
  tp_lut_free (lut);
}

static void
test_add_tag_corners_degenerate (void **state)
{
  static const struct {
    const char *what;
    double c[4][3];
    const char *message;
  } bad[] = {
    { "coincident", { { -1, 1, 0 }, { -1, 1, 0 }, { 1, -1, 0 }, { -1, -1, 0 } }, "coincide" },
    { "all equal", { { 1, 1, 1 }, { 1, 1, 1 }, { 1, 1, 1 }, { 1, 1, 1 } }, "coincide" },
    { "collinear", { { 0, 0, 0 }, { 1, 0, 0 }, { 2, 0, 0 }, { 3, 0, 0 } }, "no area" },
    { "not planar", { { -1, 1, 0.2 }, { 1, 1, -0.2 }, { 1, -1, 0.2 }, { -1, -1, -0.2 } },
      "not planar" },
    { "symmetric bow tie", { { -1, 1, 0 }, { 1, 1, 0 }, { -1, -1, 0 }, { 1, -1, 0 } },
      "no area" },
    { "bow tie", { { -1, 1, 0 }, { 1, 1, 0 }, { -1, -1, 0 }, { 1.5, -1, 0 } }, "convex" },
    { "concave", { { -1, 1, 0 }, { 1, 1, 0 }, { 0, 0.5, 0 }, { -1, -1, 0 } }, "convex" },
    /* Valid squares: a cyclic shift of the order is a tag rotated about its normal. */
    { "rotated order", { { 1, 1, 0 }, { 1, -1, 0 }, { -1, -1, 0 }, { -1, 1, 0 } }, NULL },
    { "rectangle 2:1", { { -2, 1, 0 }, { 2, 1, 0 }, { 2, -1, 0 }, { -2, -1, 0 } },
      "not a square" },
    { "rhombus", { { -1, 1, 0 }, { 1.8, 1, 0 }, { 1, -1, 0 }, { -1.8, -1, 0 } }, "not a square" },
    { "infinite", { { -1, 1, 0 }, { 1, 1, 0 }, { 1, -1, 0 }, { -1, -1, INFINITY } },
      "corner 3 is not finite" },
    { "nan", { { -1, 1, NAN }, { 1, 1, 0 }, { 1, -1, 0 }, { -1, -1, 0 } },
      "corner 0 is not finite" },
  };
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);

  for (guint i = 0; i < G_N_ELEMENTS (bad); i++) {
    gboolean ok = tp_lut_add_tag_corners (lut, i, bad[i].c, 1, &error);
    if (bad[i].message == NULL) {
      if (!ok)
        fail_msg ("%s: %s", bad[i].what, error->message);
      assert_double_near (tp_lut_find (lut, i)->size, 2, 1e-15);
      continue;
    }
    if (ok)
      fail_msg ("%s accepted", bad[i].what);
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE));
    if (strstr (error->message, bad[i].message) == NULL)
      fail_msg ("%s: '%s' lacks '%s'", bad[i].what, error->message, bad[i].message);
    g_clear_error (&error);
    assert_null (tp_lut_find (lut, i));
  }
  tp_lut_free (lut);
}

/* Corners in reversed order are the tag turned over: a valid pose with its z axis flipped,
 * which no fit can tell from a mistake. */
static void
test_add_tag_corners_reversed (void **state)
{
  const double c[4][3] = { { -1, -1, 0 }, { 1, -1, 0 }, { 1, 1, 0 }, { -1, 1, 0 } };
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
  TpPose flipped;
  const TpLutTag *t;

  assert_true (tp_lut_add_tag_corners (lut, 1, c, 1, &error));
  t = tp_lut_find (lut, 1);
  tp_pose_from_xyz_euler_deg (0, 0, 0, 180, 0, 0, &flipped);
  assert_poses_near (&t->tag_in_array, &flipped, 1e-15, 1e-15);
  tp_lut_free (lut);
}

static char *
write_file (const char *dir, const char *name, const char *text)
{
  char *path = g_build_filename (dir, name, NULL);
  assert_true (g_file_set_contents (path, text, -1, NULL));
  return path;
}

static void
test_h811_file (void **state)
{
  char *path = tp_test_data_path ("h811.lut");
  char *dir = tp_test_tmpdir ();
  char *regenerated = g_build_filename (dir, "h811.lut", NULL);
  char *file_text, *generated_text;
  GError *error = NULL;
  TpLut *grid = tp_lut_new_grid ("tag36h11", "mm", 9, 9, 2.4, 1.3, 0, &error);
  TpLut *lut = tp_lut_load (path, &error);

  if (lut == NULL)
    fail_msg ("%s", error->message);
  grid->name = g_strdup ("H-811 9x9 tag36h11 (Schempp & Schulz 2022)");
  assert_luts_near (lut, grid, &(TagTolerance) { 1e-12, 0, 0, 1e-12 });

  /* The file is exactly what tp_lut_save writes for the grid. */
  assert_true (tp_lut_save (grid, regenerated, &error));
  assert_true (g_file_get_contents (path, &file_text, NULL, NULL));
  assert_true (g_file_get_contents (regenerated, &generated_text, NULL, NULL));
  assert_string_equal (file_text, generated_text);

  g_free (file_text);
  g_free (generated_text);
  tp_lut_free (lut);
  tp_lut_free (grid);
  tp_test_rmtree (dir);
  g_free (regenerated);
  g_free (dir);
  g_free (path);
}

static void
test_save_load_round_trip (void **state)
{
  const char *units[] = { "mm", "um", "m", "in" };
  GRand *rng = g_rand_new_with_seed (11);
  char *dir = tp_test_tmpdir ();

  for (guint u = 0; u < G_N_ELEMENTS (units); u++) {
    GError *error = NULL;
    TpLut *lut = tp_lut_new ("tagStandard41h12", units[u], &error), *back;
    /* Lengths of a few tens of mm, in this unit. */
    double scale = 1.0 / lut->unit_in_mm;
    char *path = g_strdup_printf ("%s/lut-%s.lut", dir, units[u]);
    char *path2 = g_strdup_printf ("%s/lut-%s-2.lut", dir, units[u]);
    char *text1, *text2;

    lut->name = g_strdup ("round  trip: spaces kept");
    for (int id = 0; id < 20; id++) {
      TpPose pose;
      tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -20, 20) * scale,
          g_rand_double_range (rng, -20, 20) * scale, g_rand_double_range (rng, -2, 2) * scale,
          g_rand_double_range (rng, -180, 180), g_rand_double_range (rng, -89, 89),
          g_rand_double_range (rng, -180, 180), &pose);
      if (id % 3 == 0) {
        double c[4][3];
        square_corners (2.4 * scale, &pose, c);
        for (int i = 0; i < 4; i++)
          for (int a = 0; a < 3; a++)
            c[i][a] += g_rand_double_range (rng, -0.002, 0.002) * scale;
        assert_true (tp_lut_add_tag_corners (lut, 100 - id, (const double (*)[3]) c,
                id % 2 ? 1.0 : 0.25 * id + 0.125, &error));
      } else {
        assert_true (tp_lut_add_tag (lut, 100 - id, g_rand_double_range (rng, 1, 3) * scale,
                &pose, id % 2 ? 1.0 : 1.0 / 3.0, &error));
      }
    }

    assert_true (tp_lut_save (lut, path, &error));
    back = tp_lut_load (path, &error);
    if (back == NULL)
      fail_msg ("%s", error->message);
    assert_string_equal (back->name, lut->name);
    assert_string_equal (back->family, lut->family);
    assert_string_equal (back->unit, lut->unit);
    assert_int_equal (tp_lut_size (back), tp_lut_size (lut));
    for (guint i = 0; i < tp_lut_size (lut); i++) {
      const TpLutTag *a = tp_lut_get (back, i), *b = tp_lut_get (lut, i);
      /* Worst cases of rounding to 1e-7 mm and 1e-9°: a written length moves by <= 5e-8 mm,
       * an angle by 8.7e-12 rad (< 1e-10 mm at the corners). A pose tag's corners move with
       * its centre and half its size change along both axes (5e-8 + 5e-8/√2 mm). A corners
       * tag's edges (so its size) move by <= 2·√3·5e-8 mm, its centroid by 5e-8 mm, its
       * fitted rotation by about a corner shift over the 1.7 mm centre-corner lever. */
      const double e = 1e-10;
      TagTolerance pose_tag = { 5e-8 + e, 1e-10, 5e-8 + e, 8.6e-8 + e };
      TagTolerance corners_tag = { 5e-8 + e, 2e-7, 1.8e-7, 5e-8 + e };
      TagTolerance tol = b->from_corners ? corners_tag : pose_tag;
      tol.t *= scale;
      tol.size *= scale;
      tol.corners *= scale;
      assert_tags_near (a, b, &tol);
    }

    /* Saving what was loaded writes the same text. */
    assert_true (tp_lut_save (back, path2, &error));
    assert_true (g_file_get_contents (path, &text1, NULL, NULL));
    assert_true (g_file_get_contents (path2, &text2, NULL, NULL));
    assert_string_equal (text1, text2);

    g_free (text1);
    g_free (text2);
    tp_lut_free (lut);
    tp_lut_free (back);
    g_free (path);
    g_free (path2);
  }
  g_rand_free (rng);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_load_syntax (void **state)
{
  const char *text =
      "# leading comment\r\n"
      "\r\n"
      "   tagpose-lut\t1   # magic\r\n"
      "name   Bench array, rev. B   # trailing comment\r\n"
      "unit um\r\n"
      "family tag25h9\r\n"
      "\t# tag ID SIZE X Y Z RX RY RZ [WEIGHT]\r\n"
      "tag 3 2400 -1850 0 0 0 0 90 0.5\r\n"
      "tag\t4\t2.4e3\t1850\t0\t0\t0\t0\t0\r\n"
      "corners 2 -1200 4900 1 1200 4900 0 1200 2500 0 -1200 2500 -1 2\r\n"
      "# no newline at the end\r\n"
      "tag 7 2400 0 0 0 0 0 0";
  char *dir = tp_test_tmpdir ();
  char *path = write_file (dir, "syntax.lut", text);
  GError *error = NULL;
  TpLut *lut = tp_lut_load (path, &error);
  const TpLutTag *t;

  if (lut == NULL)
    fail_msg ("%s", error->message);
  assert_string_equal (lut->name, "Bench array, rev. B");
  assert_string_equal (lut->family, "tag25h9");
  assert_string_equal (lut->unit, "um");
  assert_int_equal (tp_lut_size (lut), 4);
  assert_int_equal (tp_lut_get (lut, 0)->id, 3);
  assert_int_equal (tp_lut_get (lut, 2)->id, 2);

  t = tp_lut_find (lut, 3);
  assert_double_near (t->size, 2400, 0);
  assert_double_near (t->weight, 0.5, 0);
  assert_double_near (t->corners[0][0], -1850 - 1200, 1e-9);   /* (-1200, 1200) turned by 90° */
  assert_double_near (t->corners[0][1], -1200, 1e-9);
  t = tp_lut_find (lut, 4);
  assert_double_near (t->size, 2400, 0);
  assert_double_near (t->tag_in_array.t[0], 1850, 0);
  t = tp_lut_find (lut, 2);
  assert_true (t->from_corners);
  assert_double_near (t->weight, 2, 0);
  assert_double_near (t->size, 2400, 1e-3);
  assert_double_near (t->tag_in_array.t[1], 3700, 1e-9);
  assert_double_near (t->corners[0][2], 1, 0);
  assert_double_near (tp_lut_find (lut, 7)->tag_in_array.t[0], 0, 0);

  tp_lut_free (lut);
  tp_test_rmtree (dir);
  g_free (path);
  g_free (dir);
}

#define HEAD "tagpose-lut 1\nfamily tag36h11\nunit mm\n"
#define TAG0 "tag 0 2.4 0 0 0 0 0 0\n"

static void
test_load_errors (void **state)
{
  static const struct {
    const char *text;
    int line;
    const char *message;
  } cases[] = {
    { "", 1, "not a tagpose LUT: no 'tagpose-lut 1' line" },
    { "# only a comment\n\n", 2, "not a tagpose LUT: no 'tagpose-lut 1' line" },
    { "family tag36h11\ntagpose-lut 1\n", 1, "not a tagpose LUT: the first line must be" },
    { "tagpose-lut\nfamily tag36h11\n", 1, "unsupported LUT version ''" },
    { "tagpose-lut 2\n", 1, "unsupported LUT version '2'" },
    { "tagpose-lut 1.0\n", 1, "unsupported LUT version '1.0'" },
    { "tagpose-lut 1 extra\n", 1, "unsupported LUT version" },
    { "# c\ntagpose-lut 1\ncolour red\n", 3, "unknown key 'colour'" },
    { "tagpose-lut 1\ntagpose-lut 1\n", 2, "unknown key 'tagpose-lut'" },
    { "tagpose-lut 1\nfamily tag36h11\nunit ft\n", 3, "unknown unit 'ft'" },
    { "tagpose-lut 1\nfamily tag36h11\nunit MM\n", 3, "unknown unit 'MM'" },
    { "tagpose-lut 1\nfamily tag36h12\n", 2, "unknown family 'tag36h12'" },
    { "tagpose-lut 1\nfamily\n", 2, "'family' takes exactly one value" },
    { "tagpose-lut 1\nunit mm um\n", 2, "'unit' takes exactly one value" },
    { "tagpose-lut 1\nname\n", 2, "'name' takes a name" },
    { "tagpose-lut 1\nunit mm\nunit mm\n", 3, "duplicate 'unit'" },
    { "tagpose-lut 1\nname a\nname b\n", 3, "duplicate 'name'" },
    { "tagpose-lut 1\nunit mm\n" TAG0, 3, "missing 'family' before the first tag" },
    { "tagpose-lut 1\nfamily tag36h11\n" TAG0, 3, "missing 'unit' before the first tag" },
    { HEAD TAG0 "name late\n", 5, "'name' must come before the first tag" },
    { HEAD, 3, "no tags" },
    { HEAD "# the end", 4, "no tags" },
    { HEAD "tag 0 2.4 0 0 0 0 0\n", 4, "'tag' needs ID SIZE X Y Z RX RY RZ [WEIGHT]: 8 or 9 "
      "fields after the keyword, got 7" },
    { HEAD "tag 0 2.4 0 0 0 0 0 0 1 1\n", 4, "'tag' needs ID SIZE X Y Z RX RY RZ [WEIGHT]: 8 "
      "or 9 fields after the keyword, got 10" },
    { HEAD "tag\n", 4, "'tag' needs ID SIZE X Y Z RX RY RZ [WEIGHT]: 8 or 9 fields after the "
      "keyword, got 0" },
    { HEAD "corners 0 0 0 0 1 0 0 1 1 0 0 1\n", 4, "'corners' needs ID X0 Y0 Z0 X1 Y1 Z1 X2 Y2 "
      "Z2 X3 Y3 Z3 [WEIGHT]: 13 or 14 fields after the keyword, got 12" },
    { HEAD "tag 0 2.4x 0 0 0 0 0 0\n", 4, "'2.4x' is not a number" },
    { HEAD "tag 0 2.4 0 0 abc 0 0 0\n", 4, "'abc' is not a number" },
    { HEAD "tag 0 2.4 0 0 0 0 0 nan\n", 4, "'nan' is not a number" },
    { HEAD "tag 0 2.4 0 0 0 0 0 0 inf\n", 4, "'inf' is not a number" },
    { HEAD "tag 0 2.4 1e999 0 0 0 0 0\n", 4, "'1e999' is not a number" },
    { HEAD "tag 0 2.4 0 0 0 0 0 0 0x\n", 4, "'0x' is not a number" },
    { HEAD "tag 0 2.4 0 0 0 0 0 0 .\n", 4, "'.' is not a number" },
    { HEAD "tag 0 2,4 0 0 0 0 0 0\n", 4, "'2,4' is not a number" },
    { HEAD "tag 4.5 2.4 0 0 0 0 0 0\n", 4, "tag id '4.5' is not an integer" },
    { HEAD "tag x 2.4 0 0 0 0 0 0\n", 4, "tag id 'x' is not an integer" },
    { HEAD "tag 99999999999 2.4 0 0 0 0 0 0\n", 4, "tag id '99999999999' is not an integer" },
    { HEAD "tag -3 2.4 0 0 0 0 0 0\n", 4, "negative tag id -3" },
    { HEAD TAG0 "# gap\n" TAG0, 6, "duplicate tag id 0" },
    { HEAD TAG0 "corners 0 -1 1 0 1 1 0 1 -1 0 -1 -1 0\n", 5, "duplicate tag id 0" },
    { HEAD "tag 1 0 0 0 0 0 0 0\n", 4, "tag 1: size must be positive (got 0)" },
    { HEAD "tag 1 -2.4 0 0 0 0 0 0\n", 4, "tag 1: size must be positive (got -2.4)" },
    { HEAD "tag 1 2.4 0 0 0 0 0 0 0\n", 4, "tag 1: weight must be positive (got 0)" },
    { HEAD "tag 1 2.4 0 0 0 0 0 0 -1\n", 4, "tag 1: weight must be positive (got -1)" },
    { HEAD "corners 1 -1 1 0 1 1 0 1 -1 0 -1 -1 0 0\n", 4, "tag 1: weight must be positive" },
    { HEAD "corners 1 0 0 0 1 0 0 2 0 0 3 0 0\n", 4, "tag 1: corners enclose no area" },
    { HEAD "corners 1 -2 1 0 2 1 0 2 -1 0 -2 -1 0\n", 4, "tag 1: corners are not a square" },
    { HEAD "corners 2 -1 1 0 1 1 0 -1 -1 0 1.5 -1 0\n", 4, "tag 2: corners do not form a convex" },
    /* Values no real array has. */
    { HEAD "tag 587 2.4 0 0 0 0 0 0\n", 4, "tag id 587 is not in family tag36h11 (ids 0..586)" },
    { "tagpose-lut 1\nfamily tag16h5\nunit mm\ntag 30 2.4 0 0 0 0 0 0\n", 4,
      "tag id 30 is not in family tag16h5 (ids 0..29)" },
    { HEAD "tag 1 2.4 10000.1 0 0 0 0 0\n", 4, "tag 1: centre x = 10000.1 mm is beyond ±10000 mm "
      "(10 m): no array is that large" },
    { "tagpose-lut 1\nfamily tag36h11\nunit m\ntag 1 0.0024 0 -10.5 0 0 0 0\n", 4,
      "tag 1: centre y = -10.5 m is beyond ±10 m (10 m)" },
    { HEAD "tag 1 2.4 0 0 9999.5 90 0 0\n", 4, "tag 1: corner z = 10000.7 mm is beyond ±10000 mm" },
    { HEAD "corners 1 -1 1 0 1 1 0 1 -1 0 -1 -1 -20000\n", 4, "tag 1: corner z = -20000 mm is "
      "beyond ±10000 mm" },
    { HEAD "corners 1 -1 1 2e4 1 1 2e4 1 -1 2e4 -1 -1 2e4\n", 4, "tag 1: corner z = 20000 mm is "
      "beyond ±10000 mm" },
    { HEAD "tag 1 0.0009 0 0 0 0 0 0\n", 4, "tag 1: size 0.0009 mm is outside 0.001 .. 10000 mm" },
    { "tagpose-lut 1\nfamily tag36h11\nunit um\ntag 1 0.5 0 0 0 0 0 0\n", 4,
      "tag 1: size 0.5 um is outside 0.001 .. 10000 mm" },
    { HEAD "tag 1 10001 0 0 0 0 0 0\n", 4, "tag 1: size 10001 mm is outside 0.001 .. 10000 mm" },
    { HEAD "corners 1 -1e-4 1e-4 0 1e-4 1e-4 0 1e-4 -1e-4 0 -1e-4 -1e-4 0\n", 4,
      "tag 1: size 0.0002 mm is outside" },
    { HEAD "tag 1 2.4 0 0 0 0 0 0 1e-7\n", 4, "tag 1: weight 1e-07 is outside 1e-06 .. 1e+06" },
    { HEAD "tag 1 2.4 0 0 0 0 0 0 2e6\n", 4, "tag 1: weight 2e+06 is outside 1e-06 .. 1e+06" },
    { HEAD "tag 1 2.4 0 0 0 360.5 0 0\n", 4, "tag 1: RX = 360.5 is beyond ±360 degrees" },
    { HEAD "tag 1 2.4 0 0 0 0 -400 0\n", 4, "tag 1: RY = -400 is beyond ±360 degrees" },
    { HEAD "tag 1 2.4 0 0 0 0 0 1e308\n", 4, "tag 1: RZ = 1e+308 is beyond ±360 degrees" },
    { "tagpose-lut 1\nname Bench \xff\xfe array\n", 2, "the name is not UTF-8 text" },
  };
  char *dir = tp_test_tmpdir ();

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *name = g_strdup_printf ("bad-%02u.lut", i);
    char *path = write_file (dir, name, cases[i].text);
    char *expected = g_strdup_printf ("%s:%d: %s", path, cases[i].line, cases[i].message);
    GError *error = NULL;
    TpLut *lut = tp_lut_load (path, &error);

    if (lut != NULL)
      fail_msg ("case %u accepted", i);
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE));
    if (!g_str_has_prefix (error->message, expected))
      fail_msg ("case %u: got '%s', want '%s...'", i, error->message, expected);
    g_error_free (error);
    g_free (expected);
    g_free (path);
    g_free (name);
  }
  tp_test_rmtree (dir);
  g_free (dir);
}

/* A NUL byte used to end the parse silently: the tags after it were dropped without an error
 * (the reproducer cut data/h811.lut to 23 of its 81 tags). */
static void
test_load_nul_byte (void **state)
{
  char *h811 = tp_test_data_path ("h811.lut"), *contents, *dir = tp_test_tmpdir ();
  gsize length;
  static const struct {
    int line, column;
  } at[] = { { 30, 5 }, { 1, 1 }, { 89, 1 } };

  assert_true (g_file_get_contents (h811, &contents, &length, NULL));
  for (guint k = 0; k < G_N_ELEMENTS (at); k++) {
    char *copy = g_memdup2 (contents, length), *p = copy, *path, *expected;
    gsize copy_length = length;
    GError *error = NULL;

    for (int line = 1; line < at[k].line; line++)
      p = strchr (p, '\n') + 1;
    if (p == copy + length) {   /* after the final newline: append the NUL */
      copy = g_realloc (copy, length + 1);
      p = copy + length;
      copy_length++;
    }
    p[at[k].column - 1] = '\0';
    path = g_build_filename (dir, "nul.lut", NULL);
    assert_true (g_file_set_contents (path, copy, (gssize) copy_length, NULL));
    assert_null (tp_lut_load (path, &error));
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE));
    expected = g_strdup_printf ("%s:%d: NUL byte at column %d: not a text file", path, at[k].line,
        at[k].column);
    assert_string_equal (error->message, expected);
    g_error_free (error);
    g_free (expected);
    g_free (path);
    g_free (copy);
  }
  g_free (contents);
  g_free (h811);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* The API refuses what the loader refuses: ids the family lacks, sizes and positions beyond
 * the limits (here in um, where the numbers are 1000× the mm limits). */
static void
test_add_tag_limits (void **state)
{
  GError *error = NULL;
  TpLut *lut = tp_lut_new ("tag16h5", "um", &error);
  TpPose pose;
  double corners[4][3];

  assert_non_null (lut);
  assert_int_equal (lut->n_codes, 30);
  tp_pose_identity (&pose);
  assert_true (tp_lut_add_tag (lut, 29, 2400, &pose, 1, &error));
  assert_false (tp_lut_add_tag (lut, 30, 2400, &pose, 1, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  assert_string_equal (error->message, "tag id 30 is not in family tag16h5 (ids 0..29)");
  g_clear_error (&error);

  pose.t[0] = 1e7 - 0.5;   /* corners at 10 m exactly: allowed */
  assert_true (tp_lut_add_tag (lut, 1, 1, &pose, 1, &error));
  pose.t[0] = 1.0000001e7;
  assert_false (tp_lut_add_tag (lut, 2, 1, &pose, 1, &error));
  assert_non_null (strstr (error->message, "centre x = 1e+07 um is beyond ±1e+07 um (10 m)"));
  g_clear_error (&error);
  pose.t[0] = 0;
  assert_false (tp_lut_add_tag (lut, 2, 0.99, &pose, 1, &error));
  assert_string_equal (error->message, "tag 2: size 0.99 um is outside 0.001 .. 10000 mm");
  g_clear_error (&error);

  for (int i = 0; i < 4; i++) {
    tp_tag_corner_local (2400, i, corners[i]);
    corners[i][1] += 1e7 - 1000;   /* the corners at y = 10 m + 200 um */
  }
  assert_false (tp_lut_add_tag_corners (lut, 3, (const double (*)[3]) corners, 1, &error));
  assert_non_null (strstr (error->message, "tag 3: corner y = 1.0000"));
  g_clear_error (&error);
  assert_false (tp_lut_add_tag (lut, 3, 2400, &pose, 1e7, &error));
  assert_string_equal (error->message, "tag 3: weight 1e+07 is outside 1e-06 .. 1e+06");
  g_clear_error (&error);
  assert_int_equal (tp_lut_size (lut), 2);
  tp_lut_free (lut);
}

static void
test_load_save_io_errors (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *missing = g_build_filename (dir, "missing.lut", NULL);
  char *in_missing_dir = g_build_filename (dir, "no", "such.lut", NULL);
  GError *error = NULL;
  TpLut *lut;

  assert_null (tp_lut_load (missing, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_non_null (strstr (error->message, missing));
  assert_non_null (strstr (error->message, g_strerror (ENOENT)));
  g_clear_error (&error);

  assert_null (tp_lut_load (dir, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_non_null (strstr (error->message, dir));
  g_clear_error (&error);

  lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 2.4, 0, 0, &error);
  assert_false (tp_lut_save (lut, in_missing_dir, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_true (g_str_has_prefix (error->message, in_missing_dir));
  g_clear_error (&error);

  tp_lut_free (lut);
  tp_test_rmtree (dir);
  g_free (in_missing_dir);
  g_free (missing);
  g_free (dir);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_corner_local),
    cmocka_unit_test (test_grid_h811),
    cmocka_unit_test (test_grid_even_and_first_id),
    cmocka_unit_test (test_grid_errors),
    cmocka_unit_test (test_new_errors),
    cmocka_unit_test (test_add_tag),
    cmocka_unit_test (test_add_tag_corners_exact),
    cmocka_unit_test (test_add_tag_corners_least_squares),
    cmocka_unit_test (test_add_tag_corners_degenerate),
    cmocka_unit_test (test_add_tag_corners_reversed),
    cmocka_unit_test (test_h811_file),
    cmocka_unit_test (test_save_load_round_trip),
    cmocka_unit_test (test_load_syntax),
    cmocka_unit_test (test_load_errors),
    cmocka_unit_test (test_load_nul_byte),
    cmocka_unit_test (test_add_tag_limits),
    cmocka_unit_test (test_load_save_io_errors),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
