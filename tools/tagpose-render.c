/* tagpose-render — renders synthetic camera frames of a tag array with known poses.
 *
 *   tagpose-render [OPTIONS] --out-dir DIR
 *
 * Writes DIR/frame-00000.png, ... and DIR/truth.csv (posesink's CSV format) with the pose of the
 * array in the camera for each frame. Poses: one (--pose), a list (--poses FILE), a staircase
 * along one axis (--staircase) or random ones (--random), the last two about --pose. Options
 * take millimetres and degrees; truth.csv is in the LUT's unit. Exits 2 on bad options or
 * input, 1 when rendering or writing fails. See docs/TOOLS.md.
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include <glib/gstdio.h>
#include <tagpose/tagpose.h>

/* The home pose: the array centred 13742.116 · 13.03 / 2448 mm in front of the h811 camera,
 * where its 2448 px span 13.03 mm of the array. */
#define HOME_Z_MM (13742.116 * 13.03 / 2448.0)

static char *opt_lut = NULL, *opt_camera = NULL, *opt_out_dir = NULL;
static char *opt_pose = NULL, *opt_poses = NULL, *opt_staircase = NULL;
static int opt_random = 0;
static gint64 opt_seed = 0;
static double opt_random_xy = 5.0, opt_random_z = 2.0, opt_random_rxy = 5.0,
    opt_random_rz = 20.0;
/* Rendering options; main() starts them at tp_render_params_init's defaults. */
static double opt_noise, opt_blur, opt_exposure, opt_white, opt_black, opt_background;
static int opt_supersample;
static double opt_fps = 10.0;
static gboolean opt_quiet = FALSE;

static GOptionEntry entries[] = {
  { "lut", 'l', 0, G_OPTION_ARG_FILENAME, &opt_lut,
    "Tag look-up table (default $TAGPOSE_DATA_DIR/h811.lut, else data/h811.lut)", "FILE" },
  { "camera", 'c', 0, G_OPTION_ARG_FILENAME, &opt_camera,
    "OpenCV calibration file (default $TAGPOSE_DATA_DIR/h811-camera.yml, else "
    "data/h811-camera.yml)", "FILE" },
  { "out-dir", 'o', 0, G_OPTION_ARG_FILENAME, &opt_out_dir,
    "Output directory for frame-NNNNN.png and truth.csv (required)", "DIR" },
  { "pose", 'p', 0, G_OPTION_ARG_STRING, &opt_pose,
    "Pose of the array in the camera, mm and degrees (R = Rz*Ry*Rx); the base of "
    "--staircase and --random (default 0,0,73.145,0,0,0)", "X,Y,Z,RX,RY,RZ" },
  { "poses", 0, 0, G_OPTION_ARG_FILENAME, &opt_poses,
    "Render the poses of a posesink CSV file (LUT units), one frame each", "FILE" },
  { "staircase", 0, 0, G_OPTION_ARG_STRING, &opt_staircase,
    "STEPS steps of STEP (mm or degrees) along AXIS (x y z rx ry rz) and back, IMAGES frames "
    "at each of the 2*STEPS+1 positions", "AXIS,STEP,STEPS,IMAGES" },
  { "random", 'n', 0, G_OPTION_ARG_INT, &opt_random,
    "Render N poses drawn uniformly within the --random-* ranges about --pose", "N" },
  { "random-xy", 0, 0, G_OPTION_ARG_DOUBLE, &opt_random_xy,
    "Half range of random x and y, mm (default 5)", "MM" },
  { "random-z", 0, 0, G_OPTION_ARG_DOUBLE, &opt_random_z,
    "Half range of random z, mm (default 2)", "MM" },
  { "random-rxy", 0, 0, G_OPTION_ARG_DOUBLE, &opt_random_rxy,
    "Half range of random rx and ry, degrees (default 5)", "DEG" },
  { "random-rz", 0, 0, G_OPTION_ARG_DOUBLE, &opt_random_rz,
    "Half range of random rz, degrees (default 20)", "DEG" },
  { "seed", 's', 0, G_OPTION_ARG_INT64, &opt_seed,
    "Seed of the random poses; frame i's noise uses SEED + i (default 0)", "SEED" },
  { "noise", 0, 0, G_OPTION_ARG_DOUBLE, &opt_noise,
    "Gaussian sensor noise, DN (default 0)", "DN" },
  { "blur", 0, 0, G_OPTION_ARG_DOUBLE, &opt_blur,
    "Gaussian defocus blur sigma, px (default 0.8)", "PX" },
  { "exposure", 0, 0, G_OPTION_ARG_DOUBLE, &opt_exposure,
    "Multiplies all levels before clipping (default 1)", "FACTOR" },
  { "white", 0, 0, G_OPTION_ARG_DOUBLE, &opt_white,
    "Level of white at exposure 1, DN (default 220)", "DN" },
  { "black", 0, 0, G_OPTION_ARG_DOUBLE, &opt_black,
    "Level of black at exposure 1, DN (default 25)", "DN" },
  { "background", 0, 0, G_OPTION_ARG_DOUBLE, &opt_background,
    "Level beyond the array's plate at exposure 1, DN (default 200)", "DN" },
  { "supersample", 0, 0, G_OPTION_ARG_INT, &opt_supersample,
    "Rays per axis in pixels where several surfaces meet (default 16)", "N" },
  { "fps", 0, 0, G_OPTION_ARG_DOUBLE, &opt_fps,
    "Frame rate for the timestamps in truth.csv (default 10)", "FPS" },
  { "quiet", 'q', 0, G_OPTION_ARG_NONE, &opt_quiet, "Print nothing on success", NULL },
  { NULL }
};

