/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-lut.c — the tag look-up table: building, loading, saving (format: docs/LUT-FORMAT.md). */
#include <tagpose/tp-lut.h>
#include <tagpose/tp-error.h>
#include "tp-family.h"
#include "tp-maths.h"
#include "tp-text.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LUT_MAGIC "tagpose-lut"
#define LUT_VERSION 1

/* Tolerances of the corner check, relative to the fitted edge length. */
#define CORNERS_MAX_PLANE_DISTANCE 0.01
#define CORNERS_MAX_SQUARE_DEVIATION 0.1

/* Saved positions resolve 1e-7 mm in any unit; angles 1e-9 degrees. */
#define SAVE_RESOLUTION_MM 1e-7
#define SAVE_ANGLE_DECIMALS 9

static const struct {
  const char *name;
  double in_mm;
} units[] = {
  { "mm", 1.0 },
  { "um", 1e-3 },
  { "m", 1e3 },
  { "in", 25.4 },
};

/* ---- small vector helpers ---- */

static void
sub3 (const double a[3], const double b[3], double out[3])
{
  for (int i = 0; i < 3; i++)
    out[i] = a[i] - b[i];
}



static double
dist3 (const double a[3], const double b[3])
{
  double d[3];
  sub3 (a, b, d);
  return sqrt (tp_maths_dot3 (d, d));
}

/* ---- construction ---- */

void
tp_tag_corner_local (double size, int i, double out[3])
{
  /* libapriltag order: (-,+), (+,+), (+,-), (-,-). */
  static const double sign[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };
  out[0] = sign[i & 3][0] * size / 2;
  out[1] = sign[i & 3][1] * size / 2;
  out[2] = 0.0;
}

static double
unit_in_mm (const char *unit)
{
  for (guint i = 0; i < G_N_ELEMENTS (units); i++)
    if (g_strcmp0 (unit, units[i].name) == 0)
      return units[i].in_mm;
  return 0.0;
}

TpLut *
tp_lut_new (const char *family, const char *unit, GError **error)
{
  TpLut *lut;

  if (tp_family_find (family) == NULL) {
    char *list = tp_family_list ();
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "unknown AprilTag family '%s' (libapriltag has %s)", family ? family : "(null)", list);
    g_free (list);
    return NULL;
  }
  if (unit_in_mm (unit) == 0.0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "unknown unit '%s' (use mm, um, m or in)", unit ? unit : "(null)");
    return NULL;
  }

  lut = g_new0 (TpLut, 1);
  lut->family = g_strdup (family);
  lut->unit = g_strdup (unit);
  lut->unit_in_mm = unit_in_mm (unit);
  lut->n_codes = tp_family_code_count (tp_family_find (family));
  lut->tags = g_array_new (FALSE, TRUE, sizeof (TpLutTag));
  lut->by_id = g_hash_table_new (g_direct_hash, g_direct_equal);
  return lut;
}

void
tp_lut_free (TpLut *lut)
{
  if (lut == NULL)
    return;
  g_free (lut->name);
  g_free (lut->family);
  g_free (lut->unit);
  g_array_free (lut->tags, TRUE);
  g_hash_table_destroy (lut->by_id);
  g_free (lut);
}

/* Checks what every tag needs: a new id the family has, a weight within the limits. */
static gboolean
check_new_tag (const TpLut *lut, int id, double weight, GError **error)
{
  if (id < 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "negative tag id %d", id);
    return FALSE;
  }
  if ((guint) id >= lut->n_codes) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "tag id %d is not in family %s (ids 0..%u)", id, lut->family, lut->n_codes - 1);
    return FALSE;
  }
  if (g_hash_table_contains (lut->by_id, GINT_TO_POINTER (id))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "duplicate tag id %d", id);
    return FALSE;
  }
  if (!(weight > 0.0) || !isfinite (weight)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "tag %d: weight must be positive (got %g)", id, weight);
    return FALSE;
  }
  if (weight < TP_LUT_MIN_WEIGHT || weight > TP_LUT_MAX_WEIGHT) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "tag %d: weight %g is outside %g .. %g", id, weight, TP_LUT_MIN_WEIGHT, TP_LUT_MAX_WEIGHT);
    return FALSE;
  }
  return TRUE;
}

