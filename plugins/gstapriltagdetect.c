/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstapriltagdetect.c — apriltagdetect: detects AprilTags, attaches a TagposeDetectionMeta.
 *
 * A thin wrapper over tp_detector_detect(). A frame's 8-bit luma plane is handed to the
 * detector where it lies in the mapped buffer, never copied; packed 4:2:2 is converted in one
 * pass into an 8-bit plane the element owns and reuses. GRAY16 goes to
 * tp_detector_detect_u16(), which fits the corners at 16 bits: in place when it is in the
 * host's byte order, else byte-swapped into a 16-bit plane the element owns. The element is in
 * passthrough so that the frame is only mapped for reading.
 */
/**
 * SECTION:element-apriltagdetect
 * @title: apriltagdetect
 *
 * Detects the AprilTags of one family in each video frame and attaches a
 * #TagposeDetectionMeta to every buffer: the tags' ids and corners in pixels (OpenCV
 * convention, centre of the top-left pixel at (0, 0)). A frame without tags gets an empty meta;
 * a frame on which detection failed gets an empty meta flagged
 * TAGPOSE_DETECTION_META_FLAG_FAILED and the element posts a warning. All properties but
 * camera may be changed while playing; they take effect at the next frame. The camera file is
 * read at start: a new path while running is refused with a warning and the file in use kept.
 *
 * GRAY16_LE and GRAY16_BE (10- to 16-bit mono cameras, 16-bit PNGs) are measured at their
 * full precision, with #GstTagposeApriltagDetect:bit-depth significant bits when set, else
 * the bit depth of the largest sample seen since the caps were set, or the caps' depth field
 * (aravissrc's) if that is larger.
 * YUY2 and UYVY (UVC webcams) are detected on their luma.
 *
 * ## Example launch line
 * |[
 * gst-launch-1.0 v4l2src ! video/x-raw,format=YUY2 ! \
 *     apriltagdetect family=tag36h11 quad-decimate=1 ! fakesink
 * ]|
 */
#ifdef HAVE_CONFIG_H
#include "config.h"
#endif

#include "gstapriltagdetect.h"
#include "gsttagposeelements.h"
#include "gsttagposeproperty.h"

#include <math.h>
#include <string.h>
#include <gst/video/video.h>
#include <tagpose/tagpose.h>
#include <tagpose-meta.h>

GST_DEBUG_CATEGORY_STATIC (gst_tagpose_apriltag_detect_debug);
#define GST_CAT_DEFAULT gst_tagpose_apriltag_detect_debug

enum
{
  PROP_0,
  PROP_FAMILY,
  PROP_QUAD_DECIMATE,
  PROP_NTHREADS,
  PROP_QUAD_SIGMA,
  PROP_REFINE_EDGES,
  PROP_DECODE_SHARPENING,
  PROP_MAX_HAMMING,
  PROP_MIN_MARGIN,
  PROP_BORDER_PX,
  PROP_REFINE_CORNERS,
  PROP_CAMERA,
  PROP_BIT_DEPTH,
  PROP_EFFECTIVE_BIT_DEPTH,
  PROP_EFFECTIVE_QUAD_DECIMATE,
  PROP_TRACKING,
  PROP_REDETECT_INTERVAL,
  PROP_FIT_PROFILE,
};

/* Notified from the streaming thread when it changes. */
static GParamSpec *effective_bit_depth_pspec;
static GParamSpec *effective_quad_decimate_pspec;

#define MAX_NTHREADS 256


/* The widest GRAY16 samples: 16 significant bits. */
#define MAX_BIT_DEPTH 16

/* Formats whose luma is a full-resolution 8-bit plane 0, detected in place, then those whose
 * luma luma_plane() converts into the element's own 8-bit plane. */
#define DETECT_FORMATS \
    "{ GRAY8, I420, YV12, NV12, NV21, Y42B, Y444, GRAY16_LE, GRAY16_BE, YUY2, UYVY }"

struct _GstTagposeApriltagDetect
{
  GstVideoFilter parent;

  /* Protected by the object lock: the properties, handed to the detector at the next frame
   * when @settings_changed. @settings.family is a static string of libtagpose. */
  TpDetectorParams settings;
  gboolean settings_changed;
  guint bit_depth;              /* GRAY16 significant bits, 0 = auto */
  gchar *camera_path;           /* OpenCV calibration file for the edge fit, or NULL; fixed
                                   while @running */
  gboolean running;             /* from start() (which reads @camera_path) to stop() */

  /* Streaming thread only (created in start(), freed in stop()). */
  TpDetector *detector;
  TpCamera camera;              /* loaded from @camera_path in start() */
  gboolean have_camera;         /* @camera is set: settings.camera points to it */
  GArray *detections;           /* TpDetection scratch */
  GArray *tags;                 /* TagposeTag scratch */
  gboolean failing;             /* the previous frame's detection failed (warn once per run) */
  gboolean overexposed;         /* the previous frame had clipped tag edges (warn once per run) */
  gchar *camera_file;           /* the file @camera came from: camera_path, or pnp's */
  gboolean asked_downstream;    /* TAGPOSE_CAMERA_QUERY was sent this run */
  /* The converted 8-bit luma (stride = width) of formats without one, reused across frames:
   * allocated in set_info() when the size changes, freed in stop(). */
  guint8 *luma8;
  gsize luma8_size;             /* bytes */
  /* GRAY16 not in the host's byte order (or not 2-byte aligned), swapped or copied into
   * here (stride = 2·width), allocated at the first such frame. */
  guint16 *luma16;
  gsize luma16_size;            /* bytes */
  guint auto_bit_depth;         /* GRAY16 auto: the caps' depth or, if more, the bits of the
                                   largest sample since set_info() */
  /* Atomic (read by get_property): the bit depth GRAY16 was last detected with, 0 = none. */
  guint effective_bit_depth;
  /* Atomic (read by get_property): the decimation the last frame was searched at × 10, 0 =
   * none yet (notified when it changes). */
  gint effective_quad_decimate_x10;
};