static const char *const axis_names[6] = { "x", "y", "z", "rx", "ry", "rz" };

/* Fails with an error naming @option. */
static gboolean
bad_option (GError **error, const char *option, const char *format, ...) G_GNUC_PRINTF (3, 4);

static gboolean
bad_option (GError **error, const char *option, const char *format, ...)
{
  va_list args;
  char *msg;
  va_start (args, format);
  msg = g_strdup_vprintf (format, args);
  va_end (args);
  g_set_error (error, TP_ERROR, TP_ERROR_INVALID_ARG, "%s: %s", option, msg);
  g_free (msg);
  return FALSE;
}

/* Splits @text at commas into exactly @n doubles. */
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

/* A default data file: $TAGPOSE_DATA_DIR/@name, else data/@name. */
static char *
default_data_file (const char *name)
{
  const char *dir = g_getenv ("TAGPOSE_DATA_DIR");
  return g_build_filename (dir != NULL && *dir != '\0' ? dir : "data", name, NULL);
}

/* x, y, z (LUT unit) and angles (degrees) to a pose. */
static void
pose_from_params (const double p[6], TpPose *out)
{
  tp_pose_from_xyz_euler_deg (p[0], p[1], p[2], p[3], p[4], p[5], out);
}

/* --pose and --staircase, parsed by check_options (mm and degrees). */
static double base_mm[6] = { 0.0, 0.0, HOME_Z_MM, 0.0, 0.0, 0.0 };
static int stair_axis = -1;
static double stair_step;
static gint64 stair_steps, stair_images;

static gboolean
parse_pose_option (GError **error)
{
  if (opt_pose != NULL && !parse_doubles (opt_pose, 6, base_mm))
    return bad_option (error, "--pose", "expected X,Y,Z,RX,RY,RZ (mm, degrees), got '%s'",
        opt_pose);
  return TRUE;
}

