/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-tool-design.c — tagpose-design as a command: --paper-h811's table against the paper's
 * equations (3–10) evaluated here, its sweep report against tp_design_sweep() and the sweep's
 * documented sampling, and bad options (exit 2, naming the option).
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <apriltag/tag36h11.h>
#include <tagpose/tagpose.h>
#include <tagpose/tp-design.h>

#include "tp-test-util.h"

/* ---- running the tool ---- */

/* Runs tagpose-design with @args (NULL-terminated); see tp_test_run_tool(). */
static int
run_design (const char *const *args, char **out, char **err)
{
  return tp_test_run_tool ("tagpose-design", args, out, err);
}

/* ---- reading its report ---- */

/* The line of @out that starts with @prefix after its indentation, or fails. g_free() it. */
static char *
find_line (const char *out, const char *prefix)
{
  char **lines = g_strsplit (out, "\n", -1);
  char *found = NULL;
  for (char **l = lines; *l != NULL && found == NULL; l++)
    if (g_str_has_prefix (g_strchug (*l), prefix))
      found = g_strdup (*l);
  g_strfreev (lines);
  if (found == NULL)
    fail_msg ("no line '%s...' in:\n%s", prefix, out);
  return found;
}

/* The cells of the --paper-h811 table row @quantity: paper, formulas, calibrated (columns
 * are at least two spaces apart). g_strfreev() it. */
static char **
table_row (const char *out, const char *quantity)
{
  char *line = find_line (out, quantity);
  char **cells = g_regex_split_simple ("\\s{2,}", line + strlen (quantity), 0, 0);
  g_free (line);
  /* The split leaves an empty cell before the first column. */
  if (g_strv_length (cells) != 4 || cells[0][0] != '\0')
    fail_msg ("row '%s': expected 3 columns", quantity);
  char **row = g_new0 (char *, 4);
  for (int i = 0; i < 3; i++)
    row[i] = g_strdup (cells[i + 1]);
  g_strfreev (cells);
  return row;
}

/* Parses "A" (n = 1) or "A x B" (n = 2) into @v, or fails. */
static void
parse_cell (const char *cell, int n, double *v)
{
  char **parts = g_strsplit (cell, " x ", -1);
  if ((int) g_strv_length (parts) != n)
    fail_msg ("'%s': expected %d number(s)", cell, n);
  for (int i = 0; i < n; i++) {
    char *end;
    v[i] = g_ascii_strtod (parts[i], &end);
    if (end == parts[i] || *end != '\0')
      fail_msg ("'%s' is not a number", parts[i]);
  }
  g_strfreev (parts);
}

/* The number after @key in @line (e.g. "b = "), or fails. */
static double
number_after (const char *line, const char *key)
{
  const char *p = strstr (line, key);
  if (p == NULL)
    fail_msg ("no '%s' in '%s'", key, line);
  char *end;
  double v = g_ascii_strtod (p + strlen (key), &end);
  if (end == p + strlen (key))
    fail_msg ("no number after '%s' in '%s'", key, line);
  return v;
}

/* @printed, a value printed with @decimals decimals, is @value rounded. */
#define assert_printed(printed, value, decimals) \
  assert_double_near ((printed), (value), 0.5 * pow (10.0, -(decimals)) + 1e-9)

/* ---- the paper's equations, evaluated here ---- */

/* One design path by the paper's formulas: the inputs of tp_design_params_init_h811(). */
typedef struct {
  double L[2], scale, b, fov[2], eps, eps01, ata[2], g_max, t_min, t_max[2], D[2], D_near[2];
} Expected;

