/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-element-posesink.c — the posesink element in a GstHarness. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <fcntl.h>
#include <unistd.h>
#include <glib/gstdio.h>
#include <gst/gst.h>
#include <gst/check/gstharness.h>

#include <tagpose/tp-posecsv.h>
#include "tagpose-meta.h"
#include "tp-test-util.h"
#include "tp-test-gst.h"

/* The kinds of buffer the sink must handle, one per row of the standard sequence. */
typedef enum {
  FUSED_VALID,      /* madfuse ran and produced a pose */
  FUSED_INVALID,    /* madfuse ran, no pose (counts still reported) */
  JOINT_VALID,      /* pnp mode=joint, no madfuse */
  JOINT_INVALID,    /* pnp mode=joint, the solve failed */
  PER_TAG_UNFUSED,  /* pnp mode=per-tag without madfuse: no platform pose */
  NO_META,          /* no pose meta at all */
  N_KINDS
} BufferKind;

static void
fused_pose (TpPose *p)
{
  tp_pose_from_xyz_euler_deg (1.25, -2.5, 512.125, 1.5, -2.25, 30.0, p);
}

static void
joint_pose (TpPose *p)
{
  tp_pose_from_xyz_euler_deg (-4.0, 3.0, 700.0, -0.5, 0.75, -120.0, p);
}

/* A buffer of @kind; PTS @pts (GST_CLOCK_TIME_NONE for none). */
static GstBuffer *
make_buffer (BufferKind kind, GstClockTime pts)
{
  GstBuffer *buf = gst_buffer_new ();
  TagposePoseMeta *meta = NULL;

  GST_BUFFER_PTS (buf) = pts;
  switch (kind) {
    case FUSED_VALID:
    case FUSED_INVALID:
      meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 1.0);
      meta->fused_done = TRUE;
      meta->fused_valid = kind == FUSED_VALID;
      fused_pose (&meta->fused);
      meta->fused_rms_px = 0.0625;
      meta->fused_n_used = kind == FUSED_VALID ? 11 : 1;
      meta->fused_n_rejected = 2;
      /* Joint fields must be ignored once fused. */
      meta->joint_valid = TRUE;
      joint_pose (&meta->joint);
      meta->joint_n_used = 99;
      break;
    case JOINT_VALID:
    case JOINT_INVALID:
      meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_JOINT, 1.0);
      meta->joint_valid = kind == JOINT_VALID;
      joint_pose (&meta->joint);
      meta->joint_rms_px = 0.125;
      meta->joint_n_used = 7;
      meta->joint_n_rejected = 1;
      break;
    case PER_TAG_UNFUSED:
      meta = gst_buffer_add_tagpose_pose_meta (buf, "sqpnp", TAGPOSE_POSE_MODE_PER_TAG, 1.0);
      meta->joint_n_used = 5;   /* must not leak into the row */
      break;
    case NO_META:
    case N_KINDS:
      break;
  }
  return buf;
}

/* The row the sink must write for buffer number @frame of @kind with @pts_ns. */
static TpPoseRow
expected_row (BufferKind kind, guint64 frame, gint64 pts_ns)
{
  TpPoseRow row;

  memset (&row, 0, sizeof row);
  row.frame = frame;
  row.pts_ns = pts_ns;
  row.rms_px = NAN;
  tp_pose_identity (&row.pose);
  switch (kind) {
    case FUSED_VALID:
    case FUSED_INVALID:
      row.valid = kind == FUSED_VALID;
      fused_pose (&row.pose);
      row.rms_px = 0.0625;
      row.tags_used = kind == FUSED_VALID ? 11 : 1;
      row.tags_rejected = 2;
      break;
    case JOINT_VALID:
    case JOINT_INVALID:
      row.valid = kind == JOINT_VALID;
      joint_pose (&row.pose);
      row.rms_px = 0.125;
      row.tags_used = 7;
      row.tags_rejected = 1;
      break;
    case PER_TAG_UNFUSED:
    case NO_META:
    case N_KINDS:
      break;
  }
  return row;
}

/* A harness around a posesink writing to @location (NULL: stdout) in @format (NULL: the
 * default), both set before it starts. */
