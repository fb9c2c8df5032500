/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gsttagposeproperty.h — the rule all tagpose elements follow for settings fixed once running.
 *
 * A file-path property (apriltagdetect camera, pnp tag-lut and camera, posesink location) is
 * read when the element starts (READY -> PAUSED). A change after that is refused in one way
 * everywhere: a GST_RESOURCE_ERROR_SETTINGS warning on the bus naming the property, the value in
 * use and the value refused; the element keeps what it loaded, and the property keeps reading
 * back the value in use. Setting the value already in use is accepted silently.
 */
#pragma once

#include <gst/gst.h>

G_BEGIN_DECLS

/* Posts the warning that @property of @element cannot change from @in_use to @requested while
 * the element is running. Call it without the object lock held (posting a message takes it).
 * NULL strings are shown as "(unset)". */
void gst_tagpose_element_refuse_change (GstElement * element, const gchar * property,
    const gchar * in_use, const gchar * requested);

/* set_property for a path property of @element: under the object lock, replaces *@path by a
 * copy of @value unless *@running is set (both *@path and *@running are protected by the
 * object lock); a different path while running is refused with
 * gst_tagpose_element_refuse_change(). @unset names a NULL path in the warning (e.g. "stdout"),
 * NULL for "(unset)". Returns TRUE when the value was taken. Call it without the lock held. */
gboolean gst_tagpose_element_set_path (GstElement * element, const GParamSpec * pspec,
    gchar ** path, const gboolean * running, const GValue * value, const gchar * unset);

G_END_DECLS
