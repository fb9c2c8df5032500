/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* gsttagposeproperty.c — refusing changes to settings that are fixed once an element runs. */
#ifdef HAVE_CONFIG_H
#include "config.h"
#endif

#include "gsttagposeproperty.h"

#define UNSET "(unset)"

void
gst_tagpose_element_refuse_change (GstElement * element, const gchar * property,
    const gchar * in_use, const gchar * requested)
{
  if (in_use == NULL)
    in_use = UNSET;
  if (requested == NULL)
    requested = UNSET;

  /* GST_ELEMENT_WARNING spelled out: it logs in the caller's debug category, and this file has
   * none; the message itself is the same. */
  gst_element_message_full (element, GST_MESSAGE_WARNING, GST_RESOURCE_ERROR,
      GST_RESOURCE_ERROR_SETTINGS,
      g_strdup_printf ("Cannot change %s from \"%s\" to \"%s\" while running; still using "
          "\"%s\". Set it in the NULL or READY state.", property, in_use, requested, in_use),
      g_strdup_printf ("%s: in use %s, refused %s", property, in_use, requested),
      __FILE__, GST_FUNCTION, __LINE__);
}

gboolean
gst_tagpose_element_set_path (GstElement * element, const GParamSpec * pspec, gchar ** path,
    const gboolean * running, const GValue * value, const gchar * unset)
{
  const gchar *requested = g_value_get_string (value);
  gchar *in_use = NULL;
  gboolean refused;

  GST_OBJECT_LOCK (element);
  refused = *running && g_strcmp0 (*path, requested) != 0;
  if (refused) {
    in_use = g_strdup (*path);
  } else {
    g_free (*path);
    *path = g_strdup (requested);
  }
  GST_OBJECT_UNLOCK (element);

  if (refused) {
    gst_tagpose_element_refuse_change (element, pspec->name,
        in_use != NULL ? in_use : unset, requested != NULL ? requested : unset);
    g_free (in_use);
  }
  return !refused;
}
