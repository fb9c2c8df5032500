/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-element-apriltagdetect.c — the apriltagdetect element in a GstHarness. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <gst/check/gstharness.h>
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#include "tagpose-meta.h"
#include "tp-test-util.h"
#include "tp-test-gst.h"

/* Small frames keep the tests fast. The width is not a multiple of 4, so every format's luma
 * stride is larger than the width: a detector reading with the wrong stride sees a sheared
 * image. */
#define WIDTH 150
#define HEIGHT 110
#define MAGNIFY 8      /* px per tag module */
#define TAG_ID 42

/* The tag is drawn with edges on pixel boundaries, so its corners are known exactly. With
 * quad-decimate=1 and refine-edges=false libapriltag fits the quad's lines through the edge
 * pixels of these ideal step edges and lands on the boundaries to rounding. */
#define EXACT_TOLERANCE_PX 1e-6
/* With the default settings (decimation 2, edge refinement) the corners of ideal step edges
 * come out up to 1/8 px inside (libapriltag's refinement samples the gradient one pixel either
 * side). Still well below the 0.5 px a wrong pixel convention would add. */
#define DEFAULT_TOLERANCE_PX 0.25

typedef struct {
  double corners[4][2];   /* libapriltag order, OpenCV pixel convention */
  double center[2];
} ExpectedTag;

/* A @format frame: luma white with a tag36h11 tag @id whose top-left module corner is at
 * pixel (@ox, @oy), chroma neutral, luma row padding black. @expect receives the corners. */
static GstBuffer *
make_frame (GstVideoFormat format, int id, int ox, int oy, ExpectedTag *expect)
{
  apriltag_family_t *fam = tag36h11_create ();
  image_u8_t *im = apriltag_to_image (fam, id);
  int border = (fam->total_width - fam->width_at_border) / 2;
  GstVideoInfo info;
  GstVideoFrame frame;
  GstBuffer *buf;
  guint8 *luma;
  int stride;

  gst_video_info_set_format (&info, format, WIDTH, HEIGHT);
  buf = gst_buffer_new_allocate (NULL, info.size, NULL);
  gst_buffer_memset (buf, 0, 128, info.size);
  assert_true (gst_video_frame_map (&frame, &info, buf, GST_MAP_WRITE));
  luma = GST_VIDEO_FRAME_PLANE_DATA (&frame, 0);
  stride = GST_VIDEO_FRAME_PLANE_STRIDE (&frame, 0);
  assert_true (stride > WIDTH);
  for (int y = 0; y < HEIGHT; y++) {
    memset (luma + y * stride, 0, stride);
    for (int x = 0; x < WIDTH; x++) {
      int tx = (x - ox) / MAGNIFY, ty = (y - oy) / MAGNIFY;
      gboolean inside = x >= ox && y >= oy && tx < im->width && ty < im->height;
      luma[y * stride + x] = inside ? im->buf[ty * im->stride + tx] : 255;
    }
  }
  gst_video_frame_unmap (&frame);

  if (expect) {
    /* Black square from module @border to @border + width_at_border; pixel centres are at
     * integers, so a pixel boundary b is at b - 0.5. Corner 0 is bottom-left, then
     * counter-clockwise as seen in the image (libapriltag's order). */
    double x0 = ox + MAGNIFY * border - 0.5;
    double x1 = ox + MAGNIFY * (border + fam->width_at_border) - 0.5;
    double y0 = oy + MAGNIFY * border - 0.5;
    double y1 = oy + MAGNIFY * (border + fam->width_at_border) - 0.5;
    const double corners[4][2] = { {x0, y1}, {x1, y1}, {x1, y0}, {x0, y0} };
    memcpy (expect->corners, corners, sizeof corners);
    expect->center[0] = (x0 + x1) / 2;
    expect->center[1] = (y0 + y1) / 2;
  }

  free (im->buf);
  free (im);
  tag36h11_destroy (fam);
  return buf;
}

typedef enum { DEFAULT_SETTINGS, EXACT_SETTINGS } Settings;

/* A harness around apriltagdetect fed @format frames. DEFAULT_SETTINGS: the defaults but
 * quad-decimate=2 (auto decimation searches a first frame and the next ones differently, and
 * these tests compare frames); EXACT_SETTINGS: quad-decimate=1, refine-edges=false. */
static GstHarness *
new_harness (const char *format, Settings settings)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");
  char *caps = g_strdup_printf ("video/x-raw,format=%s,width=%d,height=%d,framerate=30/1",
      format, WIDTH, HEIGHT);

  if (settings == EXACT_SETTINGS)
    g_object_set (h->element, "quad-decimate", 1.0f, "refine-edges", FALSE, NULL);
  else
    g_object_set (h->element, "quad-decimate", 2.0f, NULL);
  gst_harness_set_src_caps_str (h, caps);
  g_free (caps);
  return h;
}

/* Pushes @in and returns the output buffer; fails the test if there is none. */
static GstBuffer *
push_pull (GstHarness *h, GstBuffer *in)
{
  GstBuffer *out;

  assert_int_equal (gst_harness_push (h, in), GST_FLOW_OK);
  out = gst_harness_pull (h);
  assert_non_null (out);
  return out;
}

static void
assert_tag_found (const TagposeDetectionMeta *meta, const ExpectedTag *expect, double tolerance)
{
  assert_non_null (meta);
  assert_false (GST_META_FLAG_IS_SET (meta, TAGPOSE_DETECTION_META_FLAG_FAILED));
  assert_string_equal (g_quark_to_string (meta->family), "tag36h11");
  assert_int_equal (meta->width, WIDTH);
  assert_int_equal (meta->height, HEIGHT);
  assert_int_equal (meta->n_tags, 1);
  assert_int_equal (meta->n_border_dropped, 0);
  assert_int_equal (meta->tags[0].id, TAG_ID);
  assert_int_equal (meta->tags[0].hamming, 0);
  assert_true (meta->tags[0].decision_margin > 0);
  for (int c = 0; c < 4; c++) {
    assert_double_near (meta->tags[0].corners[c][0], expect->corners[c][0], tolerance);
    assert_double_near (meta->tags[0].corners[c][1], expect->corners[c][1], tolerance);
  }
  assert_double_near (meta->tags[0].center[0], expect->center[0], tolerance);
  assert_double_near (meta->tags[0].center[1], expect->center[1], tolerance);
}

/* Every supported format: the tag is found in the luma plane, at the right place. */
static void
test_formats (void **state)
{
  const char *formats[] = { "GRAY8", "I420", "YV12", "NV12", "NV21", "Y42B", "Y444" };

  for (guint i = 0; i < G_N_ELEMENTS (formats); i++) {
    GstHarness *h = new_harness (formats[i], EXACT_SETTINGS);
    ExpectedTag expect;
    GstBuffer *out;

    print_message ("format %s\n", formats[i]);
    out = push_pull (h, make_frame (gst_video_format_from_string (formats[i]), TAG_ID, 35, 15,
            &expect));
    assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, EXACT_TOLERANCE_PX);
    gst_buffer_unref (out);
    gst_harness_teardown (h);
  }
}

/* The default settings find the tag too (and give the corners of a refined fit). */
static void
test_default_settings (void **state)
{
  GstHarness *h = new_harness ("NV12", DEFAULT_SETTINGS);
  ExpectedTag expect;
  GstBuffer *out;

  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_NV12, TAG_ID, 35, 15, &expect));
  assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, DEFAULT_TOLERANCE_PX);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

static void
test_unsupported_format_refused (void **state)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");

  gst_harness_set_src_caps_str (h, "video/x-raw,format=RGB,width=150,height=110,"
      "framerate=30/1");
  assert_int_equal (gst_harness_push (h, gst_buffer_new_allocate (NULL, 152 * 3 * 110, NULL)),
      GST_FLOW_NOT_NEGOTIATED);
  gst_harness_teardown (h);
}

/* A frame without tags still gets a (not failed) meta. */
static void
test_empty_frame_has_meta (void **state)
{
  GstHarness *h = new_harness ("GRAY8", DEFAULT_SETTINGS);
  GstBuffer *in = gst_buffer_new_allocate (NULL, 152 * HEIGHT, NULL);
  GstBuffer *out;
  TagposeDetectionMeta *meta;

  gst_buffer_memset (in, 0, 200, 152 * HEIGHT);
  out = push_pull (h, in);
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 0);
  assert_false (GST_META_FLAG_IS_SET (meta, TAGPOSE_DETECTION_META_FLAG_FAILED));
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* The frame is read where it lies: an output buffer shares the input's memory even when the
 * input buffer is not writable (then only the buffer struct is copied). */
