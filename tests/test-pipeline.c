/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-pipeline.c — the four elements end to end on image files.
 *
 * Frames of the paper's H-811 array are rendered through the paper's camera (2448×2048) at random
 * poses (x, y ±5 mm, z ±2 mm about home, rx, ry ±5°, rz ±20°), with sensor noise, and written as
 * PNG. Each solver in both modes then runs
 *   multifilesrc ! pngdec ! apriltagdetect quad-decimate=2 ! pnp ! madfuse ! posesink
 * and the poses are scored against the ground truth, per axis, with each solver's limits below
 * (about 3x the worst error measured on these frames; tagpose-score checks them too). A pad
 * probe checks that no tag cut by the image border reaches a pose. Failures are cmocka
 * failures.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <unistd.h>
#include <gst/gst.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>
#include <tagpose-meta.h>

#include "tp-test-util.h"

#define N_FRAMES 5
#define BORDER_PX 4.0   /* apriltagdetect's default border-px */

typedef struct {
  char *dir;
  char *lut_path, *camera_path, *truth_path;
  TpLut *lut;
  TpCamera cam;
  TpPose truth[N_FRAMES];
} Fixture;

static Fixture fx;

/* Fails the test with @error's message when @ok is FALSE. */
#define assert_ok(ok, error) do { \
    if (!(ok)) \
      fail_msg ("%s: %s", #ok, (error) ? (error)->message : "no error set"); \
  } while (0)

static int
setup_frames (void **state)
{
  GError *error = NULL;
  fx.dir = tp_test_tmpdir ();
  fx.lut_path = tp_test_data_path ("h811.lut");
  fx.camera_path = tp_test_data_path ("h811-camera.yml");
  fx.lut = tp_lut_load (fx.lut_path, &error);
  assert_ok (fx.lut != NULL, error);
  assert_ok (tp_camera_load (fx.camera_path, &fx.cam, &error), error);

  TpRenderParams rp;
  tp_render_params_init (&rp);
  rp.noise_sigma = 2.0;
  GRand *rng = g_rand_new_with_seed (20220303);
  const double home_z = TP_H811_HOME_DISTANCE_MM;
  guint8 *img = g_malloc ((gsize) fx.cam.width * fx.cam.height);
  GString *csv = g_string_new (tp_pose_csv_header ());
  g_string_append_c (csv, '\n');
  for (int i = 0; i < N_FRAMES; i++) {
    tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -5, 5), g_rand_double_range (rng, -5, 5),
        home_z + g_rand_double_range (rng, -2, 2), g_rand_double_range (rng, -5, 5),
        g_rand_double_range (rng, -5, 5), g_rand_double_range (rng, -20, 20), &fx.truth[i]);
    rp.seed = 1000 + i;
    assert_ok (tp_render (fx.lut, &fx.cam, &fx.truth[i], &rp, img, fx.cam.width, &error), error);
    char name[32];
    g_snprintf (name, sizeof name, "frame-%05d.png", i);
    char *path = g_build_filename (fx.dir, name, NULL);
    assert_ok (tp_write_png_gray8 (path, img, fx.cam.width, fx.cam.height, fx.cam.width, &error),
        error);
    g_free (path);
    TpPoseRow row = { .frame = i, .pts_ns = (gint64) i * 100000000, .tags_used = 0,
      .valid = TRUE, .pose = fx.truth[i], .rms_px = 0 };
    tp_pose_row_to_csv (&row, csv);
  }
  fx.truth_path = g_build_filename (fx.dir, "truth.csv", NULL);
  assert_ok (g_file_set_contents (fx.truth_path, csv->str, -1, &error), error);
  g_string_free (csv, TRUE);
  g_free (img);
  g_rand_free (rng);
  return 0;
}

static int
teardown_frames (void **state)
{
  tp_test_rmtree (fx.dir);
  g_free (fx.dir);
  g_free (fx.lut_path);
  g_free (fx.camera_path);
  g_free (fx.truth_path);
  tp_lut_free (fx.lut);
  return 0;
}

