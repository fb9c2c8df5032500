/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-cxx-guard.h — the C boundary of the C++ bridges (internal, C++ only): no exception
 * crosses into C. Each extern "C" bridge runs its body through tp_cxx_guard(). */
#pragma once

#include <exception>
#include <glib.h>
#include <tagpose/tp-error.h>

/* Runs @body (returns gboolean) and returns its result; any C++ exception it lets out becomes
 * @error ("@what: message", TAGPOSE_ERROR_FAILED; an error @body set first is replaced) and
 * FALSE. */
template <typename Body>
static inline gboolean
tp_cxx_guard (const char *what, GError **error, Body body)
{
  try {
    return body ();
  } catch (const std::exception &e) {
    g_clear_error (error);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "%s: %s", what, e.what ());
  } catch (...) {
    g_clear_error (error);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "%s: unknown C++ exception", what);
  }
  return FALSE;
}
