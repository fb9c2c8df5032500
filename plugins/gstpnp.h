/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gstpnp.h — pnp: per-tag or joint PnP from detection metas to a pose meta. */
#pragma once

#include <gst/base/gstbasetransform.h>

G_BEGIN_DECLS

#define GST_TYPE_TAGPOSE_PNP (gst_tagpose_pnp_get_type ())
G_DECLARE_FINAL_TYPE (GstTagposePnp, gst_tagpose_pnp, GST, TAGPOSE_PNP, GstBaseTransform)

G_END_DECLS