/* TRUE when all four corners of @tag project at least @margin px inside the image. */
static gboolean
tag_fully_inside (const TpLutTag *tag, const TpPose *pose, double margin)
{
  double uv[8];
  tp_camera_project (&fx.cam, pose, &tag->corners[0][0], 4, uv);
  for (int k = 0; k < 4; k++) {
    double u = uv[2 * k], v = uv[2 * k + 1];
    if (!(u >= margin - 0.5 && v >= margin - 0.5 && u <= fx.cam.width - 0.5 - margin
            && v <= fx.cam.height - 0.5 - margin))
      return FALSE;
  }
  return TRUE;
}

typedef struct {
  int frame;
  int n_checked;
  int n_cut;
} ProbeData;

/* Checks each per-tag pose of a frame against the truth: its tag must be whole in the image. */
static GstPadProbeReturn
check_tags_probe (GstPad *pad, GstPadProbeInfo *info, gpointer user_data)
{
  ProbeData *pd = user_data;
  GstBuffer *buf = GST_PAD_PROBE_INFO_BUFFER (info);
  TagposeDetectionMeta *dm = gst_buffer_get_tagpose_detection_meta (buf);
  if (dm != NULL && pd->frame < N_FRAMES) {
    for (guint i = 0; i < dm->n_tags; i++) {
      const TpLutTag *tag = tp_lut_find (fx.lut, dm->tags[i].id);
      pd->n_checked++;
      if (tag == NULL || !tag_fully_inside (tag, &fx.truth[pd->frame], 0.0))
        pd->n_cut++;
    }
  }
  pd->frame++;
  return GST_PAD_PROBE_OK;
}

/* Limits on the worst |error| over the frames of one solver and mode: x, y, z in µm, rx, ry, rz
 * in degrees (differences of the Euler angles R = Rz·Ry·Rx, as tagpose-score reports them). */
typedef struct {
  const char *solver, *mode;
  double max[6];
} Limits;

static const char *const axis_names[6] = { "x", "y", "z", "rx", "ry", "rz" };
static const char *const axis_units[6] = { "um", "um", "um", "deg", "deg", "deg" };

/* In a child before exec: a pending alarm survives exec and kills a hung tool. */
static void
hang_guard (gpointer data)
{
  alarm (TP_TEST_HANG_GUARD_S);
}

/* Worst |error| per axis of the poses in @csv against the truth; fails on a frame without a
 * pose. */
static void
worst_errors (const char *csv, double worst[6])
{
  GError *error = NULL;
  GArray *rows = tp_pose_csv_load (csv, &error);
  assert_ok (rows != NULL, error);
  gboolean seen[N_FRAMES] = { FALSE };
  assert_int_equal (rows->len, N_FRAMES);
  for (int k = 0; k < 6; k++)
    worst[k] = 0.0;
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *m = &g_array_index (rows, TpPoseRow, i);
    double mt[3], me[3], tt[3], te[3];
    if (m->frame >= N_FRAMES || seen[m->frame])
      fail_msg ("row %u: frame %" G_GUINT64_FORMAT " unexpected or repeated", i, m->frame);
    seen[m->frame] = TRUE;
    if (!m->valid)
      fail_msg ("frame %" G_GUINT64_FORMAT " has no pose", m->frame);
    tp_pose_to_xyz_euler_deg (&m->pose, mt, me);
    tp_pose_to_xyz_euler_deg (&fx.truth[m->frame], tt, te);
    for (int k = 0; k < 3; k++) {
      worst[k] = MAX (worst[k], fabs (mt[k] - tt[k]) * 1000.0);
      worst[3 + k] = MAX (worst[3 + k], fabs (remainder (me[k] - te[k], 360.0)));
    }
  }
  g_array_unref (rows);
}

/* Prints @prefix and @st with cmocka's print_message. */
static void
print_stats (const char *prefix, const GstStructure *st)
{
  gchar *text = gst_structure_to_string (st);
  print_message ("%s%s\n", prefix, text);
  g_free (text);
}

/* What a pipeline run left: the warnings on the bus (their messages), and the stats of the
 * element named "pnp" at EOS. */
typedef struct {
  GPtrArray *warnings;   /* gchar * */
  GstStructure *stats;   /* pnp's "tagpose-pnp-stats" element message */
} RunResult;

static void
run_result_clear (RunResult *r)
{
  g_ptr_array_unref (r->warnings);
  if (r->stats)
    gst_structure_free (r->stats);
}

