/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-steps.h — minimal incremental motion (paper §5.3, eqs. 19–23; DIN ISO 230-2, ASME B5.54).
 *
 * A staircase of n steps of size S forward and n back visits P = 2n + 1 positions j = 0..2n,
 * with M_j measurements at position j. From the means x̄_j:
 *   S_i = x̄_i - x̄_(i-1), i = 1..2n                       (23) the 2n measured steps
 *   S_M = 1/(2n) · Σ_(i=1..2n) |S_i|                      (22)
 *   δ   = (S_M - S) / S                                   (19)
 *   S_std = sqrt (1/(2n-1) · Σ_(i=1..2n) (|S_i| - S_M)²)  (20) the sample deviation of the 2n steps
 *   N_j = sqrt (1/(M_j-1) · Σ_(k=1..M_j) (x_jk - x̄_j)²)   the sample deviation at position j
 *   N_max = max_(j=0..2n) N_j                             (21)
 * Eq. (21) as printed reuses eq. (20)'s 1/(2n-1) and i = 1..2n; its text ("x_i is a set of 100
 * measurements taken for every position") makes it the deviation of the M_j measurements of one
 * position, which is what is computed here. Plateaus found from the data may be any number
 * P >= 3; then 2n stands for the P - 1 steps.
 *
 * Criteria (fractions of S): |δ| <= 20 %, S_std <= 25 %, N_max <= 25 %, i.e. 4·S_std <= S and
 * 4·N_max <= S: the paper's Table 1 prints 4·S_std and 4·N_max for comparison with S. See
 * docs/man/tagpose-steps.md for how Table 1's own verdicts read.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-pose.h>

G_BEGIN_DECLS

/* The axis of a staircase: a pose parameter of the posesink CSV, x, y, z (LUT unit) or the
 * Euler angles rx, ry, rz (R = Rz·Ry·Rx, degrees). An alias of libtagpose's TpAxis
 * (tp-pose.h), kept under its former name with the same values: TP_STEPS_AXIS_X == TP_AXIS_X
 * ... TP_STEPS_AXIS_RZ == TP_AXIS_RZ. New code may use either. */
typedef TpAxis TpStepsAxis;
#define TP_STEPS_AXIS_X TP_AXIS_X      /* translation, LUT unit */
#define TP_STEPS_AXIS_Y TP_AXIS_Y
#define TP_STEPS_AXIS_Z TP_AXIS_Z
#define TP_STEPS_AXIS_RX TP_AXIS_RX    /* Euler angle (R = Rz·Ry·Rx), degrees */
#define TP_STEPS_AXIS_RY TP_AXIS_RY
#define TP_STEPS_AXIS_RZ TP_AXIS_RZ

/* Parses "x", "y", "z", "rx", "ry", "rz" (case-insensitive). FALSE for anything else. The same
 * as tp_axis_from_name(). */
TP_API gboolean tp_steps_axis_from_name (const char *name, TpStepsAxis *axis);

/* The name of @axis ("x" .. "rz"), as tp_axis_name(). Static string; "?" if invalid. */
TP_API const char *tp_steps_axis_name (TpStepsAxis axis);

/* TRUE for rx, ry, rz. */
TP_API gboolean tp_steps_axis_is_rotation (TpStepsAxis axis);

/* The value of @axis in @pose: t[0..2] (LUT unit) or the Euler angle in degrees. */
TP_API double tp_steps_axis_value (const TpPose *pose, TpStepsAxis axis);

/* The measured series of one axis: the rows of a pose table that have a pose. */
typedef struct {
  int n;              /* samples */
  double *value;      /* n axis values (LUT unit or degrees); angles unwrapped along the series */
  double *mavg;       /* n moving averages over the last `window` samples: the axis value of
                         tp_mavg's pose average, as madfuse window=N gives (same units) */
  guint *row;         /* n row indices into the table */
  guint n_rows;       /* rows in the table, with a pose or not */
  int window;         /* moving-average window N >= 1 */
} TpStepsSeries;

/* The series of @axis from @rows (GArray of TpPoseRow, borrowed) with a moving average over
 * @window >= 1 samples. Free with tp_steps_series_free(). */
TP_API TpStepsSeries *tp_steps_series_new (const GArray *rows, TpStepsAxis axis, int window);

/* Frees @s; NULL is ignored. */
TP_API void tp_steps_series_free (TpStepsSeries *s);

/* One position of a staircase: samples [first, first + count) of a series. Plain value type. */
typedef struct {
  int first;
  int count;
  int level;          /* target position in steps from position 0 (signed) */
} TpStepsPlateau;

/* The 2·@steps + 1 positions of a described staircase, @images table rows each in order (as
 * tagpose-render --staircase writes them): position j holds the samples of rows
 * [j·images, (j+1)·images); levels 0, 1, .., steps, .., 1, 0. The table must have exactly
 * (2·steps + 1)·images rows and every position at least 2 samples (TAGPOSE_ERROR_INVALID_ARG
 * otherwise). Returns a GArray of TpStepsPlateau (g_array_unref). */