static GstHarness *
new_harness (const char *location, const char *format)
{
  GstElement *sink = gst_element_factory_make ("posesink", NULL);
  GstHarness *h;

  assert_non_null (sink);
  g_object_set (sink, "location", location, NULL);
  if (format)
    gst_util_set_object_arg (G_OBJECT (sink), "format", format);
  h = gst_harness_new_with_element (sink, "sink", NULL);
  gst_object_unref (sink);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=8,height=8,framerate=30/1");
  return h;
}

static char *
read_file (const char *path)
{
  char *contents = NULL;
  GError *error = NULL;

  g_file_get_contents (path, &contents, NULL, &error);
  assert_null (error);
  return contents;
}

/* Pushes one buffer of every kind (PTS 1 ms × index, none for the last), then EOS, and checks
 * the file holds exactly the expected rows — already at EOS, before the element stops. */
static void
check_sequence (const char *format, void (*to_text) (const TpPoseRow *, GString *))
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "poses.out", NULL);
  GstHarness *h = new_harness (path, format);
  GString *expected = g_string_new (NULL);
  char *contents;

  if (strcmp (format, "csv") == 0) {
    g_string_append (expected, tp_pose_csv_header ());
    g_string_append_c (expected, '\n');
  }
  for (int k = 0; k < N_KINDS; k++) {
    gboolean has_pts = k + 1 < N_KINDS;
    GstClockTime pts = has_pts ? (GstClockTime) k * GST_MSECOND : GST_CLOCK_TIME_NONE;
    TpPoseRow row = expected_row (k, k, has_pts ? (gint64) pts : -1);

    assert_int_equal (gst_harness_push (h, make_buffer (k, pts)), GST_FLOW_OK);
    to_text (&row, expected);
  }
  assert_true (gst_harness_push_event (h, gst_event_new_eos ()));

  contents = read_file (path);
  assert_string_equal (contents, expected->str);
  g_free (contents);

  gst_harness_teardown (h);
  g_string_free (expected, TRUE);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
test_csv (void **state)
{
  check_sequence ("csv", tp_pose_row_to_csv);
}

static void
test_jsonl (void **state)
{
  check_sequence ("jsonl", tp_pose_row_to_json);
}

/* The literal rows of a frame without pose: every pose field empty (CSV) or null (JSON). */
static void
test_empty_rows_literal (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *csv = g_build_filename (dir, "p.csv", NULL);
  char *jsonl = g_build_filename (dir, "p.jsonl", NULL);
  GstHarness *h;
  char *contents;

  h = new_harness (csv, NULL);
  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, 5 * GST_SECOND)), GST_FLOW_OK);
  assert_int_equal (gst_harness_push (h, make_buffer (PER_TAG_UNFUSED, GST_CLOCK_TIME_NONE)),
      GST_FLOW_OK);
  gst_harness_teardown (h);
  contents = read_file (csv);
  assert_string_equal (contents,
      "frame,pts_ns,tags_used,tags_rejected,x,y,z,rx,ry,rz,qw,qx,qy,qz,rms_px\n"
      "0,5000000000,0,0,,,,,,,,,,,\n"
      "1,,0,0,,,,,,,,,,,\n");
  g_free (contents);

  h = new_harness (jsonl, "jsonl");
  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, GST_CLOCK_TIME_NONE)), GST_FLOW_OK);
  gst_harness_teardown (h);
  contents = read_file (jsonl);
  assert_string_equal (contents, "{\"frame\":0,\"pts_ns\":null,\"tags_used\":0,"
      "\"tags_rejected\":0,\"x\":null,\"y\":null,\"z\":null,\"rx\":null,\"ry\":null,"
      "\"rz\":null,\"qw\":null,\"qx\":null,\"qy\":null,\"qz\":null,\"rms_px\":null}\n");
  g_free (contents);

  g_free (csv);
  g_free (jsonl);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* Rows written without EOS reach the file when the element stops; a restart begins a new
 * file with frame 0. */
static void
test_flush_on_stop_and_restart (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  GstHarness *h = new_harness (path, NULL);
  char *contents;
  gchar **lines;

  for (int i = 0; i < 100; i++)
    assert_int_equal (gst_harness_push (h, make_buffer (FUSED_VALID, i * GST_MSECOND)),
        GST_FLOW_OK);
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  contents = read_file (path);
  lines = g_strsplit (contents, "\n", -1);
  assert_int_equal (g_strv_length (lines), 102);   /* header, 100 rows, "" after the last \n */
  assert_true (g_str_has_prefix (lines[100], "99,99000000,11,2,"));
  g_strfreev (lines);
  g_free (contents);

  gst_harness_play (h);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=8,height=8,framerate=30/1");
  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, 0)), GST_FLOW_OK);
  gst_harness_teardown (h);
  contents = read_file (path);
  assert_string_equal (contents, "frame,pts_ns,tags_used,tags_rejected,x,y,z,rx,ry,rz,qw,qx,qy,"
      "qz,rms_px\n0,0,0,0,,,,,,,,,,,\n");
  g_free (contents);

  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* With no location the rows go to stdout. */
