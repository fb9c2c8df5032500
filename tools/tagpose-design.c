/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-design — sizes camera, lens and tag array for a mechanism (Schempp & Schulz 2022,
 * §4.1–4.3, eqs. 3–10) and checks, by sweeping the travel through the camera model, that
 * whole tags stay in view.
 *
 *   tagpose-design [OPTIONS]
 *   tagpose-design --paper-h811 [SWEEP OPTIONS]
 *
 * Options take millimetres and degrees (the pixel size in µm). Exits 0 when every swept pose
 * shows a whole tag and the wanted n_x × n_y tags and the tags are at least t_min, 1 when not
 * (or, with --paper-h811, when the report could not be made), 2 on bad options or input files.
 * The method: docs/DESIGN.md; the options: docs/man/tagpose-design.md.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include <tagpose/tagpose.h>
#include <tagpose/tp-design.h>

#include "tagpose-tool.h"

/* Design inputs; NAN / NULL / 0 mean "not given". */
static gboolean opt_paper = FALSE;
static double opt_pixel_um = NAN, opt_focal = NAN, opt_distance = NAN, opt_spacer = NAN;
static double opt_image_distance = NAN, opt_fx_px = NAN, opt_eta = NAN, opt_spx = NAN;
static double opt_sampling = NAN, opt_tag_size = NAN, opt_gap = NAN;
static char *opt_resolution = NULL, *opt_camera = NULL, *opt_travel = NULL, *opt_family = NULL;
static char *opt_tags = NULL;
static gboolean opt_colour = FALSE;
/* Array and sweep. */
static char *opt_rotation = NULL, *opt_pivot = NULL, *opt_lut = NULL, *opt_save_lut = NULL;
static double opt_step = NAN, opt_margin_px = 0.0;
static int opt_levels_z = 5, opt_levels_rot = 3;
static gboolean opt_outer = FALSE, opt_no_sweep = FALSE;

