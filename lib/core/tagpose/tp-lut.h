/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-lut.h — the tag look-up table: where each tag sits on the array.
 *
 * File format: docs/LUT-FORMAT.md. A text file with '#' comments, a header declaring
 * the unit and family, and one line per tag giving its pose on the array or its four corners.
 * All lengths in a loaded TpLut are in the file's declared unit (mm unless stated).
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-pose.h>

G_BEGIN_DECLS

/* What a real array can be; larger or smaller values are refused as typos (a unit mix-up,
 * radians for degrees, a stray digit). Lengths in mm whatever the LUT's unit. */
#define TP_LUT_MAX_EXTENT_MM 1e4        /* |x|, |y|, |z| of every tag centre and corner: 10 m */
#define TP_LUT_MIN_TAG_SIZE_MM 1e-3     /* edge of the black square: 1 µm .. */
#define TP_LUT_MAX_TAG_SIZE_MM 1e4      /* .. 10 m */
#define TP_LUT_MIN_WEIGHT 1e-6          /* fusion weights, relative: 1e-6 .. 1e6 */
#define TP_LUT_MAX_WEIGHT 1e6
#define TP_LUT_MAX_ANGLE_DEG 360.0      /* |RX|, |RY|, |RZ| in a file */

/* One tag on the array. Plain value type. */
typedef struct {
  int id;                  /* tag id within the LUT's family */
  double size;             /* edge of the black square (libapriltag's tagsize), LUT unit, > 0 */
  TpPose tag_in_array;     /* tag frame -> array frame; the tag frame's origin is the tag centre */
  double corners[4][3];    /* corners in the array frame, libapriltag corner order, LUT unit */
  double weight;           /* fusion weight, > 0, default 1 */
  gboolean from_corners;   /* TRUE when the file gave corners (pose is then a best fit) */
} TpLutTag;

/* A loaded LUT. Owns its strings and tag array. */
typedef struct {
  char *name;              /* free-text array name, may be NULL */
  char *family;            /* libapriltag family, e.g. "tag36h11" */
  char *unit;              /* "mm", "um", "m" or "in" */
  double unit_in_mm;       /* millimetres per LUT unit */
  guint n_codes;           /* codes in the family: tag ids are 0 .. n_codes-1 */
  GArray *tags;            /* TpLutTag, in file order */
  GHashTable *by_id;       /* id -> index into @tags (internal) */
} TpLut;

/* Creates an empty LUT; @unit must be a known unit. Free with tp_lut_free(). */
TP_API TpLut *tp_lut_new (const char *family, const char *unit, GError **error);

/* Adds a tag given its pose on the array; corners are derived. Fails on a duplicate id, an id
 * the family does not have, and a size, position or weight outside the TP_LUT_* limits. */
TP_API gboolean tp_lut_add_tag (TpLut *lut, int id, double size, const TpPose *tag_in_array,
    double weight, GError **error);

/* Adds a tag given its 4 measured corners (array frame, libapriltag order); the pose and size
 * are fitted (least squares). Fails as tp_lut_add_tag() does and on degenerate corners. */
TP_API gboolean tp_lut_add_tag_corners (TpLut *lut, int id, const double corners[4][3],
    double weight, GError **error);

/* Rectangular grid: rows×cols tags, ids first_id.. row-major from the top-left, pitch =
 * size + gap, array origin at the centre of the grid (for an odd grid the centre tag),
 * x along increasing column, y along increasing row, z = x × y. */
TP_API TpLut *tp_lut_new_grid (const char *family, const char *unit, int rows, int cols,
    double size, double gap, int first_id, GError **error);

/* Loads a LUT file; errors carry the file name and line number (a NUL byte, a name that is not
 * UTF-8, angles beyond TP_LUT_MAX_ANGLE_DEG and everything the add functions refuse). Free
 * with tp_lut_free(). */
TP_API TpLut *tp_lut_load (const char *path, GError **error);

/* Writes @lut in the documented format (poses, or corners for tags loaded from corners). */
TP_API gboolean tp_lut_save (const TpLut *lut, const char *path, GError **error);

/* The tag with @id, or NULL. Borrowed pointer, valid until the LUT changes. */
TP_API const TpLutTag *tp_lut_find (const TpLut *lut, int id);

/* Number of tags. */
TP_API guint tp_lut_size (const TpLut *lut);

/* The i-th tag, borrowed. */
TP_API const TpLutTag *tp_lut_get (const TpLut *lut, guint i);

TP_API void tp_lut_free (TpLut *lut);

/* Corner i of a square tag of edge @size in its own frame (libapriltag order), z = 0. */
TP_API void tp_tag_corner_local (double size, int i, double out[3]);

G_END_DECLS