static void
test_stdout (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "stdout.txt", NULL);
  int saved = dup (STDOUT_FILENO);
  int fd = g_open (path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  GstHarness *h;
  char *contents;

  assert_true (saved >= 0 && fd >= 0);
  fflush (stdout);
  assert_true (dup2 (fd, STDOUT_FILENO) >= 0);
  close (fd);

  h = new_harness (NULL, "jsonl");
  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, 0)), GST_FLOW_OK);
  assert_true (gst_harness_push_event (h, gst_event_new_eos ()));
  gst_harness_teardown (h);

  fflush (stdout);
  assert_true (dup2 (saved, STDOUT_FILENO) >= 0);
  close (saved);
  contents = read_file (path);
  assert_true (g_str_has_prefix (contents, "{\"frame\":0,\"pts_ns\":0,"));
  assert_non_null (strstr (contents, "\"rms_px\":null}\n"));
  g_free (contents);

  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

static void
collect_pose (GstElement *sink, const GstStructure *s, gpointer data)
{
  GPtrArray *poses = data;
  g_ptr_array_add (poses, gst_structure_copy (s));
}

/* Every buffer gives a "pose" signal and, by default, an element message carrying the same
 * structure; post-messages=false silences the bus but not the signal. */
static void
test_signal_and_message (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  GstHarness *h = new_harness (path, NULL);
  GstBus *bus = gst_bus_new ();
  GPtrArray *poses = g_ptr_array_new_with_free_func ((GDestroyNotify) gst_structure_free);
  const GstStructure *s;
  GstMessage *msg;
  TpPose expect_pose;
  double q[4], v;
  guint64 frame;
  gint64 pts_ns;
  gboolean valid;
  int used, rejected;

  gst_element_set_bus (h->element, bus);
  g_signal_connect (h->element, "pose", G_CALLBACK (collect_pose), poses);
  assert_int_equal (gst_harness_push (h, make_buffer (FUSED_VALID, 40 * GST_MSECOND)),
      GST_FLOW_OK);
  assert_int_equal (gst_harness_push (h, make_buffer (JOINT_INVALID, GST_CLOCK_TIME_NONE)),
      GST_FLOW_OK);
  assert_int_equal (poses->len, 2);

  /* Frame 0: the fused pose, in LUT units and degrees. */
  s = g_ptr_array_index (poses, 0);
  assert_string_equal (gst_structure_get_name (s), "tagpose/pose");
  assert_true (gst_structure_get (s, "frame", G_TYPE_UINT64, &frame, "pts-ns", G_TYPE_INT64,
          &pts_ns, "valid", G_TYPE_BOOLEAN, &valid, "tags-used", G_TYPE_INT, &used,
          "tags-rejected", G_TYPE_INT, &rejected, NULL));
  assert_int_equal (frame, 0);
  assert_int_equal (pts_ns, 40000000);
  assert_true (valid);
  assert_int_equal (used, 11);
  assert_int_equal (rejected, 2);
  fused_pose (&expect_pose);
  tp_rot_to_quat (expect_pose.R, q);
  const char *xyz_names[] = { "x", "y", "z" }, *euler_names[] = { "rx", "ry", "rz" };
  const char *q_names[] = { "qw", "qx", "qy", "qz" };
  const double xyz_given[] = { 1.25, -2.5, 512.125 }, euler_given[] = { 1.5, -2.25, 30.0 };
  for (int i = 0; i < 3; i++) {
    assert_true (gst_structure_get_double (s, xyz_names[i], &v));
    assert_double_near (v, xyz_given[i], 1e-12);
    assert_true (gst_structure_get_double (s, euler_names[i], &v));
    assert_double_near (v, euler_given[i], 1e-9);
  }
  for (int i = 0; i < 4; i++) {
    assert_true (gst_structure_get_double (s, q_names[i], &v));
    assert_double_near (v, q[i], 1e-15);
  }
  assert_true (gst_structure_get_double (s, "rms-px", &v));
  assert_double_near (v, 0.0625, 0);

  /* Frame 1: no pose, so no pose fields; counts and RMS still reported. */
  s = g_ptr_array_index (poses, 1);
  assert_true (gst_structure_get (s, "frame", G_TYPE_UINT64, &frame, "pts-ns", G_TYPE_INT64,
          &pts_ns, "valid", G_TYPE_BOOLEAN, &valid, "tags-used", G_TYPE_INT, &used, NULL));
  assert_int_equal (frame, 1);
  assert_int_equal (pts_ns, -1);
  assert_false (valid);
  assert_int_equal (used, 7);
  assert_false (gst_structure_has_field (s, "x"));
  assert_false (gst_structure_has_field (s, "qw"));
  assert_true (gst_structure_get_double (s, "rms-px", &v));

  /* The bus got the same structures. */
  for (guint i = 0; i < 2; i++) {
    msg = gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT);
    assert_non_null (msg);
    assert_ptr_equal (GST_MESSAGE_SRC (msg), h->element);
    assert_true (gst_structure_is_equal (gst_message_get_structure (msg),
            g_ptr_array_index (poses, i)));
    gst_message_unref (msg);
  }
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT));

  g_object_set (h->element, "post-messages", FALSE, NULL);
  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, 0)), GST_FLOW_OK);
  assert_int_equal (poses->len, 3);
  assert_false (gst_structure_has_field (g_ptr_array_index (poses, 2), "rms-px"));
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT));

  gst_element_set_bus (h->element, NULL);
  gst_object_unref (bus);
  gst_harness_teardown (h);
  g_ptr_array_unref (poses);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* Pops the error message of @bus and checks its domain, code, and that it names @path. */
