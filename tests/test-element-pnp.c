/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-element-pnp.c — the pnp element on crafted detection metas.
 *
 * The corners of the data/h811.lut tags are projected through data/h811-camera.yml at a known
 * array pose (tp_camera_project), so every solver in both modes must give that pose back;
 * bad files and mismatched caps must be reported on the bus.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <gst/gst.h>
#include <gst/check/gstharness.h>
#include <tagpose/tagpose.h>
#include <tagpose-meta.h>

#include "tp-test-util.h"
#include "tp-test-gst.h"

/* Noise-free corners: 10 nm (EPnP, the least exact solver, is within 5 nm here) is 50 times
 * below the paper's smallest resolved step, and a 0.5 px convention slip moves the pose by
 * micrometres. */
#define POS_TOL_MM 1e-5
#define ROT_TOL_RAD 1e-6
#define UNKNOWN_ID 586          /* a tag36h11 id not in the 9×9 LUT */

typedef struct {
  char *lut_path, *camera_path, *tmpdir;
  TpLut *lut;
  TpCamera cam;
  TpPose truth;
  TagposeTag tags[81];          /* projections of the LUT tags wholly inside the image */
  guint n_tags;
  GstBus *bus;
} Fixture;

/* TRUE when all of @uv (n×2) lie at least @margin px inside the image. */
static gboolean
inside_image (const TpCamera * cam, const double *uv, int n, double margin)
{
  for (int i = 0; i < n; i++) {
    if (!(uv[2 * i] >= margin && uv[2 * i] <= cam->width - 1 - margin &&
            uv[2 * i + 1] >= margin && uv[2 * i + 1] <= cam->height - 1 - margin))
      return FALSE;
  }
  return TRUE;
}

static int
setup (void **state)
{
  Fixture *fx = g_new0 (Fixture, 1);
  GError *error = NULL;
  /* The paper's field of view: 13.03 mm across the image width. */
  double home_z;

  fx->lut_path = tp_test_data_path ("h811.lut");
  fx->camera_path = tp_test_data_path ("h811-camera.yml");
  fx->lut = tp_lut_load (fx->lut_path, &error);
  assert_non_null (fx->lut);
  assert_true (tp_camera_load (fx->camera_path, &fx->cam, &error));
  home_z = fx->cam.K[0] * 13.03 / fx->cam.width;
  tp_pose_from_xyz_euler_deg (0.4, -0.3, home_z, 1.5, -1.0, 5.0, &fx->truth);

  for (guint i = 0; i < tp_lut_size (fx->lut); i++) {
    const TpLutTag *lt = tp_lut_get (fx->lut, i);
    TagposeTag *tag = &fx->tags[fx->n_tags];
    double uv[5][2];

    tp_camera_project (&fx->cam, &fx->truth, &lt->corners[0][0], 4, &uv[0][0]);
    tp_camera_project (&fx->cam, &fx->truth, lt->tag_in_array.t, 1, uv[4]);
    if (!inside_image (&fx->cam, &uv[0][0], 5, 4.0))
      continue;
    *tag = (TagposeTag) {
    .id = lt->id,.hamming = 0,.decision_margin = 80,.center = {uv[4][0], uv[4][1]}};
    memcpy (tag->corners, uv, sizeof tag->corners);
    fx->n_tags++;
  }
  /* The set-up sees at least two by two tags (paper §3.3). */
  assert_true (fx->n_tags >= 4);
  assert_null (tp_lut_find (fx->lut, UNKNOWN_ID));
  fx->bus = gst_bus_new ();
  *state = fx;
  return 0;
}

static int
teardown (void **state)
{
  Fixture *fx = *state;

  if (fx->tmpdir) {
    tp_test_rmtree (fx->tmpdir);
    g_free (fx->tmpdir);
  }
  tp_lut_free (fx->lut);
  g_free (fx->lut_path);
  g_free (fx->camera_path);
  /* Queued messages hold their elements, and the elements this bus: drop them. */
  gst_bus_set_flushing (fx->bus, TRUE);
  gst_object_unref (fx->bus);
  g_free (fx);
  return 0;
}

/* A pnp element with the fixture's files, posting to the fixture's bus. */
static GstElement *
new_pnp (Fixture * fx, const char *lut_path, const char *camera_path)
{
  GstElement *pnp = gst_element_factory_make ("pnp", NULL);

  assert_non_null (pnp);
  g_object_set (pnp, "tag-lut", lut_path, "camera", camera_path, NULL);
  gst_element_set_bus (pnp, fx->bus);
  return pnp;
}

/* A playing harness around pnp with @solver and @mode, fed caps of @width×@height. */
static GstHarness *
new_harness (Fixture * fx, const char *solver, const char *mode, int width, int height)
{
  GstElement *pnp = new_pnp (fx, fx->lut_path, fx->camera_path);
  GstHarness *h;
  gchar *caps;

  gst_util_set_object_arg (G_OBJECT (pnp), "solver", solver);
  gst_util_set_object_arg (G_OBJECT (pnp), "mode", mode);
  h = gst_harness_new_with_element (pnp, "sink", "src");
  gst_object_unref (pnp);
  caps = g_strdup_printf ("video/x-raw,format=GRAY8,width=%d,height=%d,framerate=10/1",
      width, height);
  gst_harness_set_src_caps_str (h, caps);
  g_free (caps);
  return h;
}