G_DEFINE_TYPE (GstTagposeApriltagDetect, gst_tagpose_apriltag_detect,
    GST_TYPE_VIDEO_FILTER);
GST_ELEMENT_REGISTER_DEFINE (apriltagdetect, "apriltagdetect", GST_RANK_NONE,
    GST_TYPE_TAGPOSE_APRILTAG_DETECT);

static GstStaticPadTemplate sink_template = GST_STATIC_PAD_TEMPLATE ("sink",
    GST_PAD_SINK, GST_PAD_ALWAYS,
    GST_STATIC_CAPS (GST_VIDEO_CAPS_MAKE (DETECT_FORMATS)));
static GstStaticPadTemplate src_template = GST_STATIC_PAD_TEMPLATE ("src",
    GST_PAD_SRC, GST_PAD_ALWAYS,
    GST_STATIC_CAPS (GST_VIDEO_CAPS_MAKE (DETECT_FORMATS)));

/* ---- The family enum, built from the library's list so that the two cannot drift ---- */

GType
gst_tagpose_apriltag_family_get_type (void)
{
  static GType type = 0;

  if (g_once_init_enter (&type)) {
    const char *const *names = tp_detector_family_names ();
    guint n = g_strv_length ((gchar **) names);
    /* Registered once for the life of the process, as GLib requires of enum tables. */
    GEnumValue *values = g_new0 (GEnumValue, n + 1);

    for (guint i = 0; i < n; i++) {
      values[i].value = i;
      values[i].value_name = g_intern_string (names[i]);
      values[i].value_nick = g_intern_string (names[i]);
    }
    g_once_init_leave (&type,
        g_enum_register_static ("GstTagposeApriltagFamily", values));
  }
  return type;
}

/* Index of @family in tp_detector_family_names(), or -1. */
static gint
family_index (const char *family)
{
  const char *const *names = tp_detector_family_names ();

  for (gint i = 0; names[i] != NULL; i++)
    if (strcmp (names[i], family) == 0)
      return i;
  return -1;
}

/* ---- Properties ---- */

static void
gst_tagpose_apriltag_detect_set_property (GObject * object, guint prop_id,
    const GValue * value, GParamSpec * pspec)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (object);
  TpDetectorParams *s = &self->settings;

  /* Read at start only, not a detector setting: refused while running. */
  if (prop_id == PROP_CAMERA) {
    gst_tagpose_element_set_path (GST_ELEMENT (self), pspec, &self->camera_path,
        &self->running, value, NULL);
    return;
  }

  GST_OBJECT_LOCK (self);
  switch (prop_id) {
    case PROP_FAMILY:
      s->family = tp_detector_family_names ()[g_value_get_enum (value)];
      break;
    case PROP_QUAD_DECIMATE:
      s->quad_decimate = g_value_get_float (value);
      break;
    case PROP_NTHREADS:
      s->nthreads = g_value_get_int (value);
      break;
    case PROP_QUAD_SIGMA:
      s->quad_sigma = g_value_get_float (value);
      break;
    case PROP_REFINE_EDGES:
      s->refine_edges = g_value_get_boolean (value);
      break;
    case PROP_DECODE_SHARPENING:
      s->decode_sharpening = g_value_get_double (value);
      break;
    case PROP_MAX_HAMMING:
      s->max_hamming = g_value_get_int (value);
      break;
    case PROP_MIN_MARGIN:
      s->min_margin = g_value_get_float (value);
      break;
    case PROP_BORDER_PX:
      s->border_px = g_value_get_double (value);
      break;
    case PROP_REFINE_CORNERS:
      s->refine_corners = g_value_get_boolean (value);
      break;
    case PROP_TRACKING:
      s->tracking = g_value_get_boolean (value);
      break;
    case PROP_FIT_PROFILE:
      s->fit_profile = g_value_get_boolean (value);
      break;
    case PROP_REDETECT_INTERVAL:
      s->redetect_interval = (int) g_value_get_uint (value);
      break;
    case PROP_BIT_DEPTH:
      /* Read at each frame, not a detector setting. */
      self->bit_depth = g_value_get_uint (value);
      GST_OBJECT_UNLOCK (self);
      return;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID (object, prop_id, pspec);
      GST_OBJECT_UNLOCK (self);
      return;
  }
  self->settings_changed = TRUE;
  GST_OBJECT_UNLOCK (self);
}