static gboolean
parse_staircase_option (GError **error)
{
  char **parts;
  char *end = NULL;
  gboolean ok;

  if (opt_staircase == NULL)
    return TRUE;
  parts = g_strsplit (opt_staircase, ",", -1);
  ok = g_strv_length (parts) == 4;
  for (int i = 0; ok && i < 6; i++)
    if (g_ascii_strcasecmp (g_strstrip (parts[0]), axis_names[i]) == 0)
      stair_axis = i;
  if (ok) {
    stair_step = g_ascii_strtod (g_strstrip (parts[1]), &end);
    ok = *parts[1] != '\0' && *end == '\0' && isfinite (stair_step)
        && g_ascii_string_to_signed (g_strstrip (parts[2]), 10, 0, 100000, &stair_steps, NULL)
        && g_ascii_string_to_signed (g_strstrip (parts[3]), 10, 1, 100000, &stair_images,
            NULL);
  }
  g_strfreev (parts);
  if (!ok)
    return bad_option (error, "--staircase",
        "expected AXIS,STEP,STEPS,IMAGES with STEPS >= 0 and IMAGES >= 1, got '%s'",
        opt_staircase);
  if (stair_axis < 0)
    return bad_option (error, "--staircase", "unknown axis in '%s' (x y z rx ry rz)",
        opt_staircase);
  return TRUE;
}

static gboolean
check_options (GError **error)
{
  int n_modes = (opt_poses != NULL) + (opt_staircase != NULL) + (opt_random != 0);

  if (opt_out_dir == NULL)
    return bad_option (error, "--out-dir", "is required");
  if (n_modes > 1)
    return bad_option (error, "--poses/--staircase/--random", "choose one of them");
  if (opt_poses != NULL && opt_pose != NULL)
    return bad_option (error, "--pose", "cannot be combined with --poses");
  if (opt_random < 0)
    return bad_option (error, "--random", "needs N >= 1 (got %d)", opt_random);
  if (!(opt_random_xy >= 0.0) || !(opt_random_z >= 0.0) || !(opt_random_rxy >= 0.0)
      || !(opt_random_rz >= 0.0))
    return bad_option (error, "--random-*", "ranges must be >= 0");
  if (!(opt_noise >= 0.0))
    return bad_option (error, "--noise", "must be >= 0 (got %g)", opt_noise);
  if (!(opt_blur >= 0.0))
    return bad_option (error, "--blur", "must be >= 0 (got %g)", opt_blur);
  if (!(opt_exposure >= 0.0))
    return bad_option (error, "--exposure", "must be >= 0 (got %g)", opt_exposure);
  if (opt_supersample < 1)
    return bad_option (error, "--supersample", "must be >= 1 (got %d)", opt_supersample);
  if (!(opt_fps > 0.0 && isfinite (opt_fps)))
    return bad_option (error, "--fps", "must be > 0 (got %g)", opt_fps);
  return parse_pose_option (error) && parse_staircase_option (error);
}

/* Appends the staircase of --staircase about @base (LUT unit, degrees) to @poses. */
static void
staircase_poses (const TpLut *lut, const double base[6], GArray *poses)
{
  double step = stair_axis < 3 ? stair_step / lut->unit_in_mm : stair_step;

  /* 0, 1, ..., STEPS, STEPS - 1, ..., 0 steps from the base. */
  for (gint64 k = 0; k <= 2 * stair_steps; k++) {
    double p[6];
    TpPose pose;
    memcpy (p, base, sizeof (p));
    p[stair_axis] += (k <= stair_steps ? k : 2 * stair_steps - k) * step;
    pose_from_params (p, &pose);
    for (gint64 i = 0; i < stair_images; i++)
      g_array_append_val (poses, pose);
  }
}

/* Appends --random poses about @base to @poses. */
static void
random_poses (const TpLut *lut, const double base[6], GArray *poses)
{
  guint32 seed[2] = { (guint32) opt_seed, (guint32) ((guint64) opt_seed >> 32) };
  GRand *rng = g_rand_new_with_seed_array (seed, 2);
  const double range[6] = {
    opt_random_xy / lut->unit_in_mm, opt_random_xy / lut->unit_in_mm,
    opt_random_z / lut->unit_in_mm, opt_random_rxy, opt_random_rxy, opt_random_rz,
  };

  for (int n = 0; n < opt_random; n++) {
    double p[6];
    TpPose pose;
    for (int i = 0; i < 6; i++)
      p[i] = base[i] + range[i] * g_rand_double_range (rng, -1.0, 1.0);
    pose_from_params (p, &pose);
    g_array_append_val (poses, pose);
  }
  g_rand_free (rng);
}