/* Pushes a small buffer (pnp never reads the pixels) carrying a detection meta of @family with
 * @tags, and returns the output buffer. */
static GstBuffer *
push_detections (Fixture * fx, GstHarness * h, const char *family, const TagposeTag * tags,
    guint n)
{
  GstBuffer *buf = gst_harness_create_buffer (h, 64);

  if (family)
    gst_buffer_add_tagpose_detection_meta (buf, family, fx->cam.width, fx->cam.height, tags,
        n);
  assert_int_equal (gst_harness_push (h, buf), GST_FLOW_OK);
  return gst_harness_pull (h);
}

static void
assert_pose_near (const TpPose * got, const TpPose * want)
{
  for (int k = 0; k < 3; k++)
    assert_true (fabs (got->t[k] - want->t[k]) < POS_TOL_MM);
  assert_true (tp_rot_angle_between (got->R, want->R) < ROT_TOL_RAD);
}

/* The fixture's tags with an unknown id inserted at the front. */
static guint
tags_with_unknown (Fixture * fx, TagposeTag * out)
{
  out[0] = fx->tags[0];
  out[0].id = UNKNOWN_ID;
  memcpy (out + 1, fx->tags, fx->n_tags * sizeof (TagposeTag));
  return fx->n_tags + 1;
}

static void
check_per_tag (Fixture * fx, const char *solver)
{
  GstHarness *h = new_harness (fx, solver, "per-tag", fx->cam.width, fx->cam.height);
  TagposeTag tags[G_N_ELEMENTS (fx->tags) + 1];
  guint n = tags_with_unknown (fx, tags);
  GstBuffer *out = push_detections (fx, h, "tag36h11", tags, n);
  TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (out);

  assert_non_null (meta);
  assert_string_equal (g_quark_to_string (meta->solver), solver);
  assert_int_equal (meta->mode, TAGPOSE_POSE_MODE_PER_TAG);
  assert_true (meta->unit_in_mm == 1.0);
  assert_int_equal (meta->n_unknown, 1);
  assert_int_equal (meta->n_failed, 0);
  assert_int_equal (meta->n_tag_poses, fx->n_tags);
  assert_false (meta->joint_valid);
  assert_false (meta->fused_done);
  for (guint i = 0; i < meta->n_tag_poses; i++) {
    const TagposeTagPose *tp = &meta->tag_poses[i];

    assert_int_equal (tp->tag_id, fx->tags[i].id);
    assert_pose_near (&tp->array_in_camera, &fx->truth);
    assert_true (tp->rms_px < 1e-3);
    assert_memory_equal (tp->center, fx->tags[i].center, sizeof tp->center);
    assert_true (tp->weight == tp_lut_find (fx->lut, tp->tag_id)->weight);
    assert_true (tp->inlier);
  }
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

static void
check_joint (Fixture * fx, const char *solver)
{
  GstHarness *h = new_harness (fx, solver, "joint", fx->cam.width, fx->cam.height);
  TagposeTag tags[G_N_ELEMENTS (fx->tags) + 1];
  guint n = tags_with_unknown (fx, tags);
  GstBuffer *out = push_detections (fx, h, "tag36h11", tags, n);
  TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (out);

  assert_non_null (meta);
  assert_string_equal (g_quark_to_string (meta->solver), solver);
  assert_int_equal (meta->mode, TAGPOSE_POSE_MODE_JOINT);
  assert_int_equal (meta->n_unknown, 1);
  assert_int_equal (meta->n_failed, 0);
  assert_int_equal (meta->n_tag_poses, 0);
  assert_true (meta->joint_valid);
  assert_pose_near (&meta->joint, &fx->truth);
  assert_true (meta->joint_rms_px < 1e-3);
  assert_int_equal (meta->joint_n_used, fx->n_tags);
  assert_int_equal (meta->joint_n_rejected, 0);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* Every value of the solver enum: its nick is the library's name, and it solves. */
static void
test_all_solvers (void **state)
{
  Fixture *fx = *state;
  GstElement *pnp = gst_element_factory_make ("pnp", NULL);
  GParamSpec *pspec = g_object_class_find_property (G_OBJECT_GET_CLASS (pnp), "solver");
  GEnumClass *enum_class = G_PARAM_SPEC_ENUM (pspec)->enum_class;

  assert_int_equal (enum_class->n_values, TP_SOLVER_COUNT);
  for (guint i = 0; i < enum_class->n_values; i++) {
    const char *nick = enum_class->values[i].value_nick;
    TpSolver solver;

    assert_true (tp_solver_from_name (nick, &solver));
    assert_int_equal (solver, enum_class->values[i].value);
    print_message ("solver %s\n", nick);
    check_per_tag (fx, nick);
    check_joint (fx, nick);
  }
  gst_object_unref (pnp);
}

/* Defaults: the paper's method (per-tag, libapriltag's solver); the library's reject-px. */
static void
test_defaults (void **state)
{
  GstElement *pnp = gst_element_factory_make ("pnp", NULL);
  TpJointParams joint;
  gchar *lut, *camera;
  gint solver, mode;
  gdouble reject_px;

  tp_joint_params_init (&joint);
  g_object_get (pnp, "tag-lut", &lut, "camera", &camera, "solver", &solver, "mode", &mode,
      "reject-px", &reject_px, NULL);
  assert_null (lut);
  assert_null (camera);
  assert_int_equal (solver, TP_SOLVER_APRILTAG);
  assert_int_equal (mode, TP_PNP_PER_TAG);
  assert_true (reject_px == joint.reject_px);

  gst_util_set_object_arg (G_OBJECT (pnp), "mode", "joint");
  g_object_get (pnp, "mode", &mode, NULL);
  assert_int_equal (mode, TP_PNP_JOINT);
  gst_util_set_object_arg (G_OBJECT (pnp), "mode", "per-tag");
  g_object_get (pnp, "mode", &mode, NULL);
  assert_int_equal (mode, TP_PNP_PER_TAG);
  gst_object_unref (pnp);
}

/* Prints @prefix and @st with cmocka's print_message. */
static void
print_stats (const char *prefix, const GstStructure *st)
{
  gchar *text = gst_structure_to_string (st);
  print_message ("%s%s\n", prefix, text);
  g_free (text);
}

/* The element's stats structure; free with gst_structure_free(). */
static GstStructure *
get_stats (GstElement * pnp)
{
  GstStructure *st = NULL;

  g_object_get (pnp, "stats", &st, NULL);
  assert_non_null (st);
  assert_true (gst_structure_has_name (st, "tagpose-pnp-stats"));
  return st;
}

static guint64
stats_count (const GstStructure * st, const char *field)
{
  guint64 v = G_MAXUINT64;

  if (!gst_structure_get_uint64 (st, field, &v))
    fail_msg ("stats have no field %s: %s", field, gst_structure_to_string (st));
  return v;
}

/* Pops the one warning on @bus and checks its code and that its message contains each of
 * the NULL-terminated strings; fails if there is none or more than one. */
static void
assert_one_warning (GstBus * bus, GQuark domain, gint code, ...)
{
  GstMessage *msg = gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING);
  GError *err = NULL;
  va_list ap;
  const char *needle;

  assert_non_null (msg);
  gst_message_parse_warning (msg, &err, NULL);
  print_message ("warning: %s\n", err->message);
  assert_true (err->domain == domain);
  assert_int_equal (err->code, code);
  va_start (ap, code);
  while ((needle = va_arg (ap, const char *)) != NULL)
    if (strstr (err->message, needle) == NULL)
      fail_msg ("warning \"%s\" does not name \"%s\"", err->message, needle);
  va_end (ap);
  g_error_free (err);
  gst_message_unref (msg);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));
}

