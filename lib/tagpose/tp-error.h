/* tp-error.h — the GError domain of libtagpose. */
#pragma once

#include <glib.h>

G_BEGIN_DECLS

#define TP_ERROR (tp_error_quark ())
GQuark tp_error_quark (void);

typedef enum {
  TP_ERROR_FAILED,        /* generic failure */
  TP_ERROR_INVALID_ARG,   /* a bad argument or setting */
  TP_ERROR_IO,            /* a file could not be read or written */
  TP_ERROR_PARSE,         /* a file's content is malformed (message names file and line) */
  TP_ERROR_DEGENERATE,    /* geometry too degenerate to solve */
  TP_ERROR_NOT_FOUND,     /* nothing to work on (no known tag, unknown family, ...) */
} TpErrorCode;

G_END_DECLS
