/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-steps — scores a minimal-incremental-motion staircase (paper §5.3, eqs. 19–23).
 *
 *   tagpose-steps [OPTIONS] --axis AXIS --step S (--steps N --images M | --find-plateaus) POSES.csv
 *
 * Reads a posesink CSV, cuts the series of one pose parameter into the staircase's positions
 * (described, or found from the jumps), prints the positions, the steps, |δ|, 4·S_std, 4·N_max
 * and MAVG(N) as in the paper's Table 1 with the verdicts, and can draw Fig. 18 as a PNG.
 * Exits 0 when all three criteria pass, 1 when one fails, 2 on bad options or input.
 * See docs/man/tagpose-steps.md.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <tagpose/tagpose.h>
#include <tagpose/tp-steps.h>

#include "tagpose-tool.h"

static char *opt_axis = NULL, *opt_step = NULL, *opt_limits = NULL, *opt_plot = NULL;
static int opt_steps = 0, opt_images = 0, opt_window = 8, opt_min_images = 3;
static gboolean opt_find = FALSE, opt_quiet = FALSE;
static double opt_unit_in_mm = 1.0;

static GOptionEntry entries[] = {
  { "axis", 'a', 0, G_OPTION_ARG_STRING, &opt_axis,
    "Pose parameter of the staircase: x y z (LUT unit) or rx ry rz (degrees) (required)", "AXIS" },
  { "step", 's', 0, G_OPTION_ARG_STRING, &opt_step,
    "Commanded step size S > 0, in mm or degrees, or with a unit: nm um mm, deg rad mrad urad "
    "(required)", "S[UNIT]" },
  { "steps", 'n', 0, G_OPTION_ARG_INT, &opt_steps,
    "Steps forward (and as many back): 2N+1 positions", "N" },
  { "images", 'i', 0, G_OPTION_ARG_INT, &opt_images,
    "Table rows (images) per position", "M" },
  { "find-plateaus", 'f', 0, G_OPTION_ARG_NONE, &opt_find,
    "Find the positions from the jumps in the series instead of --steps and --images", NULL },
  { "min-images", 0, 0, G_OPTION_ARG_INT, &opt_min_images,
    "Shortest plateau --find-plateaus accepts, images (default 3)", "K" },
  { "window", 'w', 0, G_OPTION_ARG_INT, &opt_window,
    "Moving-average window of the MAVG(N) figure, images (default 8, as the paper)", "N" },
  { "limits", 0, 0, G_OPTION_ARG_STRING, &opt_limits,
    "Pass limits on |delta|, S_std and N_max, percent of S (default 20,25,25)", "D,SSTD,NMAX" },
  { "unit-in-mm", 0, 0, G_OPTION_ARG_DOUBLE, &opt_unit_in_mm,
    "Millimetres per LUT length unit of the table (default 1)", "MM" },
  { "plot", 'p', 0, G_OPTION_ARG_FILENAME, &opt_plot,
    "Draw the paper's Fig. 18 (target, raw, moving average) to this PNG file", "FILE" },
  { "quiet", 'q', 0, G_OPTION_ARG_NONE, &opt_quiet,
    "Print the summary only, not the positions and steps", NULL },
  { NULL }
};

/* A unit suffix of --step: its size in mm (translations) or degrees (rotations). */
typedef struct {
  const char *name;
  gboolean rotation;
  double size;
} StepUnit;

static const StepUnit step_units[] = {
  { "nm", FALSE, 1e-6 }, { "um", FALSE, 1e-3 }, { "µm", FALSE, 1e-3 }, { "mm", FALSE, 1.0 },
  { "deg", TRUE, 1.0 }, { "°", TRUE, 1.0 }, { "rad", TRUE, 180.0 / G_PI },
  { "mrad", TRUE, 0.180 / G_PI }, { "urad", TRUE, 1.8e-4 / G_PI }, { "µrad", TRUE, 1.8e-4 / G_PI },
};