/* Issue 10.7: detections of another family than the LUT's left every row empty without a word.
 * They are unknown, whatever their ids, and one warning per run names both families and the
 * LUT; the stats count them. */
static void
test_other_family_warns_once (void **state)
{
  Fixture *fx = *state;
  const char *modes[] = { "per-tag", "joint" };

  for (guint m = 0; m < G_N_ELEMENTS (modes); m++) {
    GstHarness *h = new_harness (fx, "sqpnp", modes[m], fx->cam.width, fx->cam.height);
    GstStructure *st;

    for (int run = 0; run < 2; run++) {
      for (int frame = 0; frame < 3; frame++) {
        GstBuffer *out = push_detections (fx, h, "tag25h9", fx->tags, fx->n_tags);
        TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (out);

        assert_non_null (meta);
        assert_int_equal (meta->n_unknown, fx->n_tags);
        assert_int_equal (meta->n_failed, 0);
        assert_int_equal (meta->n_tag_poses, 0);
        assert_false (meta->joint_valid);
        gst_buffer_unref (out);
      }
      assert_one_warning (fx->bus, GST_STREAM_ERROR, GST_STREAM_ERROR_WRONG_TYPE, "tag25h9",
          "tag36h11", fx->lut_path, NULL);
      st = get_stats (h->element);
      assert_true (stats_count (st, "family-mismatches") == 3 * fx->n_tags);
      assert_true (stats_count (st, "solves") == 0);
      assert_true (stats_count (st, "unknown-detections") == 0);
      gst_structure_free (st);
      /* A new run (READY -> PAUSED) warns again, once. */
      assert_int_equal (gst_element_set_state (h->element, GST_STATE_READY),
          GST_STATE_CHANGE_SUCCESS);
      assert_int_not_equal (gst_element_set_state (h->element, GST_STATE_PLAYING),
          GST_STATE_CHANGE_FAILURE);
    }
    gst_harness_teardown (h);
  }
}

