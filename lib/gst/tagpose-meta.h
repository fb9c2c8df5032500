/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-meta.h — the GstMeta types tagpose's elements attach to video buffers.
 *
 * Library: libtagpose-meta (pkg-config tagpose-meta-1.0). Applications read these metas from an
 * appsink or pad probe with gst_buffer_get_tagpose_detection_meta() / _pose_meta().
 * Pixel coordinates use OpenCV's convention (centre of the top-left pixel at (0, 0)).
 * Poses are of the array in the camera (X_cam = R·X_arr + t), lengths in LUT units (mm by default).
 */
#pragma once

#include <gst/gst.h>
#include <tagpose/tp-pose.h>
#include <tagpose/tp-camera.h>

G_BEGIN_DECLS

/* ---- Detection meta (attached by apriltagdetect) ---- */

/* One detected tag. Plain value type. */
typedef struct {
  gint id;                  /* tag id within the family */
  gint hamming;             /* corrected bit errors */
  gfloat decision_margin;   /* libapriltag's decision margin */
  gdouble center[2];        /* tag centre, px */
  gdouble corners[4][2];    /* corners in libapriltag order, px */
  gboolean refined;         /* the corners are tagpose's edge fit (else libapriltag's) */
  gdouble bloom_px;         /* how far the camera's response moved the edges into the black,
                               removed from the corners, px (docs/REFINEMENT.md); NaN if not
                               measured */
  gfloat saturated_fraction; /* share of clipped (255) pixels within 4 px of the quad's edges */
  gdouble edge_cov[4][3];   /* the edge fit's noise per edge e (corner e to e + 1): variances of
                               its line's offset at its two corners and their covariance, px²,
                               undistorted px when has_camera; NaN when not refined
                               (TpDetection.edge_cov, docs/UNCERTAINTY.md) */
  gdouble bloom_shared_sd_px; /* the removed bloom's error: shared by the frame's tags, px */
  gdouble bloom_own_sd_px;  /* and the tag's own, px (TpDetection) */
  gboolean tracked;         /* measured by tracking from the last frame (apriltagdetect
                               tracking=true; hamming and decision_margin are then the id
                               check's), else found by libapriltag's search */
  gboolean profile_fitted;  /* the corners are the frame's clipped edge profile fit's
                               (apriltagdetect fit-profile), else the edge fit's */
} TagposeTag;

typedef struct {
  GstMeta meta;
  GQuark family;            /* libapriltag family name, e.g. "tag36h11" */
  guint width, height;      /* size of the image the coordinates refer to, px */
  guint n_tags;             /* number of entries in @tags */
  TagposeTag *tags;         /* owned by the meta */
  guint n_border_dropped;   /* detections dropped because they touched the image border */
  gboolean has_camera;      /* the corners were measured with the lens model @camera */
  TpCamera camera;          /* that model, in this meta's pixels (valid when @has_camera) */
  GQuark camera_file;       /* the file it was read from, 0 if none */
} TagposeDetectionMeta;

TP_API GType tagpose_detection_meta_api_get_type (void);
#define TAGPOSE_DETECTION_META_API_TYPE (tagpose_detection_meta_api_get_type ())
TP_API const GstMetaInfo *tagpose_detection_meta_get_info (void);
#define TAGPOSE_DETECTION_META_INFO (tagpose_detection_meta_get_info ())

/* Adds a detection meta holding a copy of @tags (@n entries, may be 0), without a camera
 * (set has_camera, camera and camera_file after). Returns the meta, owned by @buffer. The
 * buffer must be writable. */
TP_API TagposeDetectionMeta *gst_buffer_add_tagpose_detection_meta (GstBuffer *buffer,
    const gchar *family, guint width, guint height, const TagposeTag *tags, guint n);

/* The custom query (GST_QUERY_CUSTOM, a structure of this name) by which the lens model is
 * given once for the whole pipeline: apriltagdetect sends it downstream at its first frame,
 * and pnp answers with the field "location" (string), the camera file it was given. */
#define TAGPOSE_CAMERA_QUERY "tagpose-camera"

/* Set in the meta's flags when detection failed on this frame (the meta then holds no tags). */
#define TAGPOSE_DETECTION_META_FLAG_FAILED ((GstMetaFlags) GST_META_FLAG_LAST)

/* The detection meta of @buffer, or NULL. Borrowed. */
#define gst_buffer_get_tagpose_detection_meta(b) \
  ((TagposeDetectionMeta *) gst_buffer_get_meta ((b), TAGPOSE_DETECTION_META_API_TYPE))

/* ---- Pose meta (attached by pnp, completed by madfuse) ---- */

