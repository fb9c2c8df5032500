/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstapriltagdetect.h — apriltagdetect: AprilTag detection on the luma plane of video frames. */
#pragma once

#include <gst/video/gstvideofilter.h>

G_BEGIN_DECLS

#define GST_TYPE_TAGPOSE_APRILTAG_DETECT (gst_tagpose_apriltag_detect_get_type ())
G_DECLARE_FINAL_TYPE (GstTagposeApriltagDetect, gst_tagpose_apriltag_detect, GST,
    TAGPOSE_APRILTAG_DETECT, GstVideoFilter)

/* The "family" property's enum: one value per libapriltag family, nick = family name. */
#define GST_TYPE_TAGPOSE_APRILTAG_FAMILY (gst_tagpose_apriltag_family_get_type ())
GType gst_tagpose_apriltag_family_get_type (void);

G_END_DECLS
