/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-element-madfuse.c — the madfuse element on hand-made pose metas.
 *
 * Per-tag poses scatter by a few micrometres about a known pose; the expected fused values are
 * computed here from the same inputs (plain or weighted means of the inliers).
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

#define WIDTH 640
#define HEIGHT 480
#define CAPS "video/x-raw,format=GRAY8,width=640,height=480,framerate=30/1"
#define EXACT 1e-9              /* mm or rad: fused values are plain arithmetic on the inputs */

/* The true array pose: 48 mm in front of the camera, slightly tilted. */
static const double TRUE_XYZ[3] = { 0.1, -0.2, 48.0 };
static const double TRUE_EULER_DEG[3] = { 0.5, -0.3, 2.0 };

typedef struct {
  GstHarness *h;
  GstBus *bus;
} Fixture;

static int
setup (void **state)
{
  Fixture *fx = g_new0 (Fixture, 1);

  fx->h = gst_harness_new ("madfuse");
  fx->bus = gst_bus_new ();
  gst_element_set_bus (fx->h->element, fx->bus);
  gst_harness_set_src_caps_str (fx->h, CAPS);
  *state = fx;
  return 0;
}

static int
teardown (void **state)
{
  Fixture *fx = *state;

  /* Queued messages hold the element, and the element this bus: drop them. */
  gst_element_set_bus (fx->h->element, NULL);
  gst_bus_set_flushing (fx->bus, TRUE);
  gst_harness_teardown (fx->h);
  gst_object_unref (fx->bus);
  g_free (fx);
  return 0;
}

/* A tag pose at the true pose moved by @d (mm) and rotated about z by @drz_deg more. */
static TagposeTagPose
tag_pose (gint id, const double d[3], double drz_deg, double cx, double cy, double weight)
{
  TagposeTagPose p = {.tag_id = id,.rms_px = 0.01 * (id + 1),.center = {cx, cy},
    .weight = weight,.inlier = TRUE
  };

  tp_pose_from_xyz_euler_deg (TRUE_XYZ[0] + d[0], TRUE_XYZ[1] + d[1], TRUE_XYZ[2] + d[2],
      TRUE_EULER_DEG[0], TRUE_EULER_DEG[1], TRUE_EULER_DEG[2] + drz_deg, &p.array_in_camera);
  return p;
}

/* Pushes a buffer carrying a per-tag pose meta with @poses and returns the output buffer. */
static GstBuffer *
push_tag_poses (GstHarness * h, const TagposeTagPose * poses, guint n)
{
  GstBuffer *buf = gst_harness_create_buffer (h, WIDTH * HEIGHT);
  TagposePoseMeta *meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp",
      TAGPOSE_POSE_MODE_PER_TAG, 1.0);

  tagpose_pose_meta_set_tag_poses (meta, poses, n);
  assert_int_equal (gst_harness_push (h, buf), GST_FLOW_OK);
  return gst_harness_pull (h);
}

/* Pushes a joint pose meta at x = @x mm (else the true pose), rotated about z by @rz_deg, with
 * @flags on the buffer, and returns the output buffer. */
static GstBuffer *
push_joint (GstHarness * h, gboolean valid, double x, double rz_deg, guint n_used,
    GstBufferFlags flags)
{
  GstBuffer *buf = gst_harness_create_buffer (h, WIDTH * HEIGHT);
  TagposePoseMeta *meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp",
      TAGPOSE_POSE_MODE_JOINT, 1.0);

  GST_BUFFER_FLAG_SET (buf, flags);
  meta->joint_valid = valid;
  tp_pose_from_xyz_euler_deg (x, TRUE_XYZ[1], TRUE_XYZ[2], TRUE_EULER_DEG[0],
      TRUE_EULER_DEG[1], rz_deg, &meta->joint);
  meta->joint_rms_px = 0.125;
  meta->joint_n_used = n_used;
  meta->joint_n_rejected = 1;
  assert_int_equal (gst_harness_push (h, buf), GST_FLOW_OK);
  return gst_harness_pull (h);
}

