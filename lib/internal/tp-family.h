/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-family.h — libapriltag's tag families by name (internal to libtagpose). */
#pragma once

#include <glib.h>
#include <apriltag/apriltag.h>

G_BEGIN_DECLS

/* One family libapriltag ships. Static. */
typedef struct {
  const char *name;                                   /* e.g. "tag36h11" */
  apriltag_family_t *(*create) (void);                /* new family, free with destroy */
  void (*destroy) (apriltag_family_t *family);
} TpFamily;

/* The family called @name, or NULL. Static. */
G_GNUC_INTERNAL const TpFamily *tp_family_find (const char *name);

/* Names of all families, NULL-terminated, static. */
G_GNUC_INTERNAL const char *const *tp_family_names (void);

/* "tag16h5, tag25h9, ...", for error messages. g_free() it. */
G_GNUC_INTERNAL char *tp_family_list (void);

/* Codes in @family (valid tag ids are 0 .. count-1), read from libapriltag. */
G_GNUC_INTERNAL guint tp_family_code_count (const TpFamily *family);

/* Modules of tag @id inside its black border's outer edge: width_at_border² bytes (at most
 * @size) of row (bit_y) by column (bit_x), nonzero = white. FALSE when the layout has no plain
 * black border around all the data (reversed border, data outside it) or @id is not in it. */
G_GNUC_INTERNAL gboolean tp_family_modules (const apriltag_family_t *family, int id,
    guint8 *modules, gsize size, int *width_at_border);

/* Bytes of the decode table libapriltag builds for @family at @max_hamming corrected bits. */
G_GNUC_INTERNAL guint64 tp_family_decode_table_bytes (const apriltag_family_t *family, int max_hamming);

G_END_DECLS
