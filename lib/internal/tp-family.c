/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-family.c — libapriltag's tag families by name. */
#include "tp-family.h"

#include <string.h>

#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

static const TpFamily families[] = {
  { "tag16h5", tag16h5_create, tag16h5_destroy },
  { "tag25h9", tag25h9_create, tag25h9_destroy },
  { "tag36h10", tag36h10_create, tag36h10_destroy },
  { "tag36h11", tag36h11_create, tag36h11_destroy },
  { "tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy },
  { "tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy },
  { "tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy },
  { "tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy },
  { "tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy },
};

static const char *const family_names[] = {
  "tag16h5", "tag25h9", "tag36h10", "tag36h11", "tagCircle21h7", "tagCircle49h12",
  "tagCustom48h12", "tagStandard41h12", "tagStandard52h13", NULL
};

G_STATIC_ASSERT (G_N_ELEMENTS (families) + 1 == G_N_ELEMENTS (family_names));

const TpFamily *
tp_family_find (const char *name)
{
  for (guint i = 0; name != NULL && i < G_N_ELEMENTS (families); i++)
    if (strcmp (families[i].name, name) == 0)
      return &families[i];
  return NULL;
}

const char *const *
tp_family_names (void)
{
  return family_names;
}

char *
tp_family_list (void)
{
  return g_strjoinv (", ", (char **) family_names);
}

guint
tp_family_code_count (const TpFamily *family)
{
  apriltag_family_t *f = family->create ();
  guint n = f->ncodes;
  family->destroy (f);
  return n;
}

gboolean
tp_family_modules (const apriltag_family_t *f, int id, guint8 *modules, gsize size,
    int *width_at_border)
{
  const int w = f->width_at_border;

  if (f->reversed_border || w < 3 || (gsize) (w * w) > size || id < 0 || (guint32) id >= f->ncodes)
    return FALSE;
  for (guint i = 0; i < f->nbits; i++)
    if (f->bit_x[i] < 1 || f->bit_x[i] > (guint32) w - 2 || f->bit_y[i] < 1
        || f->bit_y[i] > (guint32) w - 2)
      return FALSE;
  /* libapriltag's layout (apriltag_to_image): bit i is the (nbits - 1 - i)-th bit of the code,
   * at module (bit_x, bit_y) of the width_at_border grid; the border is black. */
  memset (modules, 0, (gsize) (w * w));
  for (guint i = 0; i < f->nbits; i++)
    if (f->codes[id] & ((guint64) 1 << (f->nbits - i - 1)))
      modules[f->bit_y[i] * w + f->bit_x[i]] = 1;
  *width_at_border = w;
  return TRUE;
}

guint64
tp_family_decode_table_bytes (const apriltag_family_t *family, int max_hamming)
{
  /* libapriltag's quick_decode_init: one entry per code and per flip of up to max_hamming bits
   * (counted with order, as it does), a table three times that size, 16-byte entries. */
  const guint64 n = family->ncodes, b = family->nbits;
  guint64 capacity = n;
  if (max_hamming >= 1)
    capacity += n * b;
  if (max_hamming >= 2)
    capacity += n * b * (b - 1);
  if (max_hamming >= 3)
    capacity += n * b * (b - 1) * (b - 2);
  return capacity * 3 * 16;
}