static TagposePoseMeta *
get_done_meta (GstBuffer * buf)
{
  TagposePoseMeta *meta = gst_buffer_get_tagpose_pose_meta (buf);

  assert_non_null (meta);
  assert_true (meta->fused_done);
  return meta;
}

/* Weighted mean of the translations of the poses with @use[i]; @w may be NULL. */
static void
mean_translation (const TagposeTagPose * poses, const gboolean * use, const double *w,
    guint n, double out[3])
{
  double sum_w = 0;

  memset (out, 0, 3 * sizeof (double));
  for (guint i = 0; i < n; i++) {
    double wi = w ? w[i] : 1.0;

    if (use && !use[i])
      continue;
    for (int k = 0; k < 3; k++)
      out[k] += wi * poses[i].array_in_camera.t[k];
    sum_w += wi;
  }
  for (int k = 0; k < 3; k++)
    out[k] /= sum_w;
}

static void
assert_translation_near (const double got[3], const double want[3], double tol)
{
  for (int k = 0; k < 3; k++)
    assert_true (fabs (got[k] - want[k]) <= tol);
}

/* Nine tags scattering by <= 2 µm plus one 0.5 mm off in x. */
#define N_SCATTER 10
#define OUTLIER 9
static void
make_scatter (TagposeTagPose poses[N_SCATTER])
{
  static const double um[N_SCATTER][3] = {
    {1, -0.5, 2}, {-1, 1, -2}, {2, 0, 1}, {-2, -1, -1}, {0, 2, 0},
    {1, -2, 0.5}, {-1, 0.5, -0.5}, {0.5, 1.5, 1.5}, {-0.5, -1.5, -1.5}, {500, 0, 0},
  };

  for (guint i = 0; i < N_SCATTER; i++) {
    double d[3] = { um[i][0] * 1e-3, um[i][1] * 1e-3, um[i][2] * 1e-3 };
    poses[i] = tag_pose (i, d, 0, 100 + 40 * i, 240, 1.0);
  }
}

static void
test_outlier_rejected (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_SCATTER];
  gboolean use[N_SCATTER];
  double want[3];
  TpPose truth;
  GstBuffer *out;
  TagposePoseMeta *meta;

  make_scatter (poses);
  for (guint i = 0; i < N_SCATTER; i++)
    use[i] = i != OUTLIER;
  mean_translation (poses, use, NULL, N_SCATTER, want);
  tp_pose_from_xyz_euler_deg (TRUE_XYZ[0], TRUE_XYZ[1], TRUE_XYZ[2], TRUE_EULER_DEG[0],
      TRUE_EULER_DEG[1], TRUE_EULER_DEG[2], &truth);

  out = push_tag_poses (fx->h, poses, N_SCATTER);
  meta = get_done_meta (out);
  assert_true (meta->fused_valid);
  assert_int_equal (meta->fused_n_used, N_SCATTER - 1);
  assert_int_equal (meta->fused_n_rejected, 1);
  for (guint i = 0; i < N_SCATTER; i++)
    assert_int_equal (meta->tag_poses[i].inlier, use[i]);
  assert_translation_near (meta->fused.t, want, EXACT);
  assert_true (fabs (meta->fused.t[0] - TRUE_XYZ[0]) < 1e-3);
  assert_true (tp_rot_angle_between (meta->fused.R, truth.R) < EXACT);
  /* The mean of the inliers' RMS values (0.01·(id + 1) px). */
  assert_true (fabs (meta->fused_rms_px - 0.05) < EXACT);
  gst_buffer_unref (out);
}

static void
test_threshold_zero_keeps_all (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_SCATTER];
  double want[3];
  GstBuffer *out;
  TagposePoseMeta *meta;

  make_scatter (poses);
  mean_translation (poses, NULL, NULL, N_SCATTER, want);
  g_object_set (fx->h->element, "mad-threshold", 0.0, NULL);

  out = push_tag_poses (fx->h, poses, N_SCATTER);
  meta = get_done_meta (out);
  assert_true (meta->fused_valid);
  assert_int_equal (meta->fused_n_used, N_SCATTER);
  assert_int_equal (meta->fused_n_rejected, 0);
  for (guint i = 0; i < N_SCATTER; i++)
    assert_true (meta->tag_poses[i].inlier);
  assert_translation_near (meta->fused.t, want, EXACT);
  gst_buffer_unref (out);
}

