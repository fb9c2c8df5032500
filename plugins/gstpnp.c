/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstpnp.c — pnp: turns the detection meta of each buffer into a pose meta.
 *
 * A thin wrapper over tp_pnp_solve_tag() / tp_pnp_solve_joint(): the image is never touched.
 * The tag LUT and the camera calibration are loaded when the element starts (READY -> PAUSED);
 * a change of their paths while running is refused with a warning (gsttagposeproperty.h).
 * Every solve's verdict (tp_pnp_check_pose) is counted per solver; the counts, the family
 * mismatches and the ids not in the LUT are the `stats` property and a bus message at EOS.
 */
/**
 * SECTION:element-pnp
 * @title: pnp
 *
 * Solves the pose of the tag array in the camera from the #TagposeDetectionMeta that
 * apriltagdetect attaches, and attaches a #TagposePoseMeta to every buffer: one array pose per
 * known tag (mode=per-tag, the paper's method) or one pose from all corners (mode=joint).
 *
 * ## Example launch line
 * |[
 * gst-launch-1.0 v4l2src ! videoconvert ! apriltagdetect ! \
 *     pnp tag-lut=h811.lut camera=h811-camera.yml ! madfuse ! posesink location=poses.csv
 * ]|
 */
#ifdef HAVE_CONFIG_H
#include "config.h"
#endif

#include "gstpnp.h"
#include "gsttagposeelements.h"
#include "gsttagposeproperty.h"

#include <tagpose/tagpose.h>
#include <tagpose-meta.h>

#include <math.h>
#include <string.h>

GST_DEBUG_CATEGORY_STATIC (gst_tagpose_pnp_debug);
#define GST_CAT_DEFAULT gst_tagpose_pnp_debug

enum
{
  PROP_0,
  PROP_TAG_LUT,
  PROP_CAMERA,
  PROP_SOLVER,
  PROP_MODE,
  PROP_REJECT_PX,
  PROP_MAX_RMS_PX,
  PROP_STATS,
};

#define DEFAULT_SOLVER TP_SOLVER_APRILTAG
#define DEFAULT_MODE TP_PNP_PER_TAG
/* reject-px defaults to tp_joint_params_init()'s value. */

struct _GstTagposePnp
{
  GstBaseTransform parent;

  /* Properties, protected by the object lock; the paths are fixed while @running. */
  gchar *tag_lut_path;
  gchar *camera_path;
  gboolean running;             /* from start() (which reads the paths) to stop() */
  TpSolver solver;
  TpPnpMode mode;
  gdouble reject_px;
  gdouble max_rms_px;

  /* Set in start() and cleared in stop(), both under the object lock; the streaming thread
   * reads them without the lock in between. */
  TpLut *lut;
  gchar *lut_path_in_use;       /* the file @lut came from, for messages */
  GQuark lut_family;
  TpCamera camera;              /* the lens model solves use: camera_path's, else the meta's */
  gchar *camera_path_in_use;    /* camera_path as loaded, NULL without the property */

  /* What this run saw (reset in start()): written by the streaming thread under the object
   * lock, read by the `stats` property. */
  guint64 verdicts[TP_SOLVER_COUNT][TP_POSE_VERDICT_COUNT];   /* solves by solver and verdict */
  guint64 n_family_mismatch;    /* detections of another family than the LUT's */
  guint64 n_unknown_detections; /* detections of the LUT's family with an id not in it */
  GArray *unknown_ids;          /* gint, sorted, each id once */

  /* Streaming thread only. */
  gint caps_width, caps_height; /* the video's size, 0 before caps */
  gboolean have_camera;         /* @camera is set (from the property or a meta) */
  GQuark camera_checked;        /* the meta's camera file last found to match ours */
  gboolean warned_lens;
  gboolean warned_caps_size;
  gboolean warned_no_detections;
  gboolean warned_family;
  gboolean warned_unknown;
  GArray *tag_poses;            /* TagposeTagPose scratch */
  GArray *joint_detections;     /* TpDetection scratch */
};

G_DEFINE_TYPE (GstTagposePnp, gst_tagpose_pnp, GST_TYPE_BASE_TRANSFORM);
GST_ELEMENT_REGISTER_DEFINE (pnp, "pnp", GST_RANK_NONE, GST_TYPE_TAGPOSE_PNP);

static GstStaticPadTemplate sink_template = GST_STATIC_PAD_TEMPLATE ("sink",
    GST_PAD_SINK, GST_PAD_ALWAYS, GST_STATIC_CAPS ("video/x-raw(ANY)"));
static GstStaticPadTemplate src_template = GST_STATIC_PAD_TEMPLATE ("src",
    GST_PAD_SRC, GST_PAD_ALWAYS, GST_STATIC_CAPS ("video/x-raw(ANY)"));

