/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-meta.c — TagposeDetectionMeta and TagposePoseMeta: add/get, copy, rescale, tags. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <gst/check/gstharness.h>

#include "tagpose-meta.h"
#include "tp-test-util.h"

/* Two tags of a 640×480 image; coordinates chosen to be exact in binary. */
static void
make_tags (TagposeTag tags[2])
{
  memset (tags, 0, 2 * sizeof (TagposeTag));
  tags[0].id = 7;
  tags[0].hamming = 1;
  tags[0].decision_margin = 80.5f;
  tags[0].center[0] = 119.5;
  tags[0].center[1] = 99.5;
  const double c0[4][2] = { {99.5, 119.5}, {139.5, 119.5}, {139.5, 79.5}, {99.5, 79.5} };
  memcpy (tags[0].corners, c0, sizeof c0);
  tags[0].refined = TRUE;
  tags[0].bloom_px = 0.64;
  tags[0].saturated_fraction = 0.25f;
  tags[1].id = 3;
  tags[1].bloom_px = NAN;
  tags[1].decision_margin = 42.25f;
  tags[1].center[0] = 400.0;
  tags[1].center[1] = 300.0;
  const double c1[4][2] = { {380, 320}, {420, 320}, {420, 280}, {380, 280} };
  memcpy (tags[1].corners, c1, sizeof c1);
}

static TagposeTagPose
make_tag_pose (gint id, gdouble cx, gdouble cy)
{
  TagposeTagPose tp;

  memset (&tp, 0, sizeof tp);
  tp.tag_id = id;
  tp_pose_from_xyz_euler_deg (1.5 * id, -2.0, 500.0, 1.0, -2.0, 3.0 * id, &tp.array_in_camera);
  tp.rms_px = 0.03 * id;
  tp.ambiguity = 0.25;
  tp.center[0] = cx;
  tp.center[1] = cy;
  tp.weight = 1.0;
  tp.inlier = TRUE;
  return tp;
}

/* A buffer of a 640×480 GRAY8 frame (content irrelevant). */
static GstBuffer *
new_frame (void)
{
  return gst_buffer_new_allocate (NULL, 640 * 480, NULL);
}

/* The scale transform exactly as videoscale calls it. */
static gboolean
scale_meta (GstMeta *meta, GstBuffer *src, GstBuffer *dest, int in_w, int in_h, int out_w,
    int out_h)
{
  GstVideoInfo in_info, out_info;
  GstVideoMetaTransform trans = { &in_info, &out_info };

  gst_video_info_set_format (&in_info, GST_VIDEO_FORMAT_GRAY8, in_w, in_h);
  gst_video_info_set_format (&out_info, GST_VIDEO_FORMAT_GRAY8, out_w, out_h);
  return meta->info->transform_func (dest, meta, src, gst_video_meta_transform_scale_get_quark (),
      &trans);
}

/* Counts CRITICAL messages (from g_return_if_fail) instead of printing them. */
static guint n_criticals;

static void
count_criticals (const gchar *domain, GLogLevelFlags level, const gchar *message, gpointer data)
{
  if (level & G_LOG_LEVEL_CRITICAL)
    n_criticals++;
  else
    g_log_default_handler (domain, level, message, data);
}

/* ---- Detection meta ---- */

static void
test_detection_add_get (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeTag tags[2];
  TagposeDetectionMeta *meta;

  assert_null (gst_buffer_get_tagpose_detection_meta (buf));
  make_tags (tags);
  gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, tags, 2);
  /* The meta owns a copy: the caller's array may change afterwards. */
  tags[0].id = 99;

  meta = gst_buffer_get_tagpose_detection_meta (buf);
  assert_non_null (meta);
  assert_string_equal (g_quark_to_string (meta->family), "tag36h11");
  assert_int_equal (meta->width, 640);
  assert_int_equal (meta->height, 480);
  assert_int_equal (meta->n_tags, 2);
  assert_int_equal (meta->n_border_dropped, 0);
  assert_int_equal (meta->tags[0].id, 7);
  assert_int_equal (meta->tags[0].hamming, 1);
  assert_true (meta->tags[0].decision_margin == 80.5f);
  assert_double_near (meta->tags[0].corners[2][0], 139.5, 0);
  assert_int_equal (meta->tags[1].id, 3);
  assert_double_near (meta->tags[1].center[1], 300.0, 0);
  assert_false (GST_META_FLAG_IS_SET (meta, TAGPOSE_DETECTION_META_FLAG_FAILED));
  gst_buffer_unref (buf);
}