/* Issue 10.7: ids not in the LUT were reported only at LOG level. The first frame with one
 * posts one warning naming the ids so far and their count; later ones add to the set and the
 * count silently; EOS posts the stats with all of them. */
static void
test_unknown_ids_warn_once (void **state)
{
  Fixture *fx = *state;
  const char *modes[] = { "per-tag", "joint" };

  for (guint m = 0; m < G_N_ELEMENTS (modes); m++) {
    GstHarness *h = new_harness (fx, "sqpnp", modes[m], fx->cam.width, fx->cam.height);
    TagposeTag tags[G_N_ELEMENTS (fx->tags) + 2];
    guint n = tags_with_unknown (fx, tags);   /* 586 first */
    GstStructure *st;
    GstMessage *msg;
    const GValue *ids;

    gst_buffer_unref (push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags));
    assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
    gst_buffer_unref (push_detections (fx, h, "tag36h11", tags, n));
    assert_one_warning (fx->bus, GST_STREAM_ERROR, GST_STREAM_ERROR_FAILED, "586",
        "(1 detection so far)", fx->lut_path, NULL);
    tags[n] = tags[0];
    tags[n].id = 600;
    gst_buffer_unref (push_detections (fx, h, "tag36h11", tags, n + 1));
    gst_buffer_unref (push_detections (fx, h, "tag36h11", tags + n, 1));
    assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));

    assert_true (gst_harness_push_event (h, gst_event_new_eos ()));
    msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ELEMENT);
    assert_non_null (msg);
    st = (GstStructure *) gst_message_get_structure (msg);
    assert_true (gst_structure_has_name (st, "tagpose-pnp-stats"));
    print_stats ("", st);
    assert_true (stats_count (st, "unknown-detections") == 4);
    ids = gst_structure_get_value (st, "unknown-ids");
    assert_int_equal (gst_value_array_get_size (ids), 2);
    assert_int_equal (g_value_get_int (gst_value_array_get_value (ids, 0)), 586);
    assert_int_equal (g_value_get_int (gst_value_array_get_value (ids, 1)), 600);
    /* Every frame but the last (only the unknown tag) is one joint solve or n_tags tag solves. */
    assert_true (stats_count (st, "solves") == (m == 0 ? 3 * fx->n_tags : 3));
    assert_true (stats_count (st, "valid") == stats_count (st, "solves"));
    assert_true (stats_count (st, "sqpnp-valid") == stats_count (st, "solves"));
    gst_message_unref (msg);
    assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
    gst_harness_teardown (h);
  }
}

/* max-rms-px: a solve whose pose reprojects worse than the bound is invalid and counted as
 * 'rms' per solver; the default (10 px) keeps the noise-free poses. */
static void
test_max_rms_px (void **state)
{
  Fixture *fx = *state;
  const char *modes[] = { "per-tag", "joint" };
  TagposeTag tags[G_N_ELEMENTS (fx->tags)];
  GParamSpecDouble *spec;
  gdouble max_rms;

  memcpy (tags, fx->tags, fx->n_tags * sizeof (TagposeTag));
  for (guint i = 0; i < fx->n_tags; i++)
    tags[i].corners[i % 4][0] += 0.05;   /* RMS of a tag about 0.025 px */
  for (guint m = 0; m < G_N_ELEMENTS (modes); m++) {
    GstHarness *h = new_harness (fx, "ippe", modes[m], fx->cam.width, fx->cam.height);
    GstBuffer *out;
    TagposePoseMeta *meta;
    GstStructure *st;

    spec = G_PARAM_SPEC_DOUBLE (g_object_class_find_property (G_OBJECT_GET_CLASS
            (h->element), "max-rms-px"));
    g_object_get (h->element, "max-rms-px", &max_rms, NULL);
    assert_true (max_rms == TP_PNP_DEFAULT_MAX_RMS_PX && spec->minimum > 0);
    out = push_detections (fx, h, "tag36h11", tags, fx->n_tags);
    meta = gst_buffer_get_tagpose_pose_meta (out);
    assert_int_equal (meta->n_failed, 0);
    assert_true (m == 0 ? meta->n_tag_poses == fx->n_tags : meta->joint_valid);
    gst_buffer_unref (out);

    g_object_set (h->element, "max-rms-px", 1e-3, NULL);
    out = push_detections (fx, h, "tag36h11", tags, fx->n_tags);
    meta = gst_buffer_get_tagpose_pose_meta (out);
    assert_int_equal (meta->n_failed, fx->n_tags);
    assert_int_equal (meta->n_tag_poses, 0);
    assert_false (meta->joint_valid);
    gst_buffer_unref (out);

    st = get_stats (h->element);
    print_stats ("", st);
    if (m == 0) {
      assert_true (stats_count (st, "ippe-valid") == fx->n_tags);
      assert_true (stats_count (st, "ippe-rms") == fx->n_tags);
      assert_true (stats_count (st, "solves") == 2 * fx->n_tags);
    } else {
      assert_true (stats_count (st, "ippe-valid") == 1);
      assert_true (stats_count (st, "ippe-rms") == 1);
      assert_true (stats_count (st, "solves") == 2);
    }
    assert_true (stats_count (st, "rms") == stats_count (st, "ippe-rms"));
    assert_true (stats_count (st, "behind-camera") == 0);
    assert_true (stats_count (st, "not-finite") == 0);
    assert_true (stats_count (st, "no-solution") == 0);
    assert_false (gst_structure_has_field (st, "sqpnp-valid"));
    gst_structure_free (st);
    assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
    gst_harness_teardown (h);
  }
}