/* Checks that the @n points @p (LUT unit) lie within TP_LUT_MAX_EXTENT_MM of the origin on
 * every axis; @what names them ("centre", "corner"). */
static gboolean
check_extent (const TpLut *lut, int id, const char *what, const double (*p)[3], int n,
    GError **error)
{
  static const char axis[] = "xyz";
  double limit = TP_LUT_MAX_EXTENT_MM / lut->unit_in_mm;

  for (int i = 0; i < n; i++)
    for (int a = 0; a < 3; a++)
      if (!isfinite (p[i][a]) || fabs (p[i][a]) > limit) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
            "tag %d: %s %c = %g %s is beyond ±%g %s (%g m): no array is that large", id, what,
            axis[a], p[i][a], lut->unit, limit, lut->unit, TP_LUT_MAX_EXTENT_MM / 1e3);
        return FALSE;
      }
  return TRUE;
}

/* Checks a tag's edge length (LUT unit) against the TP_LUT_*_TAG_SIZE_MM limits. */
static gboolean
check_size (const TpLut *lut, int id, double size, GError **error)
{
  if (!(size > 0.0) || !isfinite (size)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "tag %d: size must be positive (got %g)", id, size);
    return FALSE;
  }
  if (size * lut->unit_in_mm < TP_LUT_MIN_TAG_SIZE_MM
      || size * lut->unit_in_mm > TP_LUT_MAX_TAG_SIZE_MM) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "tag %d: size %g %s is outside %g .. %g mm", id, size, lut->unit,
        TP_LUT_MIN_TAG_SIZE_MM, TP_LUT_MAX_TAG_SIZE_MM);
    return FALSE;
  }
  return TRUE;
}

static void
append_tag (TpLut *lut, const TpLutTag *tag)
{
  g_hash_table_insert (lut->by_id, GINT_TO_POINTER (tag->id),
      GUINT_TO_POINTER (lut->tags->len));
  g_array_append_val (lut->tags, *tag);
}

gboolean
tp_lut_add_tag (TpLut *lut, int id, double size, const TpPose *tag_in_array,
    double weight, GError **error)
{
  TpLutTag tag = { 0 };

  if (!check_new_tag (lut, id, weight, error) || !check_size (lut, id, size, error)
      || !check_extent (lut, id, "centre", &tag_in_array->t, 1, error))
    return FALSE;

  tag.id = id;
  tag.size = size;
  tag.tag_in_array = *tag_in_array;
  tag.weight = weight;
  for (int i = 0; i < 4; i++) {
    double local[3];
    tp_tag_corner_local (size, i, local);
    tp_pose_apply (tag_in_array, local, tag.corners[i]);
  }
  if (!check_extent (lut, id, "corner", (const double (*)[3]) tag.corners, 4, error))
    return FALSE;
  append_tag (lut, &tag);
  return TRUE;
}

/* Checks that @c is a planar convex quadrilateral with non-zero edges and returns its mean
 * edge length in @size. */
