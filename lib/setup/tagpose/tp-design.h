/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-design.h — sizing camera, lens and tag array for a mechanism (paper §4.1–4.3, eqs. 3–10),
 * and checking by a sweep over the travel which tags stay in view.
 *
 * All lengths are millimetres, angles degrees. The method, and where the paper's own numbers
 * disagree with its formulas, are in docs/DESIGN.md.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-camera.h>
#include <tagpose/tp-lut.h>

G_BEGIN_DECLS

/* Inputs of the design. Plain value type; @family is borrowed.
 *
 * The magnification comes from one of two paths:
 *  - thin lens (image_distance_mm = 0): the lens equation with @focal_mm, eq. (4);
 *  - calibrated (image_distance_mm > 0): a pinhole with image distance b = fx·px of a
 *    calibration (eq. 18), FOV = L·g/b. This is the path that reproduces the paper's numbers.
 * With a spacer (spacer_mm > 0), @distance_mm is the distance without it (g_mp of eq. 5) and
 * @image_distance_mm, if given, the calibrated b without it; eq. (5) then gives the distance g'
 * and image distance b + w of the system with the spacer, which are used as a thin lens. */
typedef struct {
  double pixel_mm;           /* px: pixel pitch, > 0 */
  int res_x, res_y;          /* RES_x, RES_y: sensor resolution, px */
  double focal_mm;           /* f: focal length; needed unless calibrated without spacer */
  double distance_mm;        /* g: array to the lens' main plane (projection centre) at home */
  double spacer_mm;          /* w: spacer width, 0 for none (eq. 5) */
  double image_distance_mm;  /* b from a calibration (fx·px), 0: from the lens equation */
  double eta;                /* η, Nyquist factor: 2 monochrome, >= 3 colour (eq. 6) */
  double spx;                /* sub-pixel factor, (0, 1]: 1 none, 0.1 good software (eq. 6) */
  double travel_mm[3];       /* T_x, T_y, T_z: the mechanism moves ±T about home, >= 0 */
  const char *family;        /* libapriltag family (t_b, eq. 9), borrowed */
  double sampling;           /* p: pixels per bit, >= 2 (Nyquist; eq. 9) */
  double tag_mm;             /* t_m: chosen tag size, edge of the black square; 0: t_min */
  int n_x, n_y;              /* tags wanted in view in x and y, >= 1 (eq. 10) */
} TpDesignParams;

/* Neutral defaults: η 2, spx 1, p 2, tag36h11, 1×1 tags; everything else 0 (to be set). */
TP_API void tp_design_params_init (TpDesignParams *p);

/* Which inputs tp_design_params_init_h811() uses for the paper's H-811 set-up. */
typedef enum {
  TP_DESIGN_H811_FORMULA,    /* the paper's stated inputs through its formulas: thin lens,
                              * g = 48 mm, f = 35 mm (spacer already in g) */
  TP_DESIGN_H811_CALIBRATED, /* eq. (18)'s b = 13742.116 px · 3.45 µm and g = 73.173 mm
                              * (TP_H811_HOME_DISTANCE_MM, tp-h811.h): the pinhole distance
                              * at which the paper's FOV is seen */
} TpDesignH811Path;

/* The paper's H-811 set-up (§4.1–4.3, 5.1): 2448×2048 px of 3.45 µm, mono, spx 1,
 * travel ±17, ±16, ±6.5 mm, tag36h11 of 2.4 mm, p 2, 2×2 tags, by @path. */
TP_API void tp_design_params_init_h811 (TpDesignParams *p, TpDesignH811Path path);

/* The paper's H-811 rotational travel, ±degrees about x, y, z: 10, 10, 21. */
TP_API void tp_design_h811_rotation (double travel_deg[3]);

/* Results of the design (eqs. 3–10). Plain value type. */
typedef struct {
  int res_x, res_y;          /* copied from the inputs, px */
  double pixel_mm;           /* copied from the inputs */
  gboolean thin_lens;        /* TRUE: magnification by the lens equation, FALSE: calibrated b */
  char family[32];           /* the family's name */
  double sensor_mm[2];       /* L_x, L_y, eq. (3) */
  double distance_mm;        /* g at home: the input, or g' of eq. (5) with a spacer */
  double image_distance_mm;  /* b at home (b + w with a spacer) */
  double scale;              /* inverse mapping scale at home, array mm per sensor mm:
                              * (g - f)/f thin lens, g/b calibrated */
  double fov_mm[2];          /* FOV_x, FOV_y at home, eq. (4) */
  double epsilon_mm;         /* ε, smallest detectable unit, eq. (6) */
  double ata_mm[2];          /* ATA_x, ATA_y, array size, eq. (8) */
  int tag_bits;              /* t_b: the family's width_at_border, modules across t_m */
  int tag_total_bits;        /* the family's total_width, modules across the whole tag */
  double g_max_mm;           /* g + T_z */
  double scale_max;          /* inverse mapping scale at g_max: (g_max - f)/f, or g_max/b */
  double t_min_mm;           /* t_min, eq. (9) */
  double tag_mm;             /* t_m used: the input, or t_min */
  double t_max_mm[2];        /* largest t_m leaving D >= 0 for n tags: FOV/(n+1) */
  double spacing_mm[2];      /* D_x, D_y, eq. (10), at the home FOV */
  double g_min_mm;           /* g - T_z */
  double fov_near_mm[2];     /* FOV of the fixed-focus camera (b fixed) at g_min */
  double spacing_near_mm[2]; /* eq. (10) at fov_near_mm: n tags at every z of the travel */
  gboolean tag_too_small;    /* t_m < t_min */
  gboolean tag_too_large;    /* a D < 0: n tags of t_m do not fit the FOV */
} TpDesign;