/* A tag whose corner is off by 8 px spoils the joint solve unless reject-px drops it. */
static void
test_joint_rejects_bad_tag (void **state)
{
  Fixture *fx = *state;
  TagposeTag tags[G_N_ELEMENTS (fx->tags)];
  const double reject[] = { 1.0, 1e6 };

  memcpy (tags, fx->tags, fx->n_tags * sizeof (TagposeTag));
  tags[1].corners[2][0] += 8.0;
  for (guint r = 0; r < G_N_ELEMENTS (reject); r++) {
    GstHarness *h = new_harness (fx, "sqpnp", "joint", fx->cam.width, fx->cam.height);
    GstBuffer *out;
    TagposePoseMeta *meta;

    g_object_set (h->element, "reject-px", reject[r], NULL);
    out = push_detections (fx, h, "tag36h11", tags, fx->n_tags);
    meta = gst_buffer_get_tagpose_pose_meta (out);
    assert_true (meta->joint_valid);
    if (r == 0) {
      assert_int_equal (meta->joint_n_rejected, 1);
      assert_int_equal (meta->joint_n_used, fx->n_tags - 1);
      assert_pose_near (&meta->joint, &fx->truth);
    } else {
      assert_int_equal (meta->joint_n_rejected, 0);
      assert_int_equal (meta->joint_n_used, fx->n_tags);
      assert_true (meta->joint_rms_px > 1.0);
    }
    gst_buffer_unref (out);
    gst_harness_teardown (h);
  }
}

/* A frame with no detections, or without a detection meta, still gets an (empty) pose meta;
 * the missing meta is warned about once. */
static void
test_empty_and_missing_detections (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "apriltag", "per-tag", fx->cam.width, fx->cam.height);
  GstMessage *msg;

  for (int i = 0; i < 3; i++) {
    GstBuffer *out = push_detections (fx, h, i == 0 ? "tag36h11" : NULL, NULL, 0);
    TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (out);

    assert_non_null (meta);
    assert_int_equal (meta->n_tag_poses, 0);
    assert_int_equal (meta->n_unknown, 0);
    assert_false (meta->joint_valid);
    gst_buffer_unref (out);
    if (i == 0)
      assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  }
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_unref (msg);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  gst_harness_teardown (h);
}

/* The buffer's pixels are passed on untouched, also when the input is not writable. */
static void
test_pixels_untouched (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "sqpnp", "per-tag", fx->cam.width, fx->cam.height);
  GstBuffer *in = gst_harness_create_buffer (h, 4096), *out;
  guint8 pattern[4096];

  for (guint i = 0; i < sizeof pattern; i++)
    pattern[i] = (guint8) (i * 13);
  gst_buffer_fill (in, 0, pattern, sizeof pattern);
  gst_buffer_add_tagpose_detection_meta (in, "tag36h11", fx->cam.width, fx->cam.height,
      fx->tags, fx->n_tags);
  assert_int_equal (gst_harness_push (h, gst_buffer_ref (in)), GST_FLOW_OK);
  out = gst_harness_pull (h);
  assert_int_equal (gst_buffer_get_size (out), sizeof pattern);
  assert_int_equal (gst_buffer_memcmp (out, 0, pattern, sizeof pattern), 0);
  assert_int_equal (gst_buffer_get_tagpose_pose_meta (out)->n_tag_poses, fx->n_tags);
  /* The input, shared with us, was not given a meta behind our back. */
  assert_null (gst_buffer_get_tagpose_pose_meta (in));
  gst_buffer_unref (out);
  gst_buffer_unref (in);
  gst_harness_teardown (h);
}

/* solver and mode may change while playing; they apply from the next buffer. */
static void
test_solver_and_mode_while_playing (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "apriltag", "per-tag", fx->cam.width, fx->cam.height);
  GstBuffer *out = push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags);
  TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (out);

  assert_string_equal (g_quark_to_string (meta->solver), "apriltag");
  assert_int_equal (meta->n_tag_poses, fx->n_tags);
  gst_buffer_unref (out);

  gst_util_set_object_arg (G_OBJECT (h->element), "solver", "ippe");
  gst_util_set_object_arg (G_OBJECT (h->element), "mode", "joint");
  out = push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags);
  meta = gst_buffer_get_tagpose_pose_meta (out);
  assert_string_equal (g_quark_to_string (meta->solver), "ippe");
  assert_int_equal (meta->mode, TAGPOSE_POSE_MODE_JOINT);
  assert_true (meta->joint_valid);
  assert_pose_near (&meta->joint, &fx->truth);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* A pose meta already on the buffer (say from an earlier pnp) is replaced, not shadowed. */