static void
gst_tagpose_apriltag_detect_get_property (GObject * object, guint prop_id,
    GValue * value, GParamSpec * pspec)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (object);
  const TpDetectorParams *s = &self->settings;

  GST_OBJECT_LOCK (self);
  switch (prop_id) {
    case PROP_FAMILY:
      g_value_set_enum (value, family_index (s->family));
      break;
    case PROP_QUAD_DECIMATE:
      g_value_set_float (value, s->quad_decimate);
      break;
    case PROP_NTHREADS:
      g_value_set_int (value, s->nthreads);
      break;
    case PROP_QUAD_SIGMA:
      g_value_set_float (value, s->quad_sigma);
      break;
    case PROP_REFINE_EDGES:
      g_value_set_boolean (value, s->refine_edges);
      break;
    case PROP_DECODE_SHARPENING:
      g_value_set_double (value, s->decode_sharpening);
      break;
    case PROP_MAX_HAMMING:
      g_value_set_int (value, s->max_hamming);
      break;
    case PROP_MIN_MARGIN:
      g_value_set_float (value, s->min_margin);
      break;
    case PROP_BORDER_PX:
      g_value_set_double (value, s->border_px);
      break;
    case PROP_REFINE_CORNERS:
      g_value_set_boolean (value, s->refine_corners);
      break;
    case PROP_TRACKING:
      g_value_set_boolean (value, s->tracking);
      break;
    case PROP_FIT_PROFILE:
      g_value_set_boolean (value, s->fit_profile);
      break;
    case PROP_REDETECT_INTERVAL:
      g_value_set_uint (value, (guint) s->redetect_interval);
      break;
    case PROP_CAMERA:
      g_value_set_string (value, self->camera_path);
      break;
    case PROP_BIT_DEPTH:
      g_value_set_uint (value, self->bit_depth);
      break;
    case PROP_EFFECTIVE_BIT_DEPTH:
      g_value_set_uint (value, g_atomic_int_get (&self->effective_bit_depth));
      break;
    case PROP_EFFECTIVE_QUAD_DECIMATE:
      g_value_set_float (value, g_atomic_int_get (&self->effective_quad_decimate_x10) / 10.0f);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID (object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK (self);
}

/* ---- Streaming ---- */

/* Large families cannot afford libapriltag's decode table at the default max-hamming (7.5 GB for
 * tagCircle49h12 at 2): lower it to what fits, and say so, rather than fail. */
static void
clamp_max_hamming (GstTagposeApriltagDetect * self, TpDetectorParams * settings)
{
  int limit = tp_detector_max_hamming_for (settings->family);

  if (limit >= 0 && settings->max_hamming > limit) {
    GST_ELEMENT_WARNING (self, LIBRARY, SETTINGS,
        ("max-hamming %d is too large for family %s; using %d.", settings->max_hamming,
            settings->family, limit),
        ("libapriltag's decode table would exceed the detector's memory budget"));
    settings->max_hamming = limit;
  }
}

static gboolean
gst_tagpose_apriltag_detect_start (GstBaseTransform * trans)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (trans);
  TpDetectorParams settings;
  GError *error = NULL;

  gchar *camera_path;

  GST_OBJECT_LOCK (self);
  settings = self->settings;
  self->settings_changed = FALSE;
  camera_path = g_strdup (self->camera_path);
  self->running = TRUE;         /* from now on camera_path is the file in use */
  GST_OBJECT_UNLOCK (self);

  /* The lens model lets the edge fit work in undistorted pixels, where tag edges are straight. */
  self->have_camera = camera_path != NULL && *camera_path != '\0';
  if (self->have_camera && !tp_camera_load (camera_path, &self->camera, &error)) {
    GST_ELEMENT_ERROR (self, RESOURCE, SETTINGS, ("Cannot load camera: %s", error->message),
        ("property camera=%s", camera_path));
    g_error_free (error);
    g_free (camera_path);
    self->have_camera = FALSE;
    goto fail;
  }
  g_free (self->camera_file);
  self->camera_file = self->have_camera ? camera_path : NULL;
  if (!self->have_camera)
    g_free (camera_path);
  self->asked_downstream = FALSE;
  settings.camera = self->have_camera ? &self->camera : NULL;
  clamp_max_hamming (self, &settings);
  self->detector = tp_detector_new (&settings, &error);
  if (self->detector == NULL) {
    GST_ELEMENT_ERROR (self, LIBRARY, SETTINGS,
        ("Could not create the AprilTag detector."), ("%s", error->message));
    g_error_free (error);
    goto fail;
  }
  self->failing = FALSE;
  g_atomic_int_set (&self->effective_quad_decimate_x10, 0);
  self->overexposed = FALSE;
  return TRUE;

fail:
  GST_OBJECT_LOCK (self);
  self->running = FALSE;
  GST_OBJECT_UNLOCK (self);
  return FALSE;
}

static gboolean
gst_tagpose_apriltag_detect_stop (GstBaseTransform * trans)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (trans);

  g_clear_pointer (&self->detector, tp_detector_free);
  g_clear_pointer (&self->luma8, g_free);
  g_clear_pointer (&self->luma16, g_free);
  g_clear_pointer (&self->camera_file, g_free);
  self->have_camera = FALSE;
  self->luma8_size = 0;
  self->luma16_size = 0;
  GST_OBJECT_LOCK (self);
  self->running = FALSE;
  GST_OBJECT_UNLOCK (self);
  return TRUE;
}

/* Sizes the converted plane for the new caps (kept when the size is unchanged) and restarts
 * the GRAY16 bit-depth estimate: a new format may be a new camera mode. */