static void
test_detection_empty (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeDetectionMeta *meta;
  GstBuffer *copy;

  meta = gst_buffer_add_tagpose_detection_meta (buf, "tag25h9", 640, 480, NULL, 0);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 0);
  assert_null (meta->tags);

  copy = gst_buffer_copy (buf);
  meta = gst_buffer_get_tagpose_detection_meta (copy);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 0);
  assert_null (meta->tags);
  assert_string_equal (g_quark_to_string (meta->family), "tag25h9");
  gst_buffer_unref (copy);
  gst_buffer_unref (buf);
}

static void
test_detection_copy (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeTag tags[2];
  TagposeDetectionMeta *src, *dst;
  GstBuffer *copy;

  make_tags (tags);
  src = gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, tags, 2);
  src->n_border_dropped = 4;
  GST_META_FLAG_SET (src, TAGPOSE_DETECTION_META_FLAG_FAILED);

  copy = gst_buffer_copy (buf);
  dst = gst_buffer_get_tagpose_detection_meta (copy);
  assert_non_null (dst);
  assert_ptr_not_equal (dst, src);
  assert_ptr_not_equal (dst->tags, src->tags);
  assert_int_equal (dst->family, src->family);
  assert_int_equal (dst->width, 640);
  assert_int_equal (dst->height, 480);
  assert_int_equal (dst->n_tags, 2);
  assert_int_equal (dst->n_border_dropped, 4);
  assert_memory_equal (dst->tags, tags, 2 * sizeof (TagposeTag));
  assert_true (GST_META_FLAG_IS_SET (dst, TAGPOSE_DETECTION_META_FLAG_FAILED));

  /* Freeing the original must leave the copy intact (no shared array). */
  gst_buffer_unref (buf);
  assert_memory_equal (dst->tags, tags, 2 * sizeof (TagposeTag));
  gst_buffer_unref (copy);
}

/* A copy of a byte range of the frame no longer holds the image the coordinates refer to. */
static void
test_detection_region_copy_dropped (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeTag tags[2];
  GstBuffer *part;

  make_tags (tags);
  gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, tags, 2);
  part = gst_buffer_copy_region (buf, GST_BUFFER_COPY_ALL, 640, 640 * 100);
  assert_null (gst_buffer_get_tagpose_detection_meta (part));
  gst_buffer_unref (part);
  gst_buffer_unref (buf);
}

