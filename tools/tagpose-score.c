/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-score — compares measured poses with ground truth, both in posesink's CSV format.
 *
 *   tagpose-score [OPTIONS] MEASURED.csv TRUTH.csv
 *
 * Rows are matched by frame through a hash table (linear in the rows; a frame twice in either
 * file is bad input). Prints per-frame errors (x, y, z in µm for a mm LUT; rx, ry, rz in
 * degrees, as differences of the Euler angles R = Rz·Ry·Rx) and a summary. A torn last line (a
 * posesink killed mid-row) is dropped with a warning. With limits given, exits 1 when any frame
 * exceeds one or has no pose; exits 2 on bad input.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include <tagpose/tagpose.h>

static double max_xy_um = INFINITY, max_z_um = INFINITY;
static double max_rxy_deg = INFINITY, max_rz_deg = INFINITY;
static double unit_in_mm = 1.0;
static gboolean quiet = FALSE;

static GOptionEntry entries[] = {
  { "max-xy-um", 0, 0, G_OPTION_ARG_DOUBLE, &max_xy_um, "Limit on |error| in x and y, µm", "UM" },
  { "max-z-um", 0, 0, G_OPTION_ARG_DOUBLE, &max_z_um, "Limit on |error| in z, µm", "UM" },
  { "max-rxy-deg", 0, 0, G_OPTION_ARG_DOUBLE, &max_rxy_deg, "Limit on |error| in rx and ry, degrees", "DEG" },
  { "max-rz-deg", 0, 0, G_OPTION_ARG_DOUBLE, &max_rz_deg, "Limit on |error| in rz, degrees", "DEG" },
  { "unit-in-mm", 0, 0, G_OPTION_ARG_DOUBLE, &unit_in_mm, "Millimetres per pose length unit (default 1)", "MM" },
  { "quiet", 'q', 0, G_OPTION_ARG_NONE, &quiet, "Print the summary only", NULL },
  { NULL }
};


/* Loads the pose table @path (frames unique); a dropped torn last line is reported on
 * stderr. NULL with @error set on bad input. */
static GArray *
load_table (const char *path, GError **error)
{
  char *warning = NULL;
  GArray *rows = tp_pose_csv_load_full (path, TP_POSE_CSV_LOAD_UNIQUE_FRAMES, &warning, error);

  if (warning != NULL)
    g_printerr ("tagpose-score: warning: %s\n", warning);
  g_free (warning);
  return rows;
}

/* frame -> its row in @rows (borrowed: the keys and values point into @rows, which must not
 * change while the table is used). */
static GHashTable *
index_by_frame (GArray *rows)
{
  GHashTable *index = g_hash_table_new (g_int64_hash, g_int64_equal);

  for (guint i = 0; i < rows->len; i++) {
    TpPoseRow *r = &g_array_index (rows, TpPoseRow, i);
    g_hash_table_insert (index, &r->frame, r);
  }
  return index;
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionContext *ctx = g_option_context_new ("MEASURED.csv TRUTH.csv");
  g_option_context_set_summary (ctx,
      "Compares measured poses (posesink CSV) with ground truth (tagpose-render's truth.csv).");
  g_option_context_add_main_entries (ctx, entries, NULL);
  if (!g_option_context_parse (ctx, &argc, &argv, &error) || argc != 3) {
    g_printerr ("tagpose-score: %s\n", error ? error->message : "need MEASURED.csv and TRUTH.csv");
    g_printerr ("Try 'tagpose-score --help'.\n");
    g_option_context_free (ctx);
    g_clear_error (&error);
    return 2;
  }
  g_option_context_free (ctx);

  GArray *meas = load_table (argv[1], &error);
  GArray *truth = meas ? load_table (argv[2], &error) : NULL;
  if (truth == NULL) {
    g_printerr ("tagpose-score: %s\n", error->message);
    g_error_free (error);
    if (meas != NULL)
      g_array_unref (meas);
    return 2;
  }
  GHashTable *meas_by_frame = index_by_frame (meas);

  const double um = unit_in_mm * 1000.0;  /* pose unit -> µm */
  double max_err[6] = { 0 }, sum_sq[6] = { 0 };
  guint n_scored = 0, n_missing = 0;
  gboolean over = FALSE;

  if (!quiet)
    g_print ("%6s %4s %10s %10s %10s %10s %10s %10s\n", "frame", "tags",
        "dx_um", "dy_um", "dz_um", "drx_deg", "dry_deg", "drz_deg");
  for (guint i = 0; i < truth->len; i++) {
    const TpPoseRow *t = &g_array_index (truth, TpPoseRow, i);
    const TpPoseRow *m = g_hash_table_lookup (meas_by_frame, &t->frame);
    if (m == NULL || !m->valid) {
      n_missing++;
      if (!quiet)
        g_print ("%6" G_GUINT64_FORMAT " %4d   no pose\n", t->frame, m ? m->tags_used : 0);
      continue;
    }
    double mt[3], me[3], tt[3], te[3], e[6];
    tp_pose_to_xyz_euler_deg (&m->pose, mt, me);
    tp_pose_to_xyz_euler_deg (&t->pose, tt, te);
    for (int k = 0; k < 3; k++) {
      e[k] = (mt[k] - tt[k]) * um;
      e[3 + k] = tp_angle_wrap_deg (me[k] - te[k]);
    }
    for (int k = 0; k < 6; k++) {
      max_err[k] = MAX (max_err[k], fabs (e[k]));
      sum_sq[k] += e[k] * e[k];
    }
    n_scored++;
    if (!quiet)
      g_print ("%6" G_GUINT64_FORMAT " %4d %10.4f %10.4f %10.4f %10.6f %10.6f %10.6f\n",
          t->frame, m->tags_used, e[0], e[1], e[2], e[3], e[4], e[5]);
  }

  const char *names[6] = { "x", "y", "z", "rx", "ry", "rz" };
  const char *units[6] = { "um", "um", "um", "deg", "deg", "deg" };
  const double limits[6] = { max_xy_um, max_xy_um, max_z_um, max_rxy_deg, max_rxy_deg, max_rz_deg };
  g_print ("scored %u of %u frames, %u without pose\n", n_scored, truth->len, n_missing);
  for (int k = 0; k < 6; k++) {
    double rms = n_scored ? sqrt (sum_sq[k] / n_scored) : NAN;
    gboolean bad = max_err[k] > limits[k];
    over |= bad;
    g_print ("  %-2s max|err| %10.5f %s  rms %10.5f %s", names[k], max_err[k], units[k], rms, units[k]);
    if (isfinite (limits[k]))
      g_print ("  limit %g %s %s", limits[k], units[k], bad ? "EXCEEDED" : "ok");
    g_print ("\n");
  }

  gboolean limited = FALSE;
  for (int k = 0; k < 6; k++)
    limited |= isfinite (limits[k]);
  g_hash_table_destroy (meas_by_frame);
  g_array_unref (meas);
  g_array_unref (truth);
  if (limited && (over || n_missing > 0))
    return 1;
  return 0;
}