/* --step in the table's units (LUT unit or degrees). */
static gboolean
parse_step (TpStepsAxis axis, double *step, GError **error)
{
  gboolean rotation = tp_steps_axis_is_rotation (axis);
  char *end = NULL;
  double v = g_ascii_strtod (opt_step, &end), size = -1.0;

  if (end == opt_step)
    return tp_tool_bad_option (error, "--step", "expected a number with an optional unit, got '%s'",
        opt_step);
  while (*end == ' ')
    end++;
  if (*end == '\0')
    size = 1.0;
  for (guint i = 0; size < 0.0 && i < G_N_ELEMENTS (step_units); i++)
    if (strcmp (end, step_units[i].name) == 0) {
      if (step_units[i].rotation != rotation)
        return tp_tool_bad_option (error, "--step", "unit '%s' does not fit axis %s", end,
            tp_steps_axis_name (axis));
      size = step_units[i].size;
    }
  if (size < 0.0)
    return tp_tool_bad_option (error, "--step", "unknown unit '%s' (nm um µm mm, deg rad mrad urad)",
        end);
  if (!(v > 0.0) || !isfinite (v))
    return tp_tool_bad_option (error, "--step", "must be > 0 (got '%s')", opt_step);
  *step = rotation ? v * size : v * size / opt_unit_in_mm;
  return TRUE;
}

static gboolean
parse_limits (TpStepsLimits *limits, GError **error)
{
  double pct[3];
  char **parts;
  gboolean ok;

  if (opt_limits == NULL)
    return TRUE;
  parts = g_strsplit (opt_limits, ",", -1);
  ok = g_strv_length (parts) == 3;
  for (int i = 0; ok && i < 3; i++) {
    char *end = NULL;
    pct[i] = g_ascii_strtod (g_strstrip (parts[i]), &end);
    ok = end != parts[i] && *end == '\0' && pct[i] >= 0.0 && isfinite (pct[i]);
  }
  g_strfreev (parts);
  if (!ok)
    return tp_tool_bad_option (error, "--limits", "expected three percentages >= 0, got '%s'",
        opt_limits);
  limits->delta = pct[0] / 100.0;
  limits->s_std = pct[1] / 100.0;
  limits->n_max = pct[2] / 100.0;
  return TRUE;
}

static gboolean
check_options (int argc, TpStepsAxis *axis, double *step, TpStepsLimits *limits,
    GError **error)
{
  if (argc != 2)
    return tp_tool_bad_option (error, "POSES.csv", "exactly one pose table is needed");
  if (opt_axis == NULL)
    return tp_tool_bad_option (error, "--axis", "is required");
  if (!tp_steps_axis_from_name (opt_axis, axis))
    return tp_tool_bad_option (error, "--axis", "unknown axis '%s' (x y z rx ry rz)", opt_axis);
  if (!(opt_unit_in_mm > 0.0) || !isfinite (opt_unit_in_mm))
    return tp_tool_bad_option (error, "--unit-in-mm", "must be > 0 (got %g)", opt_unit_in_mm);
  if (opt_step == NULL)
    return tp_tool_bad_option (error, "--step", "is required");
  if (!parse_step (*axis, step, error))
    return FALSE;
  if (opt_find && (opt_steps != 0 || opt_images != 0))
    return tp_tool_bad_option (error, "--find-plateaus", "cannot be combined with --steps/--images");
  if (!opt_find && (opt_steps < 1 || opt_images < 2))
    return tp_tool_bad_option (error, "--steps/--images",
        "need N >= 1 steps and M >= 2 images per position (or --find-plateaus)");
  if (opt_min_images < 2)
    return tp_tool_bad_option (error, "--min-images", "must be >= 2 (got %d)", opt_min_images);
  if (opt_window < 1)
    return tp_tool_bad_option (error, "--window", "must be >= 1 (got %d)", opt_window);
  return parse_limits (limits, error);
}

/* "@v @unit" with 4 significant digits, or "n/a" for NaN. g_free() it. */
static char *
figure (double v, const char *unit)
{
  return isnan (v) ? g_strdup ("n/a") : g_strdup_printf ("%.4g %s", v, unit);
}

static const char *
verdict_word (gboolean ok)
{
  return ok ? "PASS" : "FAIL";
}