static void
test_detection_scale (void **state)
{
  GstBuffer *buf = new_frame ();
  GstBuffer *dest = gst_buffer_new_allocate (NULL, 320 * 240, NULL);
  TagposeTag tags[2];
  TagposeDetectionMeta *src, *dst;

  make_tags (tags);
  src = gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, tags, 2);
  src->n_border_dropped = 1;
  assert_true (scale_meta ((GstMeta *) src, buf, dest, 640, 480, 320, 240));

  dst = gst_buffer_get_tagpose_detection_meta (dest);
  assert_non_null (dst);
  assert_int_equal (dst->width, 320);
  assert_int_equal (dst->height, 240);
  assert_int_equal (dst->n_tags, 2);
  assert_int_equal (dst->n_border_dropped, 1);
  assert_int_equal (dst->tags[0].id, 7);
  /* Halving maps pixel edges onto pixel edges, x' = (x + 0.5) / 2 - 0.5: the edge at 99.5 goes
   * to the edge at 49.5, the pixel centre 400 to 199.75. */
  assert_double_near (dst->tags[0].corners[0][0], 49.5, 1e-12);
  assert_double_near (dst->tags[0].corners[0][1], 59.5, 1e-12);
  assert_double_near (dst->tags[0].corners[2][0], 69.5, 1e-12);
  assert_double_near (dst->tags[0].corners[2][1], 39.5, 1e-12);
  assert_double_near (dst->tags[0].center[0], 59.5, 1e-12);
  assert_double_near (dst->tags[0].center[1], 49.5, 1e-12);
  assert_double_near (dst->tags[1].center[0], 199.75, 1e-12);
  assert_double_near (dst->tags[1].center[1], 149.75, 1e-12);
  assert_double_near (dst->tags[1].corners[1][0], 209.75, 1e-12);
  /* The bloom is a length: halved; the rest is copied. */
  assert_double_near (dst->tags[0].bloom_px, 0.32, 1e-15);
  assert_true (isnan (dst->tags[1].bloom_px));
  assert_true (dst->tags[0].refined);
  assert_false (dst->tags[1].refined);
  assert_double_near (dst->tags[0].saturated_fraction, 0.25, 0);
  /* The source meta is untouched. */
  assert_double_near (src->tags[0].corners[0][0], 99.5, 0);
  gst_buffer_unref (dest);
  gst_buffer_unref (buf);
}

/* Anisotropic upscale: each axis uses its own ratio. */
static void
test_detection_scale_anisotropic (void **state)
{
  GstBuffer *buf = new_frame ();
  GstBuffer *dest = gst_buffer_new_allocate (NULL, 1280 * 240, NULL);
  TagposeTag tags[2];
  TagposeDetectionMeta *src, *dst;

  make_tags (tags);
  src = gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, tags, 2);
  assert_true (scale_meta ((GstMeta *) src, buf, dest, 640, 480, 1280, 240));
  dst = gst_buffer_get_tagpose_detection_meta (dest);
  assert_non_null (dst);
  /* x: (139.5 + 0.5) * 2 - 0.5; y: (79.5 + 0.5) / 2 - 0.5. */
  assert_double_near (dst->tags[0].corners[2][0], 279.5, 1e-12);
  assert_double_near (dst->tags[0].corners[2][1], 39.5, 1e-12);
  /* ×2 across, ×1/2 down: the bloom scales by their geometric mean, 1. */
  assert_double_near (dst->tags[0].bloom_px, 0.64, 1e-15);
  gst_buffer_unref (dest);
  gst_buffer_unref (buf);
}

/* An unknown transform is refused rather than copied blindly. */
static void
test_detection_unknown_transform (void **state)
{
  GstBuffer *buf = new_frame ();
  GstBuffer *dest = new_frame ();
  TagposeDetectionMeta *src;

  src = gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, NULL, 0);
  assert_false (src->meta.info->transform_func (dest, (GstMeta *) src, buf,
          g_quark_from_static_string ("tagpose-test-rotate"), NULL));
  assert_null (gst_buffer_get_tagpose_detection_meta (dest));
  gst_buffer_unref (dest);
  gst_buffer_unref (buf);
}

static void
test_api_tags (void **state)
{
  GType types[] = { TAGPOSE_DETECTION_META_API_TYPE, TAGPOSE_POSE_META_API_TYPE };

  for (guint i = 0; i < G_N_ELEMENTS (types); i++) {
    assert_true (gst_meta_api_type_has_tag (types[i], g_quark_from_string (GST_META_TAG_VIDEO_STR)));
    assert_true (gst_meta_api_type_has_tag (types[i],
            g_quark_from_string (GST_META_TAG_VIDEO_SIZE_STR)));
    assert_true (gst_meta_api_type_has_tag (types[i],
            g_quark_from_string (GST_META_TAG_VIDEO_ORIENTATION_STR)));
    assert_false (gst_meta_api_type_has_tag (types[i],
            g_quark_from_string (GST_META_TAG_VIDEO_COLORSPACE_STR)));
  }
}