/* Eq. (11) of the paper, floored as documented in tp-fusion.h. */
static double
center_weight (double m, double wmax, double cx, double cy, const double c[2])
{
  double w = m * (pow (c[0] / cx - 1, 2) + pow (c[1] / cy - 1, 2)) + wmax;
  return MAX (w, 1e-3);
}

/* Three tags, x 0, 3 and 6 µm, at the image centre, a corner and an edge, LUT weights 1, 2, 5. */
#define N_WEIGHTED 3
static void
make_weighted (TagposeTagPose poses[N_WEIGHTED])
{
  static const double centers[N_WEIGHTED][2] = { {319.5, 239.5}, {0, 0}, {639, 100} };
  static const double lut_w[N_WEIGHTED] = { 1, 2, 5 };

  for (guint i = 0; i < N_WEIGHTED; i++) {
    double d[3] = { 3e-3 * i, 0, 0 };
    poses[i] = tag_pose (i, d, 0, centers[i][0], centers[i][1], lut_w[i]);
  }
}

/* Pushes the weighted set with rejection off and checks the fused x against @w. */
static void
check_weighted (GstHarness * h, const double w[N_WEIGHTED])
{
  TagposeTagPose poses[N_WEIGHTED];
  double want[3];
  GstBuffer *out;
  TagposePoseMeta *meta;

  make_weighted (poses);
  mean_translation (poses, NULL, w, N_WEIGHTED, want);
  g_object_set (h->element, "mad-threshold", 0.0, NULL);
  out = push_tag_poses (h, poses, N_WEIGHTED);
  meta = get_done_meta (out);
  assert_true (meta->fused_valid);
  assert_translation_near (meta->fused.t, want, EXACT);
  gst_buffer_unref (out);
}

static void
test_weighting_none (void **state)
{
  Fixture *fx = *state;
  const double w[N_WEIGHTED] = { 1, 1, 1 };
  gint weighting;

  g_object_get (fx->h->element, "weighting", &weighting, NULL);
  assert_int_equal (weighting, TP_WEIGHT_NONE);
  check_weighted (fx->h, w);
}

static void
test_weighting_lut (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_WEIGHTED];
  double w[N_WEIGHTED];

  make_weighted (poses);
  for (guint i = 0; i < N_WEIGHTED; i++)
    w[i] = poses[i].weight;
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "lut");
  check_weighted (fx->h, w);
}

static void
test_weighting_center_image_centre (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_WEIGHTED];
  double w[N_WEIGHTED];
  const double m = -0.25, wmax = 2.0;
  /* The image centre in OpenCV pixels, from the caps' 640×480. */
  const double cx = (WIDTH - 1) / 2.0, cy = (HEIGHT - 1) / 2.0;

  make_weighted (poses);
  for (guint i = 0; i < N_WEIGHTED; i++)
    w[i] = center_weight (m, wmax, cx, cy, poses[i].center);
  assert_true (w[0] > w[2] && w[2] > w[1]);
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "center");
  g_object_set (fx->h->element, "center-m", m, "center-wmax", wmax, NULL);
  check_weighted (fx->h, w);
}

static void
test_weighting_center_explicit_centre (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_WEIGHTED];
  double w[N_WEIGHTED];
  const double defaults_m = -0.4, defaults_wmax = 1.0, cx = 600, cy = 120;

  make_weighted (poses);
  for (guint i = 0; i < N_WEIGHTED; i++)
    w[i] = center_weight (defaults_m, defaults_wmax, cx, cy, poses[i].center);
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "center");
  g_object_set (fx->h->element, "center-x", cx, "center-y", cy, NULL);
  check_weighted (fx->h, w);
}

