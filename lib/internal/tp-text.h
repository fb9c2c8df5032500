/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-text.h — checks on text files the loaders share (internal to libtagpose). */
#pragma once

#include <glib.h>

G_BEGIN_DECLS

/* FALSE when @text (@length bytes) holds a NUL byte, with the first one's @line and @column
 * (1-based): the loaders' line parsers would stop there and silently ignore the rest. */
G_GNUC_INTERNAL gboolean tp_text_has_no_nul (const char *text, gsize length, int *line,
    int *column);

G_END_DECLS
