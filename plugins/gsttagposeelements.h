/* gsttagposeelements.h — the elements of the tagpose plugin.
 *
 * Each element file defines its registration with GST_ELEMENT_REGISTER_DEFINE (name, ...);
 * gsttagposeplugin.c registers them all in the plugin "tagpose".
 */
#pragma once

#include <gst/gst.h>

G_BEGIN_DECLS

GST_ELEMENT_REGISTER_DECLARE (apriltagdetect);
GST_ELEMENT_REGISTER_DECLARE (pnp);
GST_ELEMENT_REGISTER_DECLARE (madfuse);
GST_ELEMENT_REGISTER_DECLARE (posesink);

G_END_DECLS