static gboolean
gst_tagpose_apriltag_detect_set_info (GstVideoFilter * filter, GstCaps * incaps,
    GstVideoInfo * in_info, GstCaps * outcaps, GstVideoInfo * out_info)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (filter);
  gsize size = 0;
  gint caps_depth;

  /* 8-bit luma that is not a plane of consecutive bytes must be converted (GRAY16 goes to
   * the detector at 16 bits). */
  if (GST_VIDEO_INFO_COMP_DEPTH (in_info, 0) == 8 &&
      GST_VIDEO_INFO_COMP_PSTRIDE (in_info, 0) != 1)
    size = (gsize) GST_VIDEO_INFO_WIDTH (in_info) * GST_VIDEO_INFO_HEIGHT (in_info);
  if (size != self->luma8_size) {
    g_free (self->luma8);
    self->luma8 = size > 0 ? g_malloc (size) : NULL;
    self->luma8_size = size;
  }
  /* aravissrc picks Mono10/12/14/16 by a `depth` field written in the caps (GRAY16_LE alone
   * means Mono16): when there is one, auto starts from it. */
  if (!gst_structure_get_int (gst_caps_get_structure (incaps, 0), "depth", &caps_depth))
    caps_depth = 8;
  self->auto_bit_depth = CLAMP (caps_depth, 8, MAX_BIT_DEPTH);
  g_atomic_int_set (&self->effective_bit_depth, 0);
  return TRUE;
}

/* The element is in passthrough so that GstVideoFilter maps frames read-only (a writable map
 * of shared memory would copy the frame). Adding the meta still needs a writable buffer: make
 * the buffer, not its memory, writable. */
static GstFlowReturn
gst_tagpose_apriltag_detect_prepare_output_buffer (GstBaseTransform * trans,
    GstBuffer * input, GstBuffer ** outbuf)
{
  *outbuf = gst_buffer_is_writable (input) ? input : gst_buffer_copy (input);
  return GST_FLOW_OK;
}

/* A borrowed luma plane: of a mapped frame or one the element converted. */
typedef struct
{
  const guint8 *data;           /* 8-bit planes */
  const guint16 *data16;        /* GRAY16: host byte order */
  gint width, height, stride;   /* px, px, bytes */
  guint bits;                   /* GRAY16: significant bits; 0 for 8-bit planes */
} LumaPlane;

/* The largest sample of a host-order 16-bit plane. */
static guint
gray16_max (const guint16 * data, gint width, gint height, gint stride)
{
  guint max = 0;

  for (gint y = 0; y < height; y++) {
    const guint16 *row = (const guint16 *) ((const guint8 *) data + (gsize) y * stride);
    for (gint x = 0; x < width; x++)
      max = MAX (max, row[x]);
  }
  return max;
}

/* A GRAY16 frame as a host-order 16-bit plane: in place when it is in the host's byte order
 * and aligned, else swapped (or copied) into self->luma16. Then the significant bits: the
 * bit-depth property, or auto (bit-depth 0): the bit depth of the largest sample seen so
 * far, or the caps' depth if larger. The estimate never shrinks, so a darker scene stays
 * darker, as on the camera. */
static void
gray16_plane (GstTagposeApriltagDetect * self, const GstVideoFrame * frame, LumaPlane * luma)
{
  const guint8 *src = GST_VIDEO_FRAME_PLANE_DATA (frame, 0);
  gint stride = GST_VIDEO_FRAME_PLANE_STRIDE (frame, 0);
  gboolean swap = (GST_VIDEO_FRAME_FORMAT (frame) == GST_VIDEO_FORMAT_GRAY16_LE)
      != (G_BYTE_ORDER == G_LITTLE_ENDIAN);
  guint bit_depth;

  if (!swap && (guintptr) src % 2 == 0 && stride % 2 == 0) {
    luma->data16 = (const guint16 *) (gconstpointer) src;
    luma->stride = stride;
  } else {
    gsize size = (gsize) luma->width * luma->height * 2;
    if (size != self->luma16_size) {
      g_free (self->luma16);
      self->luma16 = g_malloc (size);
      self->luma16_size = size;
    }
    for (gint y = 0; y < luma->height; y++) {
      const guint8 *row = src + (gsize) y * stride;
      guint16 *out = self->luma16 + (gsize) y * luma->width;
      for (gint x = 0; x < luma->width; x++) {
        guint16 v;
        memcpy (&v, row + 2 * x, 2);
        out[x] = swap ? GUINT16_SWAP_LE_BE (v) : v;
      }
    }
    luma->data16 = self->luma16;
    luma->stride = 2 * luma->width;
  }

  GST_OBJECT_LOCK (self);
  bit_depth = self->bit_depth;
  GST_OBJECT_UNLOCK (self);
  if (bit_depth == 0) {
    guint max = gray16_max (luma->data16, luma->width, luma->height, luma->stride);
    if (g_bit_storage (max) > self->auto_bit_depth) {
      self->auto_bit_depth = g_bit_storage (max);
      GST_INFO_OBJECT (self, "GRAY16 samples up to %u: %u significant bits", max,
          self->auto_bit_depth);
    }
    bit_depth = self->auto_bit_depth;
  }
  luma->bits = bit_depth;

  if ((guint) g_atomic_int_get (&self->effective_bit_depth) != bit_depth) {
    g_atomic_int_set (&self->effective_bit_depth, bit_depth);
    g_object_notify_by_pspec (G_OBJECT (self), effective_bit_depth_pspec);
  }
}

/* Copies the luma bytes of a packed 4:2:2 frame (YUY2, UYVY: every other byte) into @dst
 * (stride = width). */