/* A GRAY8 frame with a detection and a pose meta through the real videoscale (halving). */
static void
test_videoscale_element (void **state)
{
  GstHarness *h = gst_harness_new ("videoscale");
  GstBuffer *in, *out;
  TagposeTag tags[2];
  TagposeTagPose tp = make_tag_pose (7, 119.5, 99.5);
  TagposePoseMeta *pmeta;
  TagposeDetectionMeta *dmeta;

  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=640,height=480,"
      "framerate=30/1,pixel-aspect-ratio=1/1");
  gst_harness_set_sink_caps_str (h, "video/x-raw,format=GRAY8,width=320,height=240,"
      "pixel-aspect-ratio=1/1");
  in = new_frame ();
  make_tags (tags);
  gst_buffer_add_tagpose_detection_meta (in, "tag36h11", 640, 480, tags, 2);
  pmeta = gst_buffer_add_tagpose_pose_meta (in, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 1.0);
  tagpose_pose_meta_set_tag_poses (pmeta, &tp, 1);

  assert_int_equal (gst_harness_push (h, in), GST_FLOW_OK);
  out = gst_harness_pull (h);
  assert_non_null (out);
  dmeta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (dmeta);
  assert_int_equal (dmeta->width, 320);
  assert_double_near (dmeta->tags[0].corners[0][0], 49.5, 1e-12);
  assert_double_near (dmeta->tags[1].center[0], 199.75, 1e-12);
  pmeta = gst_buffer_get_tagpose_pose_meta (out);
  assert_non_null (pmeta);
  assert_int_equal (pmeta->n_tag_poses, 1);
  assert_double_near (pmeta->tag_poses[0].center[0], 59.5, 1e-12);
  assert_memory_equal (&pmeta->tag_poses[0].array_in_camera, &tp.array_in_camera, sizeof (TpPose));
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* videoflip moves pixels in ways a scale transform cannot express: the metas are dropped. */
static void
test_videoflip_drops (void **state)
{
  GstHarness *h = gst_harness_new ("videoflip");
  GstBuffer *in, *out;
  TagposeTag tags[2];
  guint8 first = 1, last = 2;

  gst_util_set_object_arg (G_OBJECT (h->element), "method", "horizontal-flip");
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=640,height=480,"
      "framerate=30/1");
  in = new_frame ();
  gst_buffer_memset (in, 0, 0, 640);
  gst_buffer_fill (in, 639, &last, 1);
  make_tags (tags);
  gst_buffer_add_tagpose_detection_meta (in, "tag36h11", 640, 480, tags, 2);
  gst_buffer_add_tagpose_pose_meta (in, "sqpnp", TAGPOSE_POSE_MODE_JOINT, 1.0);
  assert_int_equal (gst_harness_push (h, in), GST_FLOW_OK);
  out = gst_harness_pull (h);
  assert_non_null (out);
  /* The flip really happened: the last pixel of the first row is now the first. */
  gst_buffer_extract (out, 0, &first, 1);
  assert_int_equal (first, last);
  assert_null (gst_buffer_get_tagpose_detection_meta (out));
  assert_null (gst_buffer_get_tagpose_pose_meta (out));
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

static void
test_detection_bad_input (void **state)
{
  GstBuffer *buf = new_frame ();

  n_criticals = 0;
  g_log_set_default_handler (count_criticals, NULL);
  assert_null (gst_buffer_add_tagpose_detection_meta (buf, "tag36h11", 640, 480, NULL, 2));
  assert_null (gst_buffer_add_tagpose_detection_meta (NULL, "tag36h11", 640, 480, NULL, 0));
  g_log_set_default_handler (g_log_default_handler, NULL);
  assert_int_equal (n_criticals, 2);
  assert_null (gst_buffer_get_tagpose_detection_meta (buf));
  gst_buffer_unref (buf);
}

/* ---- Pose meta ---- */