static void
assert_error_names (GstBus *bus, GQuark domain, gint code, const char *path)
{
  GstMessage *msg = gst_bus_pop_filtered (bus, GST_MESSAGE_ERROR);
  GError *error = NULL;

  assert_non_null (msg);
  gst_message_parse_error (msg, &error, NULL);
  assert_true (g_error_matches (error, domain, code));
  assert_non_null (strstr (error->message, path));
  g_error_free (error);
  gst_message_unref (msg);
}

/* A location that cannot be opened fails the state change with an error naming it. */
static void
test_bad_location (void **state)
{
  GstElement *sink = gst_element_factory_make ("posesink", NULL);
  GstBus *bus = gst_bus_new ();
  const char *path = "/nonexistent-tagpose-dir/poses.csv";

  gst_element_set_bus (sink, bus);
  g_object_set (sink, "location", path, NULL);
  assert_int_equal (gst_element_set_state (sink, GST_STATE_PAUSED), GST_STATE_CHANGE_FAILURE);
  assert_error_names (bus, GST_RESOURCE_ERROR, GST_RESOURCE_ERROR_OPEN_WRITE, path);
  assert_int_equal (gst_element_set_state (sink, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  gst_element_set_bus (sink, NULL);
  gst_object_unref (bus);
  gst_object_unref (sink);
}

/* A device that refuses the data: the error at EOS names the file. */
static void
test_write_error (void **state)
{
  const char *path = "/dev/full";
  GstHarness *h;
  GstBus *bus = gst_bus_new ();

  if (!g_file_test (path, G_FILE_TEST_EXISTS))
    skip ();
  h = new_harness (path, NULL);
  gst_element_set_bus (h->element, bus);
  assert_int_equal (gst_harness_push (h, make_buffer (FUSED_VALID, 0)), GST_FLOW_OK);
  assert_false (gst_harness_push_event (h, gst_event_new_eos ()));
  assert_error_names (bus, GST_RESOURCE_ERROR, GST_RESOURCE_ERROR_WRITE, path);
  gst_element_set_bus (h->element, NULL);
  gst_object_unref (bus);
  gst_harness_teardown (h);
}

/* Counts GLib warnings instead of printing them. */
static guint n_warnings;

static void
count_warnings (const gchar *domain, GLogLevelFlags level, const gchar *message, gpointer data)
{
  if (level & G_LOG_LEVEL_WARNING)
    n_warnings++;
  else
    g_log_default_handler (domain, level, message, data);
}

/* location, format and frame-numbers are fixed while running: a change is refused with a
 * warning on the bus naming the property and both values (no g_warning); the properties read
 * back the values in use and the rows go on to the file opened at start, as CSV. */
static void
test_location_fixed_while_running (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  char *other = g_build_filename (dir, "other.csv", NULL);
  GstHarness *h = new_harness (path, NULL);
  GstBus *bus = gst_bus_new ();
  gchar *location, *contents, *header, **lines;
  gint format, format_in_use;
  guint handler;

  gst_element_set_bus (h->element, bus);
  g_object_get (h->element, "format", &format_in_use, NULL);
  n_warnings = 0;
  handler = g_log_set_handler (NULL, G_LOG_LEVEL_WARNING, count_warnings, NULL);
  g_object_set (h->element, "location", other, NULL);
  g_object_set (h->element, "location", NULL, NULL);
  gst_util_set_object_arg (G_OBJECT (h->element), "format", "jsonl");
  gst_util_set_object_arg (G_OBJECT (h->element), "frame-numbers", "timestamp");
  /* The values in use are no change. */
  g_object_set (h->element, "location", path, NULL);
  gst_util_set_object_arg (G_OBJECT (h->element), "format", "csv");
  g_log_remove_handler (NULL, handler);
  assert_int_equal (n_warnings, 0);
  assert_change_refused (bus, "location", path, other);
  assert_change_refused (bus, "location", path, "stdout");
  assert_change_refused (bus, "format", "csv", "jsonl");
  assert_change_refused (bus, "frame-numbers", "auto", "timestamp");
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));
  g_object_get (h->element, "location", &location, "format", &format, NULL);
  assert_string_equal (location, path);
  assert_int_equal (format, format_in_use);
  g_free (location);

  assert_int_equal (gst_harness_push (h, make_buffer (NO_META, 0)), GST_FLOW_OK);
  gst_harness_teardown (h);
  /* Drop the queued messages: they hold the element, which holds the bus. */
  gst_bus_set_flushing (bus, TRUE);
  gst_object_unref (bus);
  assert_false (g_file_test (other, G_FILE_TEST_EXISTS));
  contents = read_file (path);
  header = g_strconcat (tp_pose_csv_header (), "\n", NULL);
  assert_true (g_str_has_prefix (contents, header));
  /* The header and one row. */
  lines = g_strsplit (contents, "\n", -1);
  assert_int_equal (g_strv_length (lines), 3);
  g_strfreev (lines);
  g_free (header);
  g_free (contents);

  g_free (other);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* A posesink with frame-numbers @numbering on caps @caps, writing to @path, its bus @bus. */
static GstHarness *
new_numbering_harness (const char *path, const char *numbering, const char *caps, GstBus *bus)
{
  GstElement *sink = gst_element_factory_make ("posesink", NULL);
  GstHarness *h;

  assert_non_null (sink);
  g_object_set (sink, "location", path, "post-messages", FALSE, NULL);
  if (numbering != NULL)
    gst_util_set_object_arg (G_OBJECT (sink), "frame-numbers", numbering);
  gst_element_set_bus (sink, bus);
  h = gst_harness_new_with_element (sink, "sink", NULL);
  gst_object_unref (sink);
  gst_harness_set_src_caps_str (h, caps);
  return h;
}

/* Pushes a buffer with @pts and @offset (GST_BUFFER_OFFSET_NONE for none), @offset_end set to
 * @offset + @span: 1 for a frame counter, the frame's size for byte offsets. */
static void
push_numbered_span (GstHarness *h, GstClockTime pts, guint64 offset, guint64 span)
{
  GstBuffer *buf = make_buffer (NO_META, pts);
  GST_BUFFER_OFFSET (buf) = offset;
  if (offset != GST_BUFFER_OFFSET_NONE)
    GST_BUFFER_OFFSET_END (buf) = offset + span;
  assert_int_equal (gst_harness_push (h, buf), GST_FLOW_OK);
}

static void
push_numbered (GstHarness *h, GstClockTime pts, guint64 offset)
{
  push_numbered_span (h, pts, offset, 1);
}

/* The frame column of the rows in @path. */
static GArray *
frame_column (const char *path)
{
  GError *error = NULL;
  GArray *rows = tp_pose_csv_load (path, &error);
  GArray *frames = g_array_new (FALSE, FALSE, sizeof (guint64));

  assert_null (error);
  for (guint i = 0; i < rows->len; i++)
    g_array_append_val (frames, g_array_index (rows, TpPoseRow, i).frame);
  g_array_unref (rows);
  return frames;
}

static void
assert_frames (const char *path, const guint64 *expected, guint n)
{
  GArray *frames = frame_column (path);
  assert_int_equal (frames->len, n);
  for (guint i = 0; i < n; i++)
    if (g_array_index (frames, guint64, i) != expected[i])
      fail_msg ("row %u: frame %" G_GUINT64_FORMAT ", expected %" G_GUINT64_FORMAT, i,
          g_array_index (frames, guint64, i), expected[i]);
  g_array_unref (frames);
}

/* Pops the next "tagpose/frames-missing" message and checks its fields. */
static void
assert_gap_message (GstBus *bus, guint64 frame, guint64 missing, guint64 total)
{
  GstMessage *msg = gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT);
  const GstStructure *s;
  guint64 f = 0, m = 0, t = 0;

  assert_non_null (msg);
  s = gst_message_get_structure (msg);
  assert_string_equal (gst_structure_get_name (s), "tagpose/frames-missing");
  assert_true (gst_structure_get (s, "frame", G_TYPE_UINT64, &f, "missing", G_TYPE_UINT64, &m,
          "total-missing", G_TYPE_UINT64, &t, NULL));
  assert_int_equal (f, frame);
  assert_int_equal (m, missing);
  assert_int_equal (t, total);
  gst_message_unref (msg);
}