#define GST_TYPE_TAGPOSE_PNP_SOLVER (gst_tagpose_pnp_solver_get_type ())
static GType
gst_tagpose_pnp_solver_get_type (void)
{
  static GType type = 0;

  if (g_once_init_enter (&type)) {
    /* One value per row of libtagpose's solver table: nicks are tp_solver_name()'s names,
     * value names the rows' descriptions. Registered once, kept for the process. */
    int n = tp_solver_count ();
    GEnumValue *values = g_new0 (GEnumValue, n + 1);

    for (int i = 0; i < n; i++) {
      const TpSolverInfo *info = tp_solver_info ((TpSolver) i);
      values[i].value = info->solver;
      values[i].value_name = info->description;
      values[i].value_nick = info->name;
    }
    g_once_init_leave (&type, g_enum_register_static ("GstTagposePnpSolver", values));
  }
  return type;
}

#define GST_TYPE_TAGPOSE_PNP_MODE (gst_tagpose_pnp_mode_get_type ())
static GType
gst_tagpose_pnp_mode_get_type (void)
{
  static GType type = 0;
  static const GEnumValue values[] = {
    {TP_PNP_PER_TAG, "One solve per tag, each giving an array pose", "per-tag"},
    {TP_PNP_JOINT, "One solve over the corners of all known tags", "joint"},
    {0, NULL, NULL},
  };

  if (g_once_init_enter (&type))
    g_once_init_leave (&type, g_enum_register_static ("GstTagposePnpMode", values));
  return type;
}

/* "586, 601" from the sorted @ids. */
static gchar *
ids_to_string (const GArray * ids)
{
  GString *str = g_string_new (NULL);

  for (guint i = 0; i < ids->len; i++)
    g_string_append_printf (str, "%s%d", i > 0 ? ", " : "", g_array_index (ids, gint, i));
  return g_string_free (str, FALSE);
}

/* The counts of this run as a "tagpose-pnp-stats" structure (docs/ELEMENTS.md, pnp "Checks
 * and counts"): totals per verdict, "<solver>-<verdict>" for every solver that ran, the
 * family mismatches, the unknown ids and their detections. Call with the object lock held. */
static GstStructure *
stats_locked (GstTagposePnp * self)
{
  GstStructure *st = gst_structure_new_empty ("tagpose-pnp-stats");
  guint64 total[TP_POSE_VERDICT_COUNT] = { 0 }, solves = 0;
  GValue ids = G_VALUE_INIT, id = G_VALUE_INIT;

  for (int s = 0; s < TP_SOLVER_COUNT; s++) {
    guint64 n = 0;
    for (int v = 0; v < TP_POSE_VERDICT_COUNT; v++)
      n += self->verdicts[s][v];
    if (n == 0)
      continue;
    for (int v = 0; v < TP_POSE_VERDICT_COUNT; v++) {
      gchar *name = g_strdup_printf ("%s-%s", tp_solver_name ((TpSolver) s),
          tp_pose_verdict_name ((TpPoseVerdict) v));
      gst_structure_set (st, name, G_TYPE_UINT64, self->verdicts[s][v], NULL);
      g_free (name);
      total[v] += self->verdicts[s][v];
    }
    solves += n;
  }
  gst_structure_set (st, "solves", G_TYPE_UINT64, solves, NULL);
  for (int v = 0; v < TP_POSE_VERDICT_COUNT; v++)
    gst_structure_set (st, tp_pose_verdict_name ((TpPoseVerdict) v), G_TYPE_UINT64, total[v],
        NULL);

  g_value_init (&ids, GST_TYPE_ARRAY);
  g_value_init (&id, G_TYPE_INT);
  for (guint i = 0; i < self->unknown_ids->len; i++) {
    g_value_set_int (&id, g_array_index (self->unknown_ids, gint, i));
    gst_value_array_append_value (&ids, &id);
  }
  gst_structure_set (st, "family-mismatches", G_TYPE_UINT64, self->n_family_mismatch,
      "unknown-detections", G_TYPE_UINT64, self->n_unknown_detections, NULL);
  gst_structure_take_value (st, "unknown-ids", &ids);
  g_value_unset (&id);
  return st;
}

/* Counts one solve of @solver with @verdict. */
static void
count_verdict (GstTagposePnp * self, TpSolver solver, TpPoseVerdict verdict)
{
  GST_OBJECT_LOCK (self);
  self->verdicts[solver][verdict]++;
  GST_OBJECT_UNLOCK (self);
}

static void
reset_stats_locked (GstTagposePnp * self)
{
  memset (self->verdicts, 0, sizeof self->verdicts);
  self->n_family_mismatch = 0;
  self->n_unknown_detections = 0;
  g_array_set_size (self->unknown_ids, 0);
}