static void
test_replaces_old_pose_meta (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "sqpnp", "per-tag", fx->cam.width, fx->cam.height);
  GstBuffer *in = gst_harness_create_buffer (h, 64), *out;
  TagposePoseMeta *old = gst_buffer_add_tagpose_pose_meta (in, "epnp",
      TAGPOSE_POSE_MODE_JOINT, 1.0);
  gpointer iter = NULL;
  guint n_metas = 0;

  old->joint_valid = TRUE;
  gst_buffer_add_tagpose_detection_meta (in, "tag36h11", fx->cam.width, fx->cam.height,
      fx->tags, fx->n_tags);
  assert_int_equal (gst_harness_push (h, in), GST_FLOW_OK);
  out = gst_harness_pull (h);
  while (gst_buffer_iterate_meta_filtered (out, &iter, TAGPOSE_POSE_META_API_TYPE))
    n_metas++;
  assert_int_equal (n_metas, 1);
  assert_string_equal (g_quark_to_string (gst_buffer_get_tagpose_pose_meta (out)->solver),
      "sqpnp");
  assert_false (gst_buffer_get_tagpose_pose_meta (out)->joint_valid);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* Caps of another size than the calibration's warn once, naming both sizes. */
static void
test_caps_size_warning (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "sqpnp", "per-tag", fx->cam.width, fx->cam.height);
  GstMessage *msg;
  GError *err = NULL;
  gchar *want_video, *want_cam;

  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  gst_harness_teardown (h);

  h = new_harness (fx, "sqpnp", "per-tag", 1224, 1024);
  gst_buffer_unref (push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags));
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=640,height=480");
  gst_buffer_unref (push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags));

  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_parse_warning (msg, &err, NULL);
  want_video = g_strdup_printf ("%dx%d", 1224, 1024);
  want_cam = g_strdup_printf ("%dx%d", fx->cam.width, fx->cam.height);
  print_message ("warning: %s\n", err->message);
  assert_non_null (strstr (err->message, want_video));
  assert_non_null (strstr (err->message, want_cam));
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  g_free (want_video);
  g_free (want_cam);
  g_error_free (err);
  gst_message_unref (msg);
  gst_harness_teardown (h);
}