static GOptionEntry entries[] = {
  { "paper-h811", 0, 0, G_OPTION_ARG_NONE, &opt_paper,
    "The paper's H-811 set-up, side by side with the paper's numbers (fixes the design "
    "inputs)", NULL },
  { "pixel-um", 0, 0, G_OPTION_ARG_DOUBLE, &opt_pixel_um, "Pixel size px, um", "UM" },
  { "resolution", 0, 0, G_OPTION_ARG_STRING, &opt_resolution,
    "Sensor resolution RES_x x RES_y, px (default: the --camera file's)", "WxH" },
  { "focal-length", 'f', 0, G_OPTION_ARG_DOUBLE, &opt_focal, "Focal length f, mm", "MM" },
  { "distance", 'g', 0, G_OPTION_ARG_DOUBLE, &opt_distance,
    "Working distance g at home, array to the lens' main plane (projection centre), mm; with "
    "--spacer the distance without the spacer (eq. 5's g_mp)", "MM" },
  { "spacer", 'w', 0, G_OPTION_ARG_DOUBLE, &opt_spacer,
    "Spacer width w, mm: eq. (5) gives the new distance g' (default 0)", "MM" },
  { "image-distance", 'b', 0, G_OPTION_ARG_DOUBLE, &opt_image_distance,
    "Calibrated image distance b, mm (pinhole: FOV = L*g/b instead of eq. 4's lens equation)",
    "MM" },
  { "fx-px", 0, 0, G_OPTION_ARG_DOUBLE, &opt_fx_px,
    "Calibrated focal length in pixels: b = FX * px", "FX" },
  { "camera", 'c', 0, G_OPTION_ARG_FILENAME, &opt_camera,
    "OpenCV calibration file: b = fx * px, the resolution, and the camera of the sweep "
    "(with its distortion)", "FILE" },
  { "colour", 0, 0, G_OPTION_ARG_NONE, &opt_colour, "Colour camera: eta = 3 (default mono, 2)",
    NULL },
  { "eta", 0, 0, G_OPTION_ARG_DOUBLE, &opt_eta, "Nyquist factor eta (eq. 6)", "ETA" },
  { "spx", 0, 0, G_OPTION_ARG_DOUBLE, &opt_spx, "Sub-pixel factor spx (eq. 6, default 1)",
    "SPX" },
  { "travel", 'T', 0, G_OPTION_ARG_STRING, &opt_travel,
    "Travel +-T_x, +-T_y, +-T_z of the mechanism, mm", "TX,TY,TZ" },
  { "rotation", 'R', 0, G_OPTION_ARG_STRING, &opt_rotation,
    "Rotational travel +-rx, +-ry, +-rz, degrees, for the sweep (default 0,0,0)", "RX,RY,RZ" },
  { "family", 0, 0, G_OPTION_ARG_STRING, &opt_family,
    "libapriltag tag family (default tag36h11, or the --lut file's)", "NAME" },
  { "tag-size", 't', 0, G_OPTION_ARG_DOUBLE, &opt_tag_size,
    "Tag size t_m, edge of the black square, mm (default t_min, or the --lut file's)", "MM" },
  { "tags", 'n', 0, G_OPTION_ARG_STRING, &opt_tags,
    "Tags wanted in view, n_x x n_y (eq. 10, default 1x1)", "NXxNY" },
  { "sampling", 'p', 0, G_OPTION_ARG_DOUBLE, &opt_sampling,
    "Sampling factor p, pixels per bit (eq. 9, default 2)", "P" },
  { "gap", 0, 0, G_OPTION_ARG_DOUBLE, &opt_gap,
    "Gap between the generated array's tags, mm (default: D of eq. 10 at g - T_z)", "MM" },
  { "lut", 'l', 0, G_OPTION_ARG_FILENAME, &opt_lut,
    "Sweep this tag array instead of a generated one", "FILE" },
  { "save-lut", 'o', 0, G_OPTION_ARG_FILENAME, &opt_save_lut,
    "Write the generated array as a LUT file", "FILE" },
  { "pivot", 0, 0, G_OPTION_ARG_STRING, &opt_pivot,
    "Centre of the rotations in the array frame, mm (default 0,0,0)", "X,Y,Z" },
  { "step", 0, 0, G_OPTION_ARG_DOUBLE, &opt_step,
    "Sweep step in x and y, mm (default: the smallest tag size / 8)", "MM" },
  { "levels-z", 0, 0, G_OPTION_ARG_INT, &opt_levels_z,
    "Sweep samples over +-T_z (default 5)", "N" },
  { "levels-rot", 0, 0, G_OPTION_ARG_INT, &opt_levels_rot,
    "Sweep samples over each rotation range (default 3)", "N" },
  { "margin-px", 0, 0, G_OPTION_ARG_DOUBLE, &opt_margin_px,
    "A tag counts when its corners are this far inside the image, px (default 0)", "PX" },
  { "outer", 0, 0, G_OPTION_ARG_NONE, &opt_outer,
    "Count a tag only when all of it (total_width modules, white border included) is in "
    "view, not just its black square", NULL },
  { "no-sweep", 0, 0, G_OPTION_ARG_NONE, &opt_no_sweep, "Only evaluate the formulas", NULL },
  { NULL }
};

/* Splits @text at commas into exactly @n finite doubles. */
static gboolean
parse_doubles (const char *text, int n, double *out)
{
  char **parts = g_strsplit (text, ",", -1);
  gboolean ok = g_strv_length (parts) == (guint) n;
  for (int i = 0; ok && i < n; i++) {
    char *end;
    char *s = g_strstrip (parts[i]);
    out[i] = g_ascii_strtod (s, &end);
    ok = *s != '\0' && *end == '\0' && isfinite (out[i]);
  }
  g_strfreev (parts);
  return ok;
}

