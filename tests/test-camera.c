/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-camera.c — pinhole + OpenCV distortion model, and calibration files. */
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
#include <tagpose/tp-h811.h>
#include <tagpose/tp-camera.h>
#include <tagpose/tp-error.h>

/* A strong, complete coefficient set; the first n of it give the 5-, 8- and 12-coefficient
 * models. k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 tx ty. */
static const double strong_dist[TP_CAMERA_MAX_DIST] = {
  -0.25, 0.08, 0.001, -0.001, -0.01, 0.05, 0.01, 0.002,
  0.001, -0.0005, 0.0008, 0.0003, 0.01, -0.02,
};

static void
init_distorted (TpCamera *cam, int n_dist)
{
  tp_camera_init_pinhole (cam, 1280, 960, 1000, 1010, 640.5, 479.25);
  cam->n_dist = n_dist;
  memcpy (cam->dist, strong_dist, sizeof (double) * n_dist);
}

static void
test_pinhole_known (void **state)
{
  TpCamera cam;
  /* Rotation by +90° about z, then t: X_cam = (-y, x, z) + (1, -2, 5). */
  TpPose pose = { .R = { 0, -1, 0, 1, 0, 0, 0, 0, 1 }, .t = { 1, -2, 5 } };
  double pts[] = { 1, 2, 10,   0, 0, 1,   3, 4, -5 };
  double uv[6];

  tp_camera_init_pinhole (&cam, 1280, 960, 1000, 1100, 640, 480);
  assert_int_equal (cam.width, 1280);
  assert_int_equal (cam.height, 960);
  assert_false (tp_camera_has_distortion (&cam));

  tp_camera_project (&cam, NULL, pts, 2, uv);
  assert_double_near (uv[0], 640 + 1000 * 0.1, 1e-12);
  assert_double_near (uv[1], 480 + 1100 * 0.2, 1e-12);
  assert_double_near (uv[2], 640, 1e-12);
  assert_double_near (uv[3], 480, 1e-12);

  /* (1,2,10) -> (-2+1, 1-2, 15) = (-1, -1, 15); (0,0,1) -> (1, -2, 6); (3,4,-5) -> z = 0. */
  tp_camera_project (&cam, &pose, pts, 3, uv);
  assert_double_near (uv[0], 640 - 1000.0 / 15, 1e-9);
  assert_double_near (uv[1], 480 - 1100.0 / 15, 1e-9);
  assert_double_near (uv[2], 640 + 1000.0 / 6, 1e-9);
  assert_double_near (uv[3], 480 - 2200.0 / 6, 1e-9);
  assert_true (isnan (uv[4]) && isnan (uv[5]));
}

static void
test_behind_camera_is_nan (void **state)
{
  TpCamera cam;
  double pts[] = { 0.1, 0.1, -1,   0.1, 0.1, 0 };
  double uv[4];

  init_distorted (&cam, 5);
  tp_camera_project (&cam, NULL, pts, 2, uv);
  for (int i = 0; i < 4; i++)
    assert_true (isnan (uv[i]));
}

static void
test_has_distortion (void **state)
{
  TpCamera cam;

  tp_camera_init_pinhole (&cam, 10, 10, 1, 1, 5, 5);
  cam.n_dist = 5;
  assert_false (tp_camera_has_distortion (&cam));
  cam.dist[4] = 1e-9;
  assert_true (tp_camera_has_distortion (&cam));
  cam.n_dist = 4;   /* k3 is not used with 4 coefficients */
  assert_false (tp_camera_has_distortion (&cam));
}

/* OpenCV's model written out term by term for one point, tilt excluded. */
static void
reference_distort (const double k[14], double x, double y, double *xd, double *yd)
{
  double r2 = x * x, r4, r6;
  r2 += y * y;
  r4 = r2 * r2;
  r6 = r4 * r2;
  double radial = (1 + k[0] * r2 + k[1] * r4 + k[4] * r6) / (1 + k[5] * r2 + k[6] * r4 + k[7] * r6);
  *xd = x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x) + k[8] * r2 + k[9] * r4;
  *yd = y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y + k[10] * r2 + k[11] * r4;
}