static void
test_frame_not_copied (void **state)
{
  GstHarness *h = new_harness ("I420", DEFAULT_SETTINGS);
  GstBuffer *in = make_frame (GST_VIDEO_FORMAT_I420, TAG_ID, 35, 15, NULL);
  GstMemory *mem = gst_buffer_peek_memory (in, 0);
  GstBuffer *extra_ref = gst_buffer_ref (in);
  GstBuffer *out;

  out = push_pull (h, in);
  assert_ptr_not_equal (out, extra_ref);
  assert_int_equal (gst_buffer_n_memory (out), 1);
  assert_ptr_equal (gst_buffer_peek_memory (out, 0), mem);
  assert_non_null (gst_buffer_get_tagpose_detection_meta (out));
  /* The caller's buffer is untouched. */
  assert_null (gst_buffer_get_tagpose_detection_meta (extra_ref));
  gst_buffer_unref (out);

  /* A writable input is passed on as is. */
  out = push_pull (h, extra_ref);
  assert_ptr_equal (out, extra_ref);
  assert_non_null (gst_buffer_get_tagpose_detection_meta (out));
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* Properties changed between frames apply to the next frame. */
static void
test_property_changes (void **state)
{
  GstHarness *h = new_harness ("GRAY8", EXACT_SETTINGS);
  ExpectedTag expect;
  GstBuffer *out;
  TagposeDetectionMeta *meta;

  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);

  /* Another family: the tag36h11 tag is not one of its codes. */
  gst_util_set_object_arg (G_OBJECT (h->element), "family", "tag25h9");
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, NULL));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_string_equal (g_quark_to_string (meta->family), "tag25h9");
  assert_int_equal (meta->n_tags, 0);
  gst_buffer_unref (out);

  /* Back to tag36h11, but demanding a margin no detection reaches. */
  gst_util_set_object_arg (G_OBJECT (h->element), "family", "tag36h11");
  g_object_set (h->element, "min-margin", 1e6f, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, NULL));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_string_equal (g_quark_to_string (meta->family), "tag36h11");
  assert_int_equal (meta->n_tags, 0);
  gst_buffer_unref (out);

  /* Decimation moves libapriltag's unrefined corners by half a decimated pixel: the new
   * quad-decimate and refine-corners are in force. */
  g_object_set (h->element, "min-margin", 0.0f, "quad-decimate", 2.0f, "nthreads", 2,
      "refine-corners", FALSE, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_int_equal (meta->n_tags, 1);
  assert_double_near (meta->tags[0].corners[0][0], expect.corners[0][0] + 0.5, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);

  /* The edge fit does not depend on the decimation. */
  g_object_set (h->element, "refine-corners", TRUE, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);

  g_object_set (h->element, "quad-decimate", 1.0f, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* A tag whose white quiet zone starts 2 px from the left edge: dropped by the default 4 px
 * border, kept with border-px=0. A tag cut in its quiet zone is dropped even then: its corners
 * lie inside the image, but libapriltag may fit them to the image edge. */
static void
test_border (void **state)
{
  GstHarness *h = new_harness ("GRAY8", EXACT_SETTINGS);
  /* The tag image's outer (white) module starts at pixel boundary 2 (x = 1.5). */
  int ox = 2;
  ExpectedTag expect;
  GstBuffer *out;
  TagposeDetectionMeta *meta;
  double border_px;

  g_object_get (h->element, "border-px", &border_px, NULL);
  assert_double_near (border_px, 4.0, 0);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, ox, 15, NULL));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_int_equal (meta->n_tags, 0);
  assert_int_equal (meta->n_border_dropped, 1);
  gst_buffer_unref (out);

  g_object_set (h->element, "border-px", 0.0, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, ox, 15, &expect));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_int_equal (meta->n_tags, 1);
  assert_int_equal (meta->n_border_dropped, 0);
  assert_double_near (meta->tags[0].corners[0][0], expect.corners[0][0], EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);

  /* The quiet zone cut by the edge, the black square's edge 2 px inside. */
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 2 - MAGNIFY, 15, NULL));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_int_equal (meta->n_tags, 0);
  assert_int_equal (meta->n_border_dropped, 1);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

static void
test_property_defaults_and_ranges (void **state)
{
  GstElement *e = gst_element_factory_make ("apriltagdetect", NULL);
  GParamSpec *qd = g_object_class_find_property (G_OBJECT_GET_CLASS (e), "quad-decimate");
  gfloat quad_decimate, quad_sigma, min_margin;
  gint nthreads, max_hamming, family;
  gdouble sharpening;
  gboolean refine, refine_corners;
  gchar *family_str;

  assert_non_null (e);
  g_object_get (e, "family", &family, "quad-decimate", &quad_decimate, "nthreads", &nthreads,
      "quad-sigma", &quad_sigma, "refine-edges", &refine, "decode-sharpening", &sharpening,
      "max-hamming", &max_hamming, "min-margin", &min_margin, "refine-corners", &refine_corners,
      NULL);
  family_str = g_enum_to_string (G_PARAM_SPEC_VALUE_TYPE (g_object_class_find_property
          (G_OBJECT_GET_CLASS (e), "family")), family);
  assert_string_equal (family_str, "tag36h11");
  g_free (family_str);
  assert_true (quad_decimate == 0.0f);   /* auto */
  assert_int_equal (nthreads, 0);   /* one thread per core */
  assert_int_equal (G_PARAM_SPEC_INT (g_object_class_find_property (G_OBJECT_GET_CLASS (e),
              "nthreads"))->minimum, 0);
  assert_true (quad_sigma == 0.0f);
  assert_true (refine);
  assert_double_near (sharpening, 0.25, 0);
  assert_int_equal (max_hamming, 2);
  assert_true (min_margin == 0.0f);
  assert_true (refine_corners);
  assert_true (G_PARAM_SPEC_FLOAT (qd)->minimum == 0.0f);
  assert_true (qd->flags & GST_PARAM_MUTABLE_PLAYING);

  /* Tracking on, a search at least every TP_DETECT_DEFAULT_REDETECT_INTERVAL frames. */
  gboolean tracking;
  guint interval;
  g_object_get (e, "tracking", &tracking, "redetect-interval", &interval, NULL);
  assert_true (tracking);
  assert_int_equal (interval, TP_DETECT_DEFAULT_REDETECT_INTERVAL);
  assert_true (g_object_class_find_property (G_OBJECT_GET_CLASS (e), "redetect-interval")->flags
      & GST_PARAM_MUTABLE_PLAYING);

  /* GRAY16_LE: auto by default, up to 16 bits; the depth in use is read-only. */
  GParamSpec *bd = g_object_class_find_property (G_OBJECT_GET_CLASS (e), "bit-depth");
  GParamSpec *ebd = g_object_class_find_property (G_OBJECT_GET_CLASS (e), "effective-bit-depth");
  guint bit_depth, effective;
  g_object_get (e, "bit-depth", &bit_depth, "effective-bit-depth", &effective, NULL);
  assert_int_equal (bit_depth, 0);
  assert_int_equal (effective, 0);
  assert_int_equal (G_PARAM_SPEC_UINT (bd)->maximum, 16);
  assert_true (bd->flags & GST_PARAM_MUTABLE_PLAYING);
  assert_false (ebd->flags & G_PARAM_WRITABLE);

  /* All nine libapriltag families are selectable by name. */
  const char *families[] = { "tag16h5", "tag25h9", "tag36h10", "tag36h11", "tagCircle21h7",
    "tagCircle49h12", "tagCustom48h12", "tagStandard41h12", "tagStandard52h13" };
  GEnumClass *klass = g_type_class_ref (G_PARAM_SPEC_VALUE_TYPE (g_object_class_find_property
          (G_OBJECT_GET_CLASS (e), "family")));
  assert_int_equal (klass->n_values, G_N_ELEMENTS (families));
  for (guint i = 0; i < G_N_ELEMENTS (families); i++)
    assert_non_null (g_enum_get_value_by_nick (klass, families[i]));
  g_type_class_unref (klass);
  gst_object_unref (e);
}

/* The tag of the frame at (@ox, @oy) pushed through @h: its meta's only tag. */
static TagposeTag
push_tag (GstHarness *h, int ox, int oy, gboolean discont)
{
  GstBuffer *in = make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, ox, oy, NULL), *out;
  const TagposeDetectionMeta *meta;
  TagposeTag tag;

  if (discont)
    GST_BUFFER_FLAG_SET (in, GST_BUFFER_FLAG_DISCONT);
  out = push_pull (h, in);
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 1);
  tag = meta->tags[0];
  gst_buffer_unref (out);
  assert_int_equal (tag.id, TAG_ID);
  assert_true (tag.refined);
  return tag;
}

/* Tracking: the second frame's tag is tracked, with the corners a search gives (measured
 * 2026-12: the same bits on these ideal edges; the limit allows the fit's rounding); a DISCONT buffer is searched; redetect-interval
 * 2 searches every other frame; tracking=false every frame. */