/* Adds @id to the sorted set of unknown ids; TRUE if it is new. Object lock held. */
static gboolean
add_unknown_id_locked (GstTagposePnp * self, gint id)
{
  guint lo = 0, hi = self->unknown_ids->len;

  while (lo < hi) {
    guint mid = (lo + hi) / 2;
    gint v = g_array_index (self->unknown_ids, gint, mid);
    if (v == id)
      return FALSE;
    if (v < id)
      lo = mid + 1;
    else
      hi = mid;
  }
  g_array_insert_val (self->unknown_ids, lo, id);
  return TRUE;
}

static void
gst_tagpose_pnp_set_property (GObject * object, guint prop_id, const GValue * value,
    GParamSpec * pspec)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (object);

  switch (prop_id) {
    /* The files are only read in start(): a change while running is refused, so that the
     * property never names a file other than the one in use. */
    case PROP_TAG_LUT:
      gst_tagpose_element_set_path (GST_ELEMENT (self), pspec, &self->tag_lut_path,
          &self->running, value, NULL);
      break;
    case PROP_CAMERA:
      gst_tagpose_element_set_path (GST_ELEMENT (self), pspec, &self->camera_path,
          &self->running, value, NULL);
      break;
    case PROP_SOLVER:
      GST_OBJECT_LOCK (self);
      self->solver = g_value_get_enum (value);
      GST_OBJECT_UNLOCK (self);
      break;
    case PROP_MODE:
      GST_OBJECT_LOCK (self);
      self->mode = g_value_get_enum (value);
      GST_OBJECT_UNLOCK (self);
      break;
    case PROP_REJECT_PX:
      GST_OBJECT_LOCK (self);
      self->reject_px = g_value_get_double (value);
      GST_OBJECT_UNLOCK (self);
      break;
    case PROP_MAX_RMS_PX:
      GST_OBJECT_LOCK (self);
      self->max_rms_px = g_value_get_double (value);
      GST_OBJECT_UNLOCK (self);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID (object, prop_id, pspec);
      break;
  }
}

static void
gst_tagpose_pnp_get_property (GObject * object, guint prop_id, GValue * value,
    GParamSpec * pspec)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (object);

  GST_OBJECT_LOCK (self);
  switch (prop_id) {
    case PROP_TAG_LUT:
      g_value_set_string (value, self->tag_lut_path);
      break;
    case PROP_CAMERA:
      g_value_set_string (value, self->camera_path);
      break;
    case PROP_SOLVER:
      g_value_set_enum (value, self->solver);
      break;
    case PROP_MODE:
      g_value_set_enum (value, self->mode);
      break;
    case PROP_REJECT_PX:
      g_value_set_double (value, self->reject_px);
      break;
    case PROP_MAX_RMS_PX:
      g_value_set_double (value, self->max_rms_px);
      break;
    case PROP_STATS:
      g_value_take_boxed (value, stats_locked (self));
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID (object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK (self);
}

/* Posts the error of a failed load of the file @path given by property @name: NOT_FOUND for a
 * missing file, OPEN_READ for an unreadable one, SETTINGS for a malformed one. The message is
 * the library's, which names the file and the problem. */
static void
post_load_error (GstTagposePnp * self, const gchar * name, const gchar * path,
    const GError * err)
{
  GstResourceError code = GST_RESOURCE_ERROR_SETTINGS;

  if (g_error_matches (err, TAGPOSE_ERROR, TAGPOSE_ERROR_IO))
    code = g_file_test (path, G_FILE_TEST_EXISTS) ? GST_RESOURCE_ERROR_OPEN_READ :
        GST_RESOURCE_ERROR_NOT_FOUND;

  /* GST_ELEMENT_ERROR spelled out, as the error code is only known at run time. */
  gst_element_message_full (GST_ELEMENT (self), GST_MESSAGE_ERROR, GST_RESOURCE_ERROR, code,
      g_strdup_printf ("Cannot load %s: %s", name, err->message),
      g_strdup_printf ("%s=%s", name, path), __FILE__, GST_FUNCTION, __LINE__);
}

static gboolean
gst_tagpose_pnp_start (GstBaseTransform * trans)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);
  gchar *lut_path, *camera_path;
  TpLut *lut = NULL;
  TpCamera camera;
  GError *err = NULL;

  GST_OBJECT_LOCK (self);
  lut_path = g_strdup (self->tag_lut_path);
  camera_path = g_strdup (self->camera_path);
  self->running = TRUE;         /* from now on the paths are the files in use */
  GST_OBJECT_UNLOCK (self);

  /* The camera may instead come with the detections, from apriltagdetect's camera. */
  if (lut_path == NULL) {
    GST_ELEMENT_ERROR (self, RESOURCE, NOT_FOUND, ("The tag-lut property is not set"), (NULL));
    goto fail;
  }
  lut = tp_lut_load (lut_path, &err);
  if (lut == NULL) {
    post_load_error (self, "tag-lut", lut_path, err);
    goto fail;
  }
  if (camera_path != NULL && !tp_camera_load (camera_path, &camera, &err)) {
    post_load_error (self, "camera", camera_path, err);
    goto fail;
  }
  GST_INFO_OBJECT (self, "LUT %s: %u %s tags in %s; camera %s", lut_path, tp_lut_size (lut),
      lut->family, lut->unit, camera_path ? camera_path : "from the detections");

  GST_OBJECT_LOCK (self);
  self->lut = lut;
  g_free (self->lut_path_in_use);
  self->lut_path_in_use = lut_path;
  self->lut_family = g_quark_from_string (lut->family);
  if (camera_path != NULL)
    self->camera = camera;
  g_free (self->camera_path_in_use);
  self->camera_path_in_use = camera_path;
  camera_path = NULL;
  reset_stats_locked (self);
  GST_OBJECT_UNLOCK (self);
  self->have_camera = self->camera_path_in_use != NULL;
  self->camera_checked = 0;
  self->warned_lens = FALSE;
  self->caps_width = self->caps_height = 0;
  self->warned_caps_size = FALSE;
  self->warned_no_detections = FALSE;
  self->warned_family = FALSE;
  self->warned_unknown = FALSE;
  g_free (camera_path);
  return TRUE;

