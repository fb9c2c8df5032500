/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-render.h — synthetic images of a tag array seen through a camera model.
 *
 * Area-correct: a pixel that straddles an edge is supersampled. Then the optics (vignetting,
 * defocus blur, veiling glare), the sensor (exposure, noise, full well) and the camera's
 * encoding (gamma, 8 bits, or up to 16 with tp_render_u16()). Deterministic for a given seed.
 * Output is GRAY8 (GRAY16) in OpenCV's pixel convention.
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
  double noise_sigma;     /* Gaussian sensor noise, DN (linear, before the gamma), 0 = none,
                             default 0 */
  guint64 seed;           /* noise seed */
  double vignetting;      /* relative fall-off of the light at the image corners, 0 .. 1:
                             1 − vignetting·(r/r_corner)², r from the principal point;
                             default 0 */
  double glare;           /* share of the light spread by veiling glare, 0 .. 1, default 0 */
  double glare_sigma_px;  /* width of the glare's Gaussian, px, > 0, default 50 */
  double full_well;       /* linear level at which the sensor saturates, DN (0 .. 255 scale),
                             0 = none (only the 8-bit range clips), default 0 */
  double gamma;           /* encoding exponent: out = 255·(linear/255)^gamma, > 0, default 1
                             (0.45 .. 0.5 as many UVC and GigE cameras deliver) */
  int blur_cells;         /* where the blur is applied: 1 (default) blurs the pixels' area
                             coverage on the pixel grid; N (2 .. TP_RENDER_MAX_BLUR_CELLS)
                             renders N × N cells per pixel, blurs them and then sums each
                             pixel's cells, as a camera's optics blur the light before its
                             pixels integrate it (on the pixel grid a gamma-encoded edge's
                             bloom depends on its sub-pixel phase: 0.029 px peak-to-peak at
                             gamma 0.6, 0.006 px with 2 cells, 0.002 px with 4; a clipped
                             edge's keeps the share a camera has too). N² times the
                             rasterising, N³ the blur, N² the memory. */
} TpRenderParams;

/* The largest TpRenderParams.blur_cells. */
#define TP_RENDER_MAX_BLUR_CELLS 4

/* Fills @p with the defaults above: an ideal linear camera with 0.8 px of blur. */
TP_API void tp_render_params_init (TpRenderParams *p);

/* Renders @lut's array at @array_in_camera through @cam into @out (cam->width × cam->height,
 * row stride @stride bytes, caller-owned). Each tag is drawn in its own plane (tags may sit off
 * the array plane) on a white plate; tags must not overlap in the view. Fails if the LUT's
 * family is unknown or a tag id is not in it. */
TP_API gboolean tp_render (const TpLut *lut, const TpCamera *cam, const TpPose *array_in_camera,
    const TpRenderParams *params, guint8 *out, int stride, GError **error);

/* tp_render() into 16-bit pixels (host order, @stride_bytes bytes per row, even, @out 2-byte
 * aligned) of @significant_bits (1..16): the same linear image, levels and noise in DN of the
 * 0..255 scale as for tp_render(), stretched to 0..2^significant_bits − 1 before rounding and
 * clipping, so the frame differs from the 8-bit one only by its finer quantisation. */
TP_API gboolean tp_render_u16 (const TpLut *lut, const TpCamera *cam,
    const TpPose *array_in_camera, const TpRenderParams *params, int significant_bits,
    guint16 *out, int stride_bytes, GError **error);

/* Writes an 8-bit grey PNG. */
TP_API gboolean tp_write_png_gray8 (const char *path, const guint8 *data, int width, int height,
    int stride, GError **error);

/* Reads a grey PNG as 8 bits (colour is converted to luma, 16-bit samples are scaled to 8).
 * Returns g_malloc'd data (stride = width). */
TP_API guint8 *tp_read_png_gray8 (const char *path, int *width, int *height, GError **error);

/* Writes a 16-bit grey PNG of @data (host order, @stride_bytes bytes per row) whose values use
 * the low @significant_bits (1..16): the samples are stored shifted up to 16 bits with an sBIT
 * chunk of @significant_bits (PNG's way to keep a 12-bit camera's values exact), so
 * tp_read_png_gray16() gives @data back. Values above 2^significant_bits − 1 fail. */
TP_API gboolean tp_write_png_gray16 (const char *path, const guint16 *data, int width, int height,
    int stride_bytes, int significant_bits, GError **error);

/* Reads a PNG at its own depth: 16-bit files at 16 bits, grey ones with an sBIT chunk at
 * that depth (values 0 .. 2^sBIT − 1, as tp_write_png_gray16() wrote them); files of 8 bits
 * and less (palettes, 1-, 2-, 4-bit grey expanded) at 8 bits. Colour becomes luma at the
 * file's depth (libpng's default weights), alpha is dropped. @significant_bits receives the
 * bits of the values: 16, the sBIT, or 8. Returns g_malloc'd host-order data, stride =
 * 2·width bytes. */
TP_API guint16 *tp_read_png_gray16 (const char *path, int *width, int *height,
    int *significant_bits, GError **error);

G_END_DECLS