#define TRACKED_SAME_PX 1e-9
static void
test_tracking (void **state)
{
  GstHarness *h = new_harness ("GRAY8", DEFAULT_SETTINGS);
  GstHarness *searched = new_harness ("GRAY8", DEFAULT_SETTINGS);
  const int path[][2] = { { 35, 15 }, { 38, 14 }, { 41, 13 }, { 44, 12 } };
  double worst = 0.0;

  g_object_set (searched->element, "tracking", FALSE, NULL);
  for (guint f = 0; f < G_N_ELEMENTS (path); f++) {
    TagposeTag a = push_tag (h, path[f][0], path[f][1], FALSE);
    TagposeTag b = push_tag (searched, path[f][0], path[f][1], FALSE);
    assert_int_equal (a.tracked, f > 0);
    assert_false (b.tracked);
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++)
        worst = MAX (worst, fabs (a.corners[c][k] - b.corners[c][k]));
  }
  print_message ("tracked corners within %.2g px of the searched ones\n", worst);
  assert_true (worst <= TRACKED_SAME_PX);

  /* A gap in the stream: searched. */
  assert_false (push_tag (h, 44, 12, TRUE).tracked);
  assert_true (push_tag (h, 44, 12, FALSE).tracked);

  g_object_set (h->element, "redetect-interval", 2, NULL);
  /* New settings: a new search, then every other frame. */
  for (int f = 0; f < 4; f++)
    assert_int_equal (push_tag (h, 44, 12, FALSE).tracked, f % 2 == 1);

  g_object_set (h->element, "tracking", FALSE, NULL);
  for (int f = 0; f < 2; f++)
    assert_false (push_tag (h, 44, 12, FALSE).tracked);
  gst_harness_teardown (h);
  gst_harness_teardown (searched);
}

/* A frame too small for the detector: it passes with an empty meta flagged as failed, and one
 * warning is posted for the run of failing frames. */
static void
test_detector_error (void **state)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");
  GstBus *bus = gst_bus_new ();
  GstBuffer *in, *out;
  TagposeDetectionMeta *meta;
  GstMessage *msg;
  GError *error = NULL;
  gchar *debug = NULL;
  guint8 pixels[16], back[16];

  gst_element_set_bus (h->element, bus);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=4,height=4,framerate=30/1");
  for (int i = 0; i < 16; i++)
    pixels[i] = i * 16;

  for (int frame = 0; frame < 2; frame++) {
    in = gst_buffer_new_memdup (pixels, sizeof pixels);
    out = push_pull (h, in);
    meta = gst_buffer_get_tagpose_detection_meta (out);
    assert_non_null (meta);
    assert_true (GST_META_FLAG_IS_SET (meta, TAGPOSE_DETECTION_META_FLAG_FAILED));
    assert_int_equal (meta->n_tags, 0);
    assert_int_equal (gst_buffer_extract (out, 0, back, sizeof back), sizeof back);
    assert_memory_equal (back, pixels, sizeof pixels);
    gst_buffer_unref (out);
  }

  msg = gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_parse_warning (msg, &error, &debug);
  assert_true (g_error_matches (error, GST_STREAM_ERROR, GST_STREAM_ERROR_FAILED));
  assert_non_null (strstr (debug, "smaller than"));
  g_clear_error (&error);
  g_free (debug);
  gst_message_unref (msg);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));

  gst_element_set_bus (h->element, NULL);
  gst_object_unref (bus);
  gst_harness_teardown (h);
}

/* ---- The camera property: the corner refinement in undistorted pixels ---- */

#define LENS_WIDTH 320
#define LENS_HEIGHT 240

/* Largest distance, px, of the detected corners from the projected LUT corners, with the
 * element's camera property set to @camera_path or unset. */
static double
lens_corner_error (const TpLut *lut, const TpCamera *cam, const TpPose *pose, const guint8 *plane,
    const char *camera_path)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");
  double want[4][2], worst = 0;

  /* The camera is read at start: set it on a stopped element. */
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  g_object_set (h->element, "quad-decimate", 1.0f, "camera", camera_path, NULL);
  assert_int_not_equal (gst_element_set_state (h->element, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=320,height=240,framerate=30/1");
  GstBuffer *out = push_pull (h, gst_buffer_new_memdup (plane, LENS_WIDTH * LENS_HEIGHT));
  TagposeDetectionMeta *meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 1);
  tp_camera_project (cam, pose, &tp_lut_get (lut, 0)->corners[0][0], 4, &want[0][0]);
  for (int c = 0; c < 4; c++)
    worst = MAX (worst, hypot (meta->tags[0].corners[c][0] - want[c][0],
            meta->tags[0].corners[c][1] - want[c][1]));
  gst_buffer_unref (out);
  gst_harness_teardown (h);
  return worst;
}

/* Through a strongly distorted lens the tag's edges are curved in the image: with the camera
 * file the refinement fits them straight in undistorted pixels and lands closer. */
static void
test_camera_lens_model (void **state)
{
  GError *error = NULL;
  TpCamera cam;
  TpPose pose;
  TpRenderParams rp;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 20.0, 2.0, TAG_ID, &error);
  char *dir = tp_test_tmpdir (), *path = g_build_filename (dir, "lens.yml", NULL);
  guint8 *plane = g_malloc (LENS_WIDTH * LENS_HEIGHT);

  tp_camera_init_pinhole (&cam, LENS_WIDTH, LENS_HEIGHT, 300, 300, 159.5, 119.5);
  cam.n_dist = 5;
  cam.dist[0] = -0.35;   /* k1: barrel, corners of a 100 px tag bend by ~1 px */
  cam.dist[1] = 0.12;
  assert_true (tp_camera_save (&cam, path, &error));
  tp_pose_from_xyz_euler_deg (12, 8, 100, 4, -3, 9, &pose);
  tp_render_params_init (&rp);
  assert_true (tp_render (lut, &cam, &pose, &rp, plane, LENS_WIDTH, &error));

  double with_lens = lens_corner_error (lut, &cam, &pose, plane, path);
  double without = lens_corner_error (lut, &cam, &pose, plane, NULL);
  print_message ("corner error with the lens model %.4f px, without %.4f px\n", with_lens, without);
  assert_true (with_lens < 0.02);
  assert_true (with_lens < 0.5 * without);

  tp_test_rmtree (dir);
  g_free (path);
  g_free (dir);
  g_free (plane);
  tp_lut_free (lut);
}

/* The lens model given once, to pnp downstream: apriltagdetect measures the corners with it
 * (as accurately as with its own camera property), and the meta says so. Given to both and
 * different, the first frame fails with an error naming both files. */
static void
test_camera_from_pnp (void **state)
{
  GError *error = NULL;
  TpCamera cam, other;
  TpPose pose;
  TpRenderParams rp;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 20.0, 2.0, TAG_ID, &error);
  char *dir = tp_test_tmpdir (), *path = g_build_filename (dir, "lens.yml", NULL);
  char *other_path = g_build_filename (dir, "other.yml", NULL);
  char *lut_path = g_build_filename (dir, "one.lut", NULL);
  guint8 *plane = g_malloc (LENS_WIDTH * LENS_HEIGHT);
  double want[4][2], worst = 0;
  GstHarness *h;
  GstBuffer *out;
  TagposeDetectionMeta *meta;
  gchar *desc;
  GstBus *bus;
  GstMessage *msg;

  tp_camera_init_pinhole (&cam, LENS_WIDTH, LENS_HEIGHT, 300, 300, 159.5, 119.5);
  cam.n_dist = 5;
  cam.dist[0] = -0.35;
  cam.dist[1] = 0.12;
  other = cam;
  other.dist[0] = -0.30;
  assert_true (tp_camera_save (&cam, path, &error));
  assert_true (tp_camera_save (&other, other_path, &error));
  assert_true (tp_lut_save (lut, lut_path, &error));
  tp_pose_from_xyz_euler_deg (12, 8, 100, 4, -3, 9, &pose);
  tp_render_params_init (&rp);
  assert_true (tp_render (lut, &cam, &pose, &rp, plane, LENS_WIDTH, &error));

  desc = g_strdup_printf ("apriltagdetect quad-decimate=1 ! pnp tag-lut=\"%s\" camera=\"%s\"",
      lut_path, path);
  h = gst_harness_new_parse (desc);
  g_free (desc);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=320,height=240,framerate=30/1");
  out = push_pull (h, gst_buffer_new_memdup (plane, LENS_WIDTH * LENS_HEIGHT));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 1);
  assert_true (meta->has_camera);
  assert_string_equal (g_quark_to_string (meta->camera_file), path);
  assert_true (tp_camera_same_model (&meta->camera, &cam));
  tp_camera_project (&cam, &pose, &tp_lut_get (lut, 0)->corners[0][0], 4, &want[0][0]);
  for (int c = 0; c < 4; c++)
    worst = MAX (worst, hypot (meta->tags[0].corners[c][0] - want[c][0],
            meta->tags[0].corners[c][1] - want[c][1]));
  print_message ("corner error with pnp's lens model %.4f px\n", worst);
  /* As with the camera property itself (measured 0.0022 px, without a lens model 0.2 px). */
  assert_true (worst < 0.006);
  gst_buffer_unref (out);
  gst_harness_teardown (h);

  desc = g_strdup_printf ("apriltagdetect camera=\"%s\" ! pnp tag-lut=\"%s\" camera=\"%s\"",
      other_path, lut_path, path);
  h = gst_harness_new_parse (desc);
  g_free (desc);
  bus = gst_bus_new ();
  gst_element_set_bus (h->element, bus);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=320,height=240,framerate=30/1");
  assert_int_equal (gst_harness_push (h, gst_buffer_new_memdup (plane, LENS_WIDTH * LENS_HEIGHT)),
      GST_FLOW_ERROR);
  msg = gst_bus_pop_filtered (bus, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_parse_error (msg, &error, NULL);
  print_message ("error: %s\n", error->message);
  assert_non_null (strstr (error->message, path));
  assert_non_null (strstr (error->message, other_path));
  g_clear_error (&error);
  gst_message_unref (msg);
  gst_element_set_bus (h->element, NULL);
  gst_object_unref (bus);
  gst_harness_teardown (h);

  tp_test_rmtree (dir);
  g_free (path);
  g_free (other_path);
  g_free (lut_path);
  g_free (dir);
  g_free (plane);
  tp_lut_free (lut);
}

