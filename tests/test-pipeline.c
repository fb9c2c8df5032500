/* test-pipeline.c — the four elements end to end on image files.
 *
 * Frames of the paper's H-811 array are rendered through the paper's camera (2448×2048) at random
 * poses (x, y ±5 mm, z ±2 mm about home, rx, ry ±5°, rz ±20°), with sensor noise, and written as
 * PNG. Each solver in both modes then runs
 *   multifilesrc ! pngdec ! apriltagdetect quad-decimate=2 ! pnp ! madfuse ! posesink
 * and tagpose-score checks the poses against the ground truth with the limits below (the issue's
 * acceptance figures for joint sqpnp and per-tag apriltag, applied to every solver). A pad probe
 * checks that no tag cut by the image border reaches a pose.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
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

static int
setup_frames (void **state)
{
  GError *error = NULL;
  fx.dir = tp_test_tmpdir ();
  fx.lut_path = tp_test_data_path ("h811.lut");
  fx.camera_path = tp_test_data_path ("h811-camera.yml");
  fx.lut = tp_lut_load (fx.lut_path, &error);
  g_assert_no_error (error);
  g_assert_true (tp_camera_load (fx.camera_path, &fx.cam, &error));

  TpRenderParams rp;
  tp_render_params_init (&rp);
  rp.noise_sigma = 2.0;
  GRand *rng = g_rand_new_with_seed (20220303);
  const double home_z = 13742.116 * 13.03 / 2448;
  guint8 *img = g_malloc ((gsize) fx.cam.width * fx.cam.height);
  GString *csv = g_string_new (tp_pose_csv_header ());
  g_string_append_c (csv, '\n');
  for (int i = 0; i < N_FRAMES; i++) {
    tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -5, 5), g_rand_double_range (rng, -5, 5),
        home_z + g_rand_double_range (rng, -2, 2), g_rand_double_range (rng, -5, 5),
        g_rand_double_range (rng, -5, 5), g_rand_double_range (rng, -20, 20), &fx.truth[i]);
    rp.seed = 1000 + i;
    g_assert_true (tp_render (fx.lut, &fx.cam, &fx.truth[i], &rp, img, fx.cam.width, &error));
    char name[32];
    g_snprintf (name, sizeof name, "frame-%05d.png", i);
    char *path = g_build_filename (fx.dir, name, NULL);
    g_assert_true (tp_write_png_gray8 (path, img, fx.cam.width, fx.cam.height, fx.cam.width, &error));
    g_free (path);
    TpPoseRow row = { .frame = i, .pts_ns = (gint64) i * 100000000, .tags_used = 0,
      .valid = TRUE, .pose = fx.truth[i], .rms_px = 0 };
    tp_pose_row_to_csv (&row, csv);
  }
  fx.truth_path = g_build_filename (fx.dir, "truth.csv", NULL);
  g_assert_true (g_file_set_contents (fx.truth_path, csv->str, -1, NULL));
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

/* Runs the pipeline for one solver and mode and scores it with tagpose-score. */
static void
run_and_score (const char *solver, const char *mode, const char *limits)
{
  GError *error = NULL;
  char *csv = g_strdup_printf ("%s/poses-%s-%s.csv", fx.dir, mode, solver);
  char *desc = g_strdup_printf ("multifilesrc location=\"%s/frame-%%05d.png\" index=0 stop-index=%d "
      "caps=image/png,framerate=10/1 ! pngdec ! video/x-raw,format=GRAY8 "
      "! apriltagdetect name=det quad-decimate=2 nthreads=2 "
      "! pnp tag-lut=\"%s\" camera=\"%s\" solver=%s mode=%s ! madfuse "
      "! posesink location=\"%s\"",
      fx.dir, N_FRAMES - 1, fx.lut_path, fx.camera_path, solver, mode, csv);
  GstElement *pipe = gst_parse_launch (desc, &error);
  g_assert_no_error (error);

  ProbeData pd = { 0 };
  GstElement *det = gst_bin_get_by_name (GST_BIN (pipe), "det");
  GstPad *pad = gst_element_get_static_pad (det, "src");
  gst_pad_add_probe (pad, GST_PAD_PROBE_TYPE_BUFFER, check_tags_probe, &pd, NULL);
  gst_object_unref (pad);
  gst_object_unref (det);

  g_assert_cmpint (gst_element_set_state (pipe, GST_STATE_PLAYING), !=, GST_STATE_CHANGE_FAILURE);
  GstBus *bus = gst_element_get_bus (pipe);
  GstMessage *msg = gst_bus_timed_pop_filtered (bus, TP_TEST_HANG_GUARD_S * GST_SECOND,
      GST_MESSAGE_EOS | GST_MESSAGE_ERROR);
  g_assert_nonnull (msg);
  if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR) {
    gst_message_parse_error (msg, &error, NULL);
    fail_msg ("pipeline error: %s", error->message);
  }
  gst_message_unref (msg);
  gst_object_unref (bus);
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (pipe);

  /* No tag cut by the border may reach pnp. */
  g_assert_cmpint (pd.frame, ==, N_FRAMES);
  g_assert_cmpint (pd.n_checked, >=, 4 * N_FRAMES);
  g_assert_cmpint (pd.n_cut, ==, 0);

  const char *tools = g_getenv ("TAGPOSE_TOOLS_DIR");
  char *score = g_build_filename (tools ? tools : "tools", "tagpose-score", NULL);
  char *cmd = g_strdup_printf ("\"%s\" %s \"%s\" \"%s\"", score, limits, csv, fx.truth_path);
  char *out = NULL, *err = NULL;
  int status = -1;
  g_assert_true (g_spawn_command_line_sync (cmd, &out, &err, &status, &error));
  print_message ("solver=%s mode=%s\n%s%s", solver, mode, out, err);
  g_assert_true (g_spawn_check_wait_status (status, NULL));
  g_free (out);
  g_free (err);
  g_free (cmd);
  g_free (score);
  g_free (desc);
  g_free (csv);
}