/* "AxB" into two integers in [1, 1000000]. */
static gboolean
parse_pair (const char *text, int *a, int *b)
{
  char **parts = g_strsplit_set (text, "xX", -1);
  gint64 va = 0, vb = 0;
  gboolean ok = g_strv_length (parts) == 2
      && g_ascii_string_to_signed (g_strstrip (parts[0]), 10, 1, 1000000, &va, NULL)
      && g_ascii_string_to_signed (g_strstrip (parts[1]), 10, 1, 1000000, &vb, NULL);
  g_strfreev (parts);
  *a = va;
  *b = vb;
  return ok;
}

/* Sets *@dst to @value when it was given (not NaN). */
static void
take (double *dst, double value)
{
  if (!isnan (value))
    *dst = value;
}

/* The design inputs from the options. @cam (when --camera) and @lut (when --lut) are read
 * here too, since they give b, the resolution, the family and the tag size. */
static gboolean
params_from_options (TpDesignParams *p, TpCamera *cam, gboolean *have_cam, TpLut **lut,
    GError **error)
{
  tp_design_params_init (p);
  *have_cam = FALSE;

  if (opt_camera != NULL) {
    if (!tp_camera_load (opt_camera, cam, error))
      return FALSE;
    *have_cam = TRUE;
    p->res_x = cam->width;
    p->res_y = cam->height;
  }
  if (opt_lut != NULL) {
    *lut = tp_lut_load (opt_lut, error);
    if (*lut == NULL)
      return FALSE;
    double min_size = INFINITY;
    for (guint i = 0; i < tp_lut_size (*lut); i++)
      min_size = MIN (min_size, tp_lut_get (*lut, i)->size * (*lut)->unit_in_mm);
    p->tag_mm = min_size;
    p->family = (*lut)->family;
    if (opt_family != NULL && g_strcmp0 (opt_family, (*lut)->family) != 0)
      return tp_tool_bad_option (error, "--family", "'%s' differs from the family of %s (%s)",
          opt_family, opt_lut, (*lut)->family);
  }

  if (opt_resolution != NULL) {
    int w, h;
    if (!parse_pair (opt_resolution, &w, &h))
      return tp_tool_bad_option (error, "--resolution", "expected WxH in px, got '%s'", opt_resolution);
    if (*have_cam && (w != cam->width || h != cam->height))
      return tp_tool_bad_option (error, "--resolution", "%dx%d differs from %s (%dx%d)", w, h,
          opt_camera, cam->width, cam->height);
    p->res_x = w;
    p->res_y = h;
  }
  if (isnan (opt_pixel_um))
    return tp_tool_bad_option (error, "--pixel-um", "is required");
  p->pixel_mm = opt_pixel_um * 1e-3;
  if (p->res_x == 0)
    return tp_tool_bad_option (error, "--resolution", "is required (or --camera)");
  if (isnan (opt_distance))
    return tp_tool_bad_option (error, "--distance", "is required");
  if (opt_travel == NULL || !parse_doubles (opt_travel, 3, p->travel_mm))
    return tp_tool_bad_option (error, "--travel", "expected TX,TY,TZ in mm, got '%s'",
        opt_travel ? opt_travel : "nothing");

  int n_b = !isnan (opt_image_distance) + !isnan (opt_fx_px) + *have_cam;
  if (n_b > 1)
    return tp_tool_bad_option (error, "--image-distance/--fx-px/--camera", "give only one of them");
  take (&p->image_distance_mm, opt_image_distance);
  if (!isnan (opt_fx_px))
    p->image_distance_mm = opt_fx_px * p->pixel_mm;
  if (*have_cam)
    p->image_distance_mm = cam->K[0] * p->pixel_mm;

  take (&p->focal_mm, opt_focal);
  take (&p->distance_mm, opt_distance);
  take (&p->spacer_mm, opt_spacer);
  if (opt_colour)
    p->eta = 3.0;
  take (&p->eta, opt_eta);
  take (&p->spx, opt_spx);
  take (&p->sampling, opt_sampling);
  take (&p->tag_mm, opt_tag_size);
  if (opt_family != NULL)
    p->family = opt_family;
  if (opt_tags != NULL && !parse_pair (opt_tags, &p->n_x, &p->n_y))
    return tp_tool_bad_option (error, "--tags", "expected NXxNY, e.g. 2x2, got '%s'", opt_tags);
  return TRUE;
}