static guint64
stats_count (const GstStructure *st, const char *field)
{
  guint64 v = G_MAXUINT64;
  if (st == NULL || !gst_structure_get_uint64 (st, field, &v))
    fail_msg ("pnp stats lack %s", field);
  return v;
}

/* Runs the pipeline @desc to EOS, with @probe (may be NULL) on the src pad of the element
 * named "det"; fails the test on an error or a hang. */
static void
run_pipeline (const char *desc, GstPadProbeCallback probe, gpointer probe_data, RunResult *res)
{
  GError *error = NULL;
  GstElement *pipe = gst_parse_launch (desc, &error);
  assert_ok (pipe != NULL && error == NULL, error);

  res->warnings = g_ptr_array_new_with_free_func (g_free);
  res->stats = NULL;
  if (probe != NULL) {
    GstElement *det = gst_bin_get_by_name (GST_BIN (pipe), "det");
    GstPad *pad = gst_element_get_static_pad (det, "src");
    gst_pad_add_probe (pad, GST_PAD_PROBE_TYPE_BUFFER, probe, probe_data, NULL);
    gst_object_unref (pad);
    gst_object_unref (det);
  }

  assert_int_not_equal (gst_element_set_state (pipe, GST_STATE_PLAYING), GST_STATE_CHANGE_FAILURE);
  GstBus *bus = gst_element_get_bus (pipe);
  GstMessage *msg;
  for (;;) {
    msg = gst_bus_timed_pop_filtered (bus, TP_TEST_HANG_GUARD_S * GST_SECOND,
        GST_MESSAGE_EOS | GST_MESSAGE_ERROR | GST_MESSAGE_WARNING | GST_MESSAGE_ELEMENT);
    if (msg == NULL || GST_MESSAGE_TYPE (msg) == GST_MESSAGE_EOS)
      break;
    if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR) {
      gst_message_parse_error (msg, &error, NULL);
      break;
    }
    if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_WARNING) {
      GError *w = NULL;
      gst_message_parse_warning (msg, &w, NULL);
      g_ptr_array_add (res->warnings, g_strdup (w->message));
      g_error_free (w);
    } else if (gst_message_has_name (msg, "tagpose-pnp-stats") && res->stats == NULL) {
      res->stats = gst_structure_copy (gst_message_get_structure (msg));
    }
    gst_message_unref (msg);
  }
  /* Stopped before any failure, so that the next test does not run beside it. */
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (pipe);
  gst_object_unref (bus);
  if (msg == NULL)
    fail_msg ("pipeline hung: no EOS in %d s", TP_TEST_HANG_GUARD_S);
  gst_message_unref (msg);
  if (error != NULL)
    fail_msg ("pipeline error: %s", error->message);
  if (res->stats == NULL)
    fail_msg ("pnp posted no stats at EOS");
}

/* Runs the pipeline for one solver and mode and scores it against @lim, in the test and with
 * tagpose-score. */
