/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-error.h — the GError domain of libtagpose. */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>

G_BEGIN_DECLS

#define TAGPOSE_ERROR (tagpose_error_quark ())
TP_API GQuark tagpose_error_quark (void);

typedef enum {
  TAGPOSE_ERROR_FAILED,        /* generic failure */
  TAGPOSE_ERROR_INVALID_ARG,   /* a bad argument or setting */
  TAGPOSE_ERROR_IO,            /* a file could not be read or written */
  TAGPOSE_ERROR_PARSE,         /* a file's content is malformed (message names file and line) */
  TAGPOSE_ERROR_DEGENERATE,    /* geometry too degenerate to solve */
  TAGPOSE_ERROR_NOT_FOUND,     /* nothing to work on (no known tag, unknown family, ...) */
} TagposeErrorCode;

G_END_DECLS