static gboolean
check_quadrilateral (int id, const double c[4][3], double *size, GError **error)
{
  double normal[3] = { 0 }, centroid[3] = { 0 }, len, mean_edge = 0.0;
  int concave_corner;

  for (int i = 0; i < 4; i++)
    if (!isfinite (c[i][0]) || !isfinite (c[i][1]) || !isfinite (c[i][2])) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE, "tag %d: corner %d is not finite",
          id, i);
      return FALSE;
    }
  for (int i = 0; i < 4; i++) {
    double edge = dist3 (c[(i + 1) % 4], c[i]), n[3];
    if (!(edge > 0.0)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "tag %d: corners %d and %d coincide", id, i, (i + 1) % 4);
      return FALSE;
    }
    mean_edge += edge / 4;
    tp_maths_cross3 (c[i], c[(i + 1) % 4], n);   /* Newell's polygon normal */
    for (int a = 0; a < 3; a++) {
      normal[a] += n[a];
      centroid[a] += c[i][a] / 4;
    }
  }
  len = sqrt (tp_maths_dot3 (normal, normal));
  if (!(len > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE, "tag %d: corners enclose no area", id);
    return FALSE;
  }
  for (int a = 0; a < 3; a++)
    normal[a] /= len;

  /* Convexity in the plane: the corners in axes u, v with u × v = normal, where they wind
   * positively (Newell's normal follows the winding). */
  {
    double e0[3], u[3], v[3], d, inplane[4][2];
    sub3 (c[1], c[0], e0);
    d = tp_maths_dot3 (e0, normal);
    for (int a = 0; a < 3; a++)
      u[a] = e0[a] - d * normal[a];
    d = sqrt (tp_maths_dot3 (u, u));
    for (int a = 0; a < 3; a++)
      u[a] /= d;
    tp_maths_cross3 (normal, u, v);
    for (int i = 0; i < 4; i++) {
      double off[3];
      sub3 (c[i], centroid, off);
      inplane[i][0] = tp_maths_dot3 (off, u);
      inplane[i][1] = tp_maths_dot3 (off, v);
    }
    if (tp_maths_quad_is_convex ((const double (*)[2]) inplane, &concave_corner))
      concave_corner = -1;
  }

  for (int i = 0; i < 4; i++) {
    double off[3];
    sub3 (c[i], centroid, off);
    if (fabs (tp_maths_dot3 (off, normal)) > CORNERS_MAX_PLANE_DISTANCE * mean_edge) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "tag %d: corners are not planar (corner %d is %g off their plane)", id, i,
          fabs (tp_maths_dot3 (off, normal)));
      return FALSE;
    }
    if (concave_corner == (i + 1) % 4) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "tag %d: corners do not form a convex quadrilateral (at corner %d)", id,
          concave_corner);
      return FALSE;
    }
  }
  *size = mean_edge;
  return TRUE;
}

gboolean
tp_lut_add_tag_corners (TpLut *lut, int id, const double corners[4][3],
    double weight, GError **error)
{
  TpLutTag tag = { 0 };
  double model[4][3], worst = 0.0;
  int worst_corner = 0;

  if (!check_new_tag (lut, id, weight, error)
      || !check_quadrilateral (id, corners, &tag.size, error)
      || !check_extent (lut, id, "corner", corners, 4, error)
      || !check_size (lut, id, tag.size, error))
    return FALSE;

  for (int i = 0; i < 4; i++)
    tp_tag_corner_local (tag.size, i, model[i]);
  /* Least-squares rigid fit (no scale) of the model square onto the corners (Horn's closed
   * form: always a proper rotation). */
  tp_maths_rigid_fit (model[0], corners[0], 4, tag.tag_in_array.R, tag.tag_in_array.t);

  /* A shape far from a square leaves a large residual. (A reversed corner order is the tag
   * turned over, a valid pose.) */
  for (int i = 0; i < 4; i++) {
    double fitted[3], d;
    tp_pose_apply (&tag.tag_in_array, model[i], fitted);
    d = dist3 (fitted, corners[i]);
    if (d > worst) {
      worst = d;
      worst_corner = i;
    }
  }
  if (worst > CORNERS_MAX_SQUARE_DEVIATION * tag.size) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "tag %d: corners are not a square (corner %d is %g off the best-fit square of "
        "edge %g)", id, worst_corner, worst, tag.size);
    return FALSE;
  }

  tag.id = id;
  tag.weight = weight;
  tag.from_corners = TRUE;
  memcpy (tag.corners, corners, sizeof (tag.corners));
  append_tag (lut, &tag);
  return TRUE;
}

