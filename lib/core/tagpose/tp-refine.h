/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-refine.h — sub-pixel refinement of a tag's quad (the four corners of its black square).
 *
 * Pixel coordinates follow OpenCV (centre of the top-left pixel at (0, 0)); corner order is
 * libapriltag's: corner i is the image of (-1, 1), (1, 1), (1, -1), (-1, -1) of the tag square
 * [-1, 1]², and edge i runs from corner i to corner i + 1 (mod 4).
 *
 * Method: each edge is sampled along its length, away from the corners. At every sample a
 * window of whole-pixel steps along the pixel row or column nearest to the edge normal gives
 * the edge's crossing as the centroid of the intensity step (the sum of the normalised
 * profile), which is exact for a straight edge in an area-sampled image under any symmetric
 * blur, at any angle and sub-pixel phase; the inner and outer levels are read half a module
 * off the edge and fitted along it. A total least-squares line per edge (one robust rejection
 * round) and the intersections of adjacent lines give the corners; a second pass re-centres the
 * windows on the new lines. With a camera model the lines are fitted in undistorted pixels.
 *
 * Bloom. A blur spreads light across an edge symmetrically, but a response that is not linear
 * (a sensor that clips, a gamma) turns that into a shift δ of every edge towards its black side
 * (or its white side): the quad's edges move inwards, the tag looks smaller and farther. The
 * inner edge of the black border, where a white data module meets it, moves outwards by the
 * same δ, so the border's middle stays. Given the tag's modules, the inner edges are measured
 * the same way and δ is the shift that makes the outer and inner edges one border of one
 * module under one homography; the corners are then the outer edges moved back by δ.
 * docs/REFINEMENT.md derives it and gives its limits.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-camera.h>

G_BEGIN_DECLS

/* Refinement settings. Plain value type; @camera is borrowed. */
typedef struct {
  double width_at_border;     /* modules across the quad: libapriltag's family->width_at_border
                                 (8 for tag36h11), >= 3; the module sets where the inner and
                                 outer levels are read (half a module off the edge) */
  double max_halfwidth_px;    /* how far the window may reach across the edge, px (also at
                                 most 0.4 module; whole pixels along the row or column), and
                                 how far the level reads keep from the module edges: should
                                 cover the blur (>= ~3.5 sigma), default 3, at most
                                 TP_REFINE_MAX_HALFWIDTH_PX */
  double sample_step_px;      /* spacing of the samples along an edge, px, > 0, default 1.5 */
  double end_modules;         /* length of each edge left out at either end (corner rounding),
                                 modules, 0..0.4 width_at_border, default 0.5 */
  double min_contrast;        /* least |outer - inner| level difference anywhere along an edge
                                 (levels fitted along it), DN, default 10 */
  int max_passes;             /* passes (each re-centres the windows), >= 1, default 2; stops
                                 early once no corner moves by more than 1e-4 px; up to
                                 TP_REFINE_EXTRA_PASSES more while a corner still moves by over
                                 a twentieth of the window (a seed off by more than the window
                                 walks to the edge, a window a pass) */
  const TpCamera *camera;     /* borrowed, may be NULL: its distortion is removed so that edges
                                 are fitted as straight lines; NULL = distortion-free image */
  const guint8 *modules;      /* borrowed, may be NULL: the tag's modules inside the quad,
                                 width_at_border² bytes, row by (tag y from -1 up) then column bx
                                 (tag x from -1), nonzero = white, the black border included
                                 (tp_refine_modules_for); with it the bloom is measured and
                                 removed, see below; NULL = outer edges only */
} TpRefineParams;

/* Fills @p with the defaults above for tag36h11 (width_at_border 8), no camera. */
TP_API void tp_refine_params_init (TpRefineParams *p);

/* What a refinement saw. Plain value type; edge i runs from corner i to corner i + 1. */
typedef struct {
  int passes;                 /* passes run */
  int n_used[4];              /* samples kept by the final line fit of each edge */
  int n_rejected[4];          /* samples rejected as outliers there */
  double residual_rms_px[4];  /* RMS distance of the kept samples from their line, px */
  double contrast[4];         /* mean |outer - inner| level along the edge, DN (8-bit scale
                                 for 16-bit planes) */
  double max_shift_px;        /* largest distance of a refined corner from its seed, px */
  double bloom_px;            /* δ: how far the intensity response moved every black/white edge
                                 into the black (px; + when white spreads, as when the sensor
                                 clips), removed from the corners; NaN when not measured */
  double bloom_sigma_px;      /* standard error of bloom_px from the inner edges' scatter, px;
                                 NaN when not measured */
  int n_inner_used[4];        /* samples of the black border's inner edge on each side that
                                 measured it (0: no white data module there, or no modules) */
  double edge_cov[4][3];      /* the noise of edge e's fitted line: the variances of its offset
                                 (perpendicular to it) at corner e and at corner e + 1, and their
                                 covariance, px² in undistorted pixels when the fit had a camera
                                 (tp_corner_covariance turns them into the corners') */
} TpRefineStats;