static void
test_project_formula (void **state)
{
  const int n_dists[] = { 4, 5, 8, 12 };
  double pts[] = { 0.3, -0.2, 1.5,   -0.5, 0.4, 2.0,   0.1, 0.05, 1.0,   0.7, 0.6, 1.2 };

  for (guint s = 0; s < G_N_ELEMENTS (n_dists); s++) {
    TpCamera cam;
    double k[14] = { 0 }, uv[8];

    init_distorted (&cam, n_dists[s]);
    memcpy (k, cam.dist, sizeof (double) * cam.n_dist);
    tp_camera_project (&cam, NULL, pts, 4, uv);
    for (int i = 0; i < 4; i++) {
      double xd, yd;
      reference_distort (k, pts[3 * i] / pts[3 * i + 2], pts[3 * i + 1] / pts[3 * i + 2], &xd, &yd);
      assert_double_near (uv[2 * i], 1000 * xd + 640.5, 1e-9);
      assert_double_near (uv[2 * i + 1], 1010 * yd + 479.25, 1e-9);
    }
  }
}

/* Pixels of the three points of test_project_formula computed by cv::projectPoints
 * (OpenCV 4.6, zero rvec/tvec) for the strong_dist set cut to 5, 8, 12 and 14 coefficients:
 * an external reference, including the tilted-sensor model. */
static void
test_project_matches_opencv (void **state)
{
  static const struct {
    int n_dist;
    double uv[6];
  } ref[] = {
    { 5, { 837.47302658984904, 346.64094728135342, 396.3713172265625, 676.52668068093749,
           740.16624804687501, 529.60039276367183 } },
    { 8, { 836.89846262511855, 347.02782035093867, 397.64029816174809, 675.50134408530755,
           740.10382553811462, 529.56886939674791 } },
    { 12, { 836.95457126709391, 347.07551629167938, 397.73754503674809, 675.5873474790576,
            740.11624741311471, 529.57901674049788 } },
    { 14, { 837.51025427824629, 346.76133035382924, 398.3940310354651, 674.97813076031889,
            740.3849888869014, 529.7273990388951 } },
  };
  double pts[] = { 0.3, -0.2, 1.5,   -0.5, 0.4, 2.0,   0.1, 0.05, 1.0 };

  for (guint s = 0; s < G_N_ELEMENTS (ref); s++) {
    TpCamera cam;
    double uv[6];
    init_distorted (&cam, ref[s].n_dist);
    tp_camera_project (&cam, NULL, pts, 3, uv);
    for (int i = 0; i < 6; i++)
      assert_double_near (uv[i], ref[s].uv[i], 1e-9);
  }
}

/* project -> undistort gives the ideal pinhole pixel; pixel_to_ray gives X/Z. */
static void
test_undistort_round_trip (void **state)
{
  const int n_dists[] = { 4, 5, 8, 12, 14 };
  GRand *rng = g_rand_new_with_seed (7);
  enum { N = 400 };
  double pts[3 * N], uv[2 * N], ideal[2 * N];

  /* Normalised radius up to ~0.6: the whole field of a wide-angle lens. */
  for (int i = 0; i < N; i++) {
    double z = g_rand_double_range (rng, 0.5, 3.0);
    pts[3 * i] = g_rand_double_range (rng, -0.45, 0.45) * z;
    pts[3 * i + 1] = g_rand_double_range (rng, -0.4, 0.4) * z;
    pts[3 * i + 2] = z;
  }
  for (guint s = 0; s < G_N_ELEMENTS (n_dists); s++) {
    TpCamera cam, pinhole;
    double und[2 * N];

    init_distorted (&cam, n_dists[s]);
    tp_camera_init_pinhole (&pinhole, 1280, 960, 1000, 1010, 640.5, 479.25);
    tp_camera_project (&cam, NULL, pts, N, uv);
    tp_camera_project (&pinhole, NULL, pts, N, ideal);
    tp_camera_undistort_points (&cam, uv, N, und);
    for (int i = 0; i < N; i++) {
      double ray[2];
      /* The lens moves these points by up to ~100 px. */
      assert_double_near (und[2 * i], ideal[2 * i], 1e-8);
      assert_double_near (und[2 * i + 1], ideal[2 * i + 1], 1e-8);
      tp_camera_pixel_to_ray (&cam, uv[2 * i], uv[2 * i + 1], ray);
      assert_double_near (ray[0], pts[3 * i] / pts[3 * i + 2], 1e-11);
      assert_double_near (ray[1], pts[3 * i + 1] / pts[3 * i + 2], 1e-11);
    }
    /* In place. */
    tp_camera_undistort_points (&cam, uv, N, uv);
    assert_memory_equal (uv, und, sizeof (und));
  }
  g_rand_free (rng);
}