static void
extract_packed_luma (const GstVideoFrame * frame, guint8 * dst)
{
  gint width = GST_VIDEO_FRAME_WIDTH (frame);
  gint height = GST_VIDEO_FRAME_HEIGHT (frame);
  /* Component 0 is Y: its data pointer includes its offset in the macropixel. */
  const guint8 *src = GST_VIDEO_FRAME_COMP_DATA (frame, 0);
  gint stride = GST_VIDEO_FRAME_COMP_STRIDE (frame, 0);

  for (gint y = 0; y < height; y++) {
    const guint8 *row = src + (gsize) y * stride;
    guint8 *out = dst + (gsize) y * width;

    for (gint x = 0; x < width; x++)
      out[x] = row[2 * x];
  }
}

static void
luma_plane (GstTagposeApriltagDetect * self, const GstVideoFrame * frame, LumaPlane * luma)
{
  luma->width = GST_VIDEO_FRAME_WIDTH (frame);
  luma->height = GST_VIDEO_FRAME_HEIGHT (frame);
  luma->data16 = NULL;
  luma->bits = 0;

  switch (GST_VIDEO_FRAME_FORMAT (frame)) {
    case GST_VIDEO_FORMAT_GRAY8:
    case GST_VIDEO_FORMAT_I420:
    case GST_VIDEO_FORMAT_YV12:
    case GST_VIDEO_FORMAT_NV12:
    case GST_VIDEO_FORMAT_NV21:
    case GST_VIDEO_FORMAT_Y42B:
    case GST_VIDEO_FORMAT_Y444:
      luma->data = GST_VIDEO_FRAME_PLANE_DATA (frame, 0);
      luma->stride = GST_VIDEO_FRAME_PLANE_STRIDE (frame, 0);
      return;
    case GST_VIDEO_FORMAT_GRAY16_LE:
    case GST_VIDEO_FORMAT_GRAY16_BE:
      luma->data = NULL;
      gray16_plane (self, frame, luma);
      return;
    case GST_VIDEO_FORMAT_YUY2:
    case GST_VIDEO_FORMAT_UYVY:
      extract_packed_luma (frame, self->luma8);
      break;
    default:
      /* The pad templates admit only the formats above. */
      g_assert_not_reached ();
  }
  luma->data = self->luma8;
  luma->stride = luma->width;
}

/* Hands changed properties to the detector. On error the detector keeps its settings. */
static void
apply_settings (GstTagposeApriltagDetect * self)
{
  TpDetectorParams settings;
  gboolean changed;
  GError *error = NULL;

  GST_OBJECT_LOCK (self);
  changed = self->settings_changed;
  settings = self->settings;
  self->settings_changed = FALSE;
  GST_OBJECT_UNLOCK (self);

  settings.camera = self->have_camera ? &self->camera : NULL;
  if (changed)
    clamp_max_hamming (self, &settings);
  if (changed && !tp_detector_set_params (self->detector, &settings, &error)) {
    GST_ELEMENT_WARNING (self, LIBRARY, SETTINGS,
        ("Could not apply the new detector settings; keeping the previous ones."),
        ("%s", error->message));
    g_error_free (error);
  }
}

/* The lens model, given once: asks downstream (pnp) for its camera file. Without a camera of
 * its own the element takes pnp's, so that the corners are measured with the lens pnp solves
 * with; with one, pnp's must be the same model. FALSE (an error posted) when they differ. */
static gboolean
ask_downstream_camera (GstTagposeApriltagDetect * self)
{
  GstQuery *query = gst_query_new_custom (GST_QUERY_CUSTOM,
      gst_structure_new_empty (TAGPOSE_CAMERA_QUERY));
  const gchar *location = NULL;
  gboolean ok = TRUE;

  self->asked_downstream = TRUE;
  if (gst_pad_peer_query (GST_BASE_TRANSFORM_SRC_PAD (self), query))
    location = gst_structure_get_string (gst_query_get_structure (query), "location");
  if (location != NULL) {
    TpCamera theirs;
    GError *error = NULL;

    if (!tp_camera_load (location, &theirs, &error)) {
      GST_ELEMENT_WARNING (self, RESOURCE, SETTINGS,
          ("Cannot load the camera file pnp was given: %s", error->message),
          ("corners are measured %s", self->have_camera ? "with camera=" : "without a lens model"));
      g_error_free (error);
    } else if (self->have_camera && !tp_camera_same_model (&self->camera, &theirs)) {
      GST_ELEMENT_ERROR (self, RESOURCE, SETTINGS,
          ("apriltagdetect camera=%s and pnp camera=%s are different lens models; give the "
              "camera file to one of them, the other takes it", self->camera_file, location),
          (NULL));
      ok = FALSE;
    } else if (!self->have_camera) {
      GST_INFO_OBJECT (self, "measuring corners with pnp's camera %s", location);
      self->camera = theirs;
      self->have_camera = TRUE;
      self->camera_file = g_strdup (location);
      GST_OBJECT_LOCK (self);
      self->settings_changed = TRUE;
      GST_OBJECT_UNLOCK (self);
    }
  }
  gst_query_unref (query);
  return ok;
}

static void
tag_from_detection (const TpDetection * d, TagposeTag * tag)
{
  tag->id = d->id;
  tag->hamming = d->hamming;
  tag->decision_margin = d->decision_margin;
  memcpy (tag->center, d->center, sizeof tag->center);
  memcpy (tag->corners, d->corners, sizeof tag->corners);
  tag->refined = d->refined;
  tag->bloom_px = d->bloom_px;
  tag->saturated_fraction = d->saturated_fraction;
  memcpy (tag->edge_cov, d->edge_cov, sizeof tag->edge_cov);
  tag->bloom_shared_sd_px = d->bloom_shared_sd_px;
  tag->bloom_own_sd_px = d->bloom_own_sd_px;
  tag->tracked = d->tracked;
  tag->profile_fitted = d->profile_fitted;
}