/* ---- Over-exposure: the bloom and the saturation in the meta, one warning per run ---- */

/* Pops @bus's warnings, each an over-exposure one that holds @must and not @must_not (either
 * may be NULL), and returns how many. */
static int
pop_overexposure_warnings (GstBus *bus, const char *must, const char *must_not)
{
  GstMessage *msg;
  int n = 0;

  while ((msg = gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING)) != NULL) {
    GError *w = NULL;
    gst_message_parse_warning (msg, &w, NULL);
    print_message ("warning: %s\n", w->message);
    assert_non_null (strstr (w->message, "over-exposed"));
    if (must != NULL)
      assert_non_null (strstr (w->message, must));
    if (must_not != NULL)
      assert_null (strstr (w->message, must_not));
    g_error_free (w);
    gst_message_unref (msg);
    n++;
  }
  return n;
}

/* Detaches @bus from the harness's element and frees both. */
static void
release_harness (GstHarness *h, GstBus *bus)
{
  gst_element_set_bus (h->element, NULL);
  gst_object_unref (bus);
  gst_harness_teardown (h);
}

/* Pushes one 20 mm tag at @rz_deg about the axis (4° and −3° of tilt unless @square) through
 * apriltagdetect (fit-profile=@fit_profile) at each of the @n @exposure values: the meta's bloom
 * and saturation, and @want_warnings over-exposure warnings that hold @must and not @must_not. */
static void
run_exposures (const double *exposure, int n, gboolean square, double rz_deg,
    gboolean fit_profile, const char *must, const char *must_not, int want_warnings)
{
  GError *error = NULL;
  TpCamera cam;
  TpPose pose;
  TpRenderParams rp;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 20.0, 2.0, TAG_ID, &error);
  guint8 *plane = g_malloc (LENS_WIDTH * LENS_HEIGHT);
  GstHarness *h = gst_harness_new ("apriltagdetect");
  GstBus *bus = gst_bus_new ();
  char *caps = g_strdup_printf ("video/x-raw,format=GRAY8,width=%d,height=%d,framerate=30/1",
      LENS_WIDTH, LENS_HEIGHT);

  g_object_set (h->element, "fit-profile", fit_profile, NULL);
  gst_element_set_bus (h->element, bus);
  gst_harness_set_src_caps_str (h, caps);
  tp_camera_init_pinhole (&cam, LENS_WIDTH, LENS_HEIGHT, 600, 600, 159.5, 119.5);
  tp_pose_from_xyz_euler_deg (0.5, -0.3, 100, square ? 0 : 4, square ? 0 : -3, rz_deg, &pose);
  for (int f = 0; f < n; f++) {
    GstBuffer *out;
    const TagposeDetectionMeta *meta;

    tp_render_params_init (&rp);
    rp.exposure = exposure[f];
    assert_true (tp_render (lut, &cam, &pose, &rp, plane, LENS_WIDTH, &error));
    out = push_pull (h, gst_buffer_new_memdup (plane, LENS_WIDTH * LENS_HEIGHT));
    meta = gst_buffer_get_tagpose_detection_meta (out);
    assert_non_null (meta);
    assert_int_equal (meta->n_tags, 1);
    assert_true (meta->tags[0].refined);
    /* the profile fit takes the corners of clipped tags square to the sensor */
    assert_int_equal (meta->tags[0].profile_fitted, square && fit_profile && exposure[f] > 1.0);
    print_message ("exposure x%g: bloom %.4f px, %.1f %% clipped at the edges, edges across "
        "%.1f px of rows or columns\n", exposure[f], meta->tags[0].bloom_px,
        100.0 * meta->tags[0].saturated_fraction, tp_quad_axis_sweep_px (meta->tags[0].corners));
    if (square)
      assert_true (tp_quad_axis_sweep_px (meta->tags[0].corners) < 1.0);
    if (exposure[f] > 1.0) {
      /* White at 440 DN before clipping, 0.8 px of blur: the edges move ~0.6 px. */
      assert_true (meta->tags[0].bloom_px > 0.3 && meta->tags[0].bloom_px < 1.0);
      assert_true (meta->tags[0].saturated_fraction > 0.2);
    } else {
      assert_double_near (meta->tags[0].bloom_px, 0.0, 0.002);
      assert_double_near (meta->tags[0].saturated_fraction, 0.0, 0.0);
    }
    gst_buffer_unref (out);
  }
  assert_int_equal (pop_overexposure_warnings (bus, must, must_not), want_warnings);
  release_harness (h, bus);
  g_free (caps);
  g_free (plane);
  tp_lut_free (lut);
}

/* Two runs of over-exposed frames, a correctly exposed one between them: one warning each. The
 * tag is turned 9° about the axis (its edges cross ~19 px of rows and columns): no advice. */
static void
test_overexposed_frames (void **state)
{
  const double exposure[] = { 2.0, 2.0, 1.0, 2.0 };

  run_exposures (exposure, G_N_ELEMENTS (exposure), FALSE, 9.0, TRUE, NULL, "pixel rows or columns",
      2);
}

/* An over-exposed tag square to the sensor: its edges lie along the pixel rows and columns, where
 * the bloom's pixel-phase error stays (docs/REFINEMENT.md). With fit-profile=false the warning
 * says so and what to do; by default the frame's profile fit takes the corners and the warning
 * is the plain one. The same tag correctly exposed gets no warning. */
static void
test_overexposed_axis_aligned (void **state)
{
  const double exposure[] = { 1.0, 2.0, 2.0 };

  run_exposures (exposure, G_N_ELEMENTS (exposure), TRUE, 0.0, FALSE, "1 of those tags have edges "
      "along the pixel rows or columns: their poses can be off by a few micrometres. Lower the "
      "exposure, or turn the array or the camera about the optical axis until every tag edge "
      "crosses 6 px or more of rows or columns (1 degree on 350 px tags; twice that when "
      "strongly over-exposed), or set fit-profile=true.", NULL, 1);
  run_exposures (exposure, G_N_ELEMENTS (exposure), TRUE, 0.0, TRUE, "poses are corrected, "
      "lower the exposure for less noise (and where the light falls off across the tags",
      "pixel rows or columns", 1);
}

/* fit-profile (the default) on the paper's geometry square to the sensor at exposure ×2 (a
 * 1600² crop, 2 × 2 tags): the frame's profile fit gives the corners, so the warning is the plain
 * over-exposure one, and the corners are those of the truth to 0.05 px (the edge fit alone is
 * 0.1–0.2 px off there; tests/test-profile.c measures the poses). */
static void
test_fit_profile (void **state)
{
  const int size = 1600;
  GError *error = NULL;
  char *lut_path = tp_test_data_path ("h811.lut");
  TpLut *lut = tp_lut_load (lut_path, &error);
  TpCamera cam;
  TpPose pose;
  TpRenderParams rp;
  guint8 *plane = g_malloc ((gsize) size * size);
  GstHarness *h = gst_harness_new ("apriltagdetect");
  GstBus *bus = gst_bus_new ();
  char *caps = g_strdup_printf ("video/x-raw,format=GRAY8,width=%d,height=%d,framerate=30/1",
      size, size);
  const TagposeDetectionMeta *meta;
  GstBuffer *out;
  double worst = 0.0;
  gboolean fit_profile = FALSE;

  g_assert_no_error (error);
  g_object_get (h->element, "fit-profile", &fit_profile, NULL);
  assert_true (fit_profile);
  gst_element_set_bus (h->element, bus);
  gst_harness_set_src_caps_str (h, caps);
  tp_camera_init_pinhole (&cam, size, size, TP_H811_FX_PX, TP_H811_FX_PX, 0.5 * (size - 1),
      0.5 * (size - 1));
  tp_pose_from_xyz_euler_deg (-1.85 + 0.1, -1.85 - 0.13, TP_H811_HOME_DISTANCE_MM + 0.3, 0, 0,
      0, &pose);
  tp_render_params_init (&rp);
  rp.exposure = 2.0;
  rp.noise_sigma = 2.0;
  rp.seed = 100;
  assert_true (tp_render (lut, &cam, &pose, &rp, plane, size, &error));
  out = push_pull (h, gst_buffer_new_memdup (plane, (gsize) size * size));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 4);
  for (guint k = 0; k < meta->n_tags; k++) {
    const TpLutTag *t = tp_lut_find (lut, meta->tags[k].id);
    double want[4][2];
    assert_non_null (t);
    assert_true (meta->tags[k].profile_fitted);
    tp_camera_project (&cam, &pose, &t->corners[0][0], 4, &want[0][0]);
    for (int c = 0; c < 4; c++)
      worst = MAX (worst, hypot (meta->tags[k].corners[c][0] - want[c][0],
              meta->tags[k].corners[c][1] - want[c][1]));
  }
  print_message ("fit-profile: worst corner %.4f px\n", worst);
  assert_true (worst < 0.05);
  gst_buffer_unref (out);
  assert_int_equal (pop_overexposure_warnings (bus, NULL, "pixel rows or columns"), 1);
  release_harness (h, bus);
  g_free (caps);
  g_free (plane);
  tp_lut_free (lut);
  g_free (lut_path);
}