static void
test_pose_add_defaults (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposePoseMeta *meta;
  TpPose identity;

  tp_pose_identity (&identity);
  assert_null (gst_buffer_get_tagpose_pose_meta (buf));
  gst_buffer_add_tagpose_pose_meta (buf, "ippe", TAGPOSE_POSE_MODE_JOINT, 0.001);
  meta = gst_buffer_get_tagpose_pose_meta (buf);
  assert_non_null (meta);
  assert_string_equal (g_quark_to_string (meta->solver), "ippe");
  assert_int_equal (meta->mode, TAGPOSE_POSE_MODE_JOINT);
  assert_double_near (meta->unit_in_mm, 0.001, 0);
  assert_int_equal (meta->n_unknown, 0);
  assert_int_equal (meta->n_failed, 0);
  assert_int_equal (meta->n_tag_poses, 0);
  assert_null (meta->tag_poses);
  assert_false (meta->joint_valid);
  assert_int_equal (meta->joint_n_used, 0);
  assert_int_equal (meta->joint_n_rejected, 0);
  assert_true (isnan (meta->joint_rms_px));
  assert_false (meta->fused_done);
  assert_false (meta->fused_valid);
  assert_int_equal (meta->fused_n_used, 0);
  assert_int_equal (meta->fused_n_rejected, 0);
  assert_true (isnan (meta->fused_rms_px));
  assert_memory_equal (&meta->joint, &identity, sizeof (TpPose));
  assert_memory_equal (&meta->fused, &identity, sizeof (TpPose));
  gst_buffer_unref (buf);
}

static void
test_pose_set_tag_poses (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeTagPose poses[3] = {
    make_tag_pose (1, 10, 20), make_tag_pose (2, 30, 40), make_tag_pose (3, 50, 60)
  };
  TagposePoseMeta *meta;

  meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 1.0);
  tagpose_pose_meta_set_tag_poses (meta, poses, 3);
  poses[0].tag_id = 100;
  assert_int_equal (meta->n_tag_poses, 3);
  assert_int_equal (meta->tag_poses[0].tag_id, 1);
  assert_memory_equal (&meta->tag_poses[2], &poses[2], sizeof (TagposeTagPose));

  /* Replacing with a part of its own array (madfuse keeping a subset) must work. */
  tagpose_pose_meta_set_tag_poses (meta, meta->tag_poses + 1, 2);
  assert_int_equal (meta->n_tag_poses, 2);
  assert_int_equal (meta->tag_poses[0].tag_id, 2);
  assert_int_equal (meta->tag_poses[1].tag_id, 3);

  tagpose_pose_meta_set_tag_poses (meta, NULL, 0);
  assert_int_equal (meta->n_tag_poses, 0);
  assert_null (meta->tag_poses);
  gst_buffer_unref (buf);
}

static void
test_pose_copy (void **state)
{
  GstBuffer *buf = new_frame ();
  TagposeTagPose poses[2] = { make_tag_pose (1, 10, 20), make_tag_pose (2, 30, 40) };
  TagposePoseMeta *src, *dst;
  GstBuffer *copy;

  src = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 25.4);
  tagpose_pose_meta_set_tag_poses (src, poses, 2);
  src->n_unknown = 3;
  src->n_failed = 1;
  src->fused_done = TRUE;
  src->fused_valid = TRUE;
  tp_pose_from_xyz_euler_deg (1, 2, 3, 4, 5, 6, &src->fused);
  src->fused_rms_px = 0.125;
  src->fused_n_used = 2;
  src->fused_n_rejected = 1;

  copy = gst_buffer_copy (buf);
  dst = gst_buffer_get_tagpose_pose_meta (copy);
  assert_non_null (dst);
  assert_ptr_not_equal (dst->tag_poses, src->tag_poses);
  assert_int_equal (dst->solver, src->solver);
  assert_int_equal (dst->mode, TAGPOSE_POSE_MODE_PER_TAG);
  assert_double_near (dst->unit_in_mm, 25.4, 0);
  assert_int_equal (dst->n_unknown, 3);
  assert_int_equal (dst->n_failed, 1);
  assert_int_equal (dst->n_tag_poses, 2);
  assert_memory_equal (dst->tag_poses, poses, sizeof poses);
  assert_true (dst->fused_done);
  assert_true (dst->fused_valid);
  assert_memory_equal (&dst->fused, &src->fused, sizeof (TpPose));
  assert_double_near (dst->fused_rms_px, 0.125, 0);
  assert_int_equal (dst->fused_n_used, 2);
  assert_int_equal (dst->fused_n_rejected, 1);
  assert_true (isnan (dst->joint_rms_px));

  gst_buffer_unref (buf);
  assert_memory_equal (dst->tag_poses, poses, sizeof poses);
  gst_buffer_unref (copy);
}