static void
expect (const TpDesignParams *p, Expected *e)
{
  const int n[2] = { p->n_x, p->n_y };
  const double res[2] = { p->res_x, p->res_y };
  const gboolean thin_lens = p->image_distance_mm <= 0.0;
  const double g = p->distance_mm, f = p->focal_mm;
  /* t_b: the family's modules across the black square. */
  apriltag_family_t *tf = tag36h11_create ();
  const int t_b = tf->width_at_border;
  tag36h11_destroy (tf);

  assert_string_equal (p->family, "tag36h11");
  assert_true (p->spacer_mm == 0.0);
  /* Eq. (4): the lens equation 1/f = 1/g + 1/b (scale (g - f)/f), or the pinhole g/b. */
  e->b = thin_lens ? 1.0 / (1.0 / f - 1.0 / g) : p->image_distance_mm;
  e->scale = thin_lens ? (g - f) / f : g / e->b;
  e->g_max = g + p->travel_mm[2];
  double scale_max = thin_lens ? (e->g_max - f) / f : e->g_max / e->b;
  double g_min = g - p->travel_mm[2];
  /* Eq. (9): t_min = px · p · t_b at the scale of g_max. */
  e->t_min = p->pixel_mm * p->sampling * t_b * scale_max;
  double t_m = p->tag_mm > 0.0 ? p->tag_mm : e->t_min;
  for (int k = 0; k < 2; k++) {
    e->L[k] = res[k] * p->pixel_mm;                       /* eq. (3) */
    e->fov[k] = e->scale * e->L[k];                       /* eq. (4) */
    e->ata[k] = e->fov[k] + 2.0 * p->travel_mm[k];        /* eq. (8) */
    /* Eq. (10): n whole tags anywhere in the window take n tags, n - 1 gaps and one more
     * pitch: FOV >= (n + 1)·t + n·D; D = 0 gives t_max. */
    e->t_max[k] = e->fov[k] / (n[k] + 1);
    e->D[k] = (e->fov[k] - (n[k] + 1) * t_m) / n[k];
    double fov_near = e->L[k] * g_min / e->b;             /* b fixed: fixed focus */
    e->D_near[k] = (fov_near - (n[k] + 1) * t_m) / n[k];
  }
  /* Eqs. (6, 7): epsilon = eta · spx · FOV_x / RES_x. */
  e->eps = p->eta * p->spx * e->fov[0] / p->res_x;
  e->eps01 = p->eta * 0.1 * e->fov[0] / p->res_x;
}

/* ---- tests ---- */

/* The table of --paper-h811 (without the sweep): every number of the formulas and calibrated
 * columns is the paper's equation evaluated here, to the digits printed; the calibrated path
 * reproduces the paper's printed numbers. */
static void
test_paper_table (void **state)
{
  const char *args[] = { "--paper-h811", "--no-sweep", NULL };
  char *out = NULL, *err = NULL;
  TpDesignParams pf, pc;
  Expected ef, ec;
  double v[2], w[2];
  char **row;

  assert_int_equal (run_design (args, &out, &err), 0);
  print_message ("%s", out);
  tp_design_params_init_h811 (&pf, TP_DESIGN_H811_FORMULA);
  tp_design_params_init_h811 (&pc, TP_DESIGN_H811_CALIBRATED);
  assert_true (pc.image_distance_mm > 0.0 && pf.image_distance_mm == 0.0);
  expect (&pf, &ef);
  expect (&pc, &ec);

  char *line = find_line (out, "calibrated = pinhole");
  assert_printed (number_after (line, "3.45 um = "), ec.b, 4);
  assert_printed (number_after (line, "g = "), pc.distance_mm, 3);
  g_free (line);

  /* Per row: the formulas' and the calibrated column, pairs or single values. */
  struct {
    const char *quantity;
    int n, decimals;
    const double *f, *c;
  } rows[] = {
    { "sensor L (eq. 3), mm", 2, 4, ef.L, ec.L },
    { "FOV (eq. 4), mm", 2, 4, ef.fov, ec.fov },
    { "epsilon spx 1 (eq. 6, 7), um", 1, 3, NULL, NULL },
    { "epsilon spx 0.1, um", 1, 4, NULL, NULL },
    { "ATA (eq. 8), mm", 2, 4, ef.ata, ec.ata },
    { "g_max = g + T_z, mm", 1, 3, &ef.g_max, &ec.g_max },
    { "t_min (eq. 9), t_b = 8, mm", 1, 4, &ef.t_min, &ec.t_min },
    { "t_max for 2 x 2, mm", 2, 4, ef.t_max, ec.t_max },
    { "D for 2 x 2 of 2.4 (eq. 10), mm", 2, 4, ef.D, ec.D },
    { "D at g_min, mm", 2, 4, ef.D_near, ec.D_near },
  };
  const double eps_f[2] = { ef.eps * 1e3, ef.eps01 * 1e3 };
  const double eps_c[2] = { ec.eps * 1e3, ec.eps01 * 1e3 };
  rows[2].f = &eps_f[0];
  rows[2].c = &eps_c[0];
  rows[3].f = &eps_f[1];
  rows[3].c = &eps_c[1];
  for (guint i = 0; i < G_N_ELEMENTS (rows); i++) {
    row = table_row (out, rows[i].quantity);
    parse_cell (row[1], rows[i].n, v);
    parse_cell (row[2], rows[i].n, w);
    for (int k = 0; k < rows[i].n; k++) {
      assert_printed (v[k], rows[i].f[k], rows[i].decimals);
      assert_printed (w[k], rows[i].c[k], rows[i].decimals);
    }
    g_strfreev (row);
  }

  /* Eq. (5): g' = 1/(1/f - 1/(b + w)) with b from g = 100 mm and w = 10 mm; no calibrated
   * value. */
  row = table_row (out, "g' w = 10 from g = 100 (eq. 5)");
  double b100 = 1.0 / (1.0 / pf.focal_mm - 1.0 / 100.0);
  parse_cell (row[1], 1, v);
  assert_printed (v[0], 1.0 / (1.0 / pf.focal_mm - 1.0 / (b100 + 10.0)), 2);
  assert_string_equal (row[2], "-");
  g_strfreev (row);

  /* The paper's printed numbers are what the calibrated path gives, rounded as the paper
   * rounds them. */
  row = table_row (out, "FOV (eq. 4), mm");
  parse_cell (row[0], 2, v);
  assert_printed (v[0], ec.fov[0], 2);
  assert_printed (v[1], ec.fov[1], 2);
  g_strfreev (row);
  row = table_row (out, "ATA (eq. 8), mm");
  parse_cell (row[0], 2, v);
  assert_printed (v[0], ec.ata[0], 2);
  assert_printed (v[1], ec.ata[1], 2);
  g_strfreev (row);
  row = table_row (out, "epsilon spx 1 (eq. 6, 7), um");
  parse_cell (row[0], 1, v);
  assert_printed (v[0], ec.eps * 1e3, 2);
  g_strfreev (row);
  row = table_row (out, "epsilon spx 0.1, um");
  parse_cell (row[0], 1, v);
  assert_printed (v[0], ec.eps01 * 1e3, 3);
  g_strfreev (row);

  /* --no-sweep: no sweep. */
  assert_null (strstr (out, "poses"));
  g_free (out);
  g_free (err);
}

