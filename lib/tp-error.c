/* tp-error.c — the GError domain of libtagpose. */
#include "tp-error.h"

G_DEFINE_QUARK (tp-error-quark, tp_error)