TpLut *
tp_lut_new_grid (const char *family, const char *unit, int rows, int cols,
    double size, double gap, int first_id, GError **error)
{
  TpLut *lut;
  double pitch = size + gap;

  if (rows < 1 || cols < 1 || first_id < 0 || rows > (INT_MAX - first_id) / cols) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "invalid grid: %d×%d tags from id %d", rows, cols, first_id);
    return NULL;
  }
  if (!(gap >= 0.0) || !isfinite (gap)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "grid gap must be non-negative (got %g)", gap);
    return NULL;
  }
  lut = tp_lut_new (family, unit, error);
  if (lut == NULL)
    return NULL;

  for (int r = 0; r < rows; r++)
    for (int c = 0; c < cols; c++) {
      TpPose pose;
      tp_pose_identity (&pose);
      pose.t[0] = (c - (cols - 1) / 2.0) * pitch;
      pose.t[1] = (r - (rows - 1) / 2.0) * pitch;
      if (!tp_lut_add_tag (lut, first_id + r * cols + c, size, &pose, 1.0, error)) {
        tp_lut_free (lut);
        return NULL;
      }
    }
  return lut;
}

/* ---- lookup ---- */

const TpLutTag *
tp_lut_find (const TpLut *lut, int id)
{
  gpointer index;
  if (!g_hash_table_lookup_extended (lut->by_id, GINT_TO_POINTER (id), NULL, &index))
    return NULL;
  return &g_array_index (lut->tags, TpLutTag, GPOINTER_TO_UINT (index));
}

guint
tp_lut_size (const TpLut *lut)
{
  return lut->tags->len;
}

const TpLutTag *
tp_lut_get (const TpLut *lut, guint i)
{
  g_return_val_if_fail (i < lut->tags->len, NULL);
  return &g_array_index (lut->tags, TpLutTag, i);
}

/* ---- loading ---- */

#define MAX_FIELDS 16

/* One line split into whitespace-separated fields (in place); n counts all fields, only the
 * first MAX_FIELDS are kept. */
typedef struct {
  char *field[MAX_FIELDS];
  int n;
  char *rest;   /* the line after the first field, trimmed */
} Fields;

static void
split_fields (char *line, Fields *f)
{
  char *p = line;

  f->n = 0;
  f->rest = NULL;
  for (;;) {
    while (*p == ' ' || *p == '\t')
      p++;
    if (*p == '\0')
      break;
    if (f->n == 1)
      f->rest = g_strstrip (g_strdup (p));
    if (f->n < MAX_FIELDS)
      f->field[f->n] = p;
    f->n++;
    while (*p != '\0' && *p != ' ' && *p != '\t')
      p++;
    if (*p != '\0')
      *p++ = '\0';
  }
}

typedef struct {
  const char *path;
  int line;
  TpLut *lut;
  gboolean seen_tag;
  char *name;
  char *family;
  char *unit;
} Loader;

static void G_GNUC_PRINTF (3, 4)
parse_error (const Loader *ld, GError **error, const char *format, ...)
{
  va_list args;
  char *message;

  va_start (args, format);
  message = g_strdup_vprintf (format, args);
  va_end (args);
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s:%d: %s", ld->path, ld->line, message);
  g_free (message);
}

static gboolean
parse_number (const Loader *ld, const char *text, double *out, GError **error)
{
  char *end;
  /* strtod in the C locale; overflow gives inf, refused with nan and inf themselves. */
  *out = g_ascii_strtod (text, &end);
  if (end == text || *end != '\0' || !isfinite (*out)) {
    parse_error (ld, error, "'%s' is not a number", text);
    return FALSE;
  }
  return TRUE;
}

static gboolean
parse_int (const Loader *ld, const char *text, const char *what, int *out, GError **error)
{
  char *end;
  long value;
  errno = 0;
  value = strtol (text, &end, 10);
  if (end == text || *end != '\0' || errno == ERANGE || value < INT_MIN || value > INT_MAX) {
    parse_error (ld, error, "%s '%s' is not an integer", what, text);
    return FALSE;
  }
  *out = (int) value;
  return TRUE;
}

