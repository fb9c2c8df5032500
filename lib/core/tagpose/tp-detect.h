/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-detect.h — AprilTag detection over libapriltag, and tracking from frame to frame.
 *
 * Detects on a borrowed 8-bit plane without copying it (except with quad_sigma set and
 * quad_decimate 1, where libapriltag would filter the frame in place: it then works on a private
 * copy and gives the same detections). Corners, centre and homography are
 * returned in OpenCV's pixel convention (libapriltag's coordinates minus 0.5 px). Corner order
 * is libapriltag's: in the tag frame (x right, y down on the printed tag, z into the tag)
 * corner 0 = (-s/2, +s/2), 1 = (+s/2, +s/2), 2 = (+s/2, -s/2), 3 = (-s/2, -s/2).
 *
 * Tracking (TpDetectorParams.tracking, the default). When the last frame gave tags, each is
 * looked for where its corners' motion over the last two frames puts it: a coarse search of
 * each edge within TP_DETECT_TRACK_RANGE_MODULES of the prediction seeds the same sub-pixel
 * edge fit a detection gets (tp-refine.h; the same corners to ~1e-4 px), and the tag's id is
 * checked by reading its code modules through the fitted quad (bit errors <= max_hamming,
 * decision margin >= min_margin, quiet zone inside border_px). libapriltag's full-frame search
 * is skipped then. It runs instead when any tag is lost (a miss, a failed check, a jump), when
 * the last frame had none, and at least every redetect_interval frames, which is how soon a
 * tag entering the view is found. TpDetection.tracked tells which way each tag was measured.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-camera.h>

/* The largest quad decimation (libapriltag casts it to int). */
#define TP_DETECT_MAX_QUAD_DECIMATE 256.0
/* The image libapriltag's quad search sees (the frame after decimation) must be at least this
 * (one 4 px threshold tile) and under TP_DETECT_MAX_QUAD_IMAGE px a side: smaller images crash
 * its thresholding, larger ones overflow its 16-bit fixed-point coordinates
 * (apriltag_quad_thresh.c asserts h < 32768). */
#define TP_DETECT_MIN_QUAD_IMAGE 4
#define TP_DETECT_MAX_QUAD_IMAGE 32768

G_BEGIN_DECLS

/* Detector settings. Plain value type; @family points to a static or caller-owned string. */
typedef struct {
  const char *family;        /* libapriltag family name, e.g. "tag36h11" */
  double quad_decimate;      /* QD: decimation of the quad search: 1.5 or a whole number in
                              * 1 .. TP_DETECT_MAX_QUAD_DECIMATE; 0 = auto (the default): the
                              * largest that leaves the last frame's smallest tag module
                              * TP_DETECT_AUTO_MODULE_PX, at most TP_DETECT_AUTO_MAX_QD; without
                              * tags, coarse to fine until some are found, then once more at
                              * the decimation those call for if it is finer; a frame with
                              * fewer tags than the last, unless as many were found cut by the
                              * border or the motion of the tags it shares with it puts the
                              * missing ones out of the frame, once more at half the decimation */
  int nthreads;              /* NT: threads of libapriltag's search and of the per-tag work
                                (corner fits, tracking: the caller and nthreads − 1 worker
                                threads the detector keeps), up to TP_DETECT_MAX_THREADS; 0 (the
                                default) = the per-tag work on one thread per core,
                                libapriltag's search on one (its parallel union-find races,
                                AprilRobotics/apriltag#387) */
  double quad_sigma;         /* Gaussian blur (px) before quad search, 0 = none */
  gboolean refine_edges;     /* snap quad edges to strong gradients: libapriltag's search at
                                full resolution, or with refine_corners tagpose's (the same job,
                                faster) before the corner fit */
  double decode_sharpening;  /* sharpening of decoded images, libapriltag default 0.25 */
  int max_hamming;           /* corrected bit errors accepted, 0..3 (libapriltag's bits_corrected) */
  double min_margin;         /* detections below this decision margin are dropped */
  double border_px;          /* detections whose corners or white quiet zone (the whole tag, by
                                its homography) come closer than this to the image edge are
                                dropped: libapriltag fits cut tags to the image edge (px, OpenCV) */
  gboolean refine_corners;   /* after libapriltag, fit the black square's edges to sub-pixel
                                accuracy (tp-refine.h): libapriltag's corners scatter 0.05-0.2 px
                                and sit ~0.05 px outwards, which biases z; default TRUE */
  const TpCamera *camera;    /* borrowed, may be NULL: lens model for the edge fit, so that edges
                                are straight in undistorted pixels; must outlive the detector */
  gboolean correct_bloom;    /* with refine_corners: measure how far the camera's response moved
                                the edges into the black (the inner edges of the border against
                                the outer ones, tp-refine.h) and remove it; tag16h5, tag25h9,
                                tag36h10, tag36h11 only; default TRUE */
  gboolean tracking;         /* measure the last frame's tags where their motion puts them
                                instead of searching the frame (see above); needs
                                refine_corners and tag16h5, tag25h9, tag36h10 or tag36h11
                                (otherwise every frame is searched); default TRUE */
  int redetect_interval;     /* with tracking: libapriltag searches at least every this many
                                frames, >= 0 (1: every frame, 0: only when a tag is lost);
                                default TP_DETECT_DEFAULT_REDETECT_INTERVAL */
  gboolean fit_profile;      /* with correct_bloom, 8- and 16-bit frames, with the lens: on
                                frames where a tag clips with an edge near the pixel rows or
                                columns (it crosses fewer than 16 px of them: 2° on 450 px
                                tags), fit the frame's clipped edge profile with all its tags'
                                corners and take those corners (docs/REFINEMENT.md, "Edges along
                                the pixel axes": the edge fit alone leaves µm there), unless
                                the fit fails or moves a corner by more than 0.5 px; ~40 ms a
                                frame for 4 tags, only on such frames; default TRUE */
} TpDetectorParams;