/* Evaluates eqs. (3)–(10) for @p into @d. Fails (TAGPOSE_ERROR_INVALID_ARG, naming the input) on
 * a non-positive or non-finite input, an unknown family, g <= f or b + w <= f in the thin
 * lens, or T_z >= g. A too small or too large tag is flagged, not an error. */
TP_API gboolean tp_design_compute (const TpDesignParams *p, TpDesign *d, GError **error);

/* The fixed-focus pinhole camera of @d: fx = fy = b/px, principal point at the image centre
 * ((RES - 1)/2 in OpenCV's pixel convention), no distortion. */
TP_API void tp_design_camera (const TpDesign *d, TpCamera *cam);

/* A grid array for @d: tags of d->tag_mm with @gap_mm between them (< 0: the smaller of
 * spacing_near_mm, eq. 10 at g_min, so that translations keep n_x × n_y tags in view at every
 * z), just enough rows and columns for the tags to span ATA_x × ATA_y; origin at the centre,
 * unit mm, ids from 0 (tp_lut_new_grid). Fails when the gap would be negative.
 * Free with tp_lut_free(). */
TP_API TpLut *tp_design_new_array (const TpDesign *d, double gap_mm, GError **error);

/* A sweep of the travel. Plain value type.
 *
 * The mechanism's motion (x, y, z, rx, ry, rz) moves the array, at home (R = I, origin on the
 * optical axis at distance g, axes parallel to the camera's), to X' = R·(X - c) + c + T with
 * R = Rz·Ry·Rx, T = (x, y, z) in the camera's axes and c the pivot in the array frame.
 * Samples: x and y at ceil(2T/step) + 1 evenly spaced values over [-T, T] (one value, 0, when
 * T = 0); z at levels_z values over [-T_z, T_z]; each rotation at levels_rot values over its
 * range (levels 1, or range 0: only 0). Every combination is projected through the camera. */
typedef struct {
  double travel_mm[3];       /* ±T_x, T_y, T_z, >= 0 */
  double travel_deg[3];      /* ±rx, ry, rz, >= 0 */
  double pivot_mm[3];        /* centre of rotation c, array frame */
  double step_mm;            /* x and y sample spacing, > 0 */
  int levels_z;              /* samples of z, >= 1 */
  int levels_rot;            /* samples of each rotation, >= 1 */
  double margin_px;          /* a tag counts when its corners are this far inside the image */
  gboolean outer;            /* count the whole tag (total_width modules, white border
                              * included) rather than the black square */
  int n_x, n_y;              /* the block of tags wanted in view, >= 1 */
} TpDesignSweep;

/* Defaults: no travel, pivot 0, step 0.1 mm, 5 z levels, 3 rotation levels, margin 0,
 * black square, 1×1. */
TP_API void tp_design_sweep_init (TpDesignSweep *s);

/* What the sweep found. Plain value type. Poses are motions: x y z (mm), rx ry rz (deg). */
typedef struct {
  guint64 n_poses;             /* poses sampled */
  int min_tags, max_tags;      /* fewest and most whole tags in view */
  double worst_pose[6];        /* the first sampled pose with min_tags */
  guint64 poses_without_tag;   /* poses with no whole tag in view */
  gboolean grid;               /* TRUE when the LUT is a rectangular grid of tags, so that
                                * n_x × n_y blocks (adjacent columns and rows) were checked;
                                * otherwise at least n_x·n_y tags were asked for */
  guint64 poses_without_block; /* poses without n_x × n_y tags in view */
  double worst_block_pose[6];  /* the first of them (zeros when none) */
} TpDesignSweepResult;

/* Sweeps @s with @cam (distortion included, via tp_camera_project) looking at @lut (its
 * unit converted to mm) whose home is @distance_mm in front of the camera. A tag is in view
 * when its four corners are at least margin_px inside [-0.5, width - 0.5] × [-0.5, height - 0.5].
 * Fails (TAGPOSE_ERROR_INVALID_ARG) on bad sweep settings or an unknown family in @lut. */
TP_API gboolean tp_design_sweep (const TpCamera *cam, const TpLut *lut, double distance_mm,
    const TpDesignSweep *s, TpDesignSweepResult *result, GError **error);

G_END_DECLS