fail:
  GST_OBJECT_LOCK (self);
  self->running = FALSE;
  GST_OBJECT_UNLOCK (self);
  g_clear_error (&err);
  g_clear_pointer (&lut, tp_lut_free);
  g_free (lut_path);
  g_free (camera_path);
  return FALSE;
}

static gboolean
gst_tagpose_pnp_stop (GstBaseTransform * trans)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);

  GST_OBJECT_LOCK (self);
  g_clear_pointer (&self->lut, tp_lut_free);
  self->running = FALSE;
  GST_OBJECT_UNLOCK (self);
  return TRUE;
}

/* Intrinsics only hold for the image size they were calibrated at: warns once. */
static void
check_caps_size (GstTagposePnp * self)
{
  if (!self->have_camera || self->caps_width == 0 || self->warned_caps_size)
    return;
  if (self->caps_width != self->camera.width || self->caps_height != self->camera.height) {
    GST_ELEMENT_WARNING (self, STREAM, FORMAT,
        ("The video is %dx%d px but the camera was calibrated at %dx%d px; poses will be wrong",
            self->caps_width, self->caps_height, self->camera.width, self->camera.height),
        (NULL));
    self->warned_caps_size = TRUE;
  }
}

static gboolean
gst_tagpose_pnp_set_caps (GstBaseTransform * trans, GstCaps * incaps, GstCaps * outcaps)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);
  GstStructure *s = gst_caps_get_structure (incaps, 0);
  gint width, height;

  if (!gst_structure_get_int (s, "width", &width) ||
      !gst_structure_get_int (s, "height", &height))
    return TRUE;
  self->caps_width = width;
  self->caps_height = height;
  check_caps_size (self);
  return TRUE;
}

/* The camera file given once: answers apriltagdetect's TAGPOSE_CAMERA_QUERY with ours. */
static gboolean
gst_tagpose_pnp_query (GstBaseTransform * trans, GstPadDirection direction, GstQuery * query)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);

  if (direction == GST_PAD_SINK && GST_QUERY_TYPE (query) == GST_QUERY_CUSTOM
      && gst_query_get_structure (query) != NULL
      && gst_structure_has_name (gst_query_get_structure (query), TAGPOSE_CAMERA_QUERY)) {
    gchar *location;
    GST_OBJECT_LOCK (self);
    location = g_strdup (self->camera_path_in_use);
    GST_OBJECT_UNLOCK (self);
    if (location != NULL) {
      gst_structure_set (gst_query_writable_structure (query), "location", G_TYPE_STRING,
          location, NULL);
      g_free (location);
      return TRUE;
    }
  }
  return GST_BASE_TRANSFORM_CLASS (gst_tagpose_pnp_parent_class)->query (trans, direction, query);
}

/* The lens model for the frame's detections: ours must be the one the corners were measured
 * with; without one, theirs. FALSE (an error posted) when they differ or there is none. */
