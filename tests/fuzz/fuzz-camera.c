/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* fuzz-camera.c — libFuzzer harness of the camera-file loader (tp_camera_load: OpenCV
 * FileStorage YAML, XML or JSON parsed in memory, then tagpose's checks).
 *
 * Invariants beyond "no crash, no leak, no UB": a refused file gets an error naming it; a loaded
 * camera has positive sizes, a finite skew-free K with fx, fy > 0 and an allowed number of finite
 * distortion coefficients; undistorting and projecting with it give finite values or NaN, never
 * infinities; and tp_camera_save (YAML, XML or JSON by the input's length) writes a file that loads
 * back to the same camera (the same numbers; -0 may come back as 0). */
#include "tp-fuzz.h"

#include <tagpose/tagpose.h>

static TpFuzzFile input;
static char *saved_path[3];   /* .yml, .xml, .json: where the round trip writes */

int LLVMFuzzerInitialize (int *argc, char ***argv);
int LLVMFuzzerTestOneInput (const uint8_t *data, size_t size);

int
LLVMFuzzerInitialize (int *argc, char ***argv)
{
  tp_fuzz_init_glib ();
  tp_fuzz_file_open (&input, "fuzz-camera-input");
  saved_path[0] = tp_fuzz_tmp_path ("saved.yml");
  saved_path[1] = tp_fuzz_tmp_path ("saved.xml");
  saved_path[2] = tp_fuzz_tmp_path ("saved.json");
  return 0;
}

static void
check_camera (const TpCamera *cam)
{
  static const int allowed_n_dist[] = { 0, 4, 5, 8, 12, 14 };
  gboolean n_dist_allowed = FALSE;

  tp_fuzz_check (cam->width > 0 && cam->height > 0, "%dx%d", cam->width, cam->height);
  tp_fuzz_check (tp_fuzz_all_finite (cam->K, 9), "K");
  tp_fuzz_check (cam->K[0] > 0 && cam->K[4] > 0 && cam->K[1] == 0 && cam->K[3] == 0
      && cam->K[6] == 0 && cam->K[7] == 0 && cam->K[8] == 1, "K is not [fx 0 cx; 0 fy cy; 0 0 1]");
  for (guint i = 0; i < G_N_ELEMENTS (allowed_n_dist); i++)
    n_dist_allowed |= cam->n_dist == allowed_n_dist[i];
  tp_fuzz_check (n_dist_allowed, "n_dist %d", cam->n_dist);
  tp_fuzz_check (tp_fuzz_all_finite (cam->dist, cam->n_dist), "distortion");
}

/* The lens model on the loaded camera: corners, centre and a point outside the image. */
static void
check_lens_model (const TpCamera *cam)
{
  double w = cam->width, h = cam->height;
  double uv[6][2] = { { 0, 0 }, { w - 1, 0 }, { w - 1, h - 1 }, { 0, h - 1 },
    { cam->K[2], cam->K[5] }, { -w, 2 * h } };
  double undistorted[6][2], ray[2], projected[6][2];
  double pts[6][3];

  tp_camera_undistort_points (cam, &uv[0][0], 6, &undistorted[0][0]);
  for (int i = 0; i < 6; i++)
    for (int a = 0; a < 2; a++)
      tp_fuzz_check (!isinf (undistorted[i][a]), "point %d undistorted to %g", i,
          undistorted[i][a]);
  tp_camera_pixel_to_ray (cam, uv[0][0], uv[0][1], ray);
  tp_fuzz_check (!isinf (ray[0]) && !isinf (ray[1]), "ray %g %g", ray[0], ray[1]);

  /* Points 1 m ahead over a wide field, one behind the camera (documented: NaN pixels). */
  for (int i = 0; i < 6; i++) {
    pts[i][0] = (i - 2.5) * 200.0;
    pts[i][1] = (i % 3 - 1) * 300.0;
    pts[i][2] = i == 5 ? -1000.0 : 1000.0;
  }
  tp_camera_project (cam, NULL, &pts[0][0], 6, &projected[0][0]);
  tp_fuzz_check (isnan (projected[5][0]) && isnan (projected[5][1]),
      "a point behind the camera projected to %g %g", projected[5][0], projected[5][1]);
}

/* Saves @cam in one of the three formats, loads it again and compares. */
static void
check_round_trip (const TpCamera *cam, size_t format)
{
  GError *error = NULL;
  TpCamera again;

  tp_fuzz_check (tp_camera_save (cam, saved_path[format], &error), "save: %s", error->message);
  tp_fuzz_check (tp_camera_load (saved_path[format], &again, &error),
      "the saved camera does not load: %s", error->message);
  tp_fuzz_check (again.width == cam->width && again.height == cam->height, "size");
  /* Compared as numbers: OpenCV writes -0 as 0, which is the same coefficient. */
  for (int i = 0; i < 9; i++)
    tp_fuzz_check (again.K[i] == cam->K[i], "K[%d] %.17g came back as %.17g", i, cam->K[i],
        again.K[i]);
  tp_fuzz_check (again.n_dist == cam->n_dist, "n_dist %d came back as %d", cam->n_dist,
      again.n_dist);
  for (int i = 0; i < cam->n_dist; i++)
    tp_fuzz_check (again.dist[i] == cam->dist[i], "dist[%d] %.17g came back as %.17g", i,
        cam->dist[i], again.dist[i]);
}

int
LLVMFuzzerTestOneInput (const uint8_t *data, size_t size)
{
  GError *error = NULL;
  TpCamera cam;

  tp_fuzz_file_set (&input, data, size);
  if (!tp_camera_load (input.path, &cam, &error)) {
    tp_fuzz_check (error != NULL, "FALSE without an error");
    tp_fuzz_check (strstr (error->message, input.path) != NULL,
        "the error does not name the file: %s", error->message);
    g_error_free (error);
    return 0;
  }
  tp_fuzz_check (error == NULL, "TRUE and an error");
  check_camera (&cam);
  check_lens_model (&cam);
  check_round_trip (&cam, size % 3);
  return 0;
}
