/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstmadfuse.h — madfuse: MAD outlier rejection and fusion of per-tag poses. */
#pragma once

#include <gst/base/gstbasetransform.h>

G_BEGIN_DECLS

#define GST_TYPE_TAGPOSE_MADFUSE (gst_tagpose_madfuse_get_type ())
G_DECLARE_FINAL_TYPE (GstTagposeMadfuse, gst_tagpose_madfuse, GST, TAGPOSE_MADFUSE,
    GstBaseTransform)

G_END_DECLS