/* READY -> PAUSED must fail with a resource error @code whose message contains @needle. */
static void
check_start_fails (Fixture * fx, const char *lut_path, const char *camera_path, gint code,
    const char *needle)
{
  GstElement *pnp = new_pnp (fx, lut_path, camera_path);
  GstMessage *msg;
  GError *err = NULL;

  assert_int_equal (gst_element_set_state (pnp, GST_STATE_PAUSED), GST_STATE_CHANGE_FAILURE);
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_parse_error (msg, &err, NULL);
  print_message ("error: %s\n", err->message);
  assert_true (err->domain == GST_RESOURCE_ERROR);
  assert_int_equal (err->code, code);
  assert_non_null (strstr (err->message, needle));
  g_error_free (err);
  gst_message_unref (msg);
  assert_int_equal (gst_element_set_state (pnp, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  gst_object_unref (pnp);
}

/* Writes @contents to @name in the fixture's temporary directory; returns the path. */
static char *
write_tmp (Fixture * fx, const char *name, const char *contents)
{
  char *path;

  if (fx->tmpdir == NULL)
    fx->tmpdir = tp_test_tmpdir ();
  path = g_build_filename (fx->tmpdir, name, NULL);
  assert_true (g_file_set_contents (path, contents, -1, NULL));
  return path;
}

static void
test_bad_files (void **state)
{
  Fixture *fx = *state;
  const char *missing = "/nonexistent/tagpose/none.lut";
  char *bad_lut = write_tmp (fx, "bad.lut", "tagpose-lut 1\nfamily tag36h11\nunit mm\n"
      "tag 0 2.4 zero 0 0 0 0 0\n");
  char *bad_cam = write_tmp (fx, "bad.yml", "%YAML:1.0\n---\nimage_width: 640\n");

  check_start_fails (fx, missing, fx->camera_path, GST_RESOURCE_ERROR_NOT_FOUND, missing);
  check_start_fails (fx, bad_lut, fx->camera_path, GST_RESOURCE_ERROR_SETTINGS, bad_lut);
  check_start_fails (fx, fx->lut_path, "/nonexistent/cam.yml", GST_RESOURCE_ERROR_NOT_FOUND,
      "/nonexistent/cam.yml");
  check_start_fails (fx, fx->lut_path, bad_cam, GST_RESOURCE_ERROR_SETTINGS, bad_cam);
  check_start_fails (fx, NULL, fx->camera_path, GST_RESOURCE_ERROR_NOT_FOUND, "tag-lut");
  g_free (bad_lut);
  g_free (bad_cam);
}

/* Pushes a detection meta carrying @cam (NULL: none) as the lens the corners were measured
 * with; returns the flow of the push (the output is dropped). */
static GstFlowReturn
push_with_camera (Fixture * fx, GstHarness * h, const TpCamera * cam, const char *file)
{
  GstBuffer *buf = gst_harness_create_buffer (h, 64), *out;
  TagposeDetectionMeta *meta = gst_buffer_add_tagpose_detection_meta (buf, "tag36h11",
      fx->cam.width, fx->cam.height, fx->tags, fx->n_tags);
  GstFlowReturn ret;

  if (cam != NULL) {
    meta->has_camera = TRUE;
    meta->camera = *cam;
    meta->camera_file = g_quark_from_string (file);
  }
  ret = gst_harness_push (h, buf);
  if (ret == GST_FLOW_OK) {
    TagposePoseMeta *pose;
    out = gst_harness_pull (h);
    pose = gst_buffer_get_tagpose_pose_meta (out);
    assert_non_null (pose);
    assert_true (pose->joint_valid);
    assert_pose_near (&pose->joint, &fx->truth);
    gst_buffer_unref (out);
  }
  return ret;
}

/* The lens model given once: pnp without a camera solves with the detections' one; with one
 * it must match theirs; without any there is no pose, and a clear error. */
static void
test_camera_given_once (void **state)
{
  Fixture *fx = *state;
  GstElement *pnp;
  GstHarness *h;
  GstMessage *msg;
  GError *err = NULL;
  TpCamera other = fx->cam;

  /* No camera property: the meta's. */
  pnp = new_pnp (fx, fx->lut_path, NULL);
  gst_util_set_object_arg (G_OBJECT (pnp), "mode", "joint");
  h = gst_harness_new_with_element (pnp, "sink", "src");
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=2448,height=2048");
  assert_int_equal (push_with_camera (fx, h, &fx->cam, "det.yml"), GST_FLOW_OK);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING | GST_MESSAGE_ERROR));
  /* None at all: an error naming both properties. */
  assert_int_equal (push_with_camera (fx, h, NULL, NULL), GST_FLOW_OK);
  gst_harness_teardown (h);
  gst_object_unref (pnp);

  pnp = new_pnp (fx, fx->lut_path, NULL);
  h = gst_harness_new_with_element (pnp, "sink", "src");
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=2448,height=2048");
  assert_int_equal (push_with_camera (fx, h, NULL, NULL), GST_FLOW_ERROR);
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_parse_error (msg, &err, NULL);
  assert_non_null (strstr (err->message, "No lens model"));
  g_clear_error (&err);
  gst_message_unref (msg);
  gst_harness_teardown (h);
  gst_object_unref (pnp);

  /* Both: the same model passes, another fails naming both files. */
  pnp = new_pnp (fx, fx->lut_path, fx->camera_path);
  gst_util_set_object_arg (G_OBJECT (pnp), "mode", "joint");
  h = gst_harness_new_with_element (pnp, "sink", "src");
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=2448,height=2048");
  assert_int_equal (push_with_camera (fx, h, &fx->cam, "same.yml"), GST_FLOW_OK);
  other.K[0] *= 1.001;
  assert_int_equal (push_with_camera (fx, h, &other, "other.yml"), GST_FLOW_ERROR);
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_parse_error (msg, &err, NULL);
  print_message ("error: %s\n", err->message);
  assert_non_null (strstr (err->message, fx->camera_path));
  assert_non_null (strstr (err->message, "other.yml"));
  g_clear_error (&err);
  gst_message_unref (msg);
  gst_harness_teardown (h);
  gst_object_unref (pnp);
}

/* pnp answers apriltagdetect's camera query with its camera file, and only when it has one. */
static void
test_camera_query (void **state)
{
  Fixture *fx = *state;
  for (int with = 0; with < 2; with++) {
    GstElement *pnp = new_pnp (fx, fx->lut_path, with ? fx->camera_path : NULL);
    GstHarness *h = gst_harness_new_with_element (pnp, "sink", "src");
    GstQuery *q = gst_query_new_custom (GST_QUERY_CUSTOM,
        gst_structure_new_empty (TAGPOSE_CAMERA_QUERY));
    const gchar *location;

    gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=2448,height=2048");
    assert_int_equal (gst_pad_peer_query (h->srcpad, q), with);
    location = gst_structure_get_string (gst_query_get_structure (q), "location");
    if (with)
      assert_string_equal (location, fx->camera_path);
    else
      assert_null (location);
    gst_query_unref (q);
    gst_harness_teardown (h);
    gst_object_unref (pnp);
  }
}

/* A distorted lens given to pnp alone, with corners measured without it: one warning. */
static void
test_lens_without_corner_model_warns (void **state)
{
  Fixture *fx = *state;
  TpCamera distorted = fx->cam;
  char *path;
  GstElement *pnp;
  GstHarness *h;
  GstMessage *msg;
  GError *err = NULL;

  distorted.n_dist = 5;
  distorted.dist[0] = -0.05;
  if (fx->tmpdir == NULL)
    fx->tmpdir = tp_test_tmpdir ();
  path = g_build_filename (fx->tmpdir, "distorted.yml", NULL);
  assert_true (tp_camera_save (&distorted, path, &err));
  pnp = new_pnp (fx, fx->lut_path, path);
  h = gst_harness_new_with_element (pnp, "sink", "src");
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=2448,height=2048");
  for (int i = 0; i < 3; i++)
    gst_buffer_unref (push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags));
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_parse_warning (msg, &err, NULL);
  assert_non_null (strstr (err->message, "without the lens model"));
  assert_non_null (strstr (err->message, path));
  g_clear_error (&err);
  gst_message_unref (msg);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  gst_harness_teardown (h);
  gst_object_unref (pnp);
  g_free (path);
}