/* Parses fields[first..first+n) as numbers. */
static gboolean
parse_numbers (const Loader *ld, const Fields *f, int first, int n, double *out,
    GError **error)
{
  for (int i = 0; i < n; i++)
    if (!parse_number (ld, f->field[first + i], &out[i], error))
      return FALSE;
  return TRUE;
}

/* Handles a header line (name, family, unit). */
static gboolean
parse_key (Loader *ld, const Fields *f, GError **error)
{
  const char *key = f->field[0];
  char **slot;

  if (strcmp (key, "name") == 0)
    slot = &ld->name;
  else if (strcmp (key, "family") == 0)
    slot = &ld->family;
  else if (strcmp (key, "unit") == 0)
    slot = &ld->unit;
  else {
    parse_error (ld, error, "unknown key '%s'", key);
    return FALSE;
  }

  if (ld->seen_tag) {
    parse_error (ld, error, "'%s' must come before the first tag", key);
    return FALSE;
  }
  if (*slot != NULL) {
    parse_error (ld, error, "duplicate '%s'", key);
    return FALSE;
  }
  if (f->n < 2 || (slot != &ld->name && f->n != 2)) {
    parse_error (ld, error, "'%s' takes %s", key,
        slot == &ld->name ? "a name" : "exactly one value");
    return FALSE;
  }
  if (slot == &ld->family && tp_family_find (f->field[1]) == NULL) {
    char *list = tp_family_list ();
    parse_error (ld, error, "unknown family '%s' (libapriltag has %s)", f->field[1], list);
    g_free (list);
    return FALSE;
  }
  if (slot == &ld->name && !g_utf8_validate (f->rest, -1, NULL)) {
    parse_error (ld, error, "the name is not UTF-8 text");
    return FALSE;
  }
  if (slot == &ld->unit && unit_in_mm (f->field[1]) == 0.0) {
    parse_error (ld, error, "unknown unit '%s' (use mm, um, m or in)", f->field[1]);
    return FALSE;
  }
  *slot = g_strdup (slot == &ld->name ? f->rest : f->field[1]);
  return TRUE;
}

/* Creates the LUT at the first tag line, once the header is complete. */
static gboolean
begin_tags (Loader *ld, GError **error)
{
  const char *missing = ld->family == NULL ? "family" : ld->unit == NULL ? "unit" : NULL;
  GError *local = NULL;

  ld->seen_tag = TRUE;
  if (missing != NULL) {
    parse_error (ld, error, "missing '%s' before the first tag", missing);
    return FALSE;
  }
  ld->lut = tp_lut_new (ld->family, ld->unit, &local);
  g_assert_no_error (local);   /* both were validated by parse_key */
  ld->lut->name = g_steal_pointer (&ld->name);
  return TRUE;
}