static guint64
get_frames_missing (GstHarness *h)
{
  guint64 missing = 0;
  g_object_get (h->element, "frames-missing", &missing, NULL);
  return missing;
}

/* frame-numbers=timestamp: frame periods of the caps framerate since the first PTS (whatever
 * it is), rounded; a jump is counted and posted as missing frames, and summed up in a warning
 * at EOS. */
static void
test_timestamp_numbers (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  GstBus *bus = gst_bus_new ();
  GstHarness *h = new_numbering_harness (path, "timestamp",
      "video/x-raw,format=GRAY8,width=8,height=8,framerate=5/1", bus);
  const GstClockTime t0 = 1234567890;
  /* 5 fps: 200 ms a frame; 30 ms of jitter; frames 3 and 4, then 6 to 8 lost. */
  const GstClockTime pts[] = { 0, 200, 430, 1000, 1800, 2000 };
  const guint64 expected[] = { 0, 1, 2, 5, 9, 10 };
  GstMessage *msg;
  GError *error = NULL;

  for (guint i = 0; i < G_N_ELEMENTS (pts); i++)
    push_numbered (h, t0 + pts[i] * GST_MSECOND, GST_BUFFER_OFFSET_NONE);
  assert_gap_message (bus, 5, 2, 2);
  assert_gap_message (bus, 9, 3, 5);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT));
  assert_int_equal (get_frames_missing (h), 5);

  assert_true (gst_harness_push_event (h, gst_event_new_eos ()));
  msg = gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING);
  assert_non_null (msg);
  gst_message_parse_warning (msg, &error, NULL);
  assert_non_null (strstr (error->message, "5 frames were lost upstream"));
  g_clear_error (&error);
  gst_message_unref (msg);
  assert_frames (path, expected, G_N_ELEMENTS (expected));

  /* A restart counts from 0 again (the flush clears the harness's EOS). */
  assert_true (gst_harness_push_event (h, gst_event_new_flush_start ()));
  assert_true (gst_harness_push_event (h, gst_event_new_flush_stop (TRUE)));
  assert_int_equal (gst_element_set_state (h->element, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
  assert_int_equal (get_frames_missing (h), 5);
  gst_harness_play (h);
  gst_harness_set_src_caps_str (h, "video/x-raw,format=GRAY8,width=8,height=8,framerate=5/1");
  assert_int_equal (get_frames_missing (h), 0);
  push_numbered (h, 7 * GST_SECOND, GST_BUFFER_OFFSET_NONE);
  push_numbered (h, 7 * GST_SECOND + 200 * GST_MSECOND, GST_BUFFER_OFFSET_NONE);
  assert_true (gst_harness_push_event (h, gst_event_new_eos ()));
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_WARNING));
  {
    const guint64 again[] = { 0, 1 };
    assert_frames (path, again, 2);
  }

  gst_element_set_bus (h->element, NULL);
  gst_harness_teardown (h);
  gst_object_unref (bus);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* Timestamps that go back start a new count after the previous row, without a gap; buffers
 * without PTS, or caps without framerate, are numbered by count. */
