/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstposesink.h — posesink: writes one pose row per buffer (CSV or JSON lines). */
#pragma once

#include <gst/base/gstbasesink.h>

G_BEGIN_DECLS

#define GST_TYPE_TAGPOSE_POSE_SINK (gst_tagpose_pose_sink_get_type ())
G_DECLARE_FINAL_TYPE (GstTagposePoseSink, gst_tagpose_pose_sink, GST, TAGPOSE_POSE_SINK,
    GstBaseSink)

/* The "format" property's enum. */
typedef enum
{
  GST_TAGPOSE_POSE_SINK_FORMAT_CSV = 0,
  GST_TAGPOSE_POSE_SINK_FORMAT_JSONL = 1,
} GstTagposePoseSinkFormat;

#define GST_TYPE_TAGPOSE_POSE_SINK_FORMAT (gst_tagpose_pose_sink_format_get_type ())
GType gst_tagpose_pose_sink_format_get_type (void);

G_END_DECLS