static gboolean
take_camera (GstTagposePnp * self, const TagposeDetectionMeta * det)
{
  if (det->has_camera && self->camera_path_in_use != NULL) {
    if (det->camera_file != self->camera_checked) {
      if (!tp_camera_same_model (&self->camera, &det->camera)) {
        GST_ELEMENT_ERROR (self, RESOURCE, SETTINGS,
            ("pnp camera=%s and the lens model apriltagdetect measured the corners with (%s) "
                "differ; give the camera file to one of them, the other takes it",
                self->camera_path_in_use, det->camera_file ? g_quark_to_string (det->camera_file)
                : "no file"), (NULL));
        return FALSE;
      }
      self->camera_checked = det->camera_file;
    }
  } else if (det->has_camera) {
    gboolean first = !self->have_camera;
    self->camera = det->camera;
    self->have_camera = TRUE;
    if (first) {
      GST_INFO_OBJECT (self, "solving with the camera of the detections (%s)",
          det->camera_file ? g_quark_to_string (det->camera_file) : "no file");
      check_caps_size (self);
    }
  } else if (self->camera_path_in_use != NULL) {
    /* Corners measured without the lens: the edge fit bent them by the distortion. */
    if (tp_camera_has_distortion (&self->camera) && !self->warned_lens) {
      GST_ELEMENT_WARNING (self, STREAM, FAILED,
          ("The corners were measured without the lens model of camera=%s, which has "
              "distortion: give the camera file to apriltagdetect too (or only to it)",
              self->camera_path_in_use), (NULL));
      self->warned_lens = TRUE;
    }
  } else if (!self->have_camera) {
    /* (Once a meta brought one, it stays in use.) */
    GST_ELEMENT_ERROR (self, RESOURCE, NOT_FOUND,
        ("No lens model: set the camera property of pnp or of apriltagdetect"), (NULL));
    return FALSE;
  }
  return TRUE;
}

/* Detections of another family than the LUT's: none can be solved. Counted; warned about
 * once per run, naming both families and the LUT. */
static void
note_family_mismatch (GstTagposePnp * self, const TagposeDetectionMeta * det)
{
  GST_OBJECT_LOCK (self);
  self->n_family_mismatch += det->n_tags;
  GST_OBJECT_UNLOCK (self);
  if (self->warned_family)
    return;
  self->warned_family = TRUE;
  GST_ELEMENT_WARNING (self, STREAM, WRONG_TYPE,
      ("The detections are of family %s but the tag LUT %s is of family %s: no tag can be "
          "solved (set apriltagdetect's family or use a %s LUT)",
          g_quark_to_string (det->family), self->lut_path_in_use, self->lut->family,
          g_quark_to_string (det->family)),
      ("%u detections in the first such frame", det->n_tags));
}

/* Counts the detections of @det whose id is not in the LUT (the family matches) and, the
 * first time any is seen in a run, warns once naming the ids so far and their count. */
static void
note_unknown_ids (GstTagposePnp * self, const TagposeDetectionMeta * det)
{
  guint n = 0;
  gchar *ids = NULL;
  guint64 count = 0;

  GST_OBJECT_LOCK (self);
  for (guint i = 0; i < det->n_tags; i++)
    if (tp_lut_find (self->lut, det->tags[i].id) == NULL) {
      add_unknown_id_locked (self, det->tags[i].id);
      n++;
    }
  self->n_unknown_detections += n;
  if (n > 0 && !self->warned_unknown) {
    ids = ids_to_string (self->unknown_ids);
    count = self->n_unknown_detections;
  }
  GST_OBJECT_UNLOCK (self);
  if (ids == NULL)
    return;
  self->warned_unknown = TRUE;
  GST_ELEMENT_WARNING (self, STREAM, FAILED,
      ("Detected tag ids not in the tag LUT %s: %s (%" G_GUINT64_FORMAT " detection%s so "
          "far); they are ignored, the total is reported at end of stream",
          self->lut_path_in_use, ids, count, count == 1 ? "" : "s"), (NULL));
  g_free (ids);
}

/* The detection the core's solvers take, from the meta's tag. d.H stays zero: the solvers
 * fit their own homographies. */
static void
detection_from_tag (const TagposeTag * tag, TpDetection * d)
{
  *d = (TpDetection) {
    .id = tag->id,
    .hamming = tag->hamming,
    .decision_margin = tag->decision_margin,
    .refined = tag->refined,
    .bloom_px = tag->bloom_px,
    .saturated_fraction = tag->saturated_fraction,
    .bloom_shared_sd_px = tag->bloom_shared_sd_px,
    .bloom_own_sd_px = tag->bloom_own_sd_px,
    .tracked = tag->tracked,
    .profile_fitted = tag->profile_fitted,
  };
  memcpy (d->center, tag->center, sizeof d->center);
  memcpy (d->corners, tag->corners, sizeof d->corners);
  memcpy (d->edge_cov, tag->edge_cov, sizeof d->edge_cov);
}