/* Passes beyond TpRefineParams.max_passes while the edges still move. */
#define TP_REFINE_EXTRA_PASSES 6

/* The largest TpRefineParams.max_halfwidth_px, px. */
#define TP_REFINE_MAX_HALFWIDTH_PX 10.0
/* The outer edges are found at most this many modules (and at least the window) from the
 * seed. */
#define TP_REFINE_SEED_MODULES 0.3

/* Refines @corners (seed in, result out, px) of the quad of one tag in a borrowed 8-bit plane
 * (@stride bytes per row, >= @width). The seed must be within TP_REFINE_SEED_MODULES of a
 * module of the truth (libapriltag's corners are, even where strong over-exposure moves them by
 * more than the window). On success the corners are replaced and @stats (may be
 * NULL) is filled. Fails with TAGPOSE_ERROR_DEGENERATE, corners untouched, when the quad is not a
 * convex quad of at least 2.5 px per module, when an edge's window or level reads leave the
 * image, when an edge has too little contrast or too few consistent samples, when the edges do
 * not settle, or when they are found farther from the seed than that; TAGPOSE_ERROR_INVALID_ARG
 * for bad arguments. */
TP_API gboolean tp_refine_quad (const guint8 *data, int width, int height, int stride,
    double corners[4][2], const TpRefineParams *params, TpRefineStats *stats, GError **error);

/* tp_refine_quad() on a borrowed 16-bit plane (host byte order, @stride_bytes bytes per row,
 * even and >= 2·@width, @data 2-byte aligned) whose values use the low @significant_bits
 * (1..16; 12 for a 12-bit camera, 16 for a full-range PNG): the edges are located at the
 * data's full precision. Levels and contrasts (TpRefineParams.min_contrast,
 * TpRefineStats.contrast) are in DN of the 8-bit scale, value·255/(2^significant_bits − 1),
 * so one set of settings serves both. */
TP_API gboolean tp_refine_quad_u16 (const guint16 *data, int width, int height, int stride_bytes,
    int significant_bits, double corners[4][2], const TpRefineParams *params,
    TpRefineStats *stats, GError **error);

#define TP_REFINE_MAX_MODULES 256   /* bytes of a module map: width_at_border up to 16 */

/* Fills @modules (TP_REFINE_MAX_MODULES bytes, the layout of TpRefineParams.modules) with the
 * modules of tag @id of libapriltag family @family_name. FALSE when the family is unknown,
 * the id not in it, or its layout has no plain black border around the data (reversed-border
 * and data-outside-the-border families: tagCircle*, tagStandard*, tagCustom*). */
TP_API gboolean tp_refine_modules_for (const char *family_name, int id,
    guint8 modules[TP_REFINE_MAX_MODULES], int *width_at_border);

/* Moves every edge of the quad @corners (px, image; in and out) @distance_px outwards (away
 * from its centre; negative: inwards), straight in undistorted pixels when @camera (may be NULL)
 * has distortion, and re-intersects them: how a bloom other than the tag's own estimate is
 * applied. FALSE, @corners untouched, when the quad is degenerate. */
TP_API gboolean tp_refine_move_edges (double corners[4][2], const TpCamera *camera,
    double distance_px);

/* How far the least-swept edge of the quad @corners (px) runs across the pixel rows or columns
 * it lies along: over its four edges, the smallest of length·|sin θ|, θ its angle to the
 * nearest pixel axis, px. Where the camera clips, an edge's bloom depends on where it falls
 * between pixels; an edge that sweeps many pixels averages that out along its length, one
 * along a pixel axis (the array square to the sensor) keeps it (docs/REFINEMENT.md, "Edges
 * along the pixel axes"). NaN for a non-finite quad. */
TP_API double tp_quad_axis_sweep_px (const double corners[4][2]);

/* The sweep (tp_quad_axis_sweep_px) below which a clipped tag's corners keep the pixel-phase
 * error of its bloom, px: on the paper's 450 px tags 3.9 px (0.5°) left up to 1 µm in z at
 * exposure ×2, 7.9 px (1°) at most 0.4 µm at ×2 and ×4 (×8 needs about twice that). */
#define TP_REFINE_MIN_AXIS_SWEEP_PX 6.0

/* The homography H (row-major, H[8] = 1) from the tag square [-1, 1]² to pixels with corner i
 * the image of (-1, 1), (1, 1), (1, -1), (-1, -1), as libapriltag's detection H (up to scale).
 * Returns FALSE, @H untouched, when three corners are collinear. */
TP_API gboolean tp_quad_homography (const double corners[4][2], double H[9]);

/* The tag centre: the intersection of the diagonals 0–2 and 1–3, px (the image of (0, 0)
 * under tp_quad_homography). Returns FALSE, @center untouched, when they do not cross. */
TP_API gboolean tp_quad_center (const double corners[4][2], double center[2]);

G_END_DECLS
