/* test-element-apriltagdetect.c — the apriltagdetect element in a GstHarness. */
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
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include "tagpose-meta.h"
#include "tp-test-util.h"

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

#define assert_double_near(a, b, eps) \
  do { \
    double a_ = (a), b_ = (b); \
    if (!(fabs (a_ - b_) <= (eps))) \
      fail_msg ("%s = %.6f, expected %.6f (tolerance %g)", #a, a_, b_, (double) (eps)); \
  } while (0)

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

/* A harness around apriltagdetect fed @format frames. EXACT_SETTINGS: quad-decimate=1,
 * refine-edges=false. */
static GstHarness *
new_harness (const char *format, Settings settings)
{
  GstHarness *h = gst_harness_new ("apriltagdetect");
  char *caps = g_strdup_printf ("video/x-raw,format=%s,width=%d,height=%d,framerate=30/1",
      format, WIDTH, HEIGHT);

  if (settings == EXACT_SETTINGS)
    g_object_set (h->element, "quad-decimate", 1.0f, "refine-edges", FALSE, NULL);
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

  /* Decimation moves the unrefined corners of the fit by half a decimated pixel: the new
   * quad-decimate is in force. */
  g_object_set (h->element, "min-margin", 0.0f, "quad-decimate", 2.0f, "nthreads", 2, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  meta = gst_buffer_get_tagpose_detection_meta (out);
  assert_int_equal (meta->n_tags, 1);
  assert_double_near (meta->tags[0].corners[0][0], expect.corners[0][0] + 0.5, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);

  g_object_set (h->element, "quad-decimate", 1.0f, NULL);
  out = push_pull (h, make_frame (GST_VIDEO_FORMAT_GRAY8, TAG_ID, 35, 15, &expect));
  assert_tag_found (gst_buffer_get_tagpose_detection_meta (out), &expect, EXACT_TOLERANCE_PX);
  gst_buffer_unref (out);
  gst_harness_teardown (h);
}

/* A tag 2 px from the left edge: dropped by the default 4 px border, kept with border-px=0. */
static void
test_border (void **state)
{
  GstHarness *h = new_harness ("GRAY8", EXACT_SETTINGS);
  /* The black square starts one module in: its left edge is at pixel boundary 2 (x = 1.5). */
  int ox = 2 - MAGNIFY;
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
  gboolean refine;
  gchar *family_str;

  assert_non_null (e);
  g_object_get (e, "family", &family, "quad-decimate", &quad_decimate, "nthreads", &nthreads,
      "quad-sigma", &quad_sigma, "refine-edges", &refine, "decode-sharpening", &sharpening,
      "max-hamming", &max_hamming, "min-margin", &min_margin, NULL);
  family_str = g_enum_to_string (G_PARAM_SPEC_VALUE_TYPE (g_object_class_find_property
          (G_OBJECT_GET_CLASS (e), "family")), family);
  assert_string_equal (family_str, "tag36h11");
  g_free (family_str);
  assert_true (quad_decimate == 2.0f);
  assert_int_equal (nthreads, 1);
  assert_true (quad_sigma == 0.0f);
  assert_true (refine);
  assert_double_near (sharpening, 0.25, 0);
  assert_int_equal (max_hamming, 2);
  assert_true (min_margin == 0.0f);
  assert_true (G_PARAM_SPEC_FLOAT (qd)->minimum == 1.0f);
  assert_true (qd->flags & GST_PARAM_MUTABLE_PLAYING);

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

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_formats),
    cmocka_unit_test (test_default_settings),
    cmocka_unit_test (test_unsupported_format_refused),
    cmocka_unit_test (test_empty_frame_has_meta),
    cmocka_unit_test (test_frame_not_copied),
    cmocka_unit_test (test_property_changes),
    cmocka_unit_test (test_border),
    cmocka_unit_test (test_property_defaults_and_ranges),
    cmocka_unit_test (test_detector_error),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