/* Without a size in the caps the image centre is unknown: centre weighting must refuse. */
static void
test_weighting_center_needs_centre (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_WEIGHTED];
  GstBuffer *buf;
  GstMessage *msg;

  make_weighted (poses);
  gst_harness_set_src_caps_str (fx->h, "video/x-raw");
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "center");
  buf = gst_harness_create_buffer (fx->h, 16);
  tagpose_pose_meta_set_tag_poses (gst_buffer_add_tagpose_pose_meta (buf, "sqpnp",
          TAGPOSE_POSE_MODE_PER_TAG, 1.0), poses, N_WEIGHTED);
  assert_int_equal (gst_harness_push (fx->h, buf), GST_FLOW_NOT_NEGOTIATED);
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_unref (msg);

  /* An explicit centre makes it work again. */
  g_object_set (fx->h->element, "center-x", 300.0, "center-y", 200.0, NULL);
  gst_buffer_unref (push_tag_poses (fx->h, poses, N_WEIGHTED));
}

/* Pushes joint poses at @xs and checks the fused x values against @want (NAN: invalid). */
static void
check_averages (GstHarness * h, const double *xs, const GstBufferFlags * flags,
    const double *want, guint n)
{
  for (guint i = 0; i < n; i++) {
    GstBuffer *out = push_joint (h, !isnan (xs[i]), isnan (xs[i]) ? 0 : xs[i],
        TRUE_EULER_DEG[2], 5, flags ? flags[i] : 0);
    TagposePoseMeta *meta = get_done_meta (out);

    assert_int_equal (meta->fused_valid, !isnan (want[i]));
    if (!isnan (want[i]))
      assert_true (fabs (meta->fused.t[0] - want[i]) < EXACT);
    gst_buffer_unref (out);
  }
}

static void
test_window_average (void **state)
{
  Fixture *fx = *state;
  /* An invalid frame neither breaks nor enters the average; DISCONT restarts it. */
  const double xs[] = { 1, 2, NAN, 4, 10, 20 };
  const GstBufferFlags flags[] = { 0, 0, 0, 0, GST_BUFFER_FLAG_DISCONT, 0 };
  const double want[] = { 1, 1.5, NAN, 3, 10, 15 };

  g_object_set (fx->h->element, "window", 2, NULL);
  check_averages (fx->h, xs, flags, want, G_N_ELEMENTS (xs));
}

static void
test_window_rotation_average (void **state)
{
  Fixture *fx = *state;
  GstBuffer *out;
  TagposePoseMeta *meta;
  double euler[3];

  g_object_set (fx->h->element, "window", 8, NULL);
  gst_buffer_unref (push_joint (fx->h, TRUE, 0, 1.0, 5, 0));
  out = push_joint (fx->h, TRUE, 0, 3.0, 5, 0);
  meta = get_done_meta (out);
  /* The rotations differ by 2° about the same axis: their mean lies half-way. */
  tp_pose_to_xyz_euler_deg (&meta->fused, NULL, euler);
  assert_true (fabs (euler[0] - TRUE_EULER_DEG[0]) < 1e-9);
  assert_true (fabs (euler[1] - TRUE_EULER_DEG[1]) < 1e-9);
  assert_true (fabs (euler[2] - 2.0) < 1e-9);
  gst_buffer_unref (out);
}

static void
test_window_reset_on_flush_and_change (void **state)
{
  Fixture *fx = *state;
  const double before[] = { 1, 3 }, want_before[] = { 1, 2 };
  const double after[] = { 7, 9 }, want_after[] = { 7, 8 };
  const double single[] = { 11, 13 };
  GstSegment segment;

  g_object_set (fx->h->element, "window", 4, NULL);
  check_averages (fx->h, before, NULL, want_before, 2);
  assert_true (gst_harness_push_event (fx->h, gst_event_new_flush_start ()));
  assert_true (gst_harness_push_event (fx->h, gst_event_new_flush_stop (TRUE)));
  gst_segment_init (&segment, GST_FORMAT_TIME);
  assert_true (gst_harness_push_event (fx->h, gst_event_new_segment (&segment)));
  check_averages (fx->h, after, NULL, want_after, 2);
  /* A new window, set while playing, starts afresh; window=1 is no averaging. */
  g_object_set (fx->h->element, "window", 1, NULL);
  check_averages (fx->h, single, NULL, single, 2);
}

