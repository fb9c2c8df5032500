/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-render.h — synthetic images of a tag array seen through a camera model.
 *
 * Area-correct: a pixel that straddles an edge is supersampled. Then defocus blur, exposure and
 * sensor noise. Deterministic for a given seed. Output is GRAY8 in OpenCV's pixel convention.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-pose.h>
#include <tagpose/tp-camera.h>
#include <tagpose/tp-lut.h>

G_BEGIN_DECLS

/* Rendering settings. Plain value type. */
typedef struct {
  int supersample;        /* samples per axis in pixels where several surfaces meet (pixels
                             within one tag get their exact area coverage), >= 1, default 16 */
  double blur_sigma_px;   /* Gaussian defocus blur, px, 0 = none, default 0.8 */
  double white;           /* level of the white surface at exposure 1, DN, default 220 */
  double black;           /* level of black modules at exposure 1, DN, default 25 */
  double background;      /* level outside the array's tags' white borders, DN, default 200 */
  double exposure;        /* multiplies all levels (then clipped to 0..255), default 1 */
  double noise_sigma;     /* Gaussian sensor noise, DN, 0 = none, default 0 */
  guint64 seed;           /* noise seed */
} TpRenderParams;

TP_API void tp_render_params_init (TpRenderParams *p);

/* Renders @lut's array at @array_in_camera through @cam into @out (cam->width × cam->height,
 * row stride @stride bytes, caller-owned). Each tag is drawn in its own plane (tags may sit off
 * the array plane) on a white plate; tags must not overlap in the view. Fails if the LUT's
 * family is unknown or a tag id is not in it. */
TP_API gboolean tp_render (const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const TpRenderParams *params, guint8 *out, int stride, GError **error);

/* Writes an 8-bit grey PNG. */
TP_API gboolean tp_write_png_gray8 (const char *path, const guint8 *data, int width, int height,
    int stride, GError **error);

/* Reads an 8-bit grey PNG (colour is converted to luma). Returns g_malloc'd data (stride = width). */
TP_API guint8 *tp_read_png_gray8 (const char *path, int *width, int *height, GError **error);

G_END_DECLS