static void
solve_per_tag (GstTagposePnp * self, TpSolver solver, gdouble max_rms_px,
    const TagposeDetectionMeta * det, TagposePoseMeta * pose)
{
  TpTagPose *solved = g_new (TpTagPose, MAX (det->n_tags, 1));
  const TagposeTag **of = g_new (const TagposeTag *, MAX (det->n_tags, 1));
  double sigma_px;
  guint i, n = 0;

  for (i = 0; i < det->n_tags; i++) {
    const TagposeTag *tag = &det->tags[i];
    const TpLutTag *lut_tag = tp_lut_find (self->lut, tag->id);
    TpTagPose tp = {.verdict = TP_POSE_NO_SOLUTION };
    GError *err = NULL;

    if (lut_tag == NULL) {
      pose->n_unknown++;
      continue;
    }
    if (!tp_pnp_solve_tag_full (solver, &self->camera, lut_tag, tag->corners, max_rms_px, &tp,
            &err)) {
      GST_LOG_OBJECT (self, "tag %d: %s", tag->id, err->message);
      g_error_free (err);
      count_verdict (self, solver, tp.verdict);
      pose->n_failed++;
      continue;
    }
    count_verdict (self, solver, TP_POSE_VALID);
    of[n] = tag;
    solved[n++] = tp;
  }

  /* Where a tag's edge fit noise is unknown (not refined), its corners count as independent
   * with the noise of the frame's pooled residuals. */
  sigma_px = tp_pnp_pooled_sigma (solved, n);
  g_array_set_size (self->tag_poses, 0);
  for (i = 0; i < n; i++) {
    TpTagPose *tp = &solved[i];
    TagposeTagPose tag_pose;
    TpDetection d;

    detection_from_tag (of[i], &d);
    tp_pnp_tag_covariance (&self->camera, tp_lut_find (self->lut, tp->tag_id), &d, sigma_px, tp);
    tag_pose = (TagposeTagPose) {
      .tag_id = tp->tag_id,
      .array_in_camera = tp->array_in_camera,
      .rms_px = tp->rms_px,
      .ambiguity = tp->ambiguity,
      .center = {of[i]->center[0], of[i]->center[1]},
      .weight = tp->weight,
      .inlier = TRUE,
      .tag_in_camera = tp->tag_in_camera,
      .has_cov = tp->has_cov,
    };
    memcpy (tag_pose.cov, tp->cov, sizeof tag_pose.cov);
    memcpy (tag_pose.cov_shared, tp->cov_shared, sizeof tag_pose.cov_shared);
    g_array_append_val (self->tag_poses, tag_pose);
  }
  tagpose_pose_meta_set_tag_poses (pose, (const TagposeTagPose *) self->tag_poses->data,
      self->tag_poses->len);
  g_free (solved);
  g_free (of);
}

static void
solve_joint (GstTagposePnp * self, TpSolver solver, const TpJointParams * params,
    const TagposeDetectionMeta * det, TagposePoseMeta * pose)
{
  TpJointPose joint = {.verdict = TP_POSE_NO_SOLUTION };
  GError *err = NULL;
  guint i;

  g_array_set_size (self->joint_detections, 0);
  for (i = 0; i < det->n_tags; i++) {
    const TagposeTag *tag = &det->tags[i];
    TpDetection d;

    if (tp_lut_find (self->lut, tag->id) == NULL) {
      pose->n_unknown++;
      continue;
    }
    detection_from_tag (tag, &d);
    g_array_append_val (self->joint_detections, d);
  }
  if (self->joint_detections->len == 0)
    return;

  if (!tp_pnp_solve_joint (solver, &self->camera, self->lut, params,
          (const TpDetection *) self->joint_detections->data,
          self->joint_detections->len, &joint, NULL, &err)) {
    GST_LOG_OBJECT (self, "joint solve: %s", err->message);
    g_error_free (err);
    count_verdict (self, solver, joint.verdict);
    pose->n_failed = self->joint_detections->len;
    return;
  }
  count_verdict (self, solver, TP_POSE_VALID);
  pose->joint_valid = TRUE;
  pose->joint = joint.array_in_camera;
  pose->joint_rms_px = joint.rms_px;
  pose->joint_n_used = joint.n_used;
  pose->joint_n_rejected = joint.n_rejected;
  pose->joint_has_cov = joint.has_cov;
  memcpy (pose->joint_cov, joint.cov, sizeof pose->joint_cov);
}