/* Poses of a sweep by its documented sampling: ceil(2T/step) + 1 values of x and y (one when
 * T = 0), levels_z of z, levels_rot of each rotation with a range. */
static guint64
sweep_poses (const TpDesignSweep *s, gboolean rotations)
{
  guint64 n = s->levels_z;
  for (int k = 0; k < 2; k++)
    n *= s->travel_mm[k] > 0.0 ? (guint64) ceil (2.0 * s->travel_mm[k] / s->step_mm) + 1 : 1;
  for (int k = 0; rotations && k < 3; k++)
    n *= s->travel_deg[k] > 0.0 ? s->levels_rot : 1;
  return n;
}

/* Checks one sweep block of the report (from @label on) against tp_design_sweep(). */
static void
check_sweep_block (const char *out, const char *label, const TpCamera *cam, const TpLut *lut,
    double distance, const TpDesignSweep *s, gboolean rotations)
{
  TpDesignSweepResult r;
  GError *error = NULL;
  const char *block = strstr (out, label);
  char *line;

  if (block == NULL)
    fail_msg ("no '%s' in:\n%s", label, out);
  if (!tp_design_sweep (cam, lut, distance, s, &r, &error))
    fail_msg ("tp_design_sweep: %s", error->message);
  assert_int_equal (r.n_poses, sweep_poses (s, rotations));
  assert_int_equal ((guint64) number_after (block, ": "), r.n_poses);
  line = find_line (block, "whole tags in view");
  assert_int_equal ((int) number_after (line, "min "), r.min_tags);
  assert_int_equal ((int) number_after (line, "max "), r.max_tags);
  g_free (line);
  line = find_line (block, "no tag in view");
  assert_int_equal ((guint64) number_after (line, "no tag in view"), r.poses_without_tag);
  g_free (line);
  line = find_line (block, "2x2 block in view");
  if (r.poses_without_block == 0)
    assert_non_null (strstr (line, "always"));
  else
    assert_int_equal ((guint64) number_after (line, "missing in "), r.poses_without_block);
  g_free (line);
}

/* --paper-h811 with a coarse sweep: the arrays it sweeps (the paper's 9 x 9 and one spanning
 * ATA, as tp_design_new_array() documents it) and each sweep's counts. */