/* A camera file that cannot be read fails the start with an error naming it. */
static void
test_camera_bad_file (void **state)
{
  GstElement *pipe = gst_parse_launch ("videotestsrc num-buffers=1 ! video/x-raw,format=GRAY8 "
      "! apriltagdetect camera=/nonexistent/lens.yml ! fakesink", NULL);
  GstBus *bus = gst_element_get_bus (pipe);
  GError *error = NULL;
  gchar *debug = NULL;

  gst_element_set_state (pipe, GST_STATE_PLAYING);
  GstMessage *msg = gst_bus_timed_pop_filtered (bus, TP_TEST_HANG_GUARD_S * GST_SECOND, GST_MESSAGE_ERROR);
  assert_non_null (msg);
  gst_message_parse_error (msg, &error, &debug);
  assert_non_null (strstr (error->message, "/nonexistent/lens.yml"));
  g_clear_error (&error);
  g_free (debug);
  gst_message_unref (msg);
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (bus);
  gst_object_unref (pipe);
}

/* In a child before exec: a pending alarm survives exec and kills a hung pipeline. */
static void
child_hang_guard (gpointer data)
{
  alarm (TP_TEST_HANG_GUARD_S);
}

/* The child's side of test_frames_libapriltag_cannot_take (this binary run with
 * --run-pipeline DESCRIPTION, so that sanitizer builds instrument it too): plays the pipeline
 * to its end and prints each warning; exits 0 at EOS, 1 on an error. */
static int
run_pipeline_child (const char *description)
{
  GError *error = NULL;
  GstElement *pipe = gst_parse_launch (description, &error);
  GstBus *bus;
  int status = -1;

  if (pipe == NULL) {
    g_print ("cannot parse: %s\n", error->message);
    return 1;
  }
  bus = gst_element_get_bus (pipe);
  gst_element_set_state (pipe, GST_STATE_PLAYING);
  while (status < 0) {
    GstMessage *msg = gst_bus_timed_pop_filtered (bus, GST_CLOCK_TIME_NONE,
        GST_MESSAGE_EOS | GST_MESSAGE_ERROR | GST_MESSAGE_WARNING);
    gchar *debug = NULL;

    if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_EOS) {
      status = 0;
    } else {
      if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR)
        gst_message_parse_error (msg, &error, &debug);
      else
        gst_message_parse_warning (msg, &error, &debug);
      g_print ("%s: %s (%s)\n", GST_MESSAGE_TYPE_NAME (msg), error->message, debug);
      if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR)
        status = 1;
      g_clear_error (&error);
      g_free (debug);
    }
    gst_message_unref (msg);
  }
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (bus);
  gst_object_unref (pipe);
  return status;
}

/* Frames libapriltag cannot take (it crashed on 16×16 px at quad-decimate 8 and aborted on a
 * height of 65536 at quad-decimate 2) pass flagged, with one warning naming the reason, and
 * the pipeline ends normally: each runs in a child process, so that a crash fails this test
 * only. */
static void
test_frames_libapriltag_cannot_take (void **state)
{
  const char *const pipelines[] = {
    "videotestsrc num-buffers=2 ! video/x-raw,format=GRAY8,width=16,height=16 "
        "! apriltagdetect quad-decimate=8 ! fakesink",
    "videotestsrc num-buffers=2 ! video/x-raw,format=GRAY8,width=16,height=65536 "
        "! apriltagdetect quad-decimate=2 ! fakesink",
  };

  for (guint i = 0; i < G_N_ELEMENTS (pipelines); i++) {
    char *self = g_file_read_link ("/proc/self/exe", NULL);
    char *argv[] = { self, (char *) "--run-pipeline", (char *) pipelines[i], NULL };
    char *out = NULL, *err = NULL;
    GError *error = NULL;
    int status = -1;

    assert_non_null (self);
    if (!g_spawn_sync (NULL, argv, NULL, G_SPAWN_DEFAULT, child_hang_guard, NULL, &out, &err,
            &status, &error))
      fail_msg ("cannot run %s: %s", self, error->message);
    if (!WIFEXITED (status) || WEXITSTATUS (status) != 0)
      fail_msg ("'%s' ended with wait status 0x%x:\n%s%s", pipelines[i], status, out, err);
    if (strstr (out, "warning: AprilTag detection failed") == NULL
        || strstr (out, "quad search") == NULL)
      fail_msg ("'%s' gave no warning about the quad search:\n%s%s", pipelines[i], out, err);
    g_free (self);
    g_free (out);
    g_free (err);
  }
}

/* The camera file is read at start: a new path while playing is refused with a warning naming
 * the property and both paths, the property reads back the file in use, and the corners are
 * still refined through its lens. Set in READY, the new path is taken. */
static void
test_camera_fixed_while_running (void **state)
{
  GError *error = NULL;
  TpCamera cam, pinhole;
  TpPose pose;
  TpRenderParams rp;
  TpLut *lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, 20.0, 2.0, TAG_ID, &error);
  char *dir = tp_test_tmpdir ();
  char *lens_path = g_build_filename (dir, "lens.yml", NULL);
  char *pinhole_path = g_build_filename (dir, "pinhole.yml", NULL);
  guint8 *plane = g_malloc (LENS_WIDTH * LENS_HEIGHT);
  GstHarness *h = gst_harness_new ("apriltagdetect");
  GstBus *bus = gst_bus_new ();
  double want[4][2], worst = 0;
  gchar *camera;

  /* The lens of test_camera_lens_model, and the same camera without distortion. */
  tp_camera_init_pinhole (&cam, LENS_WIDTH, LENS_HEIGHT, 300, 300, 159.5, 119.5);
  pinhole = cam;
  cam.n_dist = 5;
  cam.dist[0] = -0.35;
  cam.dist[1] = 0.12;
  assert_true (tp_camera_save (&cam, lens_path, &error));
  assert_true (tp_camera_save (&pinhole, pinhole_path, &error));
  tp_pose_from_xyz_euler_deg (12, 8, 100, 4, -3, 9, &pose);
  tp_render_params_init (&rp);
  assert_true (tp_render (lut, &cam, &pose, &rp, plane, LENS_WIDTH, &error));

  gst_element_set_bus (h->element, bus);
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  g_object_set (h->element, "quad-decimate", 1.0f, "camera", lens_path, NULL);
  assert_int_not_equal (gst_element_set_state (h->element, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=320,height=240,framerate=30/1");

  g_object_set (h->element, "camera", pinhole_path, NULL);
  assert_change_refused (bus, "camera", lens_path, pinhole_path);
  g_object_set (h->element, "camera", NULL, NULL);
  assert_change_refused (bus, "camera", lens_path, "(unset)");
  /* The path in use is no change. */
  g_object_set (h->element, "camera", lens_path, NULL);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));
  g_object_get (h->element, "camera", &camera, NULL);
  assert_string_equal (camera, lens_path);
  g_free (camera);

  /* Still the lens: through the pinhole model the corners would be ~0.2 px off. */
  GstBuffer *out = push_pull (h, gst_buffer_new_memdup (plane, LENS_WIDTH * LENS_HEIGHT));
  TagposeDetectionMeta *meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 1);
  tp_camera_project (&cam, &pose, &tp_lut_get (lut, 0)->corners[0][0], 4, &want[0][0]);
  for (int c = 0; c < 4; c++)
    worst = MAX (worst, hypot (meta->tags[0].corners[c][0] - want[c][0],
            meta->tags[0].corners[c][1] - want[c][1]));
  assert_true (worst < 0.02);
  gst_buffer_unref (out);

  /* Stopped, the element takes the new path without a word. */
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_READY), GST_STATE_CHANGE_SUCCESS);
  g_object_set (h->element, "camera", pinhole_path, NULL);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));
  g_object_get (h->element, "camera", &camera, NULL);
  assert_string_equal (camera, pinhole_path);
  g_free (camera);

  gst_harness_teardown (h);
  /* Drop the queued messages: they hold the element, which holds the bus. */
  gst_bus_set_flushing (bus, TRUE);
  gst_object_unref (bus);
  tp_test_rmtree (dir);
  g_free (lens_path);
  g_free (pinhole_path);
  g_free (dir);
  g_free (plane);
  tp_lut_free (lut);
}

/* ---- Formats converted: YUY2, UYVY to 8 bits; GRAY16_LE, GRAY16_BE at 16 bits ----
 *
 * A tag rendered by tp_render into 8 bits is expanded into each format; when the element's
 * conversion gives back the same 8-bit plane, the detections equal those on the GRAY8 frame.
 * GRAY16 frames are detected at 16 bits (tp_detector_detect_u16): the element's detections
 * equal those of a detector called directly on the samples with the bit depth it should use.
 * The width is odd so that every format's rows are padded (the padding holds garbage that
 * a conversion reading it would show), and YUY2/UYVY end on a half macropixel. */