/* The positions and steps; values · @scale in @unit with @decimals. */
static void
print_details (const TpStepsResult *r, const TpStepsPlateau *p, const TpStepsSeries *s,
    double scale, const char *unit, int decimals)
{
  printf ("%4s %6s %11s %7s %16s %12s %14s\n", "pos", "level", "rows", "images", "mean", "N_j",
      "MAVG N_j");
  for (int j = 0; j < r->n_positions; j++) {
    char *mavg = figure (r->mavg_noise[j] * scale, unit);
    printf ("%4d %6d %5u-%-5u %7d %13.*f %s %9.*f %s %14s\n", j, p[j].level,
        s->row[p[j].first], s->row[p[j].first + p[j].count - 1], r->count[j], decimals,
        (r->mean[j] - r->offset) * scale, unit, decimals, r->noise[j] * scale, unit, mavg);
    g_free (mavg);
  }
  printf ("(means relative to the fitted offset %.6f %s)\n\n", r->offset * scale, unit);
  printf ("%4s %13s %10s\n", "step", "S_i", "|S_i|/S");
  for (int i = 0; i < r->n_steps; i++)
    printf ("%4d %10.*f %s %9.1f %%\n", i + 1, decimals, r->step_size[i] * scale, unit,
        100.0 * fabs (r->step_size[i]) / r->step);
  printf ("\n");
}

/* The figures as a row of the paper's Table 1. */
static void
print_table_row (const TpStepsResult *r, TpStepsAxis axis, double step, double scale,
    const char *unit)
{
  char *cells[4] = {
    figure (step * scale, unit), figure (4.0 * r->s_std * scale, unit),
    figure (4.0 * r->n_max * scale, unit), figure (4.0 * r->mavg_n_max * scale, unit),
  };
  char *mavg = g_strdup_printf ("MAVG(%d)", opt_window);

  printf ("%-11s %-4s %12s %8s %12s %12s %12s\n", "motion", "axis", "S", "|delta|", "4*S_std",
      "4*N_max", mavg);
  printf ("%-11s %-4s %12s %7.2f%% %12s %12s %12s\n",
      tp_steps_axis_is_rotation (axis) ? "rotation" : "translation",
      tp_steps_axis_name (axis), cells[0], 100.0 * fabs (r->delta), cells[1], cells[2],
      cells[3]);
  for (int i = 0; i < 4; i++)
    g_free (cells[i]);
  g_free (mavg);
}