static void
test_joint_passthrough (void **state)
{
  Fixture *fx = *state;
  GstBuffer *out = push_joint (fx->h, TRUE, 0.75, 4.0, 6, 0);
  TagposePoseMeta *meta = get_done_meta (out);

  assert_true (meta->fused_valid);
  assert_memory_equal (&meta->fused, &meta->joint, sizeof (TpPose));
  assert_int_equal (meta->fused_n_used, 6);
  assert_int_equal (meta->fused_n_rejected, 1);
  assert_true (meta->fused_rms_px == 0.125);
  gst_buffer_unref (out);

  out = push_joint (fx->h, FALSE, 0, 0, 0, 0);
  meta = get_done_meta (out);
  assert_false (meta->fused_valid);
  gst_buffer_unref (out);
}

/* Issue 10.5: a fused pose with z = inf was flagged valid. A tag pose that is not finite is an
 * outlier, a joint pose that is not finite gives no fused pose, and neither reaches the moving
 * average. */
static void
test_non_finite_never_valid (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_SCATTER];
  gboolean use[N_SCATTER];
  double want[3];
  GstBuffer *out;
  TagposePoseMeta *meta;

  g_object_set (fx->h->element, "window", 4, NULL);
  make_scatter (poses);
  poses[2].array_in_camera.t[2] = INFINITY;
  poses[5].array_in_camera.R[0] = NAN;
  for (guint i = 0; i < N_SCATTER; i++)
    use[i] = i != 2 && i != 5 && i != OUTLIER;
  mean_translation (poses, use, NULL, N_SCATTER, want);
  out = push_tag_poses (fx->h, poses, N_SCATTER);
  meta = get_done_meta (out);
  assert_true (meta->fused_valid);
  assert_int_equal (meta->fused_n_used, N_SCATTER - 3);
  for (guint i = 0; i < N_SCATTER; i++)
    assert_int_equal (meta->tag_poses[i].inlier, use[i]);
  assert_translation_near (meta->fused.t, want, EXACT);
  gst_buffer_unref (out);

  /* Only non-finite tag poses, then a joint pose flagged valid at z = inf: invalid. */
  out = push_tag_poses (fx->h, poses + 2, 1);
  assert_false (get_done_meta (out)->fused_valid);
  gst_buffer_unref (out);
  out = push_joint (fx->h, TRUE, INFINITY, 0, 6, 0);
  meta = get_done_meta (out);
  assert_false (meta->fused_valid);
  gst_buffer_unref (out);

  /* The average still holds only the first frame's pose. */
  out = push_tag_poses (fx->h, poses, N_SCATTER);
  meta = get_done_meta (out);
  assert_true (meta->fused_valid);
  assert_translation_near (meta->fused.t, want, EXACT);
  gst_buffer_unref (out);
}

static void
test_min_tags (void **state)
{
  Fixture *fx = *state;
  TagposeTagPose poses[N_WEIGHTED];
  GstBuffer *out;

  make_weighted (poses);
  g_object_set (fx->h->element, "min-tags", 4, NULL);
  out = push_tag_poses (fx->h, poses, N_WEIGHTED);
  assert_false (get_done_meta (out)->fused_valid);
  gst_buffer_unref (out);
  out = push_joint (fx->h, TRUE, 0, 0, 3, 0);
  assert_false (get_done_meta (out)->fused_valid);
  gst_buffer_unref (out);

  g_object_set (fx->h->element, "min-tags", 3, NULL);
  out = push_tag_poses (fx->h, poses, N_WEIGHTED);
  assert_true (get_done_meta (out)->fused_valid);
  gst_buffer_unref (out);
  out = push_joint (fx->h, TRUE, 0, 0, 3, 0);
  assert_true (get_done_meta (out)->fused_valid);
  gst_buffer_unref (out);
}