static void
test_undistort_without_distortion_is_copy (void **state)
{
  TpCamera cam;
  double uv[] = { 0.25, 1.5, 1279.75, 959.125, -3, 2000 }, out[6], ray[2];

  tp_camera_init_pinhole (&cam, 1280, 960, 1000, 1010, 640.5, 479.25);
  cam.n_dist = 5;   /* five zeros: still no distortion */
  tp_camera_undistort_points (&cam, uv, 3, out);
  for (int i = 0; i < 6; i++)
    assert_double_near (out[i], uv[i], 1e-12);
  tp_camera_pixel_to_ray (&cam, 1640.5, -530.75, ray);
  assert_double_near (ray[0], 1.0, 1e-15);
  assert_double_near (ray[1], -1.0, 1e-15);
}

/* Pure barrel k1 = -0.5: r_d = r (1 - r²/2) peaks at r_d = 0.544 (r = 0.816). A pixel further
 * out has no undistorted position. */
static void
test_undistort_beyond_fold_is_nan (void **state)
{
  TpCamera cam;
  double uv[] = { 640 + 1000 * 0.6, 480, 640 + 1000 * 0.5, 480 }, out[4];

  tp_camera_init_pinhole (&cam, 1280, 960, 1000, 1000, 640, 480);
  cam.n_dist = 4;
  cam.dist[0] = -0.5;
  tp_camera_undistort_points (&cam, uv, 2, out);
  assert_true (isnan (out[0]) && isnan (out[1]));
  /* 0.5 = r (1 - r²/2) on the inner branch. */
  {
    double r = (out[2] - 640) / 1000;
    assert_double_near (r * (1 - r * r / 2), 0.5, 1e-12);
    assert_true (r < sqrt (2.0 / 3.0));
    assert_double_near (out[3], 480, 1e-12);
  }
}

/* ---- files ---- */

static void
test_load_h811 (void **state)
{
  char *path = tp_test_data_path ("h811-camera.yml");
  GError *error = NULL;
  TpCamera cam;

  assert_true (tp_camera_load (path, &cam, &error));
  assert_null (error);
  /* data/h811-camera.yml is the file form of tp-h811.h's camera. */
  assert_int_equal (cam.width, TP_H811_RES_X);
  assert_int_equal (cam.height, TP_H811_RES_Y);
  assert_double_near (cam.K[0], TP_H811_FX_PX, 0);
  assert_double_near (cam.K[4], TP_H811_FX_PX, 0);
  assert_double_near (cam.K[2], TP_H811_CX_PX, 0);
  assert_double_near (cam.K[5], TP_H811_CY_PX, 0);
  assert_double_near (cam.K[8], 1, 0);
  assert_double_near (cam.K[1] + cam.K[3] + cam.K[6] + cam.K[7], 0, 0);
  assert_int_equal (cam.n_dist, 5);
  assert_false (tp_camera_has_distortion (&cam));
  g_free (path);
}

