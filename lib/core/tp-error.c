/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-error.c — the GError domain of libtagpose. */
#include <tagpose/tp-error.h>

G_DEFINE_QUARK (tagpose-error-quark, tagpose_error)
