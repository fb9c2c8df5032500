/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-profile.h — a frame's clipped edge profile and its tags' geometry, fitted together
 * (docs/REFINEMENT.md, "Edges along the pixel axes"). Internal: tp-detect runs it on frames
 * that clip with edges near the pixel axes (TpDetectorParams.fit_profile).
 *
 * Where the camera clips, where an edge falls between pixels changes how far the window sum
 * (tp-refine.c) moves it, and an edge along a pixel axis keeps that error. This fit does not
 * locate edges one by one. It models every pixel near every module boundary of every tag as
 * one profile E of the frame (per pixel axis, as a function of the signed distance from the
 * true edge, black to white, knots every TP_PROFILE_KNOT_PX with a light penalty on its
 * curvature) at the boundary the tag's homography puts there. The profile and each tag's four
 * corners are fitted to all of them by damped Gauss–Newton; the tags' grids, whose boundaries
 * sit at many sub-pixel phases, pin the profile. The bloom is part of the profile: the corners
 * come out as the true ones. */
#pragma once

#include <glib.h>

#include <tagpose/tp-camera.h>

G_BEGIN_DECLS

#define TP_PROFILE_HALF_PX 5           /* pixels read either side of a boundary */
#define TP_PROFILE_KNOT_PX 0.05        /* the profile's knot spacing */

/* One tag. Plain data; @modules borrowed. */
typedef struct {
  double corners[4][2];     /* in: the start (image px, libapriltag order);
                               out: the fit */
  const guint8 *modules;    /* its module map, width_at_border² (tp_refine_modules_for) */
  int width_at_border;      /* modules across the quad, 3..16 */
} TpProfileTag;

/* What a fit did. Plain value type. */
typedef struct {
  int iterations;           /* Gauss–Newton steps taken */
  int n_samples;            /* pixel rows or columns read across boundaries */
  double rms_dn;            /* the pixels' RMS residual at the end, DN */
  double last_move_px;      /* the largest corner move of the last step, px */
  double phase_gap_px;      /* the widest span of sub-pixel phase no boundary sits at, px (the
                               worse axis, at the start) */
} TpProfileStats;

/* Fits the profile and the corners of the @n tags to the frame @data (borrowed; @stride bytes
 * per row; @bits 0: 8-bit pixels, else 16-bit ones with that many significant bits). @camera (borrowed, may be NULL) gives the lens: its distortion is removed from the
 * geometry (the boundaries are straight lines in ideal pixels), the profile stays in image
 * pixels, where the blur and the clipping happen. FALSE with an error (corners untouched) when a tag is degenerate, the boundaries give
 * too few pixels, the fit does not converge, ends no lower than its start's cost, or leaves an
 * RMS residual over 5 % of the pixels' range (the model does not hold: drawn tags). */
gboolean tp_profile_fit (const void *data, int width, int height, int stride, int bits,
    const TpCamera *camera, TpProfileTag *tags, int n, TpProfileStats *stats, GError **error);

G_END_DECLS