static void
test_timestamp_fallbacks (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  GstBus *bus = gst_bus_new ();
  GstHarness *h = new_numbering_harness (path, "timestamp",
      "video/x-raw,format=GRAY8,width=8,height=8,framerate=10/1", bus);
  const guint64 back[] = { 0, 1, 2, 3, 4 };
  const guint64 no_rate[] = { 0, 1, 2 };

  push_numbered (h, 5 * GST_SECOND, GST_BUFFER_OFFSET_NONE);
  push_numbered (h, 5 * GST_SECOND + 100 * GST_MSECOND, GST_BUFFER_OFFSET_NONE);
  push_numbered (h, 1 * GST_SECOND, GST_BUFFER_OFFSET_NONE);   /* back in time */
  push_numbered (h, 1 * GST_SECOND + 100 * GST_MSECOND, GST_BUFFER_OFFSET_NONE);
  push_numbered (h, GST_CLOCK_TIME_NONE, GST_BUFFER_OFFSET_NONE);
  assert_true (gst_harness_push_event (h, gst_event_new_eos ()));
  assert_int_equal (get_frames_missing (h), 0);
  assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT));
  assert_frames (path, back, G_N_ELEMENTS (back));
  gst_element_set_bus (h->element, NULL);
  gst_harness_teardown (h);

  h = new_numbering_harness (path, "timestamp", "video/x-raw,format=GRAY8,width=8,height=8",
      bus);
  for (int i = 0; i < 3; i++)
    push_numbered (h, i * 10 * GST_SECOND, GST_BUFFER_OFFSET_NONE);
  gst_element_set_bus (h->element, NULL);
  gst_harness_teardown (h);
  assert_frames (path, no_rate, G_N_ELEMENTS (no_rate));

  gst_object_unref (bus);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

