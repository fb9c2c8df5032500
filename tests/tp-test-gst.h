/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-test-gst.h — helpers of the element tests that need GStreamer (include after cmocka.h). */
#pragma once

#include <string.h>
#include <gst/gst.h>

/* Pops the warning posted when the change of @property from @in_use to @requested was refused
 * while running, and checks that it names the property and both values. */
static inline void
assert_change_refused (GstBus *bus, const char *property, const char *in_use,
    const char *requested)
{
  GstMessage *msg = gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING);
  char *want = g_strdup_printf ("%s from \"%s\" to \"%s\"", property, in_use, requested);
  GError *error = NULL;
  gchar *debug = NULL;

  assert_non_null (msg);
  gst_message_parse_warning (msg, &error, &debug);
  assert_true (g_error_matches (error, GST_RESOURCE_ERROR, GST_RESOURCE_ERROR_SETTINGS));
  if (strstr (error->message, want) == NULL)
    fail_msg ("warning \"%s\" does not name %s", error->message, want);
  g_error_free (error);
  g_free (debug);
  g_free (want);
  gst_message_unref (msg);
}
