/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* fuzz-lut.c — libFuzzer harness of the LUT parser: the input is a LUT file (docs/LUT-FORMAT.md).
 *
 * Invariants beyond "no crash, no leak, no UB": a refused file gets an error naming it and the
 * line ("FILE:LINE: ..."); a loaded LUT holds only finite, in-range tags that tp_lut_find finds;
 * and what tp_lut_save writes loads again with the same tags (within the writer's resolution). */
#include "tp-fuzz.h"

#include <tagpose/tagpose.h>

/* The writer rounds lengths to 1e-7 mm and angles to 1e-9 degrees; corners move by less than
 * 1e-7 mm · 2 + extent (1e4 mm) · 1.7e-11 rad. 100 times that. */
#define ROUND_TRIP_TOLERANCE_MM 1e-5

static TpFuzzFile input;
static char *saved_path;   /* where the round trip writes */

int LLVMFuzzerInitialize (int *argc, char ***argv);
int LLVMFuzzerTestOneInput (const uint8_t *data, size_t size);

int
LLVMFuzzerInitialize (int *argc, char ***argv)
{
  tp_fuzz_init_glib ();
  tp_fuzz_file_open (&input, "fuzz-lut-input");
  saved_path = tp_fuzz_tmp_path ("saved.lut");
  return 0;
}

static void
check_tag (const TpLut *lut, const TpLutTag *tag)
{
  double limit = TP_LUT_MAX_EXTENT_MM / lut->unit_in_mm;

  tp_fuzz_check (tp_lut_find (lut, tag->id) == tag, "tag %d", tag->id);
  tp_fuzz_check (isfinite (tag->size) && tag->size > 0, "tag %d size %g", tag->id, tag->size);
  tp_fuzz_check (tag->weight >= TP_LUT_MIN_WEIGHT && tag->weight <= TP_LUT_MAX_WEIGHT,
      "tag %d weight %g", tag->id, tag->weight);
  tp_fuzz_check (tp_fuzz_all_finite (tag->tag_in_array.R, 9)
      && tp_fuzz_all_finite (tag->tag_in_array.t, 3), "tag %d pose", tag->id);
  tp_fuzz_check (tp_fuzz_orthonormality_error (tag->tag_in_array.R) < 1e-9,
      "tag %d rotation off by %g", tag->id, tp_fuzz_orthonormality_error (tag->tag_in_array.R));
  for (int c = 0; c < 4; c++)
    for (int a = 0; a < 3; a++)
      tp_fuzz_check (fabs (tag->corners[c][a]) <= limit, "tag %d corner %d[%d] = %g", tag->id, c,
          a, tag->corners[c][a]);
}

/* Saves @lut, loads it again, and compares. */
static void
check_round_trip (const TpLut *lut)
{
  GError *error = NULL;
  TpLut *again;

  tp_fuzz_check (tp_lut_save (lut, saved_path, &error), "save: %s", error->message);
  again = tp_lut_load (saved_path, &error);
  tp_fuzz_check (again != NULL, "the saved LUT does not load: %s", error->message);
  tp_fuzz_check (tp_lut_size (again) == tp_lut_size (lut), "%u tags saved, %u loaded",
      tp_lut_size (lut), tp_lut_size (again));
  tp_fuzz_check (strcmp (again->family, lut->family) == 0 && strcmp (again->unit, lut->unit) == 0,
      "family/unit");
  tp_fuzz_check (g_strcmp0 (again->name, lut->name) == 0, "name '%s' came back as '%s'",
      lut->name, again->name);
  for (guint i = 0; i < tp_lut_size (lut); i++) {
    const TpLutTag *a = tp_lut_get (lut, i), *b = tp_lut_get (again, i);
    double tolerance = ROUND_TRIP_TOLERANCE_MM / lut->unit_in_mm;

    tp_fuzz_check (a->id == b->id && a->from_corners == b->from_corners, "tag %u", i);
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 3; k++)
        tp_fuzz_check (fabs (a->corners[c][k] - b->corners[c][k]) <= tolerance,
            "tag %d corner %d[%d]: %.17g saved as %.17g", a->id, c, k, a->corners[c][k],
            b->corners[c][k]);
  }
  tp_lut_free (again);
}

int
LLVMFuzzerTestOneInput (const uint8_t *data, size_t size)
{
  GError *error = NULL;
  TpLut *lut;

  tp_fuzz_file_set (&input, data, size);
  lut = tp_lut_load (input.path, &error);
  if (lut == NULL) {
    tp_fuzz_check_load_error (error, input.path);
    return 0;
  }
  tp_fuzz_check (error == NULL, "a LUT and an error");
  tp_fuzz_check (lut->family != NULL && lut->unit != NULL && lut->unit_in_mm > 0, "header");
  for (guint i = 0; i < tp_lut_size (lut); i++)
    check_tag (lut, tp_lut_get (lut, i));
  check_round_trip (lut);
  tp_lut_free (lut);
  return 0;
}