/* The sweep settings from the options, for tags of at least @min_tag_mm. */
static gboolean
sweep_from_options (const TpDesignParams *p, double min_tag_mm, TpDesignSweep *s,
    GError **error)
{
  tp_design_sweep_init (s);
  memcpy (s->travel_mm, p->travel_mm, sizeof (s->travel_mm));
  if (opt_rotation != NULL && !parse_doubles (opt_rotation, 3, s->travel_deg))
    return tp_tool_bad_option (error, "--rotation", "expected RX,RY,RZ in degrees, got '%s'",
        opt_rotation);
  if (opt_pivot != NULL && !parse_doubles (opt_pivot, 3, s->pivot_mm))
    return tp_tool_bad_option (error, "--pivot", "expected X,Y,Z in mm, got '%s'", opt_pivot);
  s->step_mm = isnan (opt_step) ? min_tag_mm / 8.0 : opt_step;
  if (!(s->step_mm > 0.0))
    return tp_tool_bad_option (error, "--step", "must be > 0 (got %g)", s->step_mm);
  if (opt_levels_z < 1)
    return tp_tool_bad_option (error, "--levels-z", "must be >= 1 (got %d)", opt_levels_z);
  if (opt_levels_rot < 1)
    return tp_tool_bad_option (error, "--levels-rot", "must be >= 1 (got %d)", opt_levels_rot);
  if (!(opt_margin_px >= 0.0))
    return tp_tool_bad_option (error, "--margin-px", "must be >= 0 (got %g)", opt_margin_px);
  s->levels_z = opt_levels_z;
  s->levels_rot = opt_levels_rot;
  s->margin_px = opt_margin_px;
  s->outer = opt_outer;
  s->n_x = p->n_x;
  s->n_y = p->n_y;
  return TRUE;
}

/* One line of the report: equation, quantity, value. */
static void
line (const char *eq, const char *quantity, const char *format, ...) G_GNUC_PRINTF (3, 4);

static void
line (const char *eq, const char *quantity, const char *format, ...)
{
  va_list args;
  char *value;
  va_start (args, format);
  value = g_strdup_vprintf (format, args);
  va_end (args);
  g_print ("  %-7s %-22s %s\n", eq, quantity, value);
  g_free (value);
}

static void
print_design (const TpDesignParams *p, const TpDesign *d)
{
  g_print ("inputs\n");
  line ("", "camera", "%d x %d px of %g um, eta %g, spx %g", p->res_x, p->res_y,
      p->pixel_mm * 1e3, p->eta, p->spx);
  if (!d->thin_lens)
    line ("", "optics", "calibrated pinhole, b = %.4f mm (fx = %.3f px), g = %g mm",
        p->image_distance_mm, p->image_distance_mm / p->pixel_mm, p->distance_mm);
  else
    line ("", "optics", "thin lens, f = %g mm, g = %g mm, spacer w = %g mm", p->focal_mm,
        p->distance_mm, p->spacer_mm);
  if (d->thin_lens && p->image_distance_mm > 0.0)
    line ("", "", "calibrated b without the spacer = %.4f mm", p->image_distance_mm);
  line ("", "travel", "+-%g, +-%g, +-%g mm", p->travel_mm[0], p->travel_mm[1],
      p->travel_mm[2]);
  line ("", "tags", "%s, %d x %d wanted in view, p = %g px per bit", d->family, p->n_x, p->n_y,
      p->sampling);
  g_print ("design\n");
  line ("eq. 3", "sensor L", "%.4f x %.4f mm", d->sensor_mm[0], d->sensor_mm[1]);
  if (p->spacer_mm > 0.0)
    line ("eq. 5", "distance g'", "%.4f mm (image distance b + w = %.4f mm)", d->distance_mm,
        d->image_distance_mm);
  line ("eq. 4", "FOV", "%.4f x %.4f mm (scale %.5f, b = %.4f mm)", d->fov_mm[0],
      d->fov_mm[1], d->scale, d->image_distance_mm);
  line ("eq. 6", "epsilon", "%.4f um", d->epsilon_mm * 1e3);
  line ("eq. 8", "ATA", "%.4f x %.4f mm", d->ata_mm[0], d->ata_mm[1]);
  line ("eq. 9", "t_min", "%.4f mm (t_b = %d modules, the family's width_at_border; "
      "g_max = %.3f mm, scale %.5f)", d->t_min_mm, d->tag_bits, d->g_max_mm, d->scale_max);
  line ("", "tag t_m", "%.4f mm (whole tag %.4f mm, %d modules)%s", d->tag_mm,
      d->tag_mm * d->tag_total_bits / d->tag_bits, d->tag_total_bits,
      d->tag_too_small ? "  SMALLER THAN t_min" : "");
  line ("", "t_max", "%.4f x %.4f mm (D = 0 for %d x %d tags)", d->t_max_mm[0],
      d->t_max_mm[1], p->n_x, p->n_y);
  line ("eq. 10", "D, largest gap", "%.4f x %.4f mm%s", d->spacing_mm[0], d->spacing_mm[1],
      d->tag_too_large ? "  NEGATIVE: the tags do not fit" : "");
  line ("", "D at g_min", "%.4f x %.4f mm (g_min = %.3f mm, FOV %.4f x %.4f mm)",
      d->spacing_near_mm[0], d->spacing_near_mm[1], d->g_min_mm, d->fov_near_mm[0],
      d->fov_near_mm[1]);
}