static void
test_paper_sweep (void **state)
{
  const char *args[] = { "--paper-h811", "--step=4", "--levels-z=3", "--levels-rot=2", NULL };
  char *out = NULL, *err = NULL;
  TpDesignParams pc;
  TpDesign dc;
  TpDesignSweep s;
  TpCamera cam;
  GError *error = NULL;
  Expected ec;

  assert_int_equal (run_design (args, &out, &err), 0);
  print_message ("%s", out);
  tp_design_params_init_h811 (&pc, TP_DESIGN_H811_CALIBRATED);
  expect (&pc, &ec);
  assert_true (tp_design_compute (&pc, &dc, &error));
  tp_design_camera (&dc, &cam);

  /* The paper's array: 9 x 9 tags of 2.4 mm, 1.3 mm apart. */
  TpLut *paper = tp_lut_new_grid ("tag36h11", "mm", 9, 9, 2.4, 1.3, 0, &error);
  assert_non_null (paper);
  assert_int_equal (tp_lut_size (paper), 9 * 9);
  char *line = find_line (out, "array: the paper's");
  char *want = g_strdup_printf ("%d tag36h11 tags spanning %.3f x %.3f mm", 9 * 9,
      9 * 2.4 + 8 * 1.3, 9 * 2.4 + 8 * 1.3);
  if (strstr (line, want) == NULL)
    fail_msg ("'%s' does not say '%s'", line, want);
  g_free (want);
  g_free (line);

  /* The ATA array: just enough columns and rows of 2.4 mm + 1.3 mm to span ATA. */
  int cols = (int) ceil ((ec.ata[0] + 1.3) / 3.7), rows = (int) ceil ((ec.ata[1] + 1.3) / 3.7);
  TpLut *ata = tp_design_new_array (&dc, 1.3, &error);
  assert_non_null (ata);
  assert_int_equal (tp_lut_size (ata), cols * rows);
  line = find_line (out, "array: as large as ATA");
  want = g_strdup_printf ("%d tag36h11 tags spanning %.3f x %.3f mm", cols * rows,
      cols * 3.7 - 1.3, rows * 3.7 - 1.3);
  if (strstr (line, want) == NULL)
    fail_msg ("'%s' does not say '%s'", line, want);
  g_free (want);
  g_free (line);

  /* The sweeps: translations, then with the paper's rotations, for each array. */
  tp_design_sweep_init (&s);
  memcpy (s.travel_mm, pc.travel_mm, sizeof s.travel_mm);
  s.step_mm = 4;
  s.levels_z = 3;
  s.levels_rot = 2;
  s.n_x = pc.n_x;
  s.n_y = pc.n_y;
  TpDesignSweep rot = s;
  tp_design_h811_rotation (rot.travel_deg);
  const char *paper_part = strstr (out, "array: the paper's");
  const char *ata_part = strstr (out, "array: as large as ATA");
  assert_true (paper_part != NULL && ata_part != NULL && paper_part < ata_part);
  char *paper_text = g_strndup (paper_part, ata_part - paper_part);
  check_sweep_block (paper_text, "translations:", &cam, paper, dc.distance_mm, &s, FALSE);
  check_sweep_block (paper_text, "translations and rotations", &cam, paper, dc.distance_mm,
      &rot, TRUE);
  check_sweep_block (ata_part, "translations:", &cam, ata, dc.distance_mm, &s, FALSE);
  check_sweep_block (ata_part, "translations and rotations", &cam, ata, dc.distance_mm, &rot,
      TRUE);

  g_free (paper_text);
  tp_lut_free (paper);
  tp_lut_free (ata);
  g_free (out);
  g_free (err);
}

/* Bad options: exit status 2, the option named on stderr, no report. */
static void
test_bad_options (void **state)
{
  static const struct {
    const char *args[8];
    const char *option;
  } cases[] = {
    { { "--no-such-option", NULL }, "--no-such-option" },
    { { "--paper-h811", "--levels-z=0", NULL }, "--levels-z" },
    { { "--paper-h811", "--levels-rot=0", NULL }, "--levels-rot" },
    { { "--paper-h811", "--step=-1", NULL }, "--step" },
    { { "--paper-h811", "--levels-z=many", NULL }, "--levels-z" },
    { { "--paper-h811", "--pixel-um=3.45", NULL }, "--paper-h811" },
    { { "--pixel-um=3.45", "--resolution=2448x2048", "--distance=73", "--travel=1,2",
          "--no-sweep", NULL }, "--travel" },
    { { "--pixel-um=3.45", "--resolution=2448", "--distance=73", "--travel=1,2,3",
          "--no-sweep", NULL }, "--resolution" },
  };

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *out = NULL, *err = NULL;
    int status = run_design (cases[i].args, &out, &err);
    if (status != 2 || strstr (err, cases[i].option) == NULL || strstr (out, "design") != NULL
        || strstr (out, "quantity") != NULL)
      fail_msg ("%s ...: exit %d (want 2), stderr '%s' (want it to name %s), stdout '%s'",
          cases[i].args[0], status, err, cases[i].option, out);
    g_free (out);
    g_free (err);
  }
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_paper_table),
    cmocka_unit_test (test_paper_sweep),
    cmocka_unit_test (test_bad_options),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