/* --plot: Fig. 18 with the figures in the title. */
static gboolean
draw_plot (const TpStepsSeries *series, GArray *plateaus, const TpStepsResult *r,
    const TpStepsVerdict *verdict, TpStepsAxis axis, double step, double scale,
    GError **error)
{
  const char *unit = tp_steps_axis_is_rotation (axis) ? "°" : "µm";
  char *s_std = figure (4.0 * r->s_std * scale, unit), *n_max = figure (4.0 * r->n_max * scale,
      unit), *mavg = figure (4.0 * r->mavg_n_max * scale, unit);
  char *title = g_strdup_printf ("%s, S = %.4g %s: |δ| = %.2f %%, 4·S_std = %s, "
      "4·N_max = %s, MAVG(%d) = %s: %s", tp_steps_axis_name (axis), step * scale, unit,
      100.0 * fabs (r->delta), s_std, n_max, opt_window, mavg,
      verdict->passed ? "PASS" : "FAIL");
  gboolean ok = tp_steps_plot_png (opt_plot, series, (const TpStepsPlateau *) plateaus->data,
      plateaus->len, r, axis, scale, unit, title, error);

  if (ok)
    printf ("plot: %s\n", opt_plot);
  else
    g_prefix_error (error, "--plot: ");
  g_free (title);
  g_free (s_std);
  g_free (n_max);
  g_free (mavg);
  return ok;
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionContext *ctx = g_option_context_new ("POSES.csv");
  TpStepsAxis axis = TP_STEPS_AXIS_X;
  TpStepsLimits limits;
  TpStepsVerdict verdict;
  TpStepsSeries *series = NULL;
  TpStepsResult *r = NULL;
  GArray *rows = NULL, *plateaus = NULL;
  char *warning = NULL;
  double step = 0.0, scale;
  const char *unit;
  int decimals, status = 2;

  tp_steps_limits_init (&limits);
  g_option_context_set_summary (ctx,
      "Scores a minimal-incremental-motion staircase measured into a posesink CSV: |delta|, "
      "4*S_std, 4*N_max\nand MAVG(N) of the paper's Table 1 with pass/fail, and the plot of "
      "its Fig. 18.");
  g_option_context_add_main_entries (ctx, entries, NULL);
  if (!g_option_context_parse (ctx, &argc, &argv, &error)
      || !check_options (argc, &axis, &step, &limits, &error)) {
    g_printerr ("tagpose-steps: %s\nTry 'tagpose-steps --help'.\n", error->message);
    g_option_context_free (ctx);
    g_error_free (error);
    return 2;
  }
  g_option_context_free (ctx);

  scale = tp_steps_axis_is_rotation (axis) ? 1.0 : 1000.0 * opt_unit_in_mm;
  unit = tp_steps_axis_is_rotation (axis) ? "deg" : "um";
  decimals = tp_steps_axis_is_rotation (axis) ? 6 : 4;   /* 1e-4 µm, 1e-6 degrees */

  /* A torn last line (posesink killed mid-row) is dropped with a warning, the rest scored. */
  rows = tp_pose_csv_load_full (argv[1], TP_POSE_CSV_LOAD_DEFAULT, &warning, &error);
  if (warning != NULL)
    g_printerr ("tagpose-steps: warning: %s\n", warning);
  g_free (warning);
  if (rows == NULL)
    goto out;
  series = tp_steps_series_new (rows, axis, opt_window);
  plateaus = opt_find
      ? tp_steps_find_plateaus (series->value, series->n, opt_min_images, &error)
      : tp_steps_plateaus_staircase (series, opt_steps, opt_images, &error);
  if (plateaus != NULL)
    r = tp_steps_evaluate (series->value, series->mavg, series->n, opt_window,
        (const TpStepsPlateau *) plateaus->data, plateaus->len, step, &error);
  if (r == NULL) {
    g_prefix_error (&error, "%s: ", argv[1]);
    goto out;
  }
  tp_steps_judge (r, &limits, &verdict);

  printf ("%s: axis %s, S = %.6g %s, ", argv[1], tp_steps_axis_name (axis), step * scale, unit);
  if (opt_find)
    printf ("%d plateaus found (%d steps)", r->n_positions, r->n_steps);
  else
    printf ("%d steps forward and %d back, %d images per position", opt_steps, opt_steps,
        opt_images);
  printf ("; %u rows, %d with a pose\n\n", series->n_rows, series->n);
  if (!opt_quiet)
    print_details (r, (const TpStepsPlateau *) plateaus->data, series, scale, unit, decimals);
  printf ("S_M      %10.*f %-3s                             (eq. 22)\n", decimals,
      r->s_mean * scale, unit);
  printf ("|delta|  %10.2f %%                limit %5.1f %%  %s  (eq. 19)\n",
      100.0 * fabs (r->delta), 100.0 * limits.delta, verdict_word (verdict.delta_ok));
  printf ("4*S_std  %10.*f %-3s  S_std = %6.1f %% of S, limit %5.1f %%  %s  (eq. 20)\n",
      decimals, 4.0 * r->s_std * scale, unit, 100.0 * r->s_std / step, 100.0 * limits.s_std,
      verdict_word (verdict.s_std_ok));
  printf ("4*N_max  %10.*f %-3s  N_max = %6.1f %% of S, limit %5.1f %%  %s  (eq. 21, "
      "position %d)\n", decimals, 4.0 * r->n_max * scale, unit, 100.0 * r->n_max / step,
      100.0 * limits.n_max, verdict_word (verdict.n_max_ok), r->n_max_position);
  if (isnan (r->mavg_n_max))
    printf ("MAVG(%d)  n/a: a position has fewer than %d images\n", opt_window, opt_window + 1);
  else
    printf ("MAVG(%d)  %10.*f %-3s  4*N_max of the moving average, = %.1f %% of S\n",
        opt_window, decimals, 4.0 * r->mavg_n_max * scale, unit, 100.0 * r->mavg_n_max / step);
  printf ("verdict: %s\n\n", verdict.passed ? "PASS" : "FAIL");
  print_table_row (r, axis, step, scale, unit);
  if (opt_plot != NULL && !draw_plot (series, plateaus, r, &verdict, axis, step, scale, &error))
    goto out;
  status = verdict.passed ? 0 : 1;

out:
  if (error != NULL) {
    g_printerr ("tagpose-steps: %s\n", error->message);
    g_error_free (error);
  }
  tp_steps_result_free (r);
  if (plateaus != NULL)
    g_array_unref (plateaus);
  tp_steps_series_free (series);
  if (rows != NULL)
    g_array_unref (rows);
  return status;
}
