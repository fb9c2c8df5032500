/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* fuzz-meta.c — libFuzzer harness of the two GstMetas (lib/gst/tagpose-meta.c): the bytes
 * are the tags (raw, any doubles), the sizes and the flags of a detection meta and the per-tag
 * poses of a pose meta.
 *
 * Invariants beyond "no crash, no leak, no UB": a buffer copy carries both metas with the same
 * contents, bit for bit; a copy of a byte region carries neither; setting a pose meta's poses
 * from its own array keeps them; a rescale to a fuzzed size moves every finite coordinate to
 * the same place relative to the image edges (and drops the metas when the input size is 0). */
#include "tp-fuzz.h"

#include <gst/gst.h>
#include <gst/video/video.h>
#include <tagpose-meta.h>

#define MAX_TAGS 64

int LLVMFuzzerInitialize (int *argc, char ***argv);
int LLVMFuzzerTestOneInput (const uint8_t *data, size_t size);

int
LLVMFuzzerInitialize (int *argc, char ***argv)
{
  tp_fuzz_init_glib ();
  g_setenv ("GST_REGISTRY_DISABLE", "yes", TRUE);   /* no plugins needed */
  gst_init (NULL, NULL);
  return 0;
}

/* Reads @n raw bytes into @out (zeros once the input runs out). */
static void
read_raw (TpFuzzBytes *b, void *out, size_t n)
{
  uint8_t *p = out;

  for (size_t i = 0; i < n; i++)
    p[i] = tp_fuzz_u8 (b);
}

/* TRUE when @scaled is where the edge-aligned rescale @in -> @out puts @p: (p + 0.5) / size is
 * kept. Non-finite inputs and results only need to stay non-finite. */
static gboolean
scaled_ok (double p, double scaled, int in, int out)
{
  double want = (p + 0.5) / in, got = (scaled + 0.5) / out;

  if (!isfinite (p) || !isfinite (want) || !isfinite (got))
    return !isfinite (p) || !isfinite (scaled) || !isfinite (want);
  return fabs (got - want) <= 1e-12 * MAX (1.0, fabs (want));
}

static void
check_rescale (GstBuffer *src, const TagposeDetectionMeta *det, const TagposePoseMeta *pose,
    int in_w, int in_h, int out_w, int out_h)
{
  GstVideoInfo in_info, out_info;
  GstVideoMetaTransform trans = { &in_info, &out_info };
  GQuark scale = gst_video_meta_transform_scale_get_quark ();
  GstBuffer *dest = gst_buffer_new ();
  const TagposeDetectionMeta *ddet;
  const TagposePoseMeta *dpose;
  gboolean ok;

  gst_video_info_init (&in_info);
  gst_video_info_init (&out_info);
  gst_video_info_set_format (&out_info, GST_VIDEO_FORMAT_GRAY8, out_w, out_h);
  if (in_w > 0 && in_h > 0)
    gst_video_info_set_format (&in_info, GST_VIDEO_FORMAT_GRAY8, in_w, in_h);

  ok = det->meta.info->transform_func (dest, (GstMeta *) det, src, scale, &trans);
  ok &= pose->meta.info->transform_func (dest, (GstMeta *) pose, src, scale, &trans);
  ddet = gst_buffer_get_tagpose_detection_meta (dest);
  dpose = gst_buffer_get_tagpose_pose_meta (dest);
  if (in_w <= 0 || in_h <= 0) {
    tp_fuzz_check (!ok && ddet == NULL && dpose == NULL, "rescale from an unknown size");
    gst_buffer_unref (dest);
    return;
  }
  tp_fuzz_check (ok && ddet != NULL && dpose != NULL, "rescale dropped a meta");
  tp_fuzz_check (ddet->width == (guint) out_w && ddet->height == (guint) out_h
      && ddet->n_tags == det->n_tags && dpose->n_tag_poses == pose->n_tag_poses, "rescale sizes");
  for (guint i = 0; i < det->n_tags; i++) {
    const TagposeTag *a = &det->tags[i], *s = &ddet->tags[i];
    tp_fuzz_check (a->id == s->id && scaled_ok (a->center[0], s->center[0], in_w, out_w)
        && scaled_ok (a->center[1], s->center[1], in_h, out_h), "tag %u centre %g,%g -> %g,%g",
        i, a->center[0], a->center[1], s->center[0], s->center[1]);
    for (int c = 0; c < 4; c++)
      tp_fuzz_check (scaled_ok (a->corners[c][0], s->corners[c][0], in_w, out_w)
          && scaled_ok (a->corners[c][1], s->corners[c][1], in_h, out_h), "tag %u corner %d", i, c);
  }
  for (guint i = 0; i < pose->n_tag_poses; i++) {
    const TagposeTagPose *a = &pose->tag_poses[i], *s = &dpose->tag_poses[i];
    tp_fuzz_check (memcmp (&a->array_in_camera, &s->array_in_camera, sizeof (TpPose)) == 0
        && scaled_ok (a->center[0], s->center[0], in_w, out_w)
        && scaled_ok (a->center[1], s->center[1], in_h, out_h), "pose %u", i);
  }
  gst_buffer_unref (dest);
}