/* The array pose one tag implies (per-tag mode). Plain value type. */
typedef struct {
  gint tag_id;              /* tag id */
  TpPose array_in_camera;   /* array pose implied by this tag, LUT units */
  gdouble rms_px;           /* reprojection RMS of its corners, px */
  gdouble ambiguity;        /* err(best)/err(second) for two-solution solvers, else 0 */
  gdouble center[2];        /* detected tag centre, px */
  gdouble weight;           /* LUT weight */
  gboolean inlier;          /* TRUE until madfuse rejects it */
  TpPose tag_in_camera;     /* the tag's own pose in the camera, LUT units (madfuse takes each
                               tag's centre from it) */
  gboolean has_cov;         /* @cov holds this pose's covariance */
  gdouble cov[36];          /* 6×6 covariance, row-major, of the pose as posesink writes it:
                               (x, y, z, rx, ry, rz) in LUT units and degrees (Euler angles,
                               R = Rz·Ry·Rx); docs/UNCERTAINTY.md */
  gdouble cov_shared[6];    /* the part of its error shared with the frame's other tags, in the
                               same units (TpTagPose.cov_shared) */
} TagposeTagPose;

typedef enum {
  TAGPOSE_POSE_MODE_PER_TAG = 0,
  TAGPOSE_POSE_MODE_JOINT = 1,
} TagposePoseMode;

typedef struct {
  GstMeta meta;
  GQuark solver;             /* solver name, e.g. "sqpnp" */
  TagposePoseMode mode;      /* per-tag or joint */
  gdouble unit_in_mm;        /* millimetres per LUT unit */
  guint n_unknown;           /* detected tags whose id is not in the LUT (ignored) */
  guint n_failed;            /* known tags whose solve failed */

  guint n_tag_poses;         /* per-tag mode: entries in @tag_poses */
  TagposeTagPose *tag_poses; /* owned by the meta */

  gboolean joint_valid;      /* joint mode: TRUE when @joint holds a pose */
  TpPose joint;              /* joint pose of the array in the camera */
  gdouble joint_rms_px;      /* its reprojection RMS, px */
  guint joint_n_used;        /* tags in the joint solve */
  guint joint_n_rejected;    /* tags rejected by residual */

  gboolean fused_done;       /* TRUE once madfuse has processed this meta */
  gboolean fused_valid;      /* set by madfuse: TRUE when @fused holds the platform pose */
  TpPose fused;              /* fused (and moving-averaged) pose of the array in the camera */
  gdouble fused_rms_px;      /* mean reprojection RMS of the tags used, px */
  guint fused_n_used;        /* tags used */
  guint fused_n_rejected;    /* tags rejected as outliers */

  gboolean joint_has_cov;    /* joint mode: @joint_cov holds @joint's covariance */
  gdouble joint_cov[36];     /* as TagposeTagPose.cov, of @joint */
  gboolean fused_has_cov;    /* set by madfuse: @fused_cov holds @fused's covariance */
  gdouble fused_cov[36];     /* as TagposeTagPose.cov, of @fused */
} TagposePoseMeta;

TP_API GType tagpose_pose_meta_api_get_type (void);
#define TAGPOSE_POSE_META_API_TYPE (tagpose_pose_meta_api_get_type ())
TP_API const GstMetaInfo *tagpose_pose_meta_get_info (void);
#define TAGPOSE_POSE_META_INFO (tagpose_pose_meta_get_info ())

/* Adds an empty pose meta (no poses, all counts 0). Owned by @buffer; must be writable. */
TP_API TagposePoseMeta *gst_buffer_add_tagpose_pose_meta (GstBuffer *buffer, const gchar *solver,
    TagposePoseMode mode, gdouble unit_in_mm);

/* Replaces the per-tag poses with a copy of @poses (@n entries). */
TP_API void tagpose_pose_meta_set_tag_poses (TagposePoseMeta *meta, const TagposeTagPose *poses, guint n);

/* The pose meta of @buffer, or NULL. Borrowed. */
#define gst_buffer_get_tagpose_pose_meta(b) \
  ((TagposePoseMeta *) gst_buffer_get_meta ((b), TAGPOSE_POSE_META_API_TYPE))

/* ---- Accessors: the metas through functions, for language bindings and C ----
 *
 * The GObject-Introspection typelib TagposeMeta-1.0 (docs/PYTHON.md) is built over these:
 * a binding cannot call the macros above nor walk the raw arrays. Nothing here copies more
 * than a struct; "borrowed" pointers live as long as the buffer's meta. In the typelib, TpPose
 * is TagposeMeta.Pose and TpCamera TagposeMeta.Camera (their fields R, t, K, ... are readable);
 * the four value types below are boxed GTypes, so bindings copy what they return. */

/* Boxed GTypes of the plain value types (copied with g_memdup2, freed with g_free). */
TP_API GType tagpose_tag_get_type (void);
#define TAGPOSE_TYPE_TAG (tagpose_tag_get_type ())
TP_API GType tagpose_tag_pose_get_type (void);
#define TAGPOSE_TYPE_TAG_POSE (tagpose_tag_pose_get_type ())
TP_API GType tagpose_pose_get_type (void);           /* of TpPose */
#define TAGPOSE_TYPE_POSE (tagpose_pose_get_type ())
TP_API GType tagpose_camera_get_type (void);         /* of TpCamera */
#define TAGPOSE_TYPE_CAMERA (tagpose_camera_get_type ())

/* The detection meta of @buffer, or NULL. Borrowed (as the macro
 * gst_buffer_get_tagpose_detection_meta). */