#define CONV_WIDTH 149
#define CONV_HEIGHT 110
#define CONV_TAG_SIZE_MM 10.0
#define CONV_FOCAL_PX 700.0
/* The reference detection on the rendered GRAY8 frame lies this close to the projected corners
 * (measured: under 0.1 px with blur 0.8 px and noise 2 DN; a half-pixel convention error
 * would show 0.5). */
#define RENDER_TOLERANCE_PX 0.25
/* The GRAY16 render of test_gray16_be_and_precision (20 DN of contrast, no noise): the largest
 * corner error, px (measured 0.0007 px; its GRAY8 twin 0.027 px). */
#define GRAY16_LOW_CONTRAST_MAX_PX 0.002
/* Detections on bit-identical 8-bit planes. */
#define SAME_PLANE_TOLERANCE_PX 1e-9

typedef struct {
  TpLut *lut;
  TpCamera cam;
  TpPose pose;
} RenderScene;

static void
scene_init (RenderScene *scene)
{
  GError *error = NULL;

  scene->lut = tp_lut_new_grid ("tag36h11", "mm", 1, 1, CONV_TAG_SIZE_MM, 2.0, TAG_ID, &error);
  g_assert_no_error (error);
  tp_camera_init_pinhole (&scene->cam, CONV_WIDTH, CONV_HEIGHT, CONV_FOCAL_PX, CONV_FOCAL_PX,
      0.5 * (CONV_WIDTH - 1) + 1.3, 0.5 * (CONV_HEIGHT - 1) - 0.7);
  tp_pose_from_xyz_euler_deg (0.3, -0.2, 110.0, 8.0, -6.0, 12.0, &scene->pose);
}

static void
scene_clear (RenderScene *scene)
{
  tp_lut_free (scene->lut);
}

/* The tag rendered at @exposure with blur and noise, CONV_WIDTH × CONV_HEIGHT, stride = width.
 * g_free() it. */
static guint8 *
render_plane (const RenderScene *scene, double exposure)
{
  TpRenderParams params;
  GError *error = NULL;
  guint8 *plane = g_malloc (CONV_WIDTH * CONV_HEIGHT);

  tp_render_params_init (&params);
  params.exposure = exposure;
  params.noise_sigma = 2.0;
  params.seed = 7;
  assert_true (tp_render (scene->lut, &scene->cam, &scene->pose, &params, plane, CONV_WIDTH,
          &error));
  g_assert_no_error (error);
  return plane;
}

/* A @format frame of CONV_WIDTH × CONV_HEIGHT with every byte set to @fill; @frame is mapped
 * for writing (unmap it, the buffer is returned). Asserts that rows are padded. */
static GstBuffer *
new_conv_frame (GstVideoFormat format, guint8 fill, GstVideoFrame *frame)
{
  GstVideoInfo info;
  GstBuffer *buf;

  gst_video_info_set_format (&info, format, CONV_WIDTH, CONV_HEIGHT);
  buf = gst_buffer_new_allocate (NULL, info.size, NULL);
  gst_buffer_memset (buf, 0, fill, info.size);
  assert_true (gst_video_frame_map (frame, &info, buf, GST_MAP_WRITE));
  assert_true (GST_VIDEO_FRAME_PLANE_STRIDE (frame, 0) >
      CONV_WIDTH * GST_VIDEO_FRAME_COMP_PSTRIDE (frame, 0));
  return buf;
}

/* A GRAY8 frame of @plane (stride = width); padding 255. */
static GstBuffer *
gray8_frame (const guint8 *plane)
{
  GstVideoFrame frame;
  GstBuffer *buf = new_conv_frame (GST_VIDEO_FORMAT_GRAY8, 255, &frame);

  for (int y = 0; y < CONV_HEIGHT; y++)
    memcpy ((guint8 *) GST_VIDEO_FRAME_PLANE_DATA (&frame, 0) +
        y * GST_VIDEO_FRAME_PLANE_STRIDE (&frame, 0), plane + y * CONV_WIDTH, CONV_WIDTH);
  gst_video_frame_unmap (&frame);
  return buf;
}

/* A GRAY16_LE (or, @big_endian, GRAY16_BE) frame of @samples (stride = width); padding
 * 0xffff, which a conversion that read it would take for the largest sample. */
static GstBuffer *
gray16_frame_in (const guint16 *samples, gboolean big_endian)
{
  GstVideoFrame frame;
  GstBuffer *buf = new_conv_frame (big_endian ? GST_VIDEO_FORMAT_GRAY16_BE
      : GST_VIDEO_FORMAT_GRAY16_LE, 0xff, &frame);

  for (int y = 0; y < CONV_HEIGHT; y++) {
    guint8 *row = (guint8 *) GST_VIDEO_FRAME_PLANE_DATA (&frame, 0) +
        y * GST_VIDEO_FRAME_PLANE_STRIDE (&frame, 0);
    for (int x = 0; x < CONV_WIDTH; x++) {
      guint16 v = samples[y * CONV_WIDTH + x];
      v = big_endian ? GUINT16_TO_BE (v) : GUINT16_TO_LE (v);
      memcpy (row + 2 * x, &v, 2);
    }
  }
  gst_video_frame_unmap (&frame);
  return buf;
}

static GstBuffer *
gray16_frame (const guint16 *samples)
{
  return gray16_frame_in (samples, FALSE);
}

/* What the element should find on @samples read with @bits significant bits: a detector with
 * its settings (the defaults, quad-decimate 2) called directly. */
static GArray *
detect_u16_direct (const guint16 *samples, guint bits)
{
  TpDetectorParams params;
  GError *error = NULL;
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpDetector *det;

  tp_detector_params_init (&params);
  params.quad_decimate = 2.0;
  det = tp_detector_new (&params, &error);
  g_assert_no_error (error);
  assert_true (tp_detector_detect_u16 (det, samples, CONV_WIDTH, CONV_HEIGHT, 2 * CONV_WIDTH,
          (int) bits, dets, NULL, &error));
  g_assert_no_error (error);
  tp_detector_free (det);
  return dets;
}

/* A YUY2 or UYVY frame with @plane as luma and random chroma (and random padding and unused
 * half macropixel). */
static GstBuffer *
packed_frame (GstVideoFormat format, const guint8 *plane, guint32 seed)
{
  GstVideoFrame frame;
  GstBuffer *buf = new_conv_frame (format, 0, &frame);
  guint8 *data = GST_VIDEO_FRAME_PLANE_DATA (&frame, 0);
  int stride = GST_VIDEO_FRAME_PLANE_STRIDE (&frame, 0);
  int y_offset = GST_VIDEO_FRAME_COMP_POFFSET (&frame, 0);
  GRand *rand = g_rand_new_with_seed (seed);

  assert_int_equal (GST_VIDEO_FRAME_COMP_PSTRIDE (&frame, 0), 2);
  assert_int_equal (y_offset, format == GST_VIDEO_FORMAT_YUY2 ? 0 : 1);
  for (int y = 0; y < CONV_HEIGHT; y++) {
    guint8 *row = data + y * stride;
    for (int i = 0; i < stride; i++)
      row[i] = g_rand_int_range (rand, 0, 256);
    for (int x = 0; x < CONV_WIDTH; x++)
      row[2 * x + y_offset] = plane[y * CONV_WIDTH + x];
  }
  g_rand_free (rand);
  gst_video_frame_unmap (&frame);
  return buf;
}

/* @plane as @bit_depth-bit samples in the low bits: each value shifted up, the bits below
 * random (they are dropped again when shifting down). g_free() the result. */
static guint16 *
expand_to_16 (const guint8 *plane, guint bit_depth, guint32 seed)
{
  guint16 *samples = g_new (guint16, CONV_WIDTH * CONV_HEIGHT);
  guint shift = bit_depth - 8;
  GRand *rand = g_rand_new_with_seed (seed);

  for (int i = 0; i < CONV_WIDTH * CONV_HEIGHT; i++)
    samples[i] = (plane[i] << shift) | g_rand_int_range (rand, 0, 1 << shift);
  g_rand_free (rand);
  return samples;
}

static guint8
plane_max (const guint8 *plane)
{
  guint8 max = 0;

  for (int i = 0; i < CONV_WIDTH * CONV_HEIGHT; i++)
    max = MAX (max, plane[i]);
  return max;
}

/* A harness with @format caps of the CONV_ size. @bit_depth is set unless it is 0 (auto, the
 * default). */
static GstHarness *
new_conv_harness (const char *format, guint bit_depth)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");
  char *caps = g_strdup_printf ("video/x-raw,format=%s,width=%d,height=%d,framerate=30/1",
      format, CONV_WIDTH, CONV_HEIGHT);

  if (bit_depth != 0)
    g_object_set (h->element, "bit-depth", bit_depth, NULL);
  /* These tests compare frames with a detection of each alone: auto decimation would search
   * the first one differently, and tracking would measure the later ones from the first's
   * tags (the same corners, but the id check's margins). */
  g_object_set (h->element, "quad-decimate", 2.0f, "tracking", FALSE, NULL);
  gst_harness_set_src_caps_str (h, caps);
  g_free (caps);
  return h;
}

static guint
effective_bit_depth (GstHarness *h)
{
  guint bits;

  g_object_get (h->element, "effective-bit-depth", &bits, NULL);
  return bits;
}