/* Appends the poses of a posesink CSV to @poses; rows without a pose are skipped. */
static gboolean
file_poses (GArray *poses, GError **error)
{
  GArray *rows = tp_pose_csv_load (opt_poses, error);
  guint skipped = 0;
  if (rows == NULL) {
    g_prefix_error (error, "--poses: ");
    return FALSE;
  }
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *row = &g_array_index (rows, TpPoseRow, i);
    if (row->valid)
      g_array_append_val (poses, row->pose);
    else
      skipped++;
  }
  g_array_unref (rows);
  if (skipped > 0 && !opt_quiet)
    g_printerr ("tagpose-render: %s: skipped %u rows without a pose\n", opt_poses, skipped);
  if (poses->len == 0)
    return bad_option (error, "--poses", "%s has no poses", opt_poses);
  return TRUE;
}

/* The poses to render, in the LUT unit. */
static GArray *
collect_poses (const TpLut *lut, GError **error)
{
  GArray *poses = g_array_new (FALSE, FALSE, sizeof (TpPose));
  double base[6];
  gboolean ok = TRUE;

  for (int i = 0; i < 6; i++)
    base[i] = i < 3 ? base_mm[i] / lut->unit_in_mm : base_mm[i];
  if (opt_poses != NULL) {
    ok = file_poses (poses, error);
  } else if (opt_staircase != NULL) {
    staircase_poses (lut, base, poses);
  } else if (opt_random > 0) {
    random_poses (lut, base, poses);
  } else {
    TpPose pose;
    pose_from_params (base, &pose);
    g_array_append_val (poses, pose);
  }
  if (!ok) {
    g_array_unref (poses);
    return NULL;
  }
  return poses;
}

/* Tags whose four corners project into the image area [-0.5, w - 0.5] × [-0.5, h - 0.5]. */
static int
count_visible_tags (const TpLut *lut, const TpCamera *cam, const TpPose *pose)
{
  int n = 0;
  for (guint i = 0; i < tp_lut_size (lut); i++) {
    double uv[8];
    gboolean inside = TRUE;
    tp_camera_project (cam, pose, &tp_lut_get (lut, i)->corners[0][0], 4, uv);
    for (int c = 0; c < 4; c++)
      inside &= uv[2 * c] >= -0.5 && uv[2 * c] <= cam->width - 0.5
          && uv[2 * c + 1] >= -0.5 && uv[2 * c + 1] <= cam->height - 0.5;
    n += inside;
  }
  return n;
}

static void
default_render_options (void)
{
  TpRenderParams p;
  tp_render_params_init (&p);
  opt_noise = p.noise_sigma;
  opt_blur = p.blur_sigma_px;
  opt_exposure = p.exposure;
  opt_white = p.white;
  opt_black = p.black;
  opt_background = p.background;
  opt_supersample = p.supersample;
}

static void
render_params (TpRenderParams *p)
{
  tp_render_params_init (p);
  p->blur_sigma_px = opt_blur;
  p->white = opt_white;
  p->black = opt_black;
  p->background = opt_background;
  p->supersample = opt_supersample;
  p->exposure = opt_exposure;
  p->noise_sigma = opt_noise;
}