/* Handles a `tag` or `corners` line. */
static gboolean
parse_tag (Loader *ld, const Fields *f, GError **error)
{
  gboolean corners = strcmp (f->field[0], "corners") == 0;
  int n_values = corners ? 13 : 8;   /* after the keyword, without the weight */
  double v[13], weight = 1.0;
  GError *local = NULL;
  int id;
  gboolean ok;

  if (!ld->seen_tag && !begin_tags (ld, error))
    return FALSE;
  if (f->n != n_values + 1 && f->n != n_values + 2) {
    parse_error (ld, error, "'%s' needs %s [WEIGHT]: %d or %d fields after the keyword, got %d",
        f->field[0], corners ? "ID X0 Y0 Z0 X1 Y1 Z1 X2 Y2 Z2 X3 Y3 Z3" : "ID SIZE X Y Z RX RY RZ",
        n_values, n_values + 1, f->n - 1);
    return FALSE;
  }
  if (!parse_int (ld, f->field[1], "tag id", &id, error)
      || !parse_numbers (ld, f, 2, n_values - 1, v, error)
      || (f->n == n_values + 2 && !parse_number (ld, f->field[n_values + 1], &weight, error)))
    return FALSE;

  if (corners) {
    double c[4][3];
    memcpy (c, v, sizeof (c));
    ok = tp_lut_add_tag_corners (ld->lut, id, (const double (*)[3]) c, weight, &local);
  } else {
    TpPose pose;
    for (int a = 0; a < 3; a++)
      if (fabs (v[4 + a]) > TP_LUT_MAX_ANGLE_DEG) {
        parse_error (ld, error, "tag %d: R%c = %g is beyond ±%g degrees (radians given?)", id,
            "XYZ"[a], v[4 + a], TP_LUT_MAX_ANGLE_DEG);
        return FALSE;
      }
    tp_pose_from_xyz_euler_deg (v[1], v[2], v[3], v[4], v[5], v[6], &pose);
    ok = tp_lut_add_tag (ld->lut, id, v[0], &pose, weight, &local);
  }
  if (!ok) {
    parse_error (ld, error, "%s", local->message);
    g_error_free (local);
  }
  return ok;
}

/* Checks the magic line `tagpose-lut 1`. */
static gboolean
parse_magic (const Loader *ld, const Fields *f, GError **error)
{
  int version = 0;

  if (strcmp (f->field[0], LUT_MAGIC) != 0) {
    parse_error (ld, error, "not a tagpose LUT: the first line must be '%s %d'", LUT_MAGIC,
        LUT_VERSION);
    return FALSE;
  }
  if (f->n != 2 || !parse_int (ld, f->field[1], "version", &version, NULL)
      || version != LUT_VERSION) {
    parse_error (ld, error, "unsupported LUT version '%s' (this reader knows %d)",
        f->n >= 2 ? f->field[1] : "", LUT_VERSION);
    return FALSE;
  }
  return TRUE;
}

TpLut *
tp_lut_load (const char *path, GError **error)
{
  GError *file_error = NULL;
  Loader ld = { .path = path };
  char *contents, *line, *next;
  gboolean have_magic = FALSE, ok = TRUE;
  gsize length;
  int column;

  if (!g_file_get_contents (path, &contents, &length, &file_error)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s", file_error->message);
    g_error_free (file_error);
    return NULL;
  }
  if (!tp_text_has_no_nul (contents, length, &ld.line, &column)) {
    parse_error (&ld, error, "NUL byte at column %d: not a text file", column);
    g_free (contents);
    return NULL;
  }

  for (line = contents; ok && line != NULL; line = next) {
    char *hash;
    Fields f;

    next = strchr (line, '\n');
    if (next != NULL)
      *next++ = '\0';
    else if (*line == '\0' && ld.line > 0)
      break;   /* nothing after the final newline */
    ld.line++;
    hash = strchr (line, '#');
    if (hash != NULL)
      *hash = '\0';
    g_strchomp (line);   /* also drops the '\r' of CRLF files */
    split_fields (line, &f);
    if (f.n == 0)
      continue;

    if (!have_magic)
      ok = have_magic = parse_magic (&ld, &f, error);
    else if (strcmp (f.field[0], "tag") == 0 || strcmp (f.field[0], "corners") == 0)
      ok = parse_tag (&ld, &f, error);
    else
      ok = parse_key (&ld, &f, error);
    g_free (f.rest);
  }

  if (ok && !have_magic) {
    parse_error (&ld, error, "not a tagpose LUT: no '%s %d' line", LUT_MAGIC, LUT_VERSION);
    ok = FALSE;
  }
  if (ok && ld.lut == NULL) {
    parse_error (&ld, error, "no tags");
    ok = FALSE;
  }
  g_free (contents);
  g_free (ld.name);
  g_free (ld.family);
  g_free (ld.unit);
  if (!ok) {
    tp_lut_free (ld.lut);
    return NULL;
  }
  return ld.lut;
}