/* The detections on a GRAY8 frame of @plane, checked against the rendered truth when
 * @scene is given. Returns the output buffer (holding the meta). */
static GstBuffer *
detect_gray8 (const guint8 *plane, const RenderScene *scene)
{
  GstHarness *h = new_conv_harness ("GRAY8", 0);
  GstBuffer *out = push_pull (h, gray8_frame (plane));
  TagposeDetectionMeta *meta = gst_buffer_get_tagpose_detection_meta (out);

  assert_non_null (meta);
  assert_int_equal (meta->n_tags, 1);
  assert_int_equal (meta->tags[0].id, TAG_ID);
  if (scene) {
    const TpLutTag *tag = tp_lut_get (scene->lut, 0);
    double uv[4][2];

    tp_camera_project (&scene->cam, &scene->pose, &tag->corners[0][0], 4, &uv[0][0]);
    for (int c = 0; c < 4; c++) {
      assert_double_near (meta->tags[0].corners[c][0], uv[c][0], RENDER_TOLERANCE_PX);
      assert_double_near (meta->tags[0].corners[c][1], uv[c][1], RENDER_TOLERANCE_PX);
    }
  }
  assert_int_equal (effective_bit_depth (h), 0);
  gst_harness_teardown (h);
  return out;
}

/* Same tags, ids, margins and coordinates, in the same image size. */
static void
assert_same_detections (GstBuffer *got, GstBuffer *expected)
{
  const TagposeDetectionMeta *a = gst_buffer_get_tagpose_detection_meta (got);
  const TagposeDetectionMeta *b = gst_buffer_get_tagpose_detection_meta (expected);

  assert_non_null (a);
  assert_non_null (b);
  assert_false (GST_META_FLAG_IS_SET (a, TAGPOSE_DETECTION_META_FLAG_FAILED));
  assert_int_equal (a->width, b->width);
  assert_int_equal (a->height, b->height);
  assert_int_equal (a->n_tags, b->n_tags);
  for (guint i = 0; i < a->n_tags; i++) {
    assert_int_equal (a->tags[i].id, b->tags[i].id);
    assert_int_equal (a->tags[i].hamming, b->tags[i].hamming);
    assert_true (a->tags[i].decision_margin == b->tags[i].decision_margin);
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++)
        assert_double_near (a->tags[i].corners[c][k], b->tags[i].corners[c][k],
            SAME_PLANE_TOLERANCE_PX);
    for (int k = 0; k < 2; k++)
      assert_double_near (a->tags[i].center[k], b->tags[i].center[k], SAME_PLANE_TOLERANCE_PX);
  }
}

/* The element's detections on @got equal @expected (tp_detector_detect_u16's), tag for tag. */
static void
assert_detections_are (GstBuffer *got, const GArray *expected)
{
  const TagposeDetectionMeta *a = gst_buffer_get_tagpose_detection_meta (got);

  assert_non_null (a);
  assert_false (GST_META_FLAG_IS_SET (a, TAGPOSE_DETECTION_META_FLAG_FAILED));
  assert_int_equal (a->width, CONV_WIDTH);
  assert_int_equal (a->height, CONV_HEIGHT);
  assert_int_equal (a->n_tags, expected->len);
  for (guint i = 0; i < a->n_tags; i++) {
    const TpDetection *d = &g_array_index (expected, TpDetection, i);
    assert_int_equal (a->tags[i].id, d->id);
    assert_int_equal (a->tags[i].hamming, d->hamming);
    assert_true (a->tags[i].decision_margin == d->decision_margin);
    assert_true (a->tags[i].refined == d->refined);
    assert_true (a->tags[i].saturated_fraction == d->saturated_fraction);
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++)
        assert_double_near (a->tags[i].corners[c][k], d->corners[c][k],
            SAME_PLANE_TOLERANCE_PX);
  }
}

/* The GRAY16 frame of @samples is detected as tp_detector_detect_u16 with @bits. */
static void
assert_gray16_detected_at (GstBuffer *got, const guint16 *samples, guint bits)
{
  GArray *expected = detect_u16_direct (samples, bits);

  assert_true (expected->len == 1);
  assert_detections_are (got, expected);
  g_array_unref (expected);
}

/* GRAY16_LE at 16, 12 and 10 bits in the low bits: the default (auto) finds the bit depth
 * and the frame is detected at 16 bits with it, as tp_detector_detect_u16 does; so does
 * bit-depth set to it. The corners are the rendered truth's. A 12-bit camera does not come
 * out 16 times too dark. */
static void
test_gray16_bit_depths (void **state)
{
  const guint depths[] = { 16, 12, 10 };
  RenderScene scene;
  guint8 *plane;
  GstBuffer *gray8;

  scene_init (&scene);
  plane = render_plane (&scene, 1.0);
  /* Auto finds the depth only from a sample with the top bit set. */
  assert_true (plane_max (plane) >= 128);
  /* The 8-bit frame's corners are the truth's too. */
  gray8 = detect_gray8 (plane, &scene);

  for (guint i = 0; i < G_N_ELEMENTS (depths); i++) {
    guint16 *samples = expand_to_16 (plane, depths[i], depths[i]);
    const TpLutTag *tag = tp_lut_get (scene.lut, 0);
    double uv[4][2];

    tp_camera_project (&scene.cam, &scene.pose, &tag->corners[0][0], 4, &uv[0][0]);
    for (guint explicit = 0; explicit < 2; explicit++) {
      GstHarness *h = new_conv_harness ("GRAY16_LE", explicit ? depths[i] : 0);
      GstBuffer *out;
      const TagposeDetectionMeta *meta;

      print_message ("GRAY16_LE, %u bits, bit-depth=%u\n", depths[i],
          explicit ? depths[i] : 0);
      assert_int_equal (effective_bit_depth (h), 0);
      out = push_pull (h, gray16_frame (samples));
      assert_gray16_detected_at (out, samples, depths[i]);
      assert_int_equal (effective_bit_depth (h), depths[i]);
      meta = gst_buffer_get_tagpose_detection_meta (out);
      assert_true (meta->tags[0].refined);
      for (int c = 0; c < 4; c++) {
        assert_double_near (meta->tags[0].corners[c][0], uv[c][0], RENDER_TOLERANCE_PX);
        assert_double_near (meta->tags[0].corners[c][1], uv[c][1], RENDER_TOLERANCE_PX);
      }
      gst_buffer_unref (out);
      gst_harness_teardown (h);
    }
    g_free (samples);
  }
  gst_buffer_unref (gray8);
  g_free (plane);
  scene_clear (&scene);
}

/* An explicit bit-depth is obeyed even when it does not fit the data: 10-bit samples read as
 * 12 bits come out 4 times darker, 12-bit samples read as 10 bits saturate. */
static void
test_gray16_explicit_mismatch (void **state)
{
  const struct { guint data_bits, bit_depth; } cases[] = { { 10, 12 }, { 12, 10 } };
  RenderScene scene;
  guint8 *plane;

  scene_init (&scene);
  plane = render_plane (&scene, 1.0);
  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    guint16 *samples = expand_to_16 (plane, cases[i].data_bits, 3);
    GstHarness *h = new_conv_harness ("GRAY16_LE", cases[i].bit_depth);
    GstBuffer *out = push_pull (h, gray16_frame (samples));
    const TagposeDetectionMeta *meta = gst_buffer_get_tagpose_detection_meta (out);

    print_message ("%u-bit samples, bit-depth=%u: saturated %.3f\n", cases[i].data_bits,
        cases[i].bit_depth, meta->n_tags > 0 ? meta->tags[0].saturated_fraction : NAN);
    assert_gray16_detected_at (out, samples, cases[i].bit_depth);
    assert_int_equal (effective_bit_depth (h), cases[i].bit_depth);
    /* Read as too few bits, the white is at the maximum: saturated; read as too many, not. */
    if (cases[i].bit_depth < cases[i].data_bits)
      assert_true (meta->tags[0].saturated_fraction > 0.3f);
    else
      assert_true (meta->tags[0].saturated_fraction == 0.0f);
    gst_buffer_unref (out);
    gst_harness_teardown (h);
    g_free (samples);
  }
  g_free (plane);
  scene_clear (&scene);
}

/* Auto over a stream of 12-bit frames: a dark first frame (samples < 2048) is read as 11 bits;
 * a bright frame raises the estimate to 12 and is itself read so; a dark frame after it keeps
 * 12 bits (the mapping does not follow the scene). New caps start afresh, from their depth
 * field when they have one. */
