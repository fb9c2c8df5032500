/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* fuzz-posecsv.c — libFuzzer harness of the pose-table reader (tp_pose_csv_load), the file
 * posesink writes and tagpose-score reads.
 *
 * Invariants beyond "no crash, no leak, no UB": a refused file gets an error "FILE:LINE: ..." (or
 * "FILE: ..." when unreadable); a row with a pose holds a finite rotation (orthonormal to 1e-9)
 * and translation, a row without one the identity; and the rows written again with
 * tp_pose_row_to_csv load back with the same frames, timestamps, counts and validity and the
 * same pose to the writer's 9 decimals. tp_pose_row_to_json runs on every row too. */
#include "tp-fuzz.h"

#include <tagpose/tagpose.h>

/* The writer's resolution: 9 decimals of x, y, z (LUT units) and 12 of the quaternion, so the
 * rotation entries move by ~1e-12 and positions by 5e-10. 20 times those. */
#define ROUND_TRIP_TOLERANCE_T 1e-8
#define ROUND_TRIP_TOLERANCE_R 1e-10

static TpFuzzFile input, rewritten;

int LLVMFuzzerInitialize (int *argc, char ***argv);
int LLVMFuzzerTestOneInput (const uint8_t *data, size_t size);

int
LLVMFuzzerInitialize (int *argc, char ***argv)
{
  tp_fuzz_init_glib ();
  tp_fuzz_file_open (&input, "fuzz-posecsv-input");
  tp_fuzz_file_open (&rewritten, "fuzz-posecsv-rewritten");
  return 0;
}

static void
check_row (const TpPoseRow *row, guint i)
{
  if (!row->valid) {
    TpPose identity;
    tp_pose_identity (&identity);
    tp_fuzz_check (memcmp (&row->pose, &identity, sizeof identity) == 0,
        "row %u has no pose but not the identity", i);
    return;
  }
  tp_fuzz_check (tp_fuzz_all_finite (row->pose.R, 9) && tp_fuzz_all_finite (row->pose.t, 3),
      "row %u: a pose with non-finite values", i);
  tp_fuzz_check (tp_fuzz_orthonormality_error (row->pose.R) < 1e-9,
      "row %u: rotation off by %g", i, tp_fuzz_orthonormality_error (row->pose.R));
}

static void
check_round_trip (const GArray *rows)
{
  GString *csv = g_string_new (tp_pose_csv_header ());
  GString *json = g_string_new (NULL);
  GError *error = NULL;
  GArray *again;

  g_string_append_c (csv, '\n');
  for (guint i = 0; i < rows->len; i++) {
    tp_pose_row_to_csv (&g_array_index (rows, TpPoseRow, i), csv);
    tp_pose_row_to_json (&g_array_index (rows, TpPoseRow, i), json);
  }
  tp_fuzz_file_set (&rewritten, csv->str, csv->len);
  again = tp_pose_csv_load (rewritten.path, &error);
  tp_fuzz_check (again != NULL, "the rewritten table does not load: %s\n%s", error->message,
      csv->str);
  tp_fuzz_check (again->len == rows->len, "%u rows written, %u read", rows->len, again->len);
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *a = &g_array_index (rows, TpPoseRow, i);
    const TpPoseRow *b = &g_array_index (again, TpPoseRow, i);

    tp_fuzz_check (a->frame == b->frame && a->pts_ns == b->pts_ns && a->valid == b->valid
        && a->tags_used == b->tags_used && a->tags_rejected == b->tags_rejected,
        "row %u changed:\n%s", i, csv->str);
    tp_fuzz_check (isnan (a->rms_px) == isnan (b->rms_px), "row %u: rms_px %g read as %g", i,
        a->rms_px, b->rms_px);
    if (!a->valid)
      continue;
    for (int k = 0; k < 9; k++)
      tp_fuzz_check (fabs (a->pose.R[k] - b->pose.R[k]) <= ROUND_TRIP_TOLERANCE_R,
          "row %u R[%d]: %.17g read as %.17g", i, k, a->pose.R[k], b->pose.R[k]);
    for (int k = 0; k < 3; k++)
      tp_fuzz_check (fabs (a->pose.t[k] - b->pose.t[k])
          <= ROUND_TRIP_TOLERANCE_T * MAX (1.0, fabs (a->pose.t[k])),
          "row %u t[%d]: %.17g read as %.17g", i, k, a->pose.t[k], b->pose.t[k]);
  }
  g_array_unref (again);
  g_string_free (csv, TRUE);
  g_string_free (json, TRUE);
}

int
LLVMFuzzerTestOneInput (const uint8_t *data, size_t size)
{
  GError *error = NULL;
  GArray *rows;

  tp_fuzz_file_set (&input, data, size);
  rows = tp_pose_csv_load (input.path, &error);
  if (rows == NULL) {
    tp_fuzz_check_load_error (error, input.path);
    return 0;
  }
  tp_fuzz_check (error == NULL, "rows and an error");
  for (guint i = 0; i < rows->len; i++)
    check_row (&g_array_index (rows, TpPoseRow, i), i);
  check_round_trip (rows);
  g_array_unref (rows);
  return 0;
}
