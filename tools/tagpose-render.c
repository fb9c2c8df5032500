/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-render — renders synthetic camera frames of a tag array with known poses.
 *
 *   tagpose-render [OPTIONS] --out-dir DIR
 *
 * Writes DIR/frame-00000.png, ... and DIR/truth.csv (posesink's CSV format) with the pose of the
 * array in the camera for each frame. Poses (lib/sim/tagpose/tp-trajectory.h): one (--pose), a list
 * (--poses FILE), a staircase (--staircase) or a sine (--sine) along one axis, or random ones
 * (--random), the last three about --pose. Options take millimetres and degrees; truth.csv is
 * in the LUT's unit. With --mechanism FILE (lib/sim/tagpose/tp-mechanism.h), a simulated
 * hexapod carries the array: the frames follow its real motion and DIR/mechanism.csv holds its
 * own reading (with its errors), DIR/platform-truth.csv its real pose (docs/WORKFLOW.md).
 * Exits 2 on bad options or input, 1 when rendering or writing fails. See docs/TOOLS.md.
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include <glib/gstdio.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>
#include <tagpose/tp-trajectory.h>
#include <tagpose/tp-mechanism.h>

#include "tagpose-tool.h"
#include "tagpose-tool-imaging.h"

/* The home pose: the array centred on the optical axis of the paper's camera at its home
 * distance (tp-h811.h), unrotated. */
#define HOME_Z_MM TP_H811_HOME_DISTANCE_MM

static char *opt_lut = NULL, *opt_camera = NULL, *opt_out_dir = NULL;
static char *opt_pose = NULL, *opt_poses = NULL, *opt_staircase = NULL, *opt_sine = NULL;
static char *opt_mechanism = NULL;
static int opt_random = 0;
static gint64 opt_seed = 0;
static double opt_random_xy = 5.0, opt_random_z = 2.0, opt_random_rxy = 5.0,
    opt_random_rz = 20.0;
/* Rendering options; main() starts them at tp_render_params_init's defaults. */
static double opt_noise, opt_blur, opt_exposure, opt_white, opt_black, opt_background;
static TpToolImaging opt_imaging;
static int opt_supersample, opt_blur_cells;
static double opt_fps = NAN;   /* NaN: not given (10, or the mechanism model's) */
static gboolean opt_quiet = FALSE;

static GOptionEntry entries[] = {
  { "lut", 'l', 0, G_OPTION_ARG_FILENAME, &opt_lut,
    "Tag look-up table (default $TAGPOSE_DATA_DIR/h811.lut, else " TP_TOOL_DATA_DIR "/h811.lut)", "FILE" },
  { "camera", 'c', 0, G_OPTION_ARG_FILENAME, &opt_camera,
    "OpenCV calibration file (default $TAGPOSE_DATA_DIR/h811-camera.yml, else "
    TP_TOOL_DATA_DIR "/h811-camera.yml)", "FILE" },
  { "out-dir", 'o', 0, G_OPTION_ARG_FILENAME, &opt_out_dir,
    "Output directory for frame-NNNNN.png and truth.csv (required)", "DIR" },
  { "pose", 'p', 0, G_OPTION_ARG_STRING, &opt_pose,
    "Pose of the array in the camera, mm and degrees (R = Rz*Ry*Rx); the base of "
    "--staircase, --sine and --random (default 0,0," G_STRINGIFY (TP_H811_HOME_DISTANCE_MM)
    ",0,0,0)", "X,Y,Z,RX,RY,RZ" },
  { "poses", 0, 0, G_OPTION_ARG_FILENAME, &opt_poses,
    "Render the poses of a posesink CSV file (LUT units), one frame each", "FILE" },
  { "staircase", 0, 0, G_OPTION_ARG_STRING, &opt_staircase,
    "STEPS steps of STEP (mm or degrees) along AXIS (x y z rx ry rz) and back, IMAGES frames "
    "at each of the 2*STEPS+1 positions", "AXIS,STEP,STEPS,IMAGES" },
  { "sine", 0, 0, G_OPTION_ARG_STRING, &opt_sine,
    "One period of PERIOD frames of a sine of AMPLITUDE (mm or degrees) along AXIS",
    "AXIS,AMPLITUDE,PERIOD" },
  { "mechanism", 'm', 0, G_OPTION_ARG_FILENAME, &opt_mechanism,
    "A simulated mechanism carries the array (model file: docs/WORKFLOW.md); also writes "
    "mechanism.csv (its reading) and platform-truth.csv", "FILE" },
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
  { "blur-cells", 0, 0, G_OPTION_ARG_INT, &opt_blur_cells,
    "Blur N x N cells per pixel before the pixels sum them, as optics do (1 = blur the pixels, "
    "default; up to 4)", "N" },
  { "fps", 0, 0, G_OPTION_ARG_DOUBLE, &opt_fps,
    "Frame rate for the timestamps in truth.csv (default 10, or the mechanism model's fps)",
    "FPS" },
  { "quiet", 'q', 0, G_OPTION_ARG_NONE, &opt_quiet, "Print nothing on success", NULL },
  { NULL }
};

static gboolean
check_options (GError **error)
{
  int n_modes = (opt_poses != NULL) + (opt_staircase != NULL) + (opt_sine != NULL)
      + (opt_random != 0) + (opt_mechanism != NULL);

  if (opt_out_dir == NULL)
    return tp_tool_bad_option (error, "--out-dir", "is required");
  if (n_modes > 1)
    return tp_tool_bad_option (error, "--poses/--staircase/--sine/--random/--mechanism",
        "choose one of them");
  if (opt_mechanism != NULL && opt_pose != NULL)
    return tp_tool_bad_option (error, "--pose", "cannot be combined with --mechanism (the "
        "model gives the poses)");
  if (opt_poses != NULL && opt_pose != NULL)
    return tp_tool_bad_option (error, "--pose", "cannot be combined with --poses");
  if (opt_random < 0)
    return tp_tool_bad_option (error, "--random", "needs N >= 1 (got %d)", opt_random);
  if (!(opt_random_xy >= 0.0) || !(opt_random_z >= 0.0) || !(opt_random_rxy >= 0.0)
      || !(opt_random_rz >= 0.0))
    return tp_tool_bad_option (error, "--random-*", "ranges must be >= 0");
  if (!(opt_noise >= 0.0))
    return tp_tool_bad_option (error, "--noise", "must be >= 0 (got %g)", opt_noise);
  if (!(opt_blur >= 0.0))
    return tp_tool_bad_option (error, "--blur", "must be >= 0 (got %g)", opt_blur);
  if (!(opt_exposure >= 0.0))
    return tp_tool_bad_option (error, "--exposure", "must be >= 0 (got %g)", opt_exposure);
  if (!tp_tool_imaging_check (&opt_imaging, 0.0, 10.0, error))
    return FALSE;
  if (opt_supersample < 1)
    return tp_tool_bad_option (error, "--supersample", "must be >= 1 (got %d)", opt_supersample);
  if (opt_blur_cells < 1 || opt_blur_cells > TP_RENDER_MAX_BLUR_CELLS)
    return tp_tool_bad_option (error, "--blur-cells", "must be 1 .. %d (got %d)",
        TP_RENDER_MAX_BLUR_CELLS, opt_blur_cells);
  if (!isnan (opt_fps) && !(opt_fps > 0.0 && isfinite (opt_fps)))
    return tp_tool_bad_option (error, "--fps", "must be > 0 (got %g)", opt_fps);
  return TRUE;
}

/* The trajectory of the options (or of @mechanism), in the LUT unit; errors name the option. */
static TpTrajectory *
make_trajectory (const TpLut *lut, const TpMechanism *mechanism, GError **error)
{
  double base[TP_N_AXES] = { 0.0, 0.0, HOME_Z_MM / lut->unit_in_mm, 0.0, 0.0, 0.0 };
  TpTrajectory *t = NULL;
  const char *option = "--pose";
  guint skipped = 0;

  if (opt_pose != NULL && !tp_pose_params_parse (opt_pose, lut->unit_in_mm, base, error)) {
    g_prefix_error (error, "--pose: ");
    return NULL;
  }
  if (mechanism != NULL) {
    /* The array in the camera at every frame of the model's real motion, in the LUT unit. */
    guint n = tp_mechanism_get_n_frames (mechanism);
    TpPose *poses = g_new (TpPose, n);
    option = "--mechanism";
    for (guint i = 0; i < n; i++) {
      tp_mechanism_array_in_camera (mechanism, i / opt_fps, &poses[i]);
      for (int k = 0; k < 3; k++)
        poses[i].t[k] /= lut->unit_in_mm;
    }
    t = tp_trajectory_new (poses, n, 1, error);
    g_free (poses);
  } else if (opt_poses != NULL) {
    option = "--poses";
    t = tp_trajectory_load (opt_poses, &skipped, error);
    if (t != NULL && skipped > 0 && !opt_quiet)
      g_printerr ("tagpose-render: %s: skipped %u rows without a pose\n", opt_poses, skipped);
  } else if (opt_staircase != NULL) {
    option = "--staircase";
    t = tp_trajectory_parse_staircase (opt_staircase, base, lut->unit_in_mm, error);
  } else if (opt_sine != NULL) {
    option = "--sine";
    t = tp_trajectory_parse_sine (opt_sine, base, lut->unit_in_mm, error);
  } else if (opt_random > 0) {
    const double mm = lut->unit_in_mm;
    const double range[TP_N_AXES] = {
      opt_random_xy / mm, opt_random_xy / mm, opt_random_z / mm,
      opt_random_rxy, opt_random_rxy, opt_random_rz,
    };
    option = "--random";
    t = tp_trajectory_new_random (base, range, (guint) opt_random, opt_seed, error);
  } else {
    t = tp_trajectory_new_static (base, error);
  }
  if (t == NULL)
    g_prefix_error (error, "%s: ", option);
  return t;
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
  opt_blur_cells = p.blur_cells;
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
  p->blur_cells = opt_blur_cells;
  p->exposure = opt_exposure;
  p->noise_sigma = opt_noise;
  tp_tool_imaging_apply (&opt_imaging, p);
}

/* Writes the mechanism's reading and its real pose at every frame into opt_out_dir. */
static gboolean
write_mechanism (const TpMechanism *m, GError **error)
{
  char *reading = g_build_filename (opt_out_dir, "mechanism.csv", NULL);
  char *real = g_build_filename (opt_out_dir, "platform-truth.csv", NULL);
  GArray *rows = tp_mechanism_readings (m), *truth = tp_mechanism_truth (m);
  gboolean ok = tp_mechanism_write_csv (rows, tp_mechanism_extra_name (m), reading, error)
      && tp_mechanism_write_csv (truth, tp_mechanism_extra_name (m), real, error);

  if (ok && !opt_quiet)
    g_print ("tagpose-render: wrote the mechanism's %u readings to %s, its real pose to %s\n",
        rows->len, reading, real);
  g_array_unref (rows);
  g_array_unref (truth);
  g_free (reading);
  g_free (real);
  return ok;
}

/* Renders every pose into opt_out_dir and writes truth.csv. */
static gboolean
render_all (const TpLut *lut, const TpCamera *cam, const TpTrajectory *trajectory,
    GError **error)
{
  TpRenderParams params;
  GString *csv = g_string_new (tp_pose_csv_header ());
  guint8 *img = g_malloc ((gsize) cam->width * cam->height);
  char *truth_path = g_build_filename (opt_out_dir, "truth.csv", NULL);
  guint n_frames = (guint) tp_trajectory_get_length (trajectory);
  gint64 start = g_get_monotonic_time ();
  gboolean ok = TRUE;

  g_string_append_c (csv, '\n');
  render_params (&params);
  for (guint i = 0; ok && i < n_frames; i++) {
    char name[32];
    char *path;
    TpPoseRow row;

    tp_trajectory_truth_row (trajectory, i, (gint64) llround (i * 1e9 / opt_fps), lut, cam,
        &row);
    params.seed = (guint64) opt_seed + i;
    g_snprintf (name, sizeof (name), "frame-%05u.png", i);
    path = g_build_filename (opt_out_dir, name, NULL);
    ok = tp_render (lut, cam, &row.pose, &params, img, cam->width, error)
        && tp_write_png_gray8 (path, img, cam->width, cam->height, cam->width, error);
    g_free (path);
    tp_pose_row_to_csv (&row, csv);
  }
  ok = ok && g_file_set_contents (truth_path, csv->str, csv->len, error);
  if (ok && !opt_quiet)
    g_print ("tagpose-render: wrote %u frames of %dx%d px and truth.csv to %s (%.3f s per "
        "frame)\n", n_frames, cam->width, cam->height, opt_out_dir,
        (g_get_monotonic_time () - start) / 1e6 / n_frames);

  g_free (truth_path);
  g_free (img);
  g_string_free (csv, TRUE);
  return ok;
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionEntry *imaging_entries;
  GOptionContext *ctx = g_option_context_new ("--out-dir DIR");
  TpLut *lut = NULL;
  TpCamera cam;
  TpTrajectory *trajectory = NULL;
  TpMechanism *mechanism = NULL;
  int status = 2;

  g_option_context_set_summary (ctx,
      "Renders synthetic frames of a tag array at known poses, with the ground truth in\n"
      "posesink's CSV format (DIR/truth.csv, lengths in the LUT's unit).");
  g_option_context_add_main_entries (ctx, entries, NULL);
  imaging_entries = tp_tool_imaging_entries (&opt_imaging, "Encoding exponent, out = 255*(linear/255)^GAMMA (default 1; many cameras 0.45)");
  g_option_context_add_main_entries (ctx, imaging_entries, NULL);
  default_render_options ();
  if (!g_option_context_parse (ctx, &argc, &argv, &error) || !check_options (&error)
      || argc != 1) {
    g_printerr ("tagpose-render: %s\n", error ? error->message : "unexpected arguments");
    g_printerr ("Try 'tagpose-render --help'.\n");
    goto out;
  }
  if (opt_lut == NULL)
    opt_lut = tp_tool_data_file ("h811.lut");
  if (opt_camera == NULL)
    opt_camera = tp_tool_data_file ("h811-camera.yml");

  lut = tp_lut_load (opt_lut, &error);
  if (lut == NULL) {
    g_printerr ("tagpose-render: --lut: %s\n", error->message);
    goto out;
  }
  if (!tp_camera_load (opt_camera, &cam, &error)) {
    g_printerr ("tagpose-render: --camera: %s\n", error->message);
    goto out;
  }
  if (opt_mechanism != NULL) {
    mechanism = tp_mechanism_load (opt_mechanism, &error);
    if (mechanism == NULL) {
      g_printerr ("tagpose-render: --mechanism: %s\n", error->message);
      goto out;
    }
    if (isnan (opt_fps))
      opt_fps = tp_mechanism_get_fps (mechanism);
    else if (opt_fps != tp_mechanism_get_fps (mechanism)) {
      g_printerr ("tagpose-render: --fps: %g differs from the mechanism model's fps %g; set it "
          "there\n", opt_fps, tp_mechanism_get_fps (mechanism));
      goto out;
    }
  }
  if (isnan (opt_fps))
    opt_fps = 10.0;
  trajectory = make_trajectory (lut, mechanism, &error);
  if (trajectory == NULL) {
    g_printerr ("tagpose-render: %s\n", error->message);
    goto out;
  }
  if (g_mkdir_with_parents (opt_out_dir, 0755) != 0) {
    g_printerr ("tagpose-render: --out-dir: cannot create %s: %s\n", opt_out_dir,
        g_strerror (errno));
    goto out;
  }
  status = render_all (lut, &cam, trajectory, &error)
      && (mechanism == NULL || write_mechanism (mechanism, &error)) ? 0 : 1;
  if (status != 0)
    g_printerr ("tagpose-render: %s\n", error->message);

out:
  g_clear_error (&error);
  tp_trajectory_free (trajectory);
  tp_mechanism_free (mechanism);
  if (lut != NULL)
    tp_lut_free (lut);
  g_option_context_free (ctx);
  g_free (imaging_entries);
  g_free (opt_lut);
  g_free (opt_camera);
  g_free (opt_out_dir);
  g_free (opt_pose);
  g_free (opt_poses);
  g_free (opt_staircase);
  g_free (opt_sine);
  g_free (opt_mechanism);
  return status;
}