static void
test_no_tags (void **state)
{
  Fixture *fx = *state;
  GstBuffer *out = push_tag_poses (fx->h, NULL, 0);
  TagposePoseMeta *meta = get_done_meta (out);

  assert_false (meta->fused_valid);
  assert_int_equal (meta->fused_n_used, 0);
  gst_buffer_unref (out);
}

/* Buffers without a pose meta pass unchanged (also when not writable), with one warning for
 * the stream. */
static void
test_no_pose_meta_warns_once (void **state)
{
  Fixture *fx = *state;
  const gsize size = WIDTH * HEIGHT;
  guint8 *pattern = g_malloc (size);
  GstMessage *msg;

  for (gsize i = 0; i < size; i++)
    pattern[i] = (guint8) (i * 7);
  for (int i = 0; i < 2; i++) {
    GstBuffer *in = gst_harness_create_buffer (fx->h, size);
    GstBuffer *out;

    gst_buffer_fill (in, 0, pattern, size);
    assert_int_equal (gst_harness_push (fx->h, gst_buffer_ref (in)), GST_FLOW_OK);
    out = gst_harness_pull (fx->h);
    assert_null (gst_buffer_get_tagpose_pose_meta (out));
    assert_int_equal (gst_buffer_get_size (out), size);
    assert_int_equal (gst_buffer_memcmp (out, 0, pattern, size), 0);
    gst_buffer_unref (out);
    gst_buffer_unref (in);
  }
  msg = gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_unref (msg);
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_WARNING));
  g_free (pattern);
}

static void
test_property_defaults (void **state)
{
  Fixture *fx = *state;
  TpFusionParams defaults;
  gdouble mad, m, wmax, cx, cy;
  guint window, min_tags;

  tp_fusion_params_init (&defaults);
  g_object_get (fx->h->element, "mad-threshold", &mad, "center-m", &m, "center-wmax", &wmax,
      "center-x", &cx, "center-y", &cy, "window", &window, "min-tags", &min_tags, NULL);
  assert_true (mad == 3.0 && mad == defaults.mad_threshold);
  assert_true (m == defaults.center_m && wmax == defaults.center_wmax);
  assert_true (cx == -1.0 && cy == -1.0);
  assert_int_equal (window, 1);
  assert_int_equal (min_tags, 1);
}

/* center-x / center-y accept every value of their range [-1, G_MAXDOUBLE], and each is used:
 * eq. (11) divides the tag centres by the optical centre, so a positive value is the centre
 * and 0 or less (the default -1, and 0) take the image centre from the caps. */
static void
test_center_xy_range (void **state)
{
  Fixture *fx = *state;
  GParamSpecDouble *spec = G_PARAM_SPEC_DOUBLE (g_object_class_find_property
      (G_OBJECT_GET_CLASS (fx->h->element), "center-x"));
  const double img_cx = (WIDTH - 1) / 2.0, img_cy = (HEIGHT - 1) / 2.0;
  const struct { double x, y, cx, cy; } cases[] = {
    {0, 0, img_cx, img_cy},
    {spec->minimum, spec->minimum, img_cx, img_cy},     /* -1, the default */
    {-0.5, 0, img_cx, img_cy},
    {0, 200, img_cx, 200},
    {600, 0, 600, img_cy},
    {G_MINDOUBLE, 1, G_MINDOUBLE, 1},                   /* the smallest positive centre */
    {spec->maximum, spec->maximum, spec->maximum, spec->maximum},
  };
  TagposeTagPose poses[N_WEIGHTED];

  assert_true (spec->minimum == -1.0 && spec->maximum == G_MAXDOUBLE);
  make_weighted (poses);
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "center");
  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    double w[N_WEIGHTED], x, y;

    g_object_set (fx->h->element, "center-x", cases[i].x, "center-y", cases[i].y, NULL);
    g_object_get (fx->h->element, "center-x", &x, "center-y", &y, NULL);
    assert_true (x == cases[i].x && y == cases[i].y);
    for (guint k = 0; k < N_WEIGHTED; k++)
      w[k] = center_weight (-0.4, 1.0, cases[i].cx, cases[i].cy, poses[k].center);
    check_weighted (fx->h, w);
  }
  assert_null (gst_bus_pop_filtered (fx->bus, GST_MESSAGE_ERROR));
}