static GstFlowReturn
gst_tagpose_apriltag_detect_transform_frame_ip (GstVideoFilter * filter,
    GstVideoFrame * frame)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (filter);
  TagposeDetectionMeta *meta;
  LumaPlane luma;
  GError *error = NULL;
  int n_border_dropped = 0;
  guint saturated;
  gboolean ok;

  if (!self->asked_downstream && !ask_downstream_camera (self))
    return GST_FLOW_ERROR;
  apply_settings (self);
  /* A gap in the stream (a seek, dropped frames): the last frame's tags predict nothing. */
  if (GST_BUFFER_FLAG_IS_SET (frame->buffer, GST_BUFFER_FLAG_DISCONT))
    tp_detector_reset_tracking (self->detector);
  luma_plane (self, frame, &luma);

  if (luma.bits > 0)
    ok = tp_detector_detect_u16 (self->detector, luma.data16, luma.width, luma.height,
        luma.stride, (int) luma.bits, self->detections, &n_border_dropped, &error);
  else
    ok = tp_detector_detect (self->detector, luma.data, luma.width, luma.height,
        luma.stride, self->detections, &n_border_dropped, &error);
  if (!ok) {
    /* One warning per run of failing frames, not one per frame. */
    if (!self->failing)
      GST_ELEMENT_WARNING (self, STREAM, FAILED,
          ("AprilTag detection failed; frames pass with empty detections."),
          ("%s", error->message));
    else
      GST_DEBUG_OBJECT (self, "detection failed: %s", error->message);
    g_error_free (error);
  }
  self->failing = !ok;
  {
    gint qd_x10 = (gint) lround (10.0 * tp_detector_get_effective_quad_decimate (self->detector));
    if (g_atomic_int_get (&self->effective_quad_decimate_x10) != qd_x10) {
      g_atomic_int_set (&self->effective_quad_decimate_x10, qd_x10);
      g_object_notify_by_pspec (G_OBJECT (self), effective_quad_decimate_pspec);
    }
  }

  g_array_set_size (self->tags, self->detections->len);
  saturated = 0;
  for (guint i = 0; i < self->detections->len; i++) {
    const TpDetection *d = &g_array_index (self->detections, TpDetection, i);
    tag_from_detection (d, &g_array_index (self->tags, TagposeTag, i));
    saturated += d->saturated_fraction > TP_DETECT_OVEREXPOSED_FRACTION;
  }
  /* Over-exposed frames: one warning per run of them. The bloom correction keeps the poses
   * right, but clipped edges carry less information, and an edge along the pixel rows or
   * columns keeps the error of where it falls between them (docs/REFINEMENT.md) unless the
   * frame's profile fit took the corners (it runs by default, unless fit-profile=false or
   * where it is refused). */
  if (saturated > 0 && !self->overexposed) {
    TpDetectorStats stats;
    guint aligned = 0;
    tp_detector_get_stats (self->detector, &stats);
    for (guint i = 0; i < self->detections->len && !stats.profile_fitted; i++) {
      const TpDetection *d = &g_array_index (self->detections, TpDetection, i);
      aligned += d->saturated_fraction > TP_DETECT_OVEREXPOSED_FRACTION
          && tp_quad_axis_sweep_px (d->corners) < TP_REFINE_MIN_AXIS_SWEEP_PX;
    }
    if (aligned > 0)
      GST_ELEMENT_WARNING (self, STREAM, FAILED,
          ("Frames are over-exposed (%u of %u tags have clipped pixels at their edges) and %u "
              "of those tags have edges along the pixel rows or columns: their poses can be "
              "off by a few micrometres. Lower the exposure, or turn the array or the camera "
              "about the optical axis until every tag edge crosses %.0f px or more of rows or "
              "columns (1 degree on 350 px tags; twice that when strongly over-exposed)%s.",
              saturated, self->detections->len, aligned, TP_REFINE_MIN_AXIS_SWEEP_PX,
              tp_detector_get_params (self->detector)->fit_profile ? ""
              : ", or set fit-profile=true"),
          ("more than %.0f %% of the pixels within %d px of a tag's edges are at %u; an edge "
              "of an over-exposed tag crosses fewer than %.0f px of rows or columns",
              100.0 * TP_DETECT_OVEREXPOSED_FRACTION, TP_DETECT_SATURATION_BAND_PX,
              luma.bits > 0 ? (1u << luma.bits) - 1u : 255u, TP_REFINE_MIN_AXIS_SWEEP_PX));
    else
      GST_ELEMENT_WARNING (self, STREAM, FAILED,
          ("Frames are over-exposed (%u of %u tags have clipped pixels at their edges): poses "
              "are corrected, lower the exposure for less noise (and where the light falls off "
              "across the tags, which the correction does not cover).", saturated,
              self->detections->len),
          ("more than %.0f %% of the pixels within %d px of a tag's edges are at %u",
              100.0 * TP_DETECT_OVEREXPOSED_FRACTION, TP_DETECT_SATURATION_BAND_PX,
              luma.bits > 0 ? (1u << luma.bits) - 1u : 255u));
  }
  self->overexposed = saturated > 0;

  meta = gst_buffer_add_tagpose_detection_meta (frame->buffer,
      tp_detector_get_params (self->detector)->family, luma.width, luma.height,
      (const TagposeTag *) self->tags->data, self->tags->len);
  meta->n_border_dropped = n_border_dropped;
  if (self->have_camera) {
    meta->has_camera = TRUE;
    meta->camera = self->camera;
    meta->camera_file = g_quark_from_string (self->camera_file);
  }
  if (!ok)
    GST_META_FLAG_SET (meta, TAGPOSE_DETECTION_META_FLAG_FAILED);

  {
    TpDetectorStats st;
    tp_detector_get_stats (self->detector, &st);
    GST_LOG_OBJECT (self, "%u tags (%u tracked%s), %d dropped at the border; %.2f ms (search "
        "%.2f ms)", meta->n_tags, st.n_tracked, st.track_lost ? ", a track lost" : "",
        n_border_dropped, 1e3 * st.total_s, 1e3 * st.search_s);
  }
  return GST_FLOW_OK;
}