static void
test_save_load_round_trip (void **state)
{
  const char *names[] = { "cam.yml", "cam.yaml", "cam.xml", "cam.json", "CAM.YML" };
  const int n_dists[] = { 0, 4, 5, 8, 12, 14 };
  char *dir = tp_test_tmpdir ();

  for (guint f = 0; f < G_N_ELEMENTS (names); f++)
    for (guint s = 0; s < G_N_ELEMENTS (n_dists); s++) {
      char *path = g_build_filename (dir, names[f], NULL);
      GError *error = NULL;
      TpCamera cam, back;

      init_distorted (&cam, n_dists[s]);
      cam.K[0] = 13742.116123456789;   /* all 17 digits must survive */
      cam.K[4] = 13742.116123456787;
      cam.K[5] = 1 / 3.0;
      assert_true (tp_camera_save (&cam, path, &error));
      assert_null (error);
      memset (&back, 0xff, sizeof (back));
      assert_true (tp_camera_load (path, &back, &error));
      assert_null (error);
      assert_int_equal (back.width, cam.width);
      assert_int_equal (back.height, cam.height);
      assert_int_equal (back.n_dist, cam.n_dist);
      assert_memory_equal (back.K, cam.K, sizeof (cam.K));
      assert_memory_equal (back.dist, cam.dist, sizeof (double) * cam.n_dist);
      g_unlink (path);
      g_free (path);
    }
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_save_errors (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *bad_ext = g_build_filename (dir, "cam.txt", NULL);
  char *no_dir = g_build_filename (dir, "missing", "cam.yml", NULL);
  GError *error = NULL;
  TpCamera cam;

  init_distorted (&cam, 5);
  assert_false (tp_camera_save (&cam, bad_ext, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG));
  assert_non_null (strstr (error->message, bad_ext));
  g_clear_error (&error);
  assert_false (g_file_test (bad_ext, G_FILE_TEST_EXISTS));

  assert_false (tp_camera_save (&cam, no_dir, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_true (g_str_has_prefix (error->message, no_dir));
  assert_non_null (strstr (error->message, g_strerror (ENOENT)));
  g_clear_error (&error);

  tp_test_rmtree (dir);
  g_free (bad_ext);
  g_free (no_dir);
  g_free (dir);
}

#define YAML_HEAD "%YAML:1.0\n---\n"
#define K_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n" \
    "  data: [ 1000., 0., 640., 0., 1000., 480., 0., 0., 1. ]\n"
#define D_OK "distortion_coefficients: !!opencv-matrix\n  rows: 1\n  cols: 5\n  dt: d\n" \
    "  data: [ -0.1, 0.01, 0., 0., 0. ]\n"
#define SIZE_OK "image_width: 1280\nimage_height: 960\n"

static void
test_load_good_variants (void **state)
{
  static const struct {
    const char *name;
    const char *text;
    int n_dist;
  } cases[] = {
    { "column.yml", YAML_HEAD K_OK SIZE_OK
      "distortion_coefficients: !!opencv-matrix\n  rows: 8\n  cols: 1\n  dt: d\n"
      "  data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]\n", 8 },
    { "float.yml", YAML_HEAD SIZE_OK D_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 3\n  dt: f\n  data: [ 1000., 0., 640., 0., 1000., 480., 0., 0., 1. ]\n", 5 },
    { "hand.json", "{ \"image_width\": 1280, \"image_height\": 960,\n"
      "  \"camera_matrix\": { \"type_id\": \"opencv-matrix\", \"rows\": 3, \"cols\": 3, \"dt\": \"d\",\n"
      "    \"data\": [ 1000, 0, 640, 0, 1000, 480, 0, 0, 1 ] },\n"
      "  \"distortion_coefficients\": { \"type_id\": \"opencv-matrix\", \"rows\": 1, \"cols\": 4,"
      " \"dt\": \"d\", \"data\": [ -0.1, 0.01, 0, 0 ] } }\n", 4 },
  };
  char *dir = tp_test_tmpdir ();

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *path = g_build_filename (dir, cases[i].name, NULL);
    GError *error = NULL;
    TpCamera cam;

    assert_true (g_file_set_contents (path, cases[i].text, -1, NULL));
    if (!tp_camera_load (path, &cam, &error))
      fail_msg ("%s: %s", cases[i].name, error->message);
    assert_int_equal (cam.n_dist, cases[i].n_dist);
    assert_double_near (cam.K[0], 1000, 0);
    assert_double_near (cam.K[5], 480, 0);
    assert_int_equal (cam.width, 1280);
    g_free (path);
  }
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_load_errors (void **state)
{
  static const struct {
    const char *name;
    int line;              /* the line the error names, 0 for none */
    const char *text;
    const char *message;   /* expected after "PATH:LINE: " or "PATH: " */
  } cases[] = {
    { "no-k.yml", 0, YAML_HEAD D_OK SIZE_OK, "missing camera_matrix" },
    { "k-2x3.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 2\n"
      "  cols: 3\n  dt: d\n  data: [ 1000., 0., 640., 0., 1000., 480. ]\n",
      "camera_matrix must be 3x3" },
    { "k-scalar.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: 1000\n", "camera_matrix is not a matrix" },
    { "k-short.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 3\n  dt: d\n  data: [ 1000., 0., 640. ]\n",
      "camera_matrix: data must hold rows × cols = 9 numbers" },
    { "k-skew.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 3\n  dt: d\n  data: [ 1000., 0.5, 640., 0., 1000., 480., 0., 0., 1. ]\n",
      "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)" },
    { "k-fx0.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 3\n  dt: d\n  data: [ 0., 0., 640., 0., 1000., 480., 0., 0., 1. ]\n",
      "camera_matrix fx and fy must be positive" },
    { "k-fyneg.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 3\n  dt: d\n  data: [ 1000., 0., 640., 0., -1000., 480., 0., 0., 1. ]\n",
      "camera_matrix fx and fy must be positive" },
    { "no-d.yml", 0, YAML_HEAD K_OK SIZE_OK, "missing distortion_coefficients" },
    { "d-seq.yml", 10, YAML_HEAD K_OK SIZE_OK "distortion_coefficients: [ 0, 0, 0, 0, 0 ]\n",
      "distortion_coefficients is not a matrix" },
    { "d-2ch.yml", 10, YAML_HEAD K_OK SIZE_OK "distortion_coefficients: !!opencv-matrix\n"
      "  rows: 1\n  cols: 2\n  dt: \"2d\"\n  data: [ 0., 0., 0., 0. ]\n",
      "distortion_coefficients is not a matrix" },
    { "d-3.yml", 10, YAML_HEAD K_OK SIZE_OK "distortion_coefficients: !!opencv-matrix\n  rows: 1\n"
      "  cols: 3\n  dt: d\n  data: [ 0., 0., 0. ]\n",
      "distortion_coefficients must be 1xN or Nx1 with N = 0, 4, 5, 8, 12 or 14 (got 1x3)" },
    { "d-2x4.yml", 10, YAML_HEAD K_OK SIZE_OK "distortion_coefficients: !!opencv-matrix\n  rows: 2\n"
      "  cols: 4\n  dt: d\n  data: [ 0., 0., 0., 0., 0., 0., 0., 0. ]\n",
      "distortion_coefficients must be 1xN or Nx1 with N = 0, 4, 5, 8, 12 or 14 (got 2x4)" },
    { "no-w.yml", 0, YAML_HEAD K_OK D_OK "image_height: 960\n", "missing image_width" },
    { "no-h.yml", 0, YAML_HEAD K_OK D_OK "image_width: 1280\n", "missing image_height" },
    { "w0.yml", 13, YAML_HEAD K_OK D_OK "image_width: 0\nimage_height: 960\n",
      "image_width must be a positive integer" },
    { "wneg.yml", 13, YAML_HEAD K_OK D_OK "image_width: -1280\nimage_height: 960\n",
      "image_width must be a positive integer" },
    { "wreal.yml", 13, YAML_HEAD K_OK D_OK "image_width: 1280.5\nimage_height: 960\n",
      "image_width must be a positive integer" },
    { "hstr.yml", 14, YAML_HEAD K_OK D_OK "image_width: 1280\nimage_height: tall\n",
      "image_height must be a positive integer" },
    { "empty.yml", 0, "", "empty file" },
    { "garbage.yml", 0, "this is : not [ yaml {\n", "not an OpenCV calibration file" },
    { "no-header.yml", 0, K_OK D_OK SIZE_OK, "not an OpenCV calibration file" },
    { "binary.yml", 0, "\x7f\x45\x4c\x46\x02\x01\x01\xff\xfe\n", "not an OpenCV calibration file" },
    { "cut.json", 2, "{ \"image_width\": 1280,\n", "not a complete JSON object" },
    { "cut.xml", 2, "<?xml version=\"1.0\"?>\n<opencv_storage><image_width>12</imag",
      "not well-formed XML" },
    /* Found by fuzzing: OpenCV's XML parser read a NULL pointer on this one. */
    { "crash.xml", 1, "<?xml version=", "not well-formed XML" },
    { "list.yml", 3, YAML_HEAD "- 1\n- 2\n", "not an OpenCV YAML calibration file: a block "
      "sequence" },
    /* The file cut at a NUL byte used to load as what came before it. */
    { "nul.yml", 10, YAML_HEAD K_OK SIZE_OK "distortion_coefficients: !!opencv-matrix\n  rows: 1\n",
      "NUL byte at column 12: not a text file" },
    /* Values no real camera has. */
    { "w-huge.yml", 13, YAML_HEAD K_OK D_OK "image_width: 70000\nimage_height: 960\n",
      "image_width 70000 px is more than any sensor has (at most 65536)" },
    { "h-huge.yml", 14, YAML_HEAD K_OK D_OK "image_width: 1280\nimage_height: 65537\n",
      "image_height 65537 px is more than any sensor has (at most 65536)" },
    { "fx-tiny.yml", 3, YAML_HEAD "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
      "  data: [ 0.5, 0., 640., 0., 0.5, 480., 0., 0., 1. ]\n" D_OK SIZE_OK,
      "camera_matrix fx = 0.5 px is outside 1 .. 1e+07 px" },
    { "fy-huge.yml", 3, YAML_HEAD "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
      "  data: [ 2e7, 0., 640., 0., 2e7, 480., 0., 0., 1. ]\n" D_OK SIZE_OK,
      "camera_matrix fx = 2e+07 px is outside 1 .. 1e+07 px" },
    { "aspect.yml", 3, YAML_HEAD "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
      "  data: [ 1000., 0., 640., 0., 4100., 480., 0., 0., 1. ]\n" D_OK SIZE_OK,
      "camera_matrix fx = 1000 and fy = 4100 px differ by more than a factor 4" },
    { "cx-typo.yml", 3, YAML_HEAD "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
      "  data: [ 13742.116, 0., 12240., 0., 13742.116, 1024., 0., 0., 1. ]\n" D_OK
      "image_width: 2448\nimage_height: 2048\n",
      "camera_matrix principal point (12240, 1024) px is more than an image away from the "
      "2448x2048 image" },
    { "cy-neg.yml", 3, YAML_HEAD "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
      "  data: [ 1000., 0., 640., 0., 1000., -961., 0., 0., 1. ]\n" D_OK SIZE_OK,
      "camera_matrix principal point (640, -961) px is more than an image away" },
    { "k1-huge.yml", 8, YAML_HEAD K_OK "distortion_coefficients: !!opencv-matrix\n  rows: 1\n"
      "  cols: 4\n  dt: d\n  data: [ -0.1, 0.01, 2e6, 0. ]\n" SIZE_OK,
      "distortion_coefficients p1 = 2e+06 is beyond ±1e+06" },
    { "tilt.json", 2, "{ \"image_width\": 1280, \"image_height\": 960,\n"
      "  \"distortion_coefficients\": { \"type_id\": \"opencv-matrix\", \"rows\": 1, \"cols\": 14,"
      " \"dt\": \"d\", \"data\": [ 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.1, -0.8 ] },\n"
      "  \"camera_matrix\": { \"type_id\": \"opencv-matrix\", \"rows\": 3, \"cols\": 3, \"dt\": \"d\",\n"
      "    \"data\": [ 1000, 0, 640, 0, 1000, 480, 0, 0, 1 ] } }\n",
      "distortion_coefficients tau_y = -0.8 is beyond ±0.785398 rad (45 degrees)" },
    /* Found by fuzzing (tests/fuzz/regressions/fuzz-camera): OpenCV's YAML parser never
     * returned on these; they are refused before OpenCV sees them. */
    { "hang.yml", 2, "%YAML:1.\n t:2\na---\n ", "not an OpenCV YAML calibration file: "
      "inconsistent indentation" },
    { "hang2.yml", 5, "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n -  -matrix\n"
      "   rows: 3\ndata: [ 0., 0. ]\n", "not an OpenCV YAML calibration file: inconsistent "
      "indentation" },
    { "open.yml", 3, "%YAML:1.0\nimage_width: 1280\ncamera_matrix: !!opencv-matrix\n",
      "not an OpenCV YAML calibration file: a mapping opened by the last line has no entry" },
    { "bracket.yml", 4, "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n  rows: 3\n  data: [ 1, 2,\n",
      "not an OpenCV YAML calibration file: a '[' never closed" },
    /* OpenCV would allocate rows × cols before it reads the data. */
    { "huge-rows.xml", 3, "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix "
      "type_id=\"opencv-matrix\"><rows>4000000000</rows><cols>3</cols><dt>d</dt>"
      "<data>1 0 0 0 1 0 0 0 1</data></camera_matrix></opencv_storage>\n",
      "camera_matrix: rows and cols must be integers 0 .. 14" },
    { "huge-cols.yml", 10, YAML_HEAD D_OK SIZE_OK "camera_matrix: !!opencv-matrix\n  rows: 3\n"
      "  cols: 100000\n  dt: d\n  data: [ 1000., 0., 640. ]\n",
      "camera_matrix: rows and cols must be integers 0 .. 14" },
    { "w-huge.xml", 2, "<?xml version=\"1.0\"?>\n<opencv_storage><image_width>100000</image_width>"
      "<image_height>960</image_height>\n<camera_matrix type_id=\"opencv-matrix\"><rows>3</rows>"
      "<cols>3</cols><dt>d</dt><data>1000 0 640 0 1000 480 0 0 1</data></camera_matrix>\n"
      "<distortion_coefficients type_id=\"opencv-matrix\"><rows>1</rows><cols>4</cols><dt>d</dt>"
      "<data>0 0 0 0</data></distortion_coefficients></opencv_storage>\n",
      "image_width 100000 px is more than any sensor has" },
  };
  char *dir = tp_test_tmpdir ();

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *path = g_build_filename (dir, cases[i].name, NULL);
    char *expected = cases[i].line > 0
        ? g_strdup_printf ("%s:%d: %s", path, cases[i].line, cases[i].message)
        : g_strdup_printf ("%s: %s", path, cases[i].message);
    /* "nul.yml" gets a NUL byte at column 12 of its last line, the file keeps its length */
    gsize length = strlen (cases[i].text);
    GError *error = NULL;
    TpCamera cam, before;

    if (strcmp (cases[i].name, "nul.yml") == 0) {
      char *text = g_strdup (cases[i].text);
      char *cut = strstr (text, "distortion_coefficients") + 11;
      *cut = '\0';
      assert_true (g_file_set_contents (path, text, (gssize) length, NULL));
      g_free (text);
    } else
      assert_true (g_file_set_contents (path, cases[i].text, -1, NULL));
    memset (&cam, 0x5a, sizeof (cam));
    before = cam;
    if (tp_camera_load (path, &cam, &error))
      fail_msg ("%s loaded", cases[i].name);
    assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE));
    if (!g_str_has_prefix (error->message, expected))
      fail_msg ("%s: got '%s', want '%s...'", cases[i].name, error->message, expected);
    assert_memory_equal (&cam, &before, sizeof (cam));
    g_error_free (error);
    g_free (expected);
    g_free (path);
  }
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_load_missing_file (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "nope.yml", NULL);
  GError *error = NULL;
  TpCamera cam;

  assert_false (tp_camera_load (path, &cam, &error));
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_non_null (strstr (error->message, path));
  assert_non_null (strstr (error->message, g_strerror (ENOENT)));
  g_clear_error (&error);

  assert_false (tp_camera_load (dir, &cam, &error));   /* a directory */
  assert_true (g_error_matches (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO));
  assert_non_null (strstr (error->message, dir));
  g_clear_error (&error);

  tp_test_rmtree (dir);
  g_free (path);
  g_free (dir);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_pinhole_known),
    cmocka_unit_test (test_behind_camera_is_nan),
    cmocka_unit_test (test_has_distortion),
    cmocka_unit_test (test_project_formula),
    cmocka_unit_test (test_project_matches_opencv),
    cmocka_unit_test (test_undistort_round_trip),
    cmocka_unit_test (test_undistort_without_distortion_is_copy),
    cmocka_unit_test (test_undistort_beyond_fold_is_nan),
    cmocka_unit_test (test_load_h811),
    cmocka_unit_test (test_save_load_round_trip),
    cmocka_unit_test (test_save_errors),
    cmocka_unit_test (test_load_good_variants),
    cmocka_unit_test (test_load_errors),
    cmocka_unit_test (test_load_missing_file),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