/* The ends of the center-m (<= 0) and center-wmax ranges give the eq. (11) weighted mean, never
 * a NaN pose. */
static void
test_center_weight_range (void **state)
{
  Fixture *fx = *state;
  GObjectClass *klass = G_OBJECT_GET_CLASS (fx->h->element);
  GParamSpecDouble *m_spec =
      G_PARAM_SPEC_DOUBLE (g_object_class_find_property (klass, "center-m"));
  GParamSpecDouble *w_spec =
      G_PARAM_SPEC_DOUBLE (g_object_class_find_property (klass, "center-wmax"));
  const double ms[] = { m_spec->minimum, -0.4, m_spec->maximum };
  const double wmaxs[] = { w_spec->minimum, 1.0, w_spec->maximum };
  const double cx = (WIDTH - 1) / 2.0, cy = (HEIGHT - 1) / 2.0;
  TagposeTagPose poses[N_WEIGHTED];

  assert_true (m_spec->minimum == -G_MAXDOUBLE && m_spec->maximum == 0.0);
  assert_true (w_spec->minimum == 0.0 && w_spec->maximum == 1e6);
  make_weighted (poses);
  gst_util_set_object_arg (G_OBJECT (fx->h->element), "weighting", "center");
  for (guint i = 0; i < G_N_ELEMENTS (ms); i++)
    for (guint j = 0; j < G_N_ELEMENTS (wmaxs); j++) {
      double w[N_WEIGHTED], m, wmax;

      g_object_set (fx->h->element, "center-m", ms[i], "center-wmax", wmaxs[j], NULL);
      g_object_get (fx->h->element, "center-m", &m, "center-wmax", &wmax, NULL);
      assert_true (m == ms[i] && wmax == wmaxs[j]);
      for (guint k = 0; k < N_WEIGHTED; k++)
        w[k] = center_weight (ms[i], wmaxs[j], cx, cy, poses[k].center);
      check_weighted (fx->h, w);
    }
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown (test_outlier_rejected, setup, teardown),
    cmocka_unit_test_setup_teardown (test_threshold_zero_keeps_all, setup, teardown),
    cmocka_unit_test_setup_teardown (test_weighting_none, setup, teardown),
    cmocka_unit_test_setup_teardown (test_weighting_lut, setup, teardown),
    cmocka_unit_test_setup_teardown (test_weighting_center_image_centre, setup, teardown),
    cmocka_unit_test_setup_teardown (test_weighting_center_explicit_centre, setup, teardown),
    cmocka_unit_test_setup_teardown (test_weighting_center_needs_centre, setup, teardown),
    cmocka_unit_test_setup_teardown (test_window_average, setup, teardown),
    cmocka_unit_test_setup_teardown (test_window_rotation_average, setup, teardown),
    cmocka_unit_test_setup_teardown (test_window_reset_on_flush_and_change, setup, teardown),
    cmocka_unit_test_setup_teardown (test_joint_passthrough, setup, teardown),
    cmocka_unit_test_setup_teardown (test_non_finite_never_valid, setup, teardown),
    cmocka_unit_test_setup_teardown (test_min_tags, setup, teardown),
    cmocka_unit_test_setup_teardown (test_no_tags, setup, teardown),
    cmocka_unit_test_setup_teardown (test_no_pose_meta_warns_once, setup, teardown),
    cmocka_unit_test_setup_teardown (test_property_defaults, setup, teardown),
    cmocka_unit_test_setup_teardown (test_center_xy_range, setup, teardown),
    cmocka_unit_test_setup_teardown (test_center_weight_range, setup, teardown),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