static void
run_and_score (const Limits *lim)
{
  GError *error = NULL;
  char *csv = g_strdup_printf ("%s/poses-%s-%s.csv", fx.dir, lim->mode, lim->solver);
  char *desc = g_strdup_printf ("multifilesrc location=\"%s/frame-%%05d.png\" index=0 stop-index=%d "
      "caps=image/png,framerate=10/1 ! pngdec ! video/x-raw,format=GRAY8 "
      "! apriltagdetect name=det quad-decimate=2 nthreads=2 "
      "! pnp tag-lut=\"%s\" camera=\"%s\" solver=%s mode=%s ! madfuse "
      "! posesink location=\"%s\"",
      fx.dir, N_FRAMES - 1, fx.lut_path, fx.camera_path, lim->solver, lim->mode, csv);
  ProbeData pd = { 0 };
  RunResult res;

  run_pipeline (desc, check_tags_probe, &pd, &res);
  /* Every solve on these frames is valid (the check refuses none), nothing is unknown. */
  print_stats ("pnp stats: ", res.stats);
  assert_true (stats_count (res.stats, "solves") >= N_FRAMES);
  assert_true (stats_count (res.stats, "valid") == stats_count (res.stats, "solves"));
  assert_true (stats_count (res.stats, "family-mismatches") == 0);
  assert_true (stats_count (res.stats, "unknown-detections") == 0);
  assert_int_equal (res.warnings->len, 0);
  run_result_clear (&res);

  /* No tag cut by the border may reach pnp. */
  assert_int_equal (pd.frame, N_FRAMES);
  assert_true (pd.n_checked >= 4 * N_FRAMES);
  assert_int_equal (pd.n_cut, 0);

  /* tagpose-score: its report, and its verdict on the limits (it has one for x and y, one for
   * rx and ry). */
  const char *tools = g_getenv ("TAGPOSE_TOOLS_DIR");
  char *score = g_build_filename (tools ? tools : "tools", "tagpose-score", NULL);
  char *argv[] = { score,
    g_strdup_printf ("--max-xy-um=%.17g", MAX (lim->max[0], lim->max[1])),
    g_strdup_printf ("--max-z-um=%.17g", lim->max[2]),
    g_strdup_printf ("--max-rxy-deg=%.17g", MAX (lim->max[3], lim->max[4])),
    g_strdup_printf ("--max-rz-deg=%.17g", lim->max[5]),
    csv, fx.truth_path, NULL };
  char *out = NULL, *err = NULL;
  int status = -1;
  assert_ok (g_spawn_sync (NULL, argv, NULL, G_SPAWN_DEFAULT, hang_guard, NULL, &out, &err,
          &status, &error), error);
  print_message ("solver=%s mode=%s\n%s%s", lim->solver, lim->mode, out, err);

  /* Each axis against its own limit. */
  double worst[6];
  worst_errors (csv, worst);
  print_message ("worst |error| over %d frames: x %.4g y %.4g z %.4g um, rx %.4g ry %.4g "
      "rz %.4g deg\n", N_FRAMES, worst[0], worst[1], worst[2], worst[3], worst[4], worst[5]);
  for (int k = 0; k < 6; k++)
    if (!(worst[k] <= lim->max[k]))
      fail_msg ("solver=%s mode=%s: worst |error| in %s %.4g %s exceeds the limit %g %s",
          lim->solver, lim->mode, axis_names[k], worst[k], axis_units[k], lim->max[k],
          axis_units[k]);
  if (!g_spawn_check_wait_status (status, &error))
    fail_msg ("tagpose-score: %s", error->message);
  g_free (out);
  g_free (err);
  for (int i = 1; i <= 4; i++)
    g_free (argv[i]);
  g_free (score);
  g_free (desc);
  g_free (csv);
}

/* The limits, per solver and mode: about 3x the worst error each showed on these frames
 * (seeded: the same on every run), rounded up to two digits. The worst errors measured, x y z
 * in um, rx ry rz in degrees, were
 *   joint   apriltag, sqpnp, iterative   0.00924 0.00455 0.129 0.00148 0.00118 5.5e-05
 *           epnp                         0.00538 0.0037 0.147 0.00136 0.00158 0.000115
 *           ippe, ippe-square            0.014 0.00593 0.251 0.00178 0.00199 4.42e-05
 *   per-tag apriltag                     0.0745 0.037 2.24 0.0186 0.0195 0.00037
 *           sqpnp, iterative             0.0208 0.0143 0.481 0.00554 0.00827 0.000159
 *           epnp                         0.11 0.107 1.82 0.021 0.0224 0.000421
 *           ippe, ippe-square            0.0168 0.0378 0.648 0.004 0.00548 0.00028
 * Joint solves use all corners of all tags in one solve; per-tag solves are fused by madfuse.
 *                                 x um    y um    z um   rx deg   ry deg   rz deg */
static const Limits limits[] = {
  { "apriltag", "joint",       { 0.028, 0.014, 0.39, 0.0045, 0.0036, 0.00017 } },
  { "sqpnp", "joint",          { 0.028, 0.014, 0.39, 0.0045, 0.0036, 0.00017 } },
  { "iterative", "joint",      { 0.028, 0.014, 0.39, 0.0045, 0.0036, 0.00017 } },
  { "epnp", "joint",           { 0.017, 0.012, 0.44, 0.0041, 0.0048, 0.00035 } },
  { "ippe", "joint",           { 0.043, 0.018, 0.76, 0.0054, 0.006, 0.00014 } },
  { "ippe-square", "joint",    { 0.043, 0.018, 0.76, 0.0054, 0.006, 0.00014 } },
  { "apriltag", "per-tag",     { 0.23, 0.12, 6.8, 0.056, 0.059, 0.0012  } },
  { "sqpnp", "per-tag",        { 0.063, 0.044, 1.5, 0.017, 0.025, 0.00048 } },
  { "iterative", "per-tag",    { 0.063, 0.044, 1.5, 0.017, 0.025, 0.00048 } },
  { "epnp", "per-tag",         { 0.34, 0.33, 5.5, 0.064, 0.068, 0.0013  } },
  { "ippe", "per-tag",         { 0.051, 0.12, 2, 0.012, 0.017, 0.00085 } },
  { "ippe-square", "per-tag",  { 0.051, 0.12, 2, 0.012, 0.017, 0.00085 } },
};

