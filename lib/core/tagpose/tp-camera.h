/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-camera.h — pinhole camera with OpenCV's distortion model.
 *
 * Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).
 * Calibration files are OpenCV FileStorage (YAML, XML or JSON) with camera_matrix,
 * distortion_coefficients, image_width and image_height, read and written through cv::FileStorage.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-pose.h>

G_BEGIN_DECLS

#define TP_CAMERA_MAX_DIST 14

/* What a real camera can be; a calibration file beyond these is refused as a mistake (swapped
 * fields, a stray digit, radians for degrees). */
#define TP_CAMERA_MAX_SIZE_PX 65536        /* image_width, image_height */
#define TP_CAMERA_MIN_FOCAL_PX 1.0         /* fx, fy .. */
#define TP_CAMERA_MAX_FOCAL_PX 1e7
#define TP_CAMERA_MAX_ASPECT 4.0           /* fx / fy and fy / fx */
#define TP_CAMERA_MAX_CENTRE_OFFSET 1.0    /* cx, cy within this many image sizes of the image */
#define TP_CAMERA_MAX_COEFFICIENT 1e6      /* |k1| .. |s4| */
#define TP_CAMERA_MAX_TILT_RAD 0.785398163 /* |tau_x|, |tau_y|: 45 degrees */

/* An intrinsic camera model. Plain value type, no ownership. */
typedef struct {
  int width;                        /* image width, px */
  int height;                       /* image height, px */
  double K[9];                      /* camera matrix, row-major, px: fx 0 cx / 0 fy cy / 0 0 1 */
  double dist[TP_CAMERA_MAX_DIST];  /* OpenCV order k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]] */
  int n_dist;                       /* number of used coefficients: 0, 4, 5, 8, 12 or 14 */
} TpCamera;

/* Fills @cam with a distortion-free pinhole model. */
TP_API void tp_camera_init_pinhole (TpCamera *cam, int width, int height,
    double fx, double fy, double cx, double cy);

/* Reads an OpenCV calibration file. Errors name the file, the line of the bad field where it
 * can be found ("FILE:LINE: ..."), and the field; NUL bytes and values beyond the
 * TP_CAMERA_* limits are refused. Returns FALSE and sets @error on failure; @cam is left
 * untouched then. */
TP_API gboolean tp_camera_load (const char *path, TpCamera *cam, GError **error);

/* Writes @cam as an OpenCV calibration file; the format follows the extension
 * (.yml/.yaml, .xml, .json). */
TP_API gboolean tp_camera_save (const TpCamera *cam, const char *path, GError **error);

/* TRUE when @a and @b are the same model: the same size, K within 1e-9 relative, the
 * distortion coefficients (missing ones are 0) within 1e-12. */
TP_API gboolean tp_camera_same_model (const TpCamera *a, const TpCamera *b);

/* TRUE when any distortion coefficient is non-zero. */
TP_API gboolean tp_camera_has_distortion (const TpCamera *cam);

/* Projects @n points given in the source frame of @pose (camera = pose(point)) to pixels,
 * with distortion. @pts is n×3, @uv is n×2 (caller-owned). A point at or behind the
 * camera gives NaN pixels. @pose NULL means the points are in the camera frame. */
TP_API void tp_camera_project (const TpCamera *cam, const TpPose *pose,
    const double *pts, int n, double *uv);

/* Removes distortion from @n pixel points: @uv_out are the pixels an ideal pinhole camera with
 * the same K would see. @uv_out may alias @uv. Without distortion it is a copy. Solved by
 * Newton's method to better than 1e-9 px; a pixel with no inverse (beyond the fold of an extreme
 * distortion) gives NaN. */
TP_API void tp_camera_undistort_points (const TpCamera *cam, const double *uv, int n, double *uv_out);

/* Pixel (u, v) to the normalised ray (x, y) with z = 1, distortion removed (NaN as above). */
TP_API void tp_camera_pixel_to_ray (const TpCamera *cam, double u, double v, double ray[2]);

G_END_DECLS
