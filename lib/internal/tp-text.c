/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-text.c — checks on text files the loaders share. */
#include "tp-text.h"

#include <string.h>

gboolean
tp_text_has_no_nul (const char *text, gsize length, int *line, int *column)
{
  const char *nul = memchr (text, '\0', length), *line_start = text;

  if (nul == NULL)
    return TRUE;
  *line = 1;
  for (const char *p = text; p < nul; p++)
    if (*p == '\n') {
      (*line)++;
      line_start = p + 1;
    }
  *column = (int) (nul - line_start) + 1;
  return FALSE;
}