/* frame-numbers=auto: raw video buffer offsets (a camera's frame number, as v4l2src sets it),
 * gaps counted; byte offsets (rawvideoparse), other caps, or count, number by count. */
static void
test_offset_numbers (void **state)
{
  char *dir = tp_test_tmpdir ();
  char *path = g_build_filename (dir, "p.csv", NULL);
  GstBus *bus = gst_bus_new ();
  const char *video = "video/x-raw,format=GRAY8,width=8,height=8,framerate=30/1";
  const guint64 offsets[] = { 41, 42, 44, 45 };
  const guint64 counted[] = { 0, 1, 2, 3 };
  const struct {
    const char *numbering, *caps;
    const guint64 *expected;
    guint64 missing;
    guint64 span;            /* offset_end - offset: 1 frame, or 64 bytes */
  } cases[] = {
    { NULL, video, offsets, 1, 1 },
    { "auto", video, counted, 0, 64 },
    { "auto", "application/x-tagpose-test", counted, 0, 1 },
    { "count", video, counted, 0, 1 },
  };

  for (guint c = 0; c < G_N_ELEMENTS (cases); c++) {
    GstHarness *h = new_numbering_harness (path, cases[c].numbering, cases[c].caps, bus);
    for (guint i = 0; i < G_N_ELEMENTS (offsets); i++)
      push_numbered_span (h, i * GST_MSECOND, offsets[i] * cases[c].span, cases[c].span);
    assert_int_equal (get_frames_missing (h), cases[c].missing);
    if (cases[c].missing > 0)
      assert_gap_message (bus, 44, 1, 1);
    assert_null (gst_bus_pop_filtered (bus, GST_MESSAGE_ELEMENT));
    gst_element_set_bus (h->element, NULL);
    gst_harness_teardown (h);
    assert_frames (path, cases[c].expected, G_N_ELEMENTS (offsets));
  }

  gst_object_unref (bus);
  g_free (path);
  tp_test_rmtree (dir);
  g_free (dir);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_csv),
    cmocka_unit_test (test_jsonl),
    cmocka_unit_test (test_empty_rows_literal),
    cmocka_unit_test (test_flush_on_stop_and_restart),
    cmocka_unit_test (test_stdout),
    cmocka_unit_test (test_signal_and_message),
    cmocka_unit_test (test_timestamp_numbers),
    cmocka_unit_test (test_timestamp_fallbacks),
    cmocka_unit_test (test_offset_numbers),
    cmocka_unit_test (test_bad_location),
    cmocka_unit_test (test_write_error),
    cmocka_unit_test (test_location_fixed_while_running),
  };

  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, NULL, NULL);
}