static void
test_gray16_auto_grows (void **state)
{
  RenderScene scene;
  guint8 *dark, *bright;
  guint16 *dark12, *bright12;
  GstBuffer *out;
  GstHarness *h;

  scene_init (&scene);
  dark = render_plane (&scene, 0.45);
  bright = render_plane (&scene, 1.0);
  assert_true (plane_max (dark) < 128 && plane_max (dark) >= 64);
  dark12 = expand_to_16 (dark, 12, 1);
  bright12 = expand_to_16 (bright, 12, 2);

  h = new_conv_harness ("GRAY16_LE", 0);
  out = push_pull (h, gray16_frame (dark12));
  assert_gray16_detected_at (out, dark12, 11);
  assert_int_equal (effective_bit_depth (h), 11);
  gst_buffer_unref (out);

  out = push_pull (h, gray16_frame (bright12));
  assert_gray16_detected_at (out, bright12, 12);
  assert_int_equal (effective_bit_depth (h), 12);
  gst_buffer_unref (out);

  out = push_pull (h, gray16_frame (dark12));
  assert_gray16_detected_at (out, dark12, 12);
  assert_int_equal (effective_bit_depth (h), 12);
  gst_buffer_unref (out);

  /* Other caps (a frame-rate change stands for a new camera mode) restart the estimate. */
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY16_LE,width=149,height=110,"
      "framerate=15/1");
  assert_int_equal (effective_bit_depth (h), 0);
  out = push_pull (h, gray16_frame (dark12));
  assert_gray16_detected_at (out, dark12, 11);
  assert_int_equal (effective_bit_depth (h), 11);
  gst_buffer_unref (out);

  /* Setting bit-depth while playing applies at the next frame. */
  g_object_set (h->element, "bit-depth", 12, NULL);
  out = push_pull (h, gray16_frame (dark12));
  assert_gray16_detected_at (out, dark12, 12);
  assert_int_equal (effective_bit_depth (h), 12);
  gst_buffer_unref (out);

  /* Auto again, with aravissrc's depth field in the caps: 12 bits from the first frame. */
  g_object_set (h->element, "bit-depth", 0, NULL);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY16_LE,depth=12,width=149,"
      "height=110,framerate=15/1");
  out = push_pull (h, gray16_frame (dark12));
  assert_gray16_detected_at (out, dark12, 12);
  assert_int_equal (effective_bit_depth (h), 12);
  gst_buffer_unref (out);
  gst_harness_teardown (h);

  g_free (dark12);
  g_free (bright12);
  g_free (dark);
  g_free (bright);
  scene_clear (&scene);
}

/* GRAY16_BE (16-bit PNGs from pngdec) and GRAY16_LE of the same samples give the same
 * detections, and a 16-bit render with 20 DN of contrast, where 8 bits quantise coarsely,
 * gives corners at least as close to the truth as its 8-bit twin. */
static void
test_gray16_be_and_precision (void **state)
{
  RenderScene scene;
  TpRenderParams params;
  GError *error = NULL;
  guint16 *samples = g_new (guint16, CONV_WIDTH * CONV_HEIGHT);
  guint8 *plane = g_malloc (CONV_WIDTH * CONV_HEIGHT);
  const TpLutTag *tag;
  double uv[4][2], err8 = 0.0, err16 = 0.0;
  GstBuffer *le, *be, *out8;
  GstHarness *h;

  scene_init (&scene);
  tp_render_params_init (&params);
  params.white = 130.0;
  params.black = 110.0;
  params.background = 125.0;
  assert_true (tp_render_u16 (scene.lut, &scene.cam, &scene.pose, &params, 16, samples,
          2 * CONV_WIDTH, &error));
  g_assert_no_error (error);
  assert_true (tp_render (scene.lut, &scene.cam, &scene.pose, &params, plane, CONV_WIDTH,
          &error));
  g_assert_no_error (error);

  h = new_conv_harness ("GRAY16_LE", 16);
  le = push_pull (h, gray16_frame_in (samples, FALSE));
  gst_harness_teardown (h);
  h = new_conv_harness ("GRAY16_BE", 16);
  be = push_pull (h, gray16_frame_in (samples, TRUE));
  assert_int_equal (effective_bit_depth (h), 16);
  gst_harness_teardown (h);
  assert_gray16_detected_at (le, samples, 16);
  assert_gray16_detected_at (be, samples, 16);
  out8 = detect_gray8 (plane, NULL);

  tag = tp_lut_get (scene.lut, 0);
  tp_camera_project (&scene.cam, &scene.pose, &tag->corners[0][0], 4, &uv[0][0]);
  for (int c = 0; c < 4; c++) {
    const TagposeTag *t16 = &gst_buffer_get_tagpose_detection_meta (le)->tags[0];
    const TagposeTag *t8 = &gst_buffer_get_tagpose_detection_meta (out8)->tags[0];
    err16 = MAX (err16, hypot (t16->corners[c][0] - uv[c][0], t16->corners[c][1] - uv[c][1]));
    err8 = MAX (err8, hypot (t8->corners[c][0] - uv[c][0], t8->corners[c][1] - uv[c][1]));
  }
  print_message ("20 DN of contrast: largest corner error GRAY16 %.4f px, GRAY8 %.4f px\n",
      err16, err8);
  assert_true (err16 <= err8);
  assert_true (err16 < GRAY16_LOW_CONTRAST_MAX_PX);

  gst_buffer_unref (le);
  gst_buffer_unref (be);
  gst_buffer_unref (out8);
  g_free (samples);
  g_free (plane);
  scene_clear (&scene);
}

/* YUY2 and UYVY with random chroma: detected on their luma, as GRAY8. */
static void
test_packed_yuv (void **state)
{
  const GstVideoFormat formats[] = { GST_VIDEO_FORMAT_YUY2, GST_VIDEO_FORMAT_UYVY };
  RenderScene scene;
  guint8 *plane;
  GstBuffer *expected;

  scene_init (&scene);
  plane = render_plane (&scene, 1.0);
  expected = detect_gray8 (plane, &scene);
  for (guint i = 0; i < G_N_ELEMENTS (formats); i++) {
    const char *name = gst_video_format_to_string (formats[i]);
    GstHarness *h = new_conv_harness (name, 0);

    print_message ("format %s\n", name);
    /* Two frames with different chroma: the reused plane holds the new frame's luma. */
    for (guint32 seed = 1; seed <= 2; seed++) {
      GstBuffer *out = push_pull (h, packed_frame (formats[i], plane, seed));

      assert_same_detections (out, expected);
      gst_buffer_unref (out);
    }
    assert_int_equal (effective_bit_depth (h), 0);
    gst_harness_teardown (h);
  }
  gst_buffer_unref (expected);
  g_free (plane);
  scene_clear (&scene);
}

/* The converted plane follows a change of frame size: a small frame first, then the tag at
 * the larger CONV_ size (a plane kept at the small size would overflow). */
static void
test_conversion_size_change (void **state)
{
  GstHarness *h = new_conv_harness ("UYVY", 0);
  RenderScene scene;
  guint8 *plane;
  GstBuffer *expected, *small, *out;
  GstVideoInfo info;

  scene_init (&scene);
  plane = render_plane (&scene, 1.0);
  expected = detect_gray8 (plane, NULL);

  gst_harness_set_src_caps_str (h, "video/x-raw,format=UYVY,width=40,height=30,framerate=30/1");
  gst_video_info_set_format (&info, GST_VIDEO_FORMAT_UYVY, 40, 30);
  small = gst_buffer_new_allocate (NULL, info.size, NULL);
  gst_buffer_memset (small, 0, 128, info.size);
  out = push_pull (h, small);
  assert_int_equal (gst_buffer_get_tagpose_detection_meta (out)->width, 40);
  assert_int_equal (gst_buffer_get_tagpose_detection_meta (out)->n_tags, 0);
  gst_buffer_unref (out);

  gst_harness_set_src_caps_str (h, "video/x-raw,format=UYVY,width=149,height=110,"
      "framerate=30/1");
  out = push_pull (h, packed_frame (GST_VIDEO_FORMAT_UYVY, plane, 9));
  assert_same_detections (out, expected);
  gst_buffer_unref (out);

  gst_harness_teardown (h);
  gst_buffer_unref (expected);
  g_free (plane);
  scene_clear (&scene);
}

int
main (int argc, char **argv)
{
  if (argc == 3 && strcmp (argv[1], "--run-pipeline") == 0) {
    gst_init (NULL, NULL);
    return run_pipeline_child (argv[2]);
  }
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_formats),
    cmocka_unit_test (test_default_settings),
    cmocka_unit_test (test_unsupported_format_refused),
    cmocka_unit_test (test_empty_frame_has_meta),
    cmocka_unit_test (test_frame_not_copied),
    cmocka_unit_test (test_property_changes),
    cmocka_unit_test (test_border),
    cmocka_unit_test (test_property_defaults_and_ranges),
    cmocka_unit_test (test_tracking),
    cmocka_unit_test (test_detector_error),
    cmocka_unit_test (test_camera_lens_model),
    cmocka_unit_test (test_overexposed_frames),
    cmocka_unit_test (test_overexposed_axis_aligned),
    cmocka_unit_test (test_fit_profile),
    cmocka_unit_test (test_camera_from_pnp),
    cmocka_unit_test (test_camera_bad_file),
    cmocka_unit_test (test_frames_libapriltag_cannot_take),
    cmocka_unit_test (test_camera_fixed_while_running),
    cmocka_unit_test (test_gray16_bit_depths),
    cmocka_unit_test (test_gray16_explicit_mismatch),
    cmocka_unit_test (test_gray16_auto_grows),
    cmocka_unit_test (test_gray16_be_and_precision),
    cmocka_unit_test (test_packed_yuv),
    cmocka_unit_test (test_conversion_size_change),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