static void
print_pose (const double m[6])
{
  g_print ("x %+.3f y %+.3f z %+.3f mm, rx %+.2f ry %+.2f rz %+.2f deg",
      m[0], m[1], m[2], m[3], m[4], m[5]);
}

/* Sweeps and prints one line block; returns FALSE on error. Sets *@ok to whether every pose
 * had a tag and the wanted block. */
static gboolean
sweep_and_print (const char *label, const TpCamera *cam, const TpLut *lut, double distance,
    const TpDesignSweep *s, gboolean *ok, GError **error)
{
  TpDesignSweepResult r;
  gint64 t0 = g_get_monotonic_time ();
  if (!tp_design_sweep (cam, lut, distance, s, &r, error))
    return FALSE;
  g_print ("  %s: %" G_GUINT64_FORMAT " poses (%.1f s)\n", label, r.n_poses,
      (g_get_monotonic_time () - t0) * 1e-6);
  g_print ("    whole tags in view  min %d, max %d; worst: ", r.min_tags, r.max_tags);
  print_pose (r.worst_pose);
  g_print ("\n    no tag in view      %" G_GUINT64_FORMAT " poses\n", r.poses_without_tag);
  g_print ("    %dx%d %s  ", s->n_x, s->n_y, r.grid ? "block in view" : "tags in view ");
  if (r.poses_without_block == 0) {
    g_print ("always\n");
  } else {
    g_print ("missing in %" G_GUINT64_FORMAT " poses, first: ", r.poses_without_block);
    print_pose (r.worst_block_pose);
    g_print ("\n");
  }
  *ok = r.poses_without_tag == 0 && r.poses_without_block == 0;
  return TRUE;
}

/* Sweeps translations alone, then (when given) translations and rotations. */
static gboolean
sweep_travel (const TpCamera *cam, const TpLut *lut, double distance, const TpDesignSweep *s,
    gboolean *ok, GError **error)
{
  TpDesignSweep translations = *s;
  gboolean ok_t, ok_r = TRUE;
  memset (translations.travel_deg, 0, sizeof (translations.travel_deg));
  if (!sweep_and_print ("translations", cam, lut, distance, &translations, &ok_t, error))
    return FALSE;
  if (s->travel_deg[0] > 0.0 || s->travel_deg[1] > 0.0 || s->travel_deg[2] > 0.0) {
    char *label = g_strdup_printf ("translations and rotations +-%g, +-%g, +-%g deg "
        "about (%g, %g, %g) mm", s->travel_deg[0], s->travel_deg[1], s->travel_deg[2],
        s->pivot_mm[0], s->pivot_mm[1], s->pivot_mm[2]);
    gboolean done = sweep_and_print (label, cam, lut, distance, s, &ok_r, error);
    g_free (label);
    if (!done)
      return FALSE;
  }
  *ok = ok_t && ok_r;
  return TRUE;
}