/* ---- saving ---- */

/* Appends " VALUE" with @decimals fixed decimals, trailing zeros dropped ("14.8", "0"). */
static void
append_number (GString *out, double value, int decimals)
{
  char format[16], buf[G_ASCII_DTOSTR_BUF_SIZE + 64];
  char *end;

  g_snprintf (format, sizeof (format), "%%.%df", decimals);
  g_ascii_formatd (buf, sizeof (buf), format, value);   /* '.' whatever the locale */
  end = buf + strlen (buf);
  if (strchr (buf, '.') != NULL) {
    while (end[-1] == '0')
      *--end = '\0';
    if (end[-1] == '.')
      *--end = '\0';
  }
  g_string_append_c (out, ' ');
  g_string_append (out, strcmp (buf, "-0") == 0 ? "0" : buf);
}

/* Appends " VALUE" with the fewest significant digits that read back exactly (weights are
 * not lengths: they keep every bit). */
static void
append_shortest (GString *out, double value)
{
  char buf[G_ASCII_DTOSTR_BUF_SIZE];

  for (int digits = 15; digits <= 17; digits++) {
    char format[8];
    g_snprintf (format, sizeof (format), "%%.%dg", digits);
    g_ascii_formatd (buf, sizeof (buf), format, value);
    if (g_ascii_strtod (buf, NULL) == value)
      break;
  }
  g_string_append_c (out, ' ');
  g_string_append (out, buf);
}

gboolean
tp_lut_save (const TpLut *lut, const char *path, GError **error)
{
  GString *out = g_string_new (NULL);
  GError *file_error = NULL;
  /* Enough decimals to resolve SAVE_RESOLUTION_MM in the LUT's unit. */
  int decimals = (int) ceil (-log10 (SAVE_RESOLUTION_MM / lut->unit_in_mm) - 1e-9);
  gboolean ok;

  decimals = MAX (decimals, 0);
  g_string_append (out, "# tagpose tag look-up table, format: docs/LUT-FORMAT.md\n");
  g_string_append_printf (out, "%s %d\n", LUT_MAGIC, LUT_VERSION);
  if (lut->name != NULL)
    g_string_append_printf (out, "name %s\n", lut->name);
  g_string_append_printf (out, "family %s\n", lut->family);
  g_string_append_printf (out, "unit %s\n", lut->unit);
  g_string_append (out, "# tag ID SIZE X Y Z RX RY RZ [WEIGHT]   (angles in degrees)\n");
  g_string_append (out, "# corners ID X0 Y0 Z0 X1 Y1 Z1 X2 Y2 Z2 X3 Y3 Z3 [WEIGHT]\n");

  for (guint i = 0; i < lut->tags->len; i++) {
    const TpLutTag *tag = &g_array_index (lut->tags, TpLutTag, i);
    if (tag->from_corners) {
      g_string_append_printf (out, "corners %d", tag->id);
      for (int c = 0; c < 4; c++)
        for (int a = 0; a < 3; a++)
          append_number (out, tag->corners[c][a], decimals);
    } else {
      double xyz[3], euler[3];
      tp_pose_to_xyz_euler_deg (&tag->tag_in_array, xyz, euler);
      g_string_append_printf (out, "tag %d", tag->id);
      append_number (out, tag->size, decimals);
      for (int a = 0; a < 3; a++)
        append_number (out, xyz[a], decimals);
      for (int a = 0; a < 3; a++)
        append_number (out, euler[a], SAVE_ANGLE_DECIMALS);
    }
    if (tag->weight != 1.0)
      append_shortest (out, tag->weight);
    g_string_append_c (out, '\n');
  }

  ok = g_file_set_contents (path, out->str, (gssize) out->len, &file_error);
  if (!ok) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, file_error->message);
    g_error_free (file_error);
  }
  g_string_free (out, TRUE);
  return ok;
}