static void
test_pose_scale (void **state)
{
  GstBuffer *buf = new_frame ();
  GstBuffer *dest = gst_buffer_new_allocate (NULL, 320 * 240, NULL);
  TagposeTagPose poses[2] = { make_tag_pose (1, 99.5, 49.5), make_tag_pose (2, 400, 300) };
  TagposePoseMeta *src, *dst;

  src = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_JOINT, 1.0);
  tagpose_pose_meta_set_tag_poses (src, poses, 2);
  src->joint_valid = TRUE;
  tp_pose_from_xyz_euler_deg (-3, 2, 700, 0.5, 0, 90, &src->joint);
  src->joint_rms_px = 0.05;
  src->joint_n_used = 2;

  assert_true (scale_meta ((GstMeta *) src, buf, dest, 640, 480, 320, 240));
  dst = gst_buffer_get_tagpose_pose_meta (dest);
  assert_non_null (dst);
  assert_int_equal (dst->n_tag_poses, 2);
  assert_double_near (dst->tag_poses[0].center[0], 49.5, 1e-12);
  assert_double_near (dst->tag_poses[0].center[1], 24.5, 1e-12);
  assert_double_near (dst->tag_poses[1].center[0], 199.75, 1e-12);
  assert_double_near (dst->tag_poses[1].center[1], 149.75, 1e-12);
  /* Poses are independent of the image size: unchanged. */
  for (guint i = 0; i < 2; i++)
    assert_memory_equal (&dst->tag_poses[i].array_in_camera, &poses[i].array_in_camera,
        sizeof (TpPose));
  assert_true (dst->joint_valid);
  assert_memory_equal (&dst->joint, &src->joint, sizeof (TpPose));
  assert_double_near (dst->joint_rms_px, 0.05, 0);
  assert_int_equal (dst->joint_n_used, 2);
  gst_buffer_unref (dest);
  gst_buffer_unref (buf);
}

static void
test_pose_empty_copy (void **state)
{
  GstBuffer *buf = new_frame ();
  GstBuffer *copy;
  TagposePoseMeta *dst;

  gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 1.0);
  copy = gst_buffer_copy (buf);
  dst = gst_buffer_get_tagpose_pose_meta (copy);
  assert_non_null (dst);
  assert_int_equal (dst->n_tag_poses, 0);
  assert_null (dst->tag_poses);
  gst_buffer_unref (copy);
  gst_buffer_unref (buf);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_detection_add_get),
    cmocka_unit_test (test_detection_empty),
    cmocka_unit_test (test_detection_copy),
    cmocka_unit_test (test_detection_region_copy_dropped),
    cmocka_unit_test (test_detection_scale),
    cmocka_unit_test (test_detection_scale_anisotropic),
    cmocka_unit_test (test_detection_unknown_transform),
    cmocka_unit_test (test_detection_bad_input),
    cmocka_unit_test (test_api_tags),
    cmocka_unit_test (test_videoscale_element),
    cmocka_unit_test (test_videoflip_drops),
    cmocka_unit_test (test_pose_add_defaults),
    cmocka_unit_test (test_pose_set_tag_poses),
    cmocka_unit_test (test_pose_copy),
    cmocka_unit_test (test_pose_scale),
    cmocka_unit_test (test_pose_empty_copy),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