static void
print_sweep_settings (const TpDesignSweep *s, const TpCamera *cam, const char *camera_name)
{
  g_print ("sweep: camera %s (fx %.3f px, %d x %d), x/y step %g mm, %d z levels, "
      "%d rotation levels, %s%s, margin %g px\n", camera_name, cam->K[0], cam->width,
      cam->height, s->step_mm, s->levels_z, s->levels_rot,
      s->outer ? "whole tags (white border included)" : "black squares",
      tp_camera_has_distortion (cam) ? ", with distortion" : "", s->margin_px);
}

static void
print_array (const char *what, const TpLut *lut)
{
  int n = tp_lut_size (lut);
  double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };
  for (int i = 0; i < n; i++)
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++) {
        lo[k] = MIN (lo[k], tp_lut_get (lut, i)->corners[c][k] * lut->unit_in_mm);
        hi[k] = MAX (hi[k], tp_lut_get (lut, i)->corners[c][k] * lut->unit_in_mm);
      }
  g_print ("array: %s, %d %s tags spanning %.3f x %.3f mm\n", what, n, lut->family,
      hi[0] - lo[0], hi[1] - lo[1]);
}

/* A design from the options: the report and the sweep. Returns the exit status. */
static int
run_design (void)
{
  GError *error = NULL;
  TpDesignParams p;
  TpDesign d;
  TpCamera cam;
  TpDesignSweep s;
  TpLut *lut = NULL;
  gboolean have_cam, ok = TRUE;
  int status = 2;

  if (!params_from_options (&p, &cam, &have_cam, &lut, &error)
      || !tp_design_compute (&p, &d, &error)
      || !sweep_from_options (&p, d.tag_mm, &s, &error))
    goto out;
  print_design (&p, &d);

  if (opt_no_sweep && opt_save_lut == NULL && lut == NULL) {
    status = 0;
    goto out;
  }
  if (lut == NULL) {
    lut = tp_design_new_array (&d, isnan (opt_gap) ? -1.0 : opt_gap, &error);
    if (lut == NULL) {
      status = 1;    /* the design leaves no room, not a bad option */
      goto out;
    }
    char *what = g_strdup_printf ("generated, gap %g mm",
        isnan (opt_gap) ? MIN (d.spacing_near_mm[0], d.spacing_near_mm[1]) : opt_gap);
    print_array (what, lut);
    g_free (what);
    if (opt_save_lut != NULL && !tp_lut_save (lut, opt_save_lut, &error)) {
      status = 1;
      goto out;
    }
  } else {
    print_array (opt_lut, lut);
  }
  if (opt_no_sweep) {
    status = 0;
    goto out;
  }
  if (!have_cam)
    tp_design_camera (&d, &cam);
  print_sweep_settings (&s, &cam, have_cam ? opt_camera : "of the design");
  status = 1;
  if (!sweep_travel (&cam, lut, d.distance_mm, &s, &ok, &error))
    goto out;
  g_print ("verdict: %s%s\n", ok ? "every swept pose shows a whole tag and the wanted tags"
      : "some swept poses lack a whole tag or the wanted tags",
      d.tag_too_small ? "; the tags are smaller than t_min (eq. 9)" : "");
  status = ok && !d.tag_too_small ? 0 : 1;

out:
  if (error != NULL) {
    g_printerr ("tagpose-design: %s\n", error->message);
    g_error_free (error);
  }
  if (lut != NULL)
    tp_lut_free (lut);
  return status;
}