TP_API TagposeDetectionMeta *tagpose_buffer_get_detection_meta (GstBuffer *buffer);

/* The libapriltag family name, e.g. "tag36h11". Static string (a quark's). */
TP_API const gchar *tagpose_detection_meta_get_family (const TagposeDetectionMeta *meta);

/* TRUE when detection failed on this frame (TAGPOSE_DETECTION_META_FLAG_FAILED; no tags then). */
TP_API gboolean tagpose_detection_meta_get_failed (const TagposeDetectionMeta *meta);

/* Number of detected tags. */
TP_API guint tagpose_detection_meta_get_n_tags (const TagposeDetectionMeta *meta);

/* Tag @index (< n_tags; NULL with a critical beyond). Borrowed. */
TP_API const TagposeTag *tagpose_detection_meta_get_tag (const TagposeDetectionMeta *meta,
    guint index);

/* All tags, *@n_tags entries (NULL when none). Borrowed. */
TP_API const TagposeTag *tagpose_detection_meta_get_tags (const TagposeDetectionMeta *meta,
    guint *n_tags);

/* The lens model the corners were measured with (px of this meta), NULL if none. Borrowed. */
TP_API const TpCamera *tagpose_detection_meta_get_camera (const TagposeDetectionMeta *meta);

/* The file that lens model was read from, NULL if none. Static string (a quark's). */
TP_API const gchar *tagpose_detection_meta_get_camera_file (const TagposeDetectionMeta *meta);

/* The four corners of @tag in libapriltag order, 8 values u0 v0 u1 v1 u2 v2 u3 v3 (px, OpenCV
 * convention). Borrowed (the tag's own corners[4][2]). */
TP_API const gdouble *tagpose_tag_get_corners (const TagposeTag *tag);

/* The tag's centre, px (OpenCV convention). */
TP_API void tagpose_tag_get_center (const TagposeTag *tag, gdouble *u, gdouble *v);

/* The pose meta of @buffer, or NULL. Borrowed (as the macro gst_buffer_get_tagpose_pose_meta). */
TP_API TagposePoseMeta *tagpose_buffer_get_pose_meta (GstBuffer *buffer);

/* The solver name, e.g. "sqpnp". Static string (a quark's). */
TP_API const gchar *tagpose_pose_meta_get_solver (const TagposePoseMeta *meta);

/* The joint pose of the array in the camera (LUT units), NULL unless joint_valid. Borrowed. */
TP_API const TpPose *tagpose_pose_meta_get_joint (const TagposePoseMeta *meta);

/* The fused platform pose (LUT units), NULL unless madfuse set fused_valid. Borrowed. */
TP_API const TpPose *tagpose_pose_meta_get_fused (const TagposePoseMeta *meta);

/* The joint pose's 6×6 covariance as TagposeTagPose.cov (row-major, of x, y, z, rx, ry, rz in
 * LUT units and degrees): *@n_values = 36 values, or NULL and 0 unless joint_valid and
 * joint_has_cov. Borrowed. */
TP_API const gdouble *tagpose_pose_meta_get_joint_covariance (const TagposePoseMeta *meta,
    guint *n_values);

/* The fused pose's covariance as above (36 values, or NULL and 0 unless the fused pose is valid
 * and fused_has_cov). Borrowed. */
TP_API const gdouble *tagpose_pose_meta_get_fused_covariance (const TagposePoseMeta *meta,
    guint *n_values);

/* Number of per-tag poses. */
TP_API guint tagpose_pose_meta_get_n_tag_poses (const TagposePoseMeta *meta);

/* Per-tag pose @index (< n_tag_poses; NULL with a critical beyond). Borrowed. */
TP_API const TagposeTagPose *tagpose_pose_meta_get_tag_pose (const TagposePoseMeta *meta,
    guint index);

/* All per-tag poses, *@n_tag_poses entries (NULL when none). Borrowed. */
TP_API const TagposeTagPose *tagpose_pose_meta_get_tag_poses (const TagposePoseMeta *meta,
    guint *n_tag_poses);

/* The array pose @tag_pose implies (LUT units). Borrowed. */
TP_API const TpPose *tagpose_tag_pose_get_pose (const TagposeTagPose *tag_pose);

/* Its covariance, cov: 36 values, or NULL and 0 unless has_cov. Borrowed. */
TP_API const gdouble *tagpose_tag_pose_get_covariance (const TagposeTagPose *tag_pose,
    guint *n_values);

/* x, y, z (the pose's length unit: LUT units for the metas) and the Euler angles rx, ry, rz in
 * degrees (R = Rz·Ry·Rx) of @pose. Any output may be NULL. */
TP_API void tagpose_pose_get_xyz_euler (const TpPose *pose, gdouble *x, gdouble *y, gdouble *z,
    gdouble *rx, gdouble *ry, gdouble *rz);

/* The rotation of @pose as a unit quaternion (w, x, y, z), w >= 0. Any output may be NULL. */
TP_API void tagpose_pose_get_quaternion (const TpPose *pose, gdouble *w, gdouble *x,
    gdouble *y, gdouble *z);

G_END_DECLS