static GstFlowReturn
gst_tagpose_pnp_transform_ip (GstBaseTransform * trans, GstBuffer * buf)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);
  TagposeDetectionMeta *det;
  TagposePoseMeta *pose;
  TpJointParams joint_params;
  TpSolver solver;
  TpPnpMode mode;
  gdouble max_rms_px;

  tp_joint_params_init (&joint_params);
  GST_OBJECT_LOCK (self);
  solver = self->solver;
  mode = self->mode;
  joint_params.reject_px = self->reject_px;
  joint_params.max_rms_px = max_rms_px = self->max_rms_px;
  GST_OBJECT_UNLOCK (self);

  /* A second pnp in a chain replaces the first one's result rather than hiding behind it. */
  while ((pose = gst_buffer_get_tagpose_pose_meta (buf)) != NULL)
    gst_buffer_remove_meta (buf, (GstMeta *) pose);
  pose = gst_buffer_add_tagpose_pose_meta (buf, tp_solver_name (solver),
      mode == TP_PNP_JOINT ? TAGPOSE_POSE_MODE_JOINT : TAGPOSE_POSE_MODE_PER_TAG,
      self->lut->unit_in_mm);

  det = gst_buffer_get_tagpose_detection_meta (buf);
  if (det == NULL) {
    if (!self->warned_no_detections) {
      GST_ELEMENT_WARNING (self, STREAM, FAILED,
          ("Buffers carry no tag detections; is apriltagdetect upstream?"), (NULL));
      self->warned_no_detections = TRUE;
    }
    return GST_FLOW_OK;
  }

  if (!take_camera (self, det))
    return GST_FLOW_ERROR;
  if (det->family != self->lut_family) {
    note_family_mismatch (self, det);
    pose->n_unknown = det->n_tags;
  } else {
    note_unknown_ids (self, det);
    if (mode == TP_PNP_JOINT)
      solve_joint (self, solver, &joint_params, det, pose);
    else
      solve_per_tag (self, solver, max_rms_px, det, pose);
  }
  GST_LOG_OBJECT (self, "%u tags: %u poses, %u unknown, %u failed, joint %s", det->n_tags,
      pose->n_tag_poses, pose->n_unknown, pose->n_failed, pose->joint_valid ? "yes" : "no");
  return GST_FLOW_OK;
}

/* At EOS: the run's counts as a "tagpose-pnp-stats" element message, and a summary in the
 * debug log at WARNING level when a solve was invalid or tags were not in the LUT. */
static gboolean
gst_tagpose_pnp_sink_event (GstBaseTransform * trans, GstEvent * event)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (trans);

  if (GST_EVENT_TYPE (event) == GST_EVENT_EOS && self->lut != NULL) {
    GstStructure *st;
    gchar *ids, *text;
    guint64 solves = 0, valid = 0, family = 0, unknown = 0;

    GST_OBJECT_LOCK (self);
    st = stats_locked (self);
    ids = ids_to_string (self->unknown_ids);
    GST_OBJECT_UNLOCK (self);
    gst_structure_get_uint64 (st, "solves", &solves);
    gst_structure_get_uint64 (st, "valid", &valid);
    gst_structure_get_uint64 (st, "family-mismatches", &family);
    gst_structure_get_uint64 (st, "unknown-detections", &unknown);
    text = gst_structure_to_string (st);
    if (solves > valid || family > 0 || unknown > 0)
      GST_WARNING_OBJECT (self, "end of stream: %" G_GUINT64_FORMAT " of %" G_GUINT64_FORMAT
          " solves invalid, %" G_GUINT64_FORMAT " detections of another family, %"
          G_GUINT64_FORMAT " detections of ids not in %s (%s): %s", solves - valid, solves,
          family, unknown, self->lut_path_in_use, ids[0] ? ids : "none", text);
    else
      GST_INFO_OBJECT (self, "end of stream: %s", text);
    g_free (text);
    g_free (ids);
    gst_element_post_message (GST_ELEMENT (self),
        gst_message_new_element (GST_OBJECT (self), st));
  }
  return GST_BASE_TRANSFORM_CLASS (gst_tagpose_pnp_parent_class)->sink_event (trans, event);
}

static void
gst_tagpose_pnp_finalize (GObject * object)
{
  GstTagposePnp *self = GST_TAGPOSE_PNP (object);

  g_free (self->tag_lut_path);
  g_free (self->camera_path);
  g_free (self->camera_path_in_use);
  g_free (self->lut_path_in_use);
  g_array_unref (self->unknown_ids);
  g_clear_pointer (&self->lut, tp_lut_free);
  g_array_unref (self->tag_poses);
  g_array_unref (self->joint_detections);
  G_OBJECT_CLASS (gst_tagpose_pnp_parent_class)->finalize (object);
}