/* ---- GObject ---- */

static void
gst_tagpose_apriltag_detect_finalize (GObject * object)
{
  GstTagposeApriltagDetect *self = GST_TAGPOSE_APRILTAG_DETECT (object);

  g_array_unref (self->detections);
  g_array_unref (self->tags);
  g_free (self->camera_path);
  G_OBJECT_CLASS (gst_tagpose_apriltag_detect_parent_class)->finalize (object);
}

static void
gst_tagpose_apriltag_detect_class_init (GstTagposeApriltagDetectClass * klass)
{
  GObjectClass *gobject_class = G_OBJECT_CLASS (klass);
  GstElementClass *element_class = GST_ELEMENT_CLASS (klass);
  GstBaseTransformClass *trans_class = GST_BASE_TRANSFORM_CLASS (klass);
  GstVideoFilterClass *filter_class = GST_VIDEO_FILTER_CLASS (klass);
  const GParamFlags flags = G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS |
      GST_PARAM_MUTABLE_PLAYING;
  TpDetectorParams defaults;

  GST_DEBUG_CATEGORY_INIT (gst_tagpose_apriltag_detect_debug, "apriltagdetect",
      0, "AprilTag detection");

  gobject_class->set_property = gst_tagpose_apriltag_detect_set_property;
  gobject_class->get_property = gst_tagpose_apriltag_detect_get_property;
  gobject_class->finalize = gst_tagpose_apriltag_detect_finalize;

  /* The library's defaults are the element's. */
  tp_detector_params_init (&defaults);

  g_object_class_install_property (gobject_class, PROP_FAMILY,
      g_param_spec_enum ("family", "Family", "AprilTag family to detect",
          GST_TYPE_TAGPOSE_APRILTAG_FAMILY, family_index (defaults.family),
          flags));
  g_object_class_install_property (gobject_class, PROP_QUAD_DECIMATE,
      g_param_spec_float ("quad-decimate", "Quad decimate",
          "Decimation factor of the quad search (faster, less range); corners are "
          "still refined at full resolution. 0 = auto: the largest that leaves the tags' "
          "modules 4 px (at most 16), see effective-quad-decimate; else 1.5 or a whole number; "
          "the decimated frame must be 4 .. 32767 px a side (other frames pass flagged as "
          "failed, with a warning)", 0.0f,
          (gfloat) TP_DETECT_MAX_QUAD_DECIMATE,
          defaults.quad_decimate, flags));
  g_object_class_install_property (gobject_class, PROP_NTHREADS,
      g_param_spec_int ("nthreads", "Threads",
          "Threads of the quad search and of the per-tag work (corner fits, tracking); 0 = the "
          "per-tag work on one per core, the quad search on one (libapriltag's parallel search "
          "races)",
          0, MAX_NTHREADS, defaults.nthreads, flags));
  g_object_class_install_property (gobject_class, PROP_QUAD_SIGMA,
      g_param_spec_float ("quad-sigma", "Quad sigma",
          "Gaussian blur (px) of the image used for the quad search; 0 = none, "
          "negative sharpens", -G_MAXFLOAT, G_MAXFLOAT, defaults.quad_sigma,
          flags));
  g_object_class_install_property (gobject_class, PROP_REFINE_EDGES,
      g_param_spec_boolean ("refine-edges", "Refine edges",
          "Snap the quad's edges to the tag at full resolution before the corners are used "
          "(tagpose's edge search with refine-corners, else libapriltag's)", defaults.refine_edges,
          flags));
  g_object_class_install_property (gobject_class, PROP_DECODE_SHARPENING,
      g_param_spec_double ("decode-sharpening", "Decode sharpening",
          "Sharpening of the sampled tag bits before decoding", 0.0, G_MAXDOUBLE,
          defaults.decode_sharpening, flags));
  g_object_class_install_property (gobject_class, PROP_MAX_HAMMING,
      g_param_spec_int ("max-hamming", "Max Hamming",
          "Bit errors corrected when decoding (more costs memory and raises false "
          "detections)", 0, 3, defaults.max_hamming, flags));
  g_object_class_install_property (gobject_class, PROP_MIN_MARGIN,
      g_param_spec_float ("min-margin", "Min margin",
          "Detections with a lower decision margin are dropped", 0.0f, G_MAXFLOAT,
          defaults.min_margin, flags));
  g_object_class_install_property (gobject_class, PROP_BORDER_PX,
      g_param_spec_double ("border-px", "Border",
          "Detections whose corners or white quiet zone come closer than this to the "
          "image edge (px) are dropped: tags cut by the edge are misfitted", 0.0, G_MAXDOUBLE,
          defaults.border_px, flags));
  g_object_class_install_property (gobject_class, PROP_REFINE_CORNERS,
      g_param_spec_boolean ("refine-corners", "Refine corners",
          "Fit the black square's edges to sub-pixel accuracy after libapriltag "
          "(libapriltag's own corners scatter 0.05-0.2 px)", defaults.refine_corners,
          flags));
  g_object_class_install_property (gobject_class, PROP_TRACKING,
      g_param_spec_boolean ("tracking", "Tracking",
          "Measure the last frame's tags where their motion puts them (the same edge fit, the "
          "id checked on the code modules) instead of searching the whole frame; the search "
          "runs when a tag is lost and every redetect-interval frames. Needs refine-corners and "
          "tag16h5, tag25h9, tag36h10 or tag36h11 (otherwise every frame is searched); each "
          "tag's meta says whether it was tracked", defaults.tracking, flags));
  g_object_class_install_property (gobject_class, PROP_FIT_PROFILE,
      g_param_spec_boolean ("fit-profile", "Fit the edge profile",
          "On frames that clip with tag edges near the pixel rows or columns (under 16 px of "
          "them), fit the frame's clipped edge profile with all its tags' corners and take "
          "those unless the fit fails or moves a corner by more than 0.5 px (the edge fit alone "
          "leaves micrometres there; ~40 ms a frame for 4 tags, only on such frames). With the "
          "lens model when one is given", defaults.fit_profile, flags));
  g_object_class_install_property (gobject_class, PROP_REDETECT_INTERVAL,
      g_param_spec_uint ("redetect-interval", "Redetect interval",
          "With tracking: search the whole frame at least every this many frames, so that a "
          "tag entering the view is found within as many (1 = every frame, 0 = only when a "
          "tag is lost)", 0, G_MAXINT, (guint) defaults.redetect_interval, flags));
  g_object_class_install_property (gobject_class, PROP_CAMERA,
      g_param_spec_string ("camera", "Camera",
          "OpenCV calibration file (YAML, XML, JSON) whose lens distortion the corner "
          "refinement removes; unset = distortion-free image. Read at start; a change while "
          "running is refused with a warning", NULL,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_READY));
  g_object_class_install_property (gobject_class, PROP_BIT_DEPTH,
      g_param_spec_uint ("bit-depth", "Bit depth",
          "GRAY16 input: significant bits per sample (e.g. 10, 12 or 16 for data in the "
          "low bits; 16 for data in the high bits), whose maximum counts as saturated; 0 = "
          "auto: the bits of the largest sample seen since the caps were set, at least the "
          "caps' depth field", 0, MAX_BIT_DEPTH, 0, flags));
  effective_bit_depth_pspec = g_param_spec_uint ("effective-bit-depth",
      "Effective bit depth", "GRAY16 input: the bit depth the last frame was detected "
      "with (bit-depth or the auto estimate); 0 before the first GRAY16 frame", 0,
      MAX_BIT_DEPTH, 0, G_PARAM_READABLE | G_PARAM_STATIC_STRINGS);
  g_object_class_install_property (gobject_class, PROP_EFFECTIVE_BIT_DEPTH,
      effective_bit_depth_pspec);
  effective_quad_decimate_pspec = g_param_spec_float ("effective-quad-decimate",
      "Effective quad decimate", "The decimation the last frame's quad search ran at "
      "(quad-decimate, or auto's choice); 0 before the first frame", 0.0f,
      (gfloat) TP_DETECT_MAX_QUAD_DECIMATE, 0.0f, G_PARAM_READABLE | G_PARAM_STATIC_STRINGS);
  g_object_class_install_property (gobject_class, PROP_EFFECTIVE_QUAD_DECIMATE,
      effective_quad_decimate_pspec);

  gst_element_class_add_static_pad_template (element_class, &sink_template);
  gst_element_class_add_static_pad_template (element_class, &src_template);
  gst_element_class_set_static_metadata (element_class, "AprilTag detector",
      "Filter/Analyzer/Video",
      "Detects AprilTags and attaches their corners as a TagposeDetectionMeta",
      GST_TAGPOSE_AUTHOR);

  trans_class->start = GST_DEBUG_FUNCPTR (gst_tagpose_apriltag_detect_start);
  trans_class->stop = GST_DEBUG_FUNCPTR (gst_tagpose_apriltag_detect_stop);
  trans_class->prepare_output_buffer =
      GST_DEBUG_FUNCPTR (gst_tagpose_apriltag_detect_prepare_output_buffer);
  trans_class->transform_ip_on_passthrough = TRUE;
  filter_class->set_info = GST_DEBUG_FUNCPTR (gst_tagpose_apriltag_detect_set_info);
  filter_class->transform_frame_ip =
      GST_DEBUG_FUNCPTR (gst_tagpose_apriltag_detect_transform_frame_ip);

  gst_type_mark_as_plugin_api (GST_TYPE_TAGPOSE_APRILTAG_FAMILY, 0);
}

static void
gst_tagpose_apriltag_detect_init (GstTagposeApriltagDetect * self)
{
  tp_detector_params_init (&self->settings);
  self->detections = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  self->tags = g_array_new (FALSE, FALSE, sizeof (TagposeTag));
  gst_base_transform_set_passthrough (GST_BASE_TRANSFORM (self), TRUE);
}