TP_API GArray *tp_steps_plateaus_staircase (const TpStepsSeries *s, int steps, int images,
    GError **error);

/* Robust noise estimate of @x (@n samples): 1.4826 · MAD of the first differences / √2, the
 * standard deviation of white noise, insensitive to a minority of jumps. 0 for n < 3. */
TP_API double tp_steps_noise_estimate (const double *x, int n);

/* Finds the plateaus of @x (@n samples) by segmenting it into pieces of constant mean: the
 * segmentation minimising Σ (x - piece mean)² / σ² + 3·ln(n) per piece (optimal partitioning,
 * PELT pruning), σ from tp_steps_noise_estimate(), pieces at least @min_len >= 2 samples long.
 * Levels follow the measured directions: each piece is one step up or down from the one
 * before. Returns a GArray of TpStepsPlateau (g_array_unref), or NULL with
 * TAGPOSE_ERROR_NOT_FOUND if fewer than 3 plateaus are found (no staircase), TAGPOSE_ERROR_INVALID_ARG
 * for bad arguments. */
TP_API GArray *tp_steps_find_plateaus (const double *x, int n, int min_len, GError **error);

/* The evaluation of one staircase, in the units of the series. Arrays owned by the result. */
typedef struct {
  int n_positions;        /* P (2n + 1 for a described staircase) */
  int n_steps;            /* P - 1 (2n) */
  double step;            /* S, the commanded step (> 0) */
  double *mean;           /* P position means x̄_j */
  double *noise;          /* P sample deviations N_j */
  double *mavg_noise;     /* P sample deviations of the moving average at position j, over
                             the samples whose window lies inside the position; NaN for a
                             position with fewer than window + 1 samples */
  int *count;             /* P sample counts M_j */
  double *step_size;      /* n_steps signed measured steps: step_size[i-1] = S_i (eq. 23) */
  double s_mean;          /* S_M (eq. 22) */
  double delta;           /* δ (eq. 19), signed fraction */
  double s_std;           /* S_std (eq. 20) */
  double n_max;           /* N_max (eq. 21) */
  int n_max_position;     /* the j of N_max */
  double mavg_n_max;      /* max over positions of mavg_noise; NaN unless every position has
                             window + 1 samples */
  int window;             /* moving-average window of mavg_n_max */
  double offset;          /* target of position j: offset + direction · S · level_j, the */
  double direction;       /*   least-squares fit to the means (direction +1 or -1) */
} TpStepsResult;

/* Evaluates the plateaus @p (@n_p of them, in order, non-overlapping) of the series @x with
 * its moving average @mavg (may be NULL: no MAVG figures) over @window samples, for the
 * commanded step @step > 0. NULL with TAGPOSE_ERROR_INVALID_ARG when fewer than 3 plateaus, a
 * plateau has fewer than 2 samples or lies outside [0, @n). Free with tp_steps_result_free(). */
TP_API TpStepsResult *tp_steps_evaluate (const double *x, const double *mavg, int n, int window,
    const TpStepsPlateau *p, int n_p, double step, GError **error);

/* Frees @r; NULL is ignored. */
TP_API void tp_steps_result_free (TpStepsResult *r);

/* Pass limits, fractions of S. Plain value type. */
typedef struct {
  double delta;           /* on |δ|, default 0.20 */
  double s_std;           /* on S_std / S, default 0.25 */
  double n_max;           /* on N_max / S, default 0.25 */
} TpStepsLimits;

/* Fills @l with the criteria of the paper (DIN ISO 230-2): 0.20, 0.25, 0.25. */
TP_API void tp_steps_limits_init (TpStepsLimits *l);

/* The verdicts on one result. Plain value type. */
typedef struct {
  gboolean delta_ok;      /* |δ| <= limit */
  gboolean s_std_ok;      /* S_std <= limit · S */
  gboolean n_max_ok;      /* N_max <= limit · S */
  gboolean passed;        /* all three */
} TpStepsVerdict;

/* Judges @r against @l; returns the overall verdict (also in @v->passed). */
TP_API gboolean tp_steps_judge (const TpStepsResult *r, const TpStepsLimits *l, TpStepsVerdict *v);

/* Draws the paper's Fig. 18 for one staircase to the PNG @path: target (black), raw (red) and
 * moving average (blue) over the row index of the table, as value - offset in display units
 * (value · @scale, e.g. 1000 for mm shown in µm, named @unit). @title may be NULL. */
TP_API gboolean tp_steps_plot_png (const char *path, const TpStepsSeries *s, const TpStepsPlateau *p,
    int n_p, const TpStepsResult *r, TpStepsAxis axis, double scale, const char *unit,
    const char *title, GError **error);

G_END_DECLS
