/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-arraydoc.h — printable drawings of a tag array at exact scale (SVG, PDF, PNG).
 *
 * The page shows the array as the camera sees it at home (x right, y down: a tag's module row 0
 * at its smallest tag-frame y, as tp_render draws it), one filled outline per tag and no seams
 * between adjacent modules, then a scale bar, the array's name and a line about the family and
 * tag size. Page lengths are millimetres from the page's top-left corner; the vector files use
 * points (1 mm = 72/25.4 pt) so that a print at 100 % has 1 mm per mm.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-lut.h>

G_BEGIN_DECLS

/* Drawing settings. Plain value type; @title points to a caller-owned string. */
typedef struct {
  const char *title;      /* text under the array; NULL = the LUT's name (none if that is NULL) */
  gboolean invert;        /* fill the tags' white modules instead of their black ones: a laser
                             that lightens black foil where it fires then makes dark-on-white
                             tags on a black plate, as in the paper; default FALSE */
  gboolean label_ids;     /* print each tag's id below its square, default FALSE */
  double label_height;    /* font size of the id labels, mm, 0 = fit the space below the tags
                             (default 0) */
  double margin;          /* blank border around everything, mm, >= 0, default 10 */
  double scale_bar;       /* length of the scale bar, mm, in (0, 1000], default 10 */
  double px_per_mm;       /* resolution of .png output, px per mm, default 600 dpi */
} TpArrayDocOptions;

/* Fills @options with the defaults. */
TP_API void tp_arraydoc_options_init (TpArrayDocOptions *options);

/* Where things land on the page. Plain value type, mm. */
typedef struct {
  double width, height;   /* page size, mm */
  double origin[2];       /* the array frame's origin on the page, mm from the top-left corner
                             (page x = origin[0] + x · mm_per_unit, page y likewise) */
  double mm_per_unit;     /* page mm per LUT unit */
  double scale_bar[2];    /* the scale bar's zero point (centre of its first tick, at the
                             bar's bottom edge), mm; its last tick is scale_bar mm to the right */
  double label_height;    /* font size of the id labels, mm; 0 without labels */
} TpArrayDocLayout;

/* Lays out @lut's page (@options NULL for the defaults). Fails (TAGPOSE_ERROR_INVALID_ARG / TAGPOSE_ERROR_NOT_FOUND) on bad options, an
 * unknown family, ids outside the family, non-finite or empty LUTs, tags tilted more than 1°
 * out of the array plane (a print is flat; projected orthographically up to that), and when
 * automatic id labels find no space between the tags. */
TP_API gboolean tp_arraydoc_layout (const TpLut *lut, const TpArrayDocOptions *options,
    TpArrayDocLayout *layout, GError **error);

/* Writes @lut's page to @path; the format follows the extension: .svg, .pdf (vector, in points)
 * or .png (8-bit grey at options->px_per_mm). @options may be NULL for the defaults. */
TP_API gboolean tp_arraydoc_write (const TpLut *lut, const char *path,
    const TpArrayDocOptions *options, GError **error);

/* TRUE when tp_arraydoc_write() knows the format of @path (.svg, .pdf, .png, any case). */
TP_API gboolean tp_arraydoc_format_supported (const char *path);

/* Draws @lut's page (@options NULL for the defaults) into a new 8-bit grey raster at
 * @px_per_mm (pixel (i, j) covers page
 * [i, i+1) × [j, j+1) / px_per_mm mm; 255 = paper, 0 = ink). Returns g_malloc'd data, stride =
 * *width. The same drawing as the vector files. */
TP_API guint8 *tp_arraydoc_render_gray8 (const TpLut *lut, const TpArrayDocOptions *options,
    double px_per_mm, int *width, int *height, GError **error);

G_END_DECLS