/* One row of the H-811 table: paper, formulas with the paper's inputs, calibrated path. */
static void
row (const char *quantity, const char *paper, const char *formula, const char *calibrated)
{
  g_print ("  %-33s %-16s %-22s %s\n", quantity, paper, formula, calibrated);
}

static char *
pair (double a, double b, int decimals)
{
  return g_strdup_printf ("%.*f x %.*f", decimals, a, decimals, b);
}

static void
row_pair (const char *quantity, const char *paper, const double f[2], const double c[2],
    int decimals)
{
  char *fs = pair (f[0], f[1], decimals), *cs = pair (c[0], c[1], decimals);
  row (quantity, paper, fs, cs);
  g_free (fs);
  g_free (cs);
}

static void
row_value (const char *quantity, const char *paper, double f, double c, int decimals)
{
  char *fs = g_strdup_printf ("%.*f", decimals, f), *cs = g_strdup_printf ("%.*f", decimals, c);
  row (quantity, paper, fs, cs);
  g_free (fs);
  g_free (cs);
}

/* --paper-h811: the design both ways, the paper's numbers beside them, and the sweeps of the
 * paper's 9x9 array (or --lut) and of an array as large as ATA. Returns the exit status. */
static int
run_paper (void)
{
  GError *error = NULL;
  TpDesignParams pf, pc, p5;
  TpDesign df, dc, df01, dc01, d5;
  TpCamera cam;
  TpDesignSweep s;
  TpLut *paper_lut = NULL, *ata_lut = NULL;
  gboolean have_cam = opt_camera != NULL, ok;
  int status = 2;

  if (!isnan (opt_pixel_um) || opt_resolution || !isnan (opt_focal) || !isnan (opt_distance)
      || !isnan (opt_spacer) || !isnan (opt_image_distance) || !isnan (opt_fx_px)
      || opt_colour || !isnan (opt_eta) || !isnan (opt_spx) || opt_travel || opt_rotation
      || opt_family || !isnan (opt_tag_size) || opt_tags || !isnan (opt_sampling)
      || !isnan (opt_gap) || opt_save_lut) {
    g_printerr ("tagpose-design: --paper-h811 fixes the design inputs; only --lut, --camera "
        "and the sweep options (--pivot, --step, --levels-*, --margin-px, --outer, "
        "--no-sweep) go with it\n");
    return 2;
  }
  tp_design_params_init_h811 (&pf, TP_DESIGN_H811_FORMULA);
  tp_design_params_init_h811 (&pc, TP_DESIGN_H811_CALIBRATED);
  /* The inputs first, so that a bad one stops before the report. */
  if (opt_lut != NULL)
    paper_lut = tp_lut_load (opt_lut, &error);
  else
    paper_lut = tp_lut_new_grid ("tag36h11", "mm", 9, 9, 2.4, 1.3, 0, &error);
  if (paper_lut == NULL || (have_cam && !tp_camera_load (opt_camera, &cam, &error))
      || !sweep_from_options (&pc, 2.4, &s, &error))
    goto out;
  tp_design_h811_rotation (s.travel_deg);

  /* Eq. (5) for the spacer: from the lens' 100 mm minimal working distance, w = 10 mm. */
  p5 = pf;
  p5.distance_mm = 100.0;
  p5.spacer_mm = 10.0;
  status = 1;
  if (!tp_design_compute (&pf, &df, &error) || !tp_design_compute (&pc, &dc, &error)
      || !tp_design_compute (&p5, &d5, &error))
    goto out;
  pf.spx = pc.spx = 0.1;
  if (!tp_design_compute (&pf, &df01, &error) || !tp_design_compute (&pc, &dc01, &error))
    goto out;

  g_print ("H-811 (Schempp & Schulz 2022, sec. 4.1-4.3): 2448 x 2048 px of 3.45 um, mono, "
      "f 35 mm, travel +-17, +-16, +-6.5 mm, tag36h11 of 2.4 mm, 2 x 2 tags, p 2\n");
  g_print ("  formulas = the paper's eqs. with its inputs: thin lens, g = 48 mm (spacer in g)\n");
  g_print ("  calibrated = pinhole, b = 13742.116 px x 3.45 um = %.4f mm (eq. 18), "
      "g = %.3f mm (see docs/DESIGN.md)\n\n", dc.image_distance_mm, dc.distance_mm);
  row ("quantity", "paper", "formulas", "calibrated");
  row_pair ("sensor L (eq. 3), mm", "-", df.sensor_mm, dc.sensor_mm, 4);
  char *g5 = g_strdup_printf ("%.2f", d5.distance_mm);
  row ("g' w = 10 from g = 100 (eq. 5)", "48 mm", g5, "-");
  g_free (g5);
  row_pair ("FOV (eq. 4), mm", "13.03 x 10.91", df.fov_mm, dc.fov_mm, 4);
  row_value ("epsilon spx 1 (eq. 6, 7), um", "10.65", df.epsilon_mm * 1e3,
      dc.epsilon_mm * 1e3, 3);
  row_value ("epsilon spx 0.1, um", "1.065", df01.epsilon_mm * 1e3, dc01.epsilon_mm * 1e3, 4);
  row_pair ("ATA (eq. 8), mm", "47.03 x 42.91", df.ata_mm, dc.ata_mm, 4);
  row_value ("g_max = g + T_z, mm", "-", df.g_max_mm, dc.g_max_mm, 3);
  row_value ("t_min (eq. 9), t_b = 8, mm", "-", df.t_min_mm, dc.t_min_mm, 4);
  row_pair ("t_max for 2 x 2, mm", "2.4 used", df.t_max_mm, dc.t_max_mm, 4);
  row_pair ("D for 2 x 2 of 2.4 (eq. 10), mm", "1.3 used", df.spacing_mm, dc.spacing_mm, 4);
  row_pair ("D at g_min, mm", "-", df.spacing_near_mm, dc.spacing_near_mm, 4);
  g_print ("\n");
  if (opt_no_sweep) {
    status = 0;
    goto out;
  }

  ata_lut = tp_design_new_array (&dc, 1.3, &error);
  if (ata_lut == NULL)
    goto out;
  if (!have_cam)
    tp_design_camera (&dc, &cam);
  if (opt_pivot == NULL)
    g_print ("Rotations about the array's centre; the hexapod's own pivot is set with "
        "--pivot.\n");
  print_sweep_settings (&s, &cam, have_cam ? opt_camera : "calibrated (b above, no distortion)");
  print_array (opt_lut ? opt_lut : "the paper's 9 x 9 of 2.4 mm, gap 1.3 mm (data/h811.lut)",
      paper_lut);
  if (!sweep_travel (&cam, paper_lut, dc.distance_mm, &s, &ok, &error))
    goto out;
  print_array ("as large as ATA, 2.4 mm tags, gap 1.3 mm", ata_lut);
  if (!sweep_travel (&cam, ata_lut, dc.distance_mm, &s, &ok, &error))
    goto out;
  status = 0;

out:
  if (error != NULL) {
    g_printerr ("tagpose-design: %s\n", error->message);
    g_error_free (error);
  }
  if (paper_lut != NULL)
    tp_lut_free (paper_lut);
  if (ata_lut != NULL)
    tp_lut_free (ata_lut);
  return status;
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionContext *ctx = g_option_context_new (NULL);
  g_option_context_set_summary (ctx,
      "Sizes camera, lens and AprilTag array for a mechanism (Schempp & Schulz 2022, "
      "eqs. 3-10)\nand sweeps the travel through the camera model to check which tags stay "
      "in view.");
  g_option_context_add_main_entries (ctx, entries, NULL);
  if (!g_option_context_parse (ctx, &argc, &argv, &error) || argc != 1) {
    g_printerr ("tagpose-design: %s\n", error ? error->message : "unexpected argument");
    g_printerr ("Try 'tagpose-design --help'.\n");
    g_clear_error (&error);
    g_option_context_free (ctx);
    return 2;
  }
  g_option_context_free (ctx);
  return opt_paper ? run_paper () : run_design ();
}