/* Frames from one full search to the next while every tag is tracked: a tag entering the view
 * is found within this many frames. */
#define TP_DETECT_DEFAULT_REDETECT_INTERVAL 10
/* How far from its predicted place a tracked tag's edge is looked for, in its modules (the
 * black border is one module wide: within about half of it the edge is the only dark-to-light
 * step outwards). */
#define TP_DETECT_TRACK_RANGE_MODULES 0.45

#define TP_DETECT_MAX_THREADS 256

/* Auto decimation: a tag module must keep this many px in the quad search's image, and the
 * decimation stays at most TP_DETECT_AUTO_MAX_QD (the corners are refined at full resolution
 * whatever the decimation). */
#define TP_DETECT_AUTO_MODULE_PX 4.0
#define TP_DETECT_AUTO_MAX_QD 16.0

/* The threads of the per-tag work @p asks for: nthreads, or the machine's cores for 0. */
TP_API int tp_detector_threads (const TpDetectorParams *p);

/* Half-width of the band around a tag's quad edges whose clipped pixels
 * TpDetection.saturated_fraction counts, px. */
#define TP_DETECT_SATURATION_BAND_PX 4
/* A tag is over-exposed when more than this share of those pixels clip
 * (TpDetection.saturated_fraction): apriltagdetect's warning and the profile fit go by it. */
#define TP_DETECT_OVEREXPOSED_FRACTION 0.01

/* Fills @p with the defaults: tag36h11, QD 0 (auto), NT 0 (all cores), sigma 0, refine on,
 * sharpening 0.25, max hamming 2, min margin 0, border 4 px, corner refinement and bloom
 * correction on, no camera, tracking on, redetect interval TP_DETECT_DEFAULT_REDETECT_INTERVAL. */
TP_API void tp_detector_params_init (TpDetectorParams *p);

/* One detected tag. Plain value type. Pixel coordinates in OpenCV convention. */
typedef struct {
  int id;                 /* tag id within the family */
  int hamming;            /* corrected bit errors */
  float decision_margin;  /* libapriltag's decision margin (higher is better) */
  double center[2];       /* tag centre, px */
  double corners[4][2];   /* corners in libapriltag order, px */
  double H[9];            /* homography from tag square [-1,1]^2 to pixels, row-major */
  gboolean refined;       /* TRUE when tagpose's edge fit replaced libapriltag's corners
                             (FALSE: refinement off, or it failed and libapriltag's are kept) */
  double bloom_px;        /* how far the camera's response moved the tag's edges into the
                             black, px, removed from the corners: the tag's own measurement
                             (TpRefineStats.bloom_px) pooled with the frame's; NaN when no tag
                             of the frame measured it */
  double bloom_sigma_px;  /* standard error of the tag's own measurement, px; NaN if none */
  float saturated_fraction; /* share of the pixels within TP_DETECT_SATURATION_BAND_PX of the
                             quad's edges (up to 128 places along each) that are at 255 (the
                             sensor or the 8 bits clipped;
                             16-bit frames: at 2^significant_bits − 1) */
  double edge_cov[4][3];  /* the edge fit's noise (TpRefineStats.edge_cov): per edge, the
                             variances of its line's offset at its two corners and their
                             covariance, px², in undistorted pixels when the detector had a
                             camera; NaN when not refined. tp_corner_covariance() gives the
                             corners' covariance from it */
  double bloom_shared_sd_px; /* the error of the bloom removed from the corners (bloom_px) is
                             bloom_shared_sd_px·ε_frame + bloom_own_sd_px·ε_tag, ε standard
                             normal, ε_frame common to every tag of the frame (the pooled
                             mean's), ε_tag the tag's own: px; both 0 when none was removed */
  double bloom_own_sd_px;
  gboolean tracked;       /* TRUE: measured by tracking from the last frame (id checked on its
                             modules; hamming and decision_margin are then that check's: bit
                             errors, and libapriltag's margin measure on the fitted quad without
                             sharpening, DN); FALSE: found by libapriltag's search */
  gboolean profile_fitted; /* TRUE: the corners are the frame's clipped edge profile fit's
                             (TpDetectorParams.fit_profile), else the edge fit's */
} TpDetection;