static const Limits *
find_limits (const char *solver, const char *mode)
{
  for (guint i = 0; i < G_N_ELEMENTS (limits); i++)
    if (strcmp (limits[i].solver, solver) == 0 && strcmp (limits[i].mode, mode) == 0)
      return &limits[i];
  fail_msg ("no limits for solver=%s mode=%s", solver, mode);
  return NULL;
}

#define PIPELINE_TEST(name, solver, mode) \
  static void name (void **state) { run_and_score (find_limits (solver, mode)); }

PIPELINE_TEST (test_joint_apriltag, "apriltag", "joint")
PIPELINE_TEST (test_joint_sqpnp, "sqpnp", "joint")
PIPELINE_TEST (test_joint_epnp, "epnp", "joint")
PIPELINE_TEST (test_joint_ippe, "ippe", "joint")
PIPELINE_TEST (test_joint_ippe_square, "ippe-square", "joint")
PIPELINE_TEST (test_joint_iterative, "iterative", "joint")
PIPELINE_TEST (test_per_tag_apriltag, "apriltag", "per-tag")
PIPELINE_TEST (test_per_tag_sqpnp, "sqpnp", "per-tag")
PIPELINE_TEST (test_per_tag_epnp, "epnp", "per-tag")
PIPELINE_TEST (test_per_tag_ippe, "ippe", "per-tag")
PIPELINE_TEST (test_per_tag_ippe_square, "ippe-square", "per-tag")
PIPELINE_TEST (test_per_tag_iterative, "iterative", "per-tag")

/* Renders one frame at @pose into its own directory under the fixture's; returns the frame's
 * location pattern (g_free). */
static char *
render_one (const char *name, const TpPose *pose)
{
  GError *error = NULL;
  TpRenderParams rp;
  char *dir = g_build_filename (fx.dir, name, NULL);
  char *path = g_build_filename (dir, "frame-00000.png", NULL);
  guint8 *img = g_malloc ((gsize) fx.cam.width * fx.cam.height);

  assert_int_equal (g_mkdir_with_parents (dir, 0700), 0);
  tp_render_params_init (&rp);
  rp.noise_sigma = 2.0;
  rp.seed = 77;
  assert_ok (tp_render (fx.lut, &fx.cam, pose, &rp, img, fx.cam.width, &error), error);
  assert_ok (tp_write_png_gray8 (path, img, fx.cam.width, fx.cam.height, fx.cam.width, &error),
      error);
  g_free (img);
  g_free (path);
  path = g_build_filename (dir, "frame-%05d.png", NULL);
  g_free (dir);
  return path;
}

/* The one pose row of @csv. */
static TpPoseRow
one_row (const char *csv)
{
  GError *error = NULL;
  GArray *rows = tp_pose_csv_load (csv, &error);
  TpPoseRow row;

  assert_ok (rows != NULL, error);
  assert_int_equal (rows->len, 1);
  row = g_array_index (rows, TpPoseRow, 0);
  g_array_unref (rows);
  return row;
}

/* Issue 10.6: solver=epnp mode=joint on the array seen head-on at home gave z = 289 198 mm
 * flagged valid, with an RMS as small as the right solution's (OpenCV's EPnP on coplanar
 * points). Now EPnP (its planar form) is as right as SQPnP on that frame, with its own RMS. */