static void
gst_tagpose_pnp_class_init (GstTagposePnpClass * klass)
{
  GObjectClass *gobject_class = G_OBJECT_CLASS (klass);
  GstElementClass *element_class = GST_ELEMENT_CLASS (klass);
  GstBaseTransformClass *trans_class = GST_BASE_TRANSFORM_CLASS (klass);
  TpJointParams joint_defaults;

  tp_joint_params_init (&joint_defaults);
  GST_DEBUG_CATEGORY_INIT (gst_tagpose_pnp_debug, "pnp", 0, "tagpose PnP");

  gobject_class->set_property = gst_tagpose_pnp_set_property;
  gobject_class->get_property = gst_tagpose_pnp_get_property;
  gobject_class->finalize = gst_tagpose_pnp_finalize;

  g_object_class_install_property (gobject_class, PROP_TAG_LUT,
      g_param_spec_string ("tag-lut", "Tag LUT",
          "Path of the tag look-up table (docs/LUT-FORMAT.md); read when the element starts, "
          "fixed while running", NULL,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_READY));
  g_object_class_install_property (gobject_class, PROP_CAMERA,
      g_param_spec_string ("camera", "Camera calibration",
          "Path of the OpenCV camera calibration file (YAML, XML or JSON); read when the "
          "element starts, fixed while running", NULL,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_READY));
  g_object_class_install_property (gobject_class, PROP_SOLVER,
      g_param_spec_enum ("solver", "Solver", "PnP solver", GST_TYPE_TAGPOSE_PNP_SOLVER,
          DEFAULT_SOLVER,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING));
  g_object_class_install_property (gobject_class, PROP_MODE,
      g_param_spec_enum ("mode", "Mode", "Per-tag poses (for madfuse) or one joint pose",
          GST_TYPE_TAGPOSE_PNP_MODE, DEFAULT_MODE,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING));
  g_object_class_install_property (gobject_class, PROP_REJECT_PX,
      g_param_spec_double ("reject-px", "Joint rejection threshold",
          "Joint mode: a tag whose corner reprojection RMS exceeds this (px) and 5x the median "
          "is dropped and the pose solved again", 0.0, G_MAXDOUBLE, joint_defaults.reject_px,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING));
  g_object_class_install_property (gobject_class, PROP_MAX_RMS_PX,
      g_param_spec_double ("max-rms-px", "Maximum reprojection RMS",
          "A pose (per tag or joint) whose corner reprojection RMS exceeds this (px) is invalid "
          "and counted as 'rms' in stats", 1e-6, G_MAXDOUBLE, joint_defaults.max_rms_px,
          G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING));
  g_object_class_install_property (gobject_class, PROP_STATS,
      g_param_spec_boxed ("stats", "Statistics",
          "Counts of this run (since READY -> PAUSED): solves, their verdicts per solver "
          "(valid, no-solution, not-finite, behind-camera, rms), family mismatches, ids not "
          "in the LUT; also posted as an element message at EOS", GST_TYPE_STRUCTURE,
          G_PARAM_READABLE | G_PARAM_STATIC_STRINGS));

  gst_element_class_add_static_pad_template (element_class, &sink_template);
  gst_element_class_add_static_pad_template (element_class, &src_template);
  gst_element_class_set_static_metadata (element_class, "AprilTag array PnP",
      "Filter/Analyzer/Video",
      "Solves the tag array's pose from apriltagdetect's detections, per tag or jointly",
      GST_TAGPOSE_AUTHOR);

  trans_class->start = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_start);
  trans_class->stop = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_stop);
  trans_class->set_caps = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_set_caps);
  trans_class->transform_ip = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_transform_ip);
  trans_class->sink_event = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_sink_event);
  trans_class->query = GST_DEBUG_FUNCPTR (gst_tagpose_pnp_query);

  gst_type_mark_as_plugin_api (GST_TYPE_TAGPOSE_PNP_SOLVER, 0);
  gst_type_mark_as_plugin_api (GST_TYPE_TAGPOSE_PNP_MODE, 0);
}

static void
gst_tagpose_pnp_init (GstTagposePnp * self)
{
  TpJointParams joint_defaults;

  tp_joint_params_init (&joint_defaults);
  self->solver = DEFAULT_SOLVER;
  self->mode = DEFAULT_MODE;
  self->reject_px = joint_defaults.reject_px;
  self->max_rms_px = joint_defaults.max_rms_px;
  self->unknown_ids = g_array_new (FALSE, FALSE, sizeof (gint));
  self->tag_poses = g_array_new (FALSE, FALSE, sizeof (TagposeTagPose));
  self->joint_detections = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  /* Only metas change: work in place on the (possibly shallow-copied) buffer. */
  gst_base_transform_set_in_place (GST_BASE_TRANSFORM (self), TRUE);
}