/* The files are read at start: a new path while running is refused, and used after a restart. */
static void
test_paths_fixed_while_running (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "sqpnp", "per-tag", fx->cam.width, fx->cam.height);
  gchar *lut;

  g_object_set (h->element, "tag-lut", "/nonexistent/other.lut", NULL);
  g_object_get (h->element, "tag-lut", &lut, NULL);
  assert_string_equal (lut, fx->lut_path);
  g_free (lut);
  gst_buffer_unref (push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags));

  assert_int_equal (gst_element_set_state (h->element, GST_STATE_READY),
      GST_STATE_CHANGE_SUCCESS);
  g_object_set (h->element, "tag-lut", "/nonexistent/other.lut", NULL);
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_PAUSED),
      GST_STATE_CHANGE_FAILURE);
  gst_harness_teardown (h);
}

/* A new tag-lut or camera while playing is refused with a warning naming the property and both
 * paths; the properties read back the files in use, the poses are still solved with them, and
 * a restart loads them again (the refused paths would not load). */
static void
test_paths_change_refused_while_playing (void **state)
{
  Fixture *fx = *state;
  GstHarness *h = new_harness (fx, "sqpnp", "per-tag", fx->cam.width, fx->cam.height);
  char *other_lut = write_tmp (fx, "other.lut", "not a LUT\n");
  char *other_cam = write_tmp (fx, "other.yml", "not a camera\n");
  gchar *lut, *camera;
  GstBuffer *out;
  TagposePoseMeta *meta;

  g_object_set (h->element, "tag-lut", other_lut, NULL);
  assert_change_refused (fx->bus, "tag-lut", fx->lut_path, other_lut);
  g_object_set (h->element, "camera", other_cam, NULL);
  assert_change_refused (fx->bus, "camera", fx->camera_path, other_cam);
  /* The paths in use are no change. */
  g_object_set (h->element, "tag-lut", fx->lut_path, "camera", fx->camera_path, NULL);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  g_object_get (h->element, "tag-lut", &lut, "camera", &camera, NULL);
  assert_string_equal (lut, fx->lut_path);
  assert_string_equal (camera, fx->camera_path);
  g_free (lut);
  g_free (camera);

  out = push_detections (fx, h, "tag36h11", fx->tags, fx->n_tags);
  meta = gst_buffer_get_tagpose_pose_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_unknown, 0);
  assert_int_equal (meta->n_tag_poses, fx->n_tags);
  for (guint i = 0; i < meta->n_tag_poses; i++)
    assert_pose_near (&meta->tag_poses[i].array_in_camera, &fx->truth);
  gst_buffer_unref (out);

  assert_int_equal (gst_element_set_state (h->element, GST_STATE_READY),
      GST_STATE_CHANGE_SUCCESS);
  assert_int_not_equal (gst_element_set_state (h->element, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR));
  gst_harness_teardown (h);
  g_free (other_lut);
  g_free (other_cam);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_defaults),
    cmocka_unit_test_setup_teardown (test_all_solvers, setup, teardown),
    cmocka_unit_test_setup_teardown (test_other_family_warns_once, setup, teardown),
    cmocka_unit_test_setup_teardown (test_unknown_ids_warn_once, setup, teardown),
    cmocka_unit_test_setup_teardown (test_max_rms_px, setup, teardown),
    cmocka_unit_test_setup_teardown (test_joint_rejects_bad_tag, setup, teardown),
    cmocka_unit_test_setup_teardown (test_empty_and_missing_detections, setup, teardown),
    cmocka_unit_test_setup_teardown (test_pixels_untouched, setup, teardown),
    cmocka_unit_test_setup_teardown (test_solver_and_mode_while_playing, setup, teardown),
    cmocka_unit_test_setup_teardown (test_replaces_old_pose_meta, setup, teardown),
    cmocka_unit_test_setup_teardown (test_caps_size_warning, setup, teardown),
    cmocka_unit_test_setup_teardown (test_camera_given_once, setup, teardown),
    cmocka_unit_test_setup_teardown (test_camera_query, setup, teardown),
    cmocka_unit_test_setup_teardown (test_lens_without_corner_model_warns, setup, teardown),
    cmocka_unit_test_setup_teardown (test_bad_files, setup, teardown),
    cmocka_unit_test_setup_teardown (test_paths_fixed_while_running, setup, teardown),
    cmocka_unit_test_setup_teardown (test_paths_change_refused_while_playing, setup, teardown),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