/* Renders every pose into opt_out_dir and writes truth.csv. */
static gboolean
render_all (const TpLut *lut, const TpCamera *cam, GArray *poses, GError **error)
{
  TpRenderParams params;
  GString *csv = g_string_new (tp_pose_csv_header ());
  guint8 *img = g_malloc ((gsize) cam->width * cam->height);
  char *truth_path = g_build_filename (opt_out_dir, "truth.csv", NULL);
  gint64 start = g_get_monotonic_time ();
  gboolean ok = TRUE;

  g_string_append_c (csv, '\n');
  render_params (&params);
  for (guint i = 0; ok && i < poses->len; i++) {
    const TpPose *pose = &g_array_index (poses, TpPose, i);
    char name[32];
    char *path;
    TpPoseRow row = {
      .frame = i,
      .pts_ns = (gint64) llround (i * 1e9 / opt_fps),
      .tags_used = count_visible_tags (lut, cam, pose),
      .tags_rejected = 0,
      .valid = TRUE,
      .pose = *pose,
      .rms_px = 0.0,
    };

    params.seed = (guint64) opt_seed + i;
    g_snprintf (name, sizeof (name), "frame-%05u.png", i);
    path = g_build_filename (opt_out_dir, name, NULL);
    ok = tp_render (lut, cam, pose, &params, img, cam->width, error)
        && tp_write_png_gray8 (path, img, cam->width, cam->height, cam->width, error);
    g_free (path);
    tp_pose_row_to_csv (&row, csv);
  }
  ok = ok && g_file_set_contents (truth_path, csv->str, csv->len, error);
  if (ok && !opt_quiet)
    g_print ("tagpose-render: wrote %u frames of %dx%d px and truth.csv to %s (%.3f s per "
        "frame)\n", poses->len, cam->width, cam->height, opt_out_dir,
        (g_get_monotonic_time () - start) / 1e6 / poses->len);

  g_free (truth_path);
  g_free (img);
  g_string_free (csv, TRUE);
  return ok;
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionContext *ctx = g_option_context_new ("--out-dir DIR");
  TpLut *lut = NULL;
  TpCamera cam;
  GArray *poses = NULL;
  int status = 2;

  g_option_context_set_summary (ctx,
      "Renders synthetic frames of a tag array at known poses, with the ground truth in\n"
      "posesink's CSV format (DIR/truth.csv, lengths in the LUT's unit).");
  g_option_context_add_main_entries (ctx, entries, NULL);
  default_render_options ();
  if (!g_option_context_parse (ctx, &argc, &argv, &error) || !check_options (&error)
      || argc != 1) {
    g_printerr ("tagpose-render: %s\n", error ? error->message : "unexpected arguments");
    g_printerr ("Try 'tagpose-render --help'.\n");
    goto out;
  }
  if (opt_lut == NULL)
    opt_lut = default_data_file ("h811.lut");
  if (opt_camera == NULL)
    opt_camera = default_data_file ("h811-camera.yml");

  lut = tp_lut_load (opt_lut, &error);
  if (lut == NULL) {
    g_printerr ("tagpose-render: --lut: %s\n", error->message);
    goto out;
  }
  if (!tp_camera_load (opt_camera, &cam, &error)) {
    g_printerr ("tagpose-render: --camera: %s\n", error->message);
    goto out;
  }
  poses = collect_poses (lut, &error);
  if (poses == NULL) {
    g_printerr ("tagpose-render: %s\n", error->message);
    goto out;
  }
  if (g_mkdir_with_parents (opt_out_dir, 0755) != 0) {
    g_printerr ("tagpose-render: --out-dir: cannot create %s: %s\n", opt_out_dir,
        g_strerror (errno));
    goto out;
  }
  status = render_all (lut, &cam, poses, &error) ? 0 : 1;
  if (status != 0)
    g_printerr ("tagpose-render: %s\n", error->message);

out:
  g_clear_error (&error);
  if (poses != NULL)
    g_array_unref (poses);
  if (lut != NULL)
    tp_lut_free (lut);
  g_option_context_free (ctx);
  g_free (opt_lut);
  g_free (opt_camera);
  g_free (opt_out_dir);
  g_free (opt_pose);
  g_free (opt_poses);
  g_free (opt_staircase);
  return status;
}