int
LLVMFuzzerTestOneInput (const uint8_t *data, size_t size)
{
  static const char *const families[] = { "tag36h11", "tag25h9", "tag16h5", "" };
  TpFuzzBytes b = { data, size };
  TagposeTag tags[MAX_TAGS];
  TagposeTagPose poses[MAX_TAGS];
  guint n_tags = tp_fuzz_u8 (&b) % (MAX_TAGS + 1);
  guint n_poses = tp_fuzz_u8 (&b) % (MAX_TAGS + 1);
  const char *family = families[tp_fuzz_u8 (&b) % G_N_ELEMENTS (families)];
  guint width = tp_fuzz_u32 (&b), height = tp_fuzz_u32 (&b);
  gboolean failed = tp_fuzz_u8 (&b) & 1;
  int out_w = 1 + tp_fuzz_u16 (&b) % 8192, out_h = 1 + tp_fuzz_u16 (&b) % 8192;
  int in_w = tp_fuzz_u16 (&b) % 8193, in_h = tp_fuzz_u16 (&b) % 8193;
  GstBuffer *buf = gst_buffer_new_allocate (NULL, 16, NULL), *copy, *region;
  TagposeDetectionMeta *det, *cdet;
  TagposePoseMeta *pose, *cpose;

  read_raw (&b, tags, n_tags * sizeof (TagposeTag));
  read_raw (&b, poses, n_poses * sizeof (TagposeTagPose));

  det = gst_buffer_add_tagpose_detection_meta (buf, family, width, height, tags, n_tags);
  if (failed)
    det->meta.flags |= TAGPOSE_DETECTION_META_FLAG_FAILED;
  pose = gst_buffer_add_tagpose_pose_meta (buf, family, tp_fuzz_u8 (&b) & 1,
      tp_fuzz_raw_double (&b));
  tagpose_pose_meta_set_tag_poses (pose, poses, n_poses);
  /* From its own array: the documented aliasing case. */
  tagpose_pose_meta_set_tag_poses (pose, pose->tag_poses, pose->n_tag_poses);
  tp_fuzz_check (pose->n_tag_poses == n_poses
      && (n_poses == 0 || memcmp (pose->tag_poses, poses, n_poses * sizeof *poses) == 0),
      "set_tag_poses from its own array");
  read_raw (&b, &pose->joint, sizeof pose->joint);
  pose->joint_valid = tp_fuzz_u8 (&b) & 1;

  copy = gst_buffer_copy (buf);
  cdet = gst_buffer_get_tagpose_detection_meta (copy);
  cpose = gst_buffer_get_tagpose_pose_meta (copy);
  tp_fuzz_check (cdet != NULL && cpose != NULL, "a copy lost a meta");
  tp_fuzz_check (cdet->family == det->family && cdet->width == width && cdet->height == height
      && cdet->n_tags == n_tags
      && (n_tags == 0 || (cdet->tags != det->tags
              && memcmp (cdet->tags, tags, n_tags * sizeof *tags) == 0)),
      "detection meta copy");
  tp_fuzz_check ((cdet->meta.flags & TAGPOSE_DETECTION_META_FLAG_FAILED) ==
      (failed ? TAGPOSE_DETECTION_META_FLAG_FAILED : 0), "failed flag");
  tp_fuzz_check (cpose->n_tag_poses == n_poses
      && (n_poses == 0 || (cpose->tag_poses != pose->tag_poses
              && memcmp (cpose->tag_poses, poses, n_poses * sizeof *poses) == 0))
      && memcmp (&cpose->joint, &pose->joint, sizeof pose->joint) == 0
      && cpose->joint_valid == pose->joint_valid && cpose->mode == pose->mode
      && cpose->solver == pose->solver, "pose meta copy");
  gst_buffer_unref (copy);

  region = gst_buffer_copy_region (buf, GST_BUFFER_COPY_ALL, 0, 8);
  tp_fuzz_check (gst_buffer_get_tagpose_detection_meta (region) == NULL
      && gst_buffer_get_tagpose_pose_meta (region) == NULL, "a region copy kept a meta");
  gst_buffer_unref (region);

  check_rescale (buf, det, pose, in_w, in_h, out_w, out_h);
  gst_buffer_unref (buf);
  return 0;
}