static void
test_head_on_epnp (void **state)
{
  TpPose home;
  tp_pose_from_xyz_euler_deg (0, 0, TP_H811_HOME_DISTANCE_MM, 0, 0, 0, &home);
  char *location = render_one ("head-on", &home);
  const char *solvers[] = { "epnp", "sqpnp" };

  for (guint s = 0; s < G_N_ELEMENTS (solvers); s++) {
    char *csv = g_strdup_printf ("%s/head-on-%s.csv", fx.dir, solvers[s]);
    char *desc = g_strdup_printf ("multifilesrc location=\"%s\" index=0 stop-index=0 "
        "caps=image/png,framerate=10/1 ! pngdec ! video/x-raw,format=GRAY8 "
        "! apriltagdetect quad-decimate=2 nthreads=2 "
        "! pnp tag-lut=\"%s\" camera=\"%s\" solver=%s mode=joint ! madfuse "
        "! posesink location=\"%s\"", location, fx.lut_path, fx.camera_path, solvers[s], csv);
    RunResult res;
    char *field = g_strdup_printf ("%s-valid", solvers[s]);

    run_pipeline (desc, NULL, NULL, &res);
    print_message ("head-on %s:\n", solvers[s]);
    print_stats ("", res.stats);
    assert_true (stats_count (res.stats, "solves") == 1);
    assert_true (stats_count (res.stats, field) == 1);
    TpPoseRow row = one_row (csv);
    double t[3], e[3];
    assert_true (row.valid);
    tp_pose_to_xyz_euler_deg (&row.pose, t, e);
    print_message ("head-on %s: x %.6f y %.6f z %.6f mm, rms %.4f px\n", solvers[s], t[0], t[1],
        t[2], row.rms_px);
    /* The solver's joint limits on the random frames; the RMS is that of a right pose. */
    const Limits *lim = find_limits (solvers[s], "joint");
    assert_true (fabs (t[0]) * 1e3 < lim->max[0] && fabs (t[1]) * 1e3 < lim->max[1]);
    assert_true (fabs (t[2] - TP_H811_HOME_DISTANCE_MM) * 1e3 < lim->max[2]);
    assert_true (row.rms_px < 0.1);
    run_result_clear (&res);
    g_free (field);
    g_free (desc);
    g_free (csv);
  }
  g_free (location);
}

/* Issue 10.7: apriltagdetect's family differing from the LUT's left every row empty with no
 * message even at GST_DEBUG=2. Now pnp posts exactly one warning naming both families and the
 * LUT, and its stats count the mismatch. */
static void
test_family_mismatch_warns (void **state)
{
  char *csv = g_strdup_printf ("%s/family.csv", fx.dir);
  char *desc = g_strdup_printf ("multifilesrc location=\"%s/frame-%%05d.png\" index=0 stop-index=1 "
      "caps=image/png,framerate=10/1 ! pngdec ! video/x-raw,format=GRAY8 "
      "! apriltagdetect family=tag16h5 quad-decimate=2 nthreads=2 "
      "! pnp tag-lut=\"%s\" camera=\"%s\" solver=sqpnp ! madfuse "
      "! posesink location=\"%s\"", fx.dir, fx.lut_path, fx.camera_path, csv);
  RunResult res;

  run_pipeline (desc, NULL, NULL, &res);
  assert_int_equal (res.warnings->len, 1);
  const char *w = g_ptr_array_index (res.warnings, 0);
  print_message ("warning: %s\n", w);
  assert_non_null (strstr (w, "tag16h5"));
  assert_non_null (strstr (w, "tag36h11"));
  assert_non_null (strstr (w, fx.lut_path));
  assert_true (stats_count (res.stats, "solves") == 0);
  run_result_clear (&res);
  g_free (desc);
  g_free (csv);
}

int
main (void)
{
  gst_init (NULL, NULL);
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_joint_apriltag),
    cmocka_unit_test (test_joint_sqpnp),
    cmocka_unit_test (test_joint_epnp),
    cmocka_unit_test (test_joint_ippe),
    cmocka_unit_test (test_joint_ippe_square),
    cmocka_unit_test (test_joint_iterative),
    cmocka_unit_test (test_per_tag_apriltag),
    cmocka_unit_test (test_per_tag_sqpnp),
    cmocka_unit_test (test_per_tag_epnp),
    cmocka_unit_test (test_per_tag_ippe),
    cmocka_unit_test (test_per_tag_ippe_square),
    cmocka_unit_test (test_per_tag_iterative),
    cmocka_unit_test (test_head_on_epnp),
    cmocka_unit_test (test_family_mismatch_warns),
  };
  return cmocka_run_group_tests (tests, setup_frames, teardown_frames);
}