typedef struct _TpDetector TpDetector;

/* Names of all families libapriltag ships, NULL-terminated, static. */
TP_API const char *const *tp_detector_family_names (void);

/* The largest max_hamming whose libapriltag decode table for @family fits the detector's memory
 * budget (256 MB): 2 for tag36h11, 1 for the 48- to 52-bit families. -1 for an unknown family. */
TP_API int tp_detector_max_hamming_for (const char *family);

/* Creates a detector; fails with an error naming the family if it is unknown.
 * Free with tp_detector_free(). */
TP_API TpDetector *tp_detector_new (const TpDetectorParams *params, GError **error);

/* Applies new settings; the family is rebuilt only if it changed. On error the detector
 * keeps its previous settings. */
TP_API gboolean tp_detector_set_params (TpDetector *det, const TpDetectorParams *params, GError **error);

/* Current settings (the family string is owned by the detector). */
TP_API const TpDetectorParams *tp_detector_get_params (const TpDetector *det);

/* The decimation the last tp_detector_detect() searched at (its last search, with auto; after
 * tracked frames the last search's), 0 before the first. */
TP_API double tp_detector_get_effective_quad_decimate (const TpDetector *det);

/* What the last tp_detector_detect() did, and its wall times. Plain value type. */
typedef struct {
  gboolean searched;        /* libapriltag searched the frame */
  guint n_searches;         /* libapriltag's runs on it (auto decimation may search again) */
  gboolean track_lost;      /* tracking was tried and lost a tag, so the frame was searched */
  guint n_tracked;          /* tags measured by tracking (0 when searched) */
  double search_s;          /* libapriltag's search (all of auto's tries), s */
  double fit_s;             /* the per-tag work: edge fits, id checks, saturation, bloom, s */
  double total_s;           /* the whole call, s */
  gboolean profile_fitted;  /* the corners are fit_profile's (it ran and was kept) */
} TpDetectorStats;

/* Fills @stats (caller-owned) for the last tp_detector_detect() or _u16(); zeros before the
 * first. */
TP_API void tp_detector_get_stats (const TpDetector *det, TpDetectorStats *stats);

/* Forgets the tags being tracked: the next frame is searched (for a cut in the stream). */
TP_API void tp_detector_reset_tracking (TpDetector *det);

/* Detects tags in a borrowed 8-bit plane. @out (a GArray of TpDetection, caller-owned) is
 * cleared then filled: detected tags in libapriltag's order, tracked ones in the last frame's.
 * @n_border_dropped, if not NULL, receives the count dropped at the image border (on a
 * tracked frame, the last search's). Images smaller than 8×8 px or with stride < width fail
 * with an error. The per-tag work runs on the detector's worker threads (made once, at the
 * first frame with two tags or more); the call returns when it is done. Not thread-safe per
 * detector. */
TP_API gboolean tp_detector_detect (TpDetector *det, const guint8 *data, int width, int height,
    int stride, GArray *out, int *n_border_dropped, GError **error);

/* Detects tags in a borrowed 16-bit plane (host byte order; @stride_bytes bytes per row, even,
 * >= 2·@width; @data 2-byte aligned) whose values use the low @significant_bits (1..16: 12 for
 * a 12-bit camera, 16 for a full-range 16-bit PNG). libapriltag's quad search runs on an
 * 8-bit image of it (value·255/(2^significant_bits − 1), above the range at 255); the corner
 * fits read the 16-bit data at full precision, and saturated_fraction counts the pixels at
 * 2^significant_bits − 1 or above. Otherwise as tp_detector_detect(); the detector's 8-bit
 * copy is kept for the next frame. */
TP_API gboolean tp_detector_detect_u16 (TpDetector *det, const guint16 *data, int width,
    int height, int stride_bytes, int significant_bits, GArray *out, int *n_border_dropped,
    GError **error);

TP_API void tp_detector_free (TpDetector *det);

G_END_DECLS