/* The acceptance limits: joint solves (all corners of all tags in one solve) and per-tag solves
 * fused by madfuse. Every solver is held to the same limits of its mode. */
#define JOINT_LIMITS "--max-xy-um 1 --max-z-um 5 --max-rxy-deg 0.03 --max-rz-deg 0.003"
#define PER_TAG_LIMITS "--max-xy-um 3 --max-z-um 30 --max-rxy-deg 0.3 --max-rz-deg 0.01"

#define PIPELINE_TEST(name, solver, mode, limits) \
  static void name (void **state) { run_and_score (solver, mode, limits); }

PIPELINE_TEST (test_joint_apriltag, "apriltag", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_joint_sqpnp, "sqpnp", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_joint_epnp, "epnp", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_joint_ippe, "ippe", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_joint_ippe_square, "ippe-square", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_joint_iterative, "iterative", "joint", JOINT_LIMITS)
PIPELINE_TEST (test_per_tag_apriltag, "apriltag", "per-tag", PER_TAG_LIMITS)
PIPELINE_TEST (test_per_tag_sqpnp, "sqpnp", "per-tag", PER_TAG_LIMITS)
PIPELINE_TEST (test_per_tag_epnp, "epnp", "per-tag", PER_TAG_LIMITS)
PIPELINE_TEST (test_per_tag_ippe, "ippe", "per-tag", PER_TAG_LIMITS)
PIPELINE_TEST (test_per_tag_ippe_square, "ippe-square", "per-tag", PER_TAG_LIMITS)
PIPELINE_TEST (test_per_tag_iterative, "iterative", "per-tag", PER_TAG_LIMITS)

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
  };
  return cmocka_run_group_tests (tests, setup_frames, teardown_frames);
}
