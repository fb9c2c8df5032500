/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-fakecam.c — tagpose-fakecam and aravissrc end to end, on loopback only.
 *
 * The test process first moves into a private network namespace holding only lo (unshare
 * CLONE_NEWNET, as root); tagpose-fakecam and the pipeline then run in it, so that neither
 * Aravis' discovery nor GVSP can reach anything else. Without a namespace the camera tests are
 * skipped (exit 77). Each test starts its own tagpose-fakecam and runs
 *   aravissrc ! apriltagdetect ! pnp ! madfuse ! posesink frame-numbers=timestamp
 * (or aravissrc ! fakesink), then checks the rows against the camera's ground truth.
 */
#define _GNU_SOURCE
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <net/if.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <arv.h>
#include <gst/gst.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#include "tp-test-util.h"

/* Limits on the |error| of every frame (sqpnp, joint mode), x y z in µm, rx ry rz in degrees:
 * about 3x the worst measured on the frames of the test (as test-pipeline's limits), rounded up
 * to two digits. The worst measured, x y z rx ry rz, were
 *   test_pipeline_accuracy (noise 2 DN, frames 0-5):
 *     0.00487 0.00508 0.139 um, 0.00214 0.00120 0.000160 deg
 *   test_packet_loss (no noise, over runs that had frames of all three positions):
 *     0.00022 0.00106 0.0082 um, 0.000102 0.000094 0.000011 deg */
static const double MAX_ERR_NOISY[6] = { 0.015, 0.016, 0.42, 0.0065, 0.0036, 0.00049 };
static const double MAX_ERR_CLEAN[6] = { 0.00065, 0.0032, 0.025, 0.00031, 0.00029, 0.000033 };

/* Every wait in these tests is for an event (a line, a frame, a register, EOS); this bound only
 * stops a hung test (tp-test-util.h). */
#define HANG_GUARD_S TP_TEST_HANG_GUARD_S

#define CAMERA_NAME "tagpose-fakecam-TEST"
#define BASE_POSE "0.5,-0.3,72,3,-2,10"    /* mm, degrees: tilted, like test-pipeline's */

/* Why the test has no private network namespace, or NULL. */
static char *netns_error;

/* Moves this (still single-threaded) process into a new network namespace and brings its lo
 * up. Children inherit it. */
static void
enter_private_netns (void)
{
  struct ifreq ifr;
  int fd;

  if (unshare (CLONE_NEWNET) != 0) {
    netns_error = g_strdup_printf ("unshare(CLONE_NEWNET) failed: %s (needs root or "
        "CAP_SYS_ADMIN)", g_strerror (errno));
    return;
  }
  memset (&ifr, 0, sizeof ifr);
  g_strlcpy (ifr.ifr_name, "lo", sizeof ifr.ifr_name);
  fd = socket (AF_INET, SOCK_DGRAM, 0);
  if (fd < 0 || ioctl (fd, SIOCGIFFLAGS, &ifr) != 0
      || (ifr.ifr_flags |= IFF_UP, ioctl (fd, SIOCSIFFLAGS, &ifr)) != 0)
    netns_error = g_strdup_printf ("cannot bring lo up in the new namespace: %s",
        g_strerror (errno));
  if (fd >= 0)
    close (fd);
}

static void
skip_without_netns (void)
{
  if (netns_error != NULL) {
    print_message ("skipped: %s\n", netns_error);
    skip ();
  }
}

static char *
tool_path (const char *name)
{
  const char *dir = g_getenv ("TAGPOSE_TOOLS_DIR");
  return g_build_filename (dir ? dir : "tools", name, NULL);
}

/* ---- tagpose-fakecam as a child process ---- */

typedef struct {
  GPid pid;              /* 0 when not running */
  int out_fd;
  GString *out;          /* its standard output so far */
} FakeCam;

/* Frames that reach a fakesink. */
typedef struct {
  GMutex lock;
  GCond grabbed;         /* signalled on every frame */
  GPtrArray *frames;     /* GBytes, under @lock */
} Grabbed;

/* What a test leaves to its teardown, so that a failing test stops its camera and pipeline
 * before what they write into is gone. */
typedef struct {
  char *dir;             /* temporary directory */
  FakeCam fc;
  GstElement *pipe;
  Grabbed grab;          /* frames of start_grabbing()'s fakesink */
  GstElement *src;       /* start_grabbing()'s aravissrc, owned */
  ArvCamera *triggered;  /* aravissrc's camera while it waits for a trigger, owned */
  int saved_stderr;      /* >= 0 while stderr goes to a file */
} Fixture;

/* Appends what the camera printed, waiting up to @timeout_ms; FALSE at end of file. */
static gboolean
read_output (FakeCam *fc, int timeout_ms)
{
  struct pollfd pfd = { .fd = fc->out_fd, .events = POLLIN };
  char buf[4096];
  ssize_t n;

  if (poll (&pfd, 1, timeout_ms) <= 0)
    return TRUE;
  n = read (fc->out_fd, buf, sizeof buf);
  if (n <= 0)
    return FALSE;
  g_string_append_len (fc->out, buf, n);
  return TRUE;
}

/* Spawns tagpose-fakecam with @args (NULL-terminated) and waits for its "ready" line. */
static void
fakecam_start (FakeCam *fc, const char *const *args)
{
  GPtrArray *argv = g_ptr_array_new_with_free_func (g_free);
  char **envp = g_environ_unsetenv (g_get_environ (), "ARV_DEBUG");
  GError *error = NULL;
  gint64 deadline = g_get_monotonic_time () + HANG_GUARD_S * G_USEC_PER_SEC;

  g_ptr_array_add (argv, tool_path ("tagpose-fakecam"));
  g_ptr_array_add (argv, g_strdup ("--serial=TEST"));
  for (int i = 0; args[i] != NULL; i++)
    g_ptr_array_add (argv, g_strdup (args[i]));
  g_ptr_array_add (argv, NULL);
  fc->out = g_string_new (NULL);
  assert_true (g_spawn_async_with_pipes (NULL, (char **) argv->pdata, envp,
          G_SPAWN_DO_NOT_REAP_CHILD, NULL, NULL, &fc->pid, NULL, &fc->out_fd, NULL, &error));
  g_assert_no_error (error);
  g_ptr_array_free (argv, TRUE);
  g_strfreev (envp);

  while (strstr (fc->out->str, "ready") == NULL) {
    if (!read_output (fc, 200) || g_get_monotonic_time () > deadline)
      fail_msg ("tagpose-fakecam did not get ready: %s", fc->out->str);
  }
}

/* Stops the camera (SIGTERM) and returns its exit status; its output stays in @fc->out. */
static int
fakecam_terminate (FakeCam *fc)
{
  int status = -1;

  kill (fc->pid, SIGTERM);
  while (read_output (fc, 10000))
    ;
  close (fc->out_fd);
  waitpid (fc->pid, &status, 0);
  g_spawn_close_pid (fc->pid);
  fc->pid = 0;
  print_message ("%s", fc->out->str);
  return status;
}

/* Kills the camera (SIGKILL: no AcquisitionStop, no goodbye) and reaps it. */
static void
fakecam_kill (FakeCam *fc)
{
  int status = -1;

  kill (fc->pid, SIGKILL);
  close (fc->out_fd);
  waitpid (fc->pid, &status, 0);
  g_spawn_close_pid (fc->pid);
  fc->pid = 0;
  assert_true (WIFSIGNALED (status) && WTERMSIG (status) == SIGKILL);
}

/* Stops the camera and checks that it exits cleanly; returns its output (g_free). */
static char *
fakecam_stop (FakeCam *fc)
{
  int status = fakecam_terminate (fc);

  if (!WIFEXITED (status) || WEXITSTATUS (status) != 0)
    fail_msg ("tagpose-fakecam exited with status %d", status);
  return g_string_free (g_steal_pointer (&fc->out), FALSE);
}

/* ---- Pipelines ---- */

typedef struct {
  guint64 stop_frame;    /* send EOS once posesink wrote this frame */
  gint done;
  guint n_rows;
  gint64 first_us, last_us;   /* arrival of the first and the last row */
} RunState;

static void
on_pose (GstElement *sink, const GstStructure *s, gpointer data)
{
  RunState *st = data;
  guint64 frame = 0;

  gst_structure_get_uint64 (s, "frame", &frame);
  st->last_us = g_get_monotonic_time ();
  if (st->n_rows++ == 0)
    st->first_us = st->last_us;
  if (frame >= st->stop_frame)
    g_atomic_int_set (&st->done, 1);
}

/* Runs @pipe until EOS, which it sends once @done turns TRUE; fails on errors, or when hung. */
static void
run_pipeline (GstElement *pipe, gint *done)
{
  GstBus *bus = gst_element_get_bus (pipe);
  gint64 deadline = g_get_monotonic_time () + HANG_GUARD_S * G_USEC_PER_SEC;
  gboolean eos_sent = FALSE;

  assert_int_not_equal (gst_element_set_state (pipe, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
  for (;;) {
    GstMessage *msg = gst_bus_timed_pop_filtered (bus, 100 * GST_MSECOND,
        GST_MESSAGE_EOS | GST_MESSAGE_ERROR);
    if (msg != NULL && GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR) {
      GError *error = NULL;
      gchar *debug = NULL;
      gst_message_parse_error (msg, &error, &debug);
      fail_msg ("pipeline error: %s (%s)", error->message, debug);
    }
    if (msg != NULL) {
      gst_message_unref (msg);
      break;
    }
    if (!eos_sent && g_atomic_int_get (done)) {
      gst_element_send_event (pipe, gst_event_new_eos ());
      eos_sent = TRUE;
    }
    if (g_get_monotonic_time () > deadline)
      fail_msg ("pipeline hung: no EOS in %d s", HANG_GUARD_S);
  }
  gst_object_unref (bus);
}

/* The measuring pipeline on the fake camera (aravissrc "src", posesink "sink"), rows to @csv. */
static GstElement *
measuring_pipeline (const char *caps, const char *src_props, const char *csv)
{
  char *lut = tp_test_data_path ("h811.lut");
  char *camera = tp_test_data_path ("h811-camera.yml");
  char *desc = g_strdup_printf ("aravissrc name=src camera-name=" CAMERA_NAME " %s ! %s "
      "! apriltagdetect quad-decimate=2 nthreads=2 "
      "! pnp tag-lut=\"%s\" camera=\"%s\" solver=sqpnp mode=joint ! madfuse "
      "! posesink name=sink frame-numbers=timestamp location=\"%s\"",
      src_props, caps, lut, camera, csv);
  GError *error = NULL;
  GstElement *pipe = gst_parse_launch (desc, &error);

  g_assert_no_error (error);
  g_free (desc);
  g_free (lut);
  g_free (camera);
  return pipe;
}

static guint64
frames_missing (GstElement *pipe)
{
  GstElement *sink = gst_bin_get_by_name (GST_BIN (pipe), "sink");
  guint64 missing = 0;

  g_object_get (sink, "frames-missing", &missing, NULL);
  gst_object_unref (sink);
  return missing;
}

static void
connect_rows (GstElement *pipe, RunState *st)
{
  GstElement *sink = gst_bin_get_by_name (GST_BIN (pipe), "sink");
  g_signal_connect (sink, "pose", G_CALLBACK (on_pose), st);
  gst_object_unref (sink);
}

static GArray *
load_rows (const char *path)
{
  GError *error = NULL;
  GArray *rows = tp_pose_csv_load (path, &error);
  g_assert_no_error (error);
  return rows;
}

static const TpPoseRow *
find_frame (GArray *rows, guint64 frame)
{
  for (guint i = 0; i < rows->len; i++)
    if (g_array_index (rows, TpPoseRow, i).frame == frame)
      return &g_array_index (rows, TpPoseRow, i);
  return NULL;
}

static double
wrap_deg (double d)
{
  return remainder (d, 360.0);
}

/* Every measured row has its frame in @truth, a pose, and each axis of its error within @max
 * (x y z µm, rx ry rz degrees). */
static void
score_rows (GArray *meas, GArray *truth, const double max[6])
{
  static const char *const names[6] = { "x", "y", "z", "rx", "ry", "rz" };
  double worst[6] = { 0 };

  assert_true (meas->len > 0);
  for (guint i = 0; i < meas->len; i++) {
    const TpPoseRow *m = &g_array_index (meas, TpPoseRow, i);
    const TpPoseRow *t = find_frame (truth, m->frame);
    double mxyz[3], meul[3], txyz[3], teul[3], e[6];

    if (t == NULL)
      fail_msg ("measured frame %" G_GUINT64_FORMAT " is not in the ground truth", m->frame);
    if (!m->valid)
      fail_msg ("frame %" G_GUINT64_FORMAT " has no pose", m->frame);
    tp_pose_to_xyz_euler_deg (&m->pose, mxyz, meul);
    tp_pose_to_xyz_euler_deg (&t->pose, txyz, teul);
    for (int k = 0; k < 3; k++) {
      e[k] = fabs (mxyz[k] - txyz[k]) * 1000.0;
      e[3 + k] = fabs (wrap_deg (meul[k] - teul[k]));
    }
    for (int k = 0; k < 6; k++) {
      worst[k] = MAX (worst[k], e[k]);
      if (!(e[k] <= max[k]))
        fail_msg ("frame %" G_GUINT64_FORMAT ": error x %.4g y %.4g z %.4g um, rx %.4g ry %.4g "
            "rz %.4g deg; %s is over its limit %g", m->frame, e[0], e[1], e[2], e[3], e[4], e[5],
            names[k], max[k]);
    }
  }
  print_message ("%u frames scored; worst |error| x %.4g y %.4g z %.4g um, rx %.4g ry %.4g "
      "rz %.4g deg\n", meas->len, worst[0], worst[1], worst[2], worst[3], worst[4], worst[5]);
}

/* ---- Tests ---- */

static void grabbed_init (Grabbed *g);
static void grabbed_clear (Grabbed *g);

static int
setup (void **state)
{
  Fixture *f = g_new0 (Fixture, 1);

  grabbed_init (&f->grab);
  f->dir = tp_test_tmpdir ();
  f->saved_stderr = -1;
  *state = f;
  return 0;
}

/* Points stderr (where Aravis' debug output goes) at @path. */
static void
redirect_stderr (Fixture *f, const char *path)
{
  int fd;

  fflush (stderr);
  f->saved_stderr = dup (STDERR_FILENO);
  fd = open (path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  assert_true (f->saved_stderr >= 0 && fd >= 0);
  assert_true (dup2 (fd, STDERR_FILENO) >= 0);
  close (fd);
}

static void
restore_stderr (Fixture *f)
{
  if (f->saved_stderr < 0)
    return;
  fflush (stderr);
  dup2 (f->saved_stderr, STDERR_FILENO);
  close (f->saved_stderr);
  f->saved_stderr = -1;
}

static void
stop_pipeline (Fixture *f)
{
  /* aravissrc 0.8.26 has no unlock(): stopping waits until its pending frame wait returns.
   * Free running at 10 fps again (set_frame_rate turns the trigger off), that is at once. */
  if (f->triggered != NULL) {
    arv_camera_set_frame_rate (f->triggered, 10.0, NULL);
    g_clear_object (&f->triggered);
  }
  g_clear_object (&f->src);
  if (f->pipe == NULL)
    return;
  gst_element_set_state (f->pipe, GST_STATE_NULL);
  g_clear_object (&f->pipe);
}

static int
teardown (void **state)
{
  Fixture *f = *state;

  restore_stderr (f);
  stop_pipeline (f);
  grabbed_clear (&f->grab);
  if (f->fc.pid != 0)
    fakecam_terminate (&f->fc);
  if (f->fc.out != NULL)
    g_string_free (f->fc.out, TRUE);
  tp_test_rmtree (f->dir);
  g_free (f->dir);
  g_free (f);
  return 0;
}

/* "--truth=DIR/truth.csv" and the path. */
static char *
truth_option (Fixture *f, char **path)
{
  *path = g_build_filename (f->dir, "truth.csv", NULL);
  return g_strconcat ("--truth=", *path, NULL);
}

/* The figure: the full 2448×2048 frames through GigE, scored against the camera's
 * ground truth with MAX_ERR_NOISY; no frame lost; the camera clock at the frame rate
 * the caps asked for (AcquisitionFrameRate). */
static void
test_pipeline_accuracy (void **state)
{
  enum { N_FRAMES = 6 };
  Fixture *f = *state;
  char *truth, *truth_arg = truth_option (f, &truth);
  char *csv = g_build_filename (f->dir, "poses.csv", NULL);
  /* All frames rendered before the camera answers: aravissrc gives up after 2 s without a
   * frame, and a sanitizer build renders a 5 MP frame in seconds. */
  const char *args[] = { truth_arg, "--pose=" BASE_POSE, "--staircase=x,0.005,2,1",
    "--noise=2", "--render-ahead=8", NULL };
  RunState st = { .stop_frame = N_FRAMES - 1 };
  GArray *meas, *truth_rows;

  skip_without_netns ();
  fakecam_start (&f->fc, args);
  f->pipe = measuring_pipeline (
      "video/x-raw,format=GRAY8,width=2448,height=2048,framerate=5/2", "", csv);
  connect_rows (f->pipe, &st);
  run_pipeline (f->pipe, &st.done);
  assert_int_equal (frames_missing (f->pipe), 0);
  stop_pipeline (f);
  g_free (fakecam_stop (&f->fc));

  meas = load_rows (csv);
  truth_rows = load_rows (truth);
  assert_true (meas->len >= N_FRAMES);
  for (guint i = 0; i < meas->len; i++) {
    const TpPoseRow *m = &g_array_index (meas, TpPoseRow, i);
    const TpPoseRow *t = find_frame (truth_rows, m->frame);
    /* Frames 0, 1, 2, ... in order, 0.4 s apart on the camera clock and in the truth. */
    assert_int_equal (m->frame, i);
    assert_non_null (t);
    assert_int_equal (t->pts_ns, (gint64) i * 400000000);
    assert_int_equal (m->pts_ns - g_array_index (meas, TpPoseRow, 0).pts_ns, t->pts_ns);
  }
  /* The frames asked for; those after them (how many arrive before the pipeline stops varies)
   * are not scored, so that the worst error is the same on every run. */
  g_array_set_size (meas, N_FRAMES);
  score_rows (meas, truth_rows, MAX_ERR_NOISY);
  print_message ("end to end at 2448x2048: %u frames in %.2f s = %.2f fps (camera asked for "
      "2.5 fps, every frame rendered with its own noise)\n", st.n_rows,
      (st.last_us - st.first_us) / 1e6, (st.n_rows - 1) / ((st.last_us - st.first_us) / 1e6));

  g_array_unref (meas);
  g_array_unref (truth_rows);
  g_free (truth_arg);
  g_free (csv);
  g_free (truth);
}

/* Aravis' account of a stream, from its debug output (stream:2, stream-thread:3): block ids
 * of the frames it completed, and of those it gave up (timeout, missing packets) or never
 * saw; its finalize statistics. */
typedef struct {
  GHashTable *completed, *failed;
  guint64 n_failures, n_completed, n_missing_frames;
} AravisAccount;

static gboolean
scan_after (const char *line, const char *prefix, const char *format, guint64 *a, guint64 *b)
{
  const char *p = strstr (line, prefix);
  return p != NULL && sscanf (p + strlen (prefix), format, a, b) >= 1;
}

static void
parse_aravis_log (const char *log, AravisAccount *acc)
{
  char **lines = g_strsplit (log, "\n", -1);

  acc->completed = g_hash_table_new (g_direct_hash, g_direct_equal);
  acc->failed = g_hash_table_new (g_direct_hash, g_direct_equal);
  for (char **l = lines; *l != NULL; l++) {
    guint64 id, n;
    if (scan_after (*l, "Completed frame ", "%" G_GUINT64_FORMAT, &id, NULL))
      g_hash_table_add (acc->completed, GSIZE_TO_POINTER (id));
    else if (scan_after (*l, "Timeout for frame ", "%" G_GUINT64_FORMAT, &id, NULL)
        || scan_after (*l, "Incomplete frame ", "%" G_GUINT64_FORMAT, &id, NULL))
      g_hash_table_add (acc->failed, GSIZE_TO_POINTER (id));
    else if (scan_after (*l, "Missed ", "%" G_GUINT64_FORMAT " frame(s) before %"
            G_GUINT64_FORMAT, &n, &id))
      for (guint64 k = 1; k <= n; k++)
        g_hash_table_add (acc->failed, GSIZE_TO_POINTER (id - k));
    else if (!scan_after (*l, "n_failures ", " = %" G_GUINT64_FORMAT, &acc->n_failures, NULL)
        && !scan_after (*l, "n_completed_buffers ", " = %" G_GUINT64_FORMAT,
            &acc->n_completed, NULL))
      scan_after (*l, "n_missing_frames ", " = %" G_GUINT64_FORMAT, &acc->n_missing_frames,
          NULL);
  }
  g_strfreev (lines);
}

/* 1 % of the GVSP packets lost: the pipeline runs on; the frames Aravis completed are exactly
 * posesink's rows, and posesink's count of missing frames is exactly the frames Aravis failed
 * in between. Jumbo packets (65000 bytes, 80 per frame) let about half the frames through. */
static void
test_packet_loss (void **state)
{
  enum { N_FRAMES = 30 };
  Fixture *f = *state;
  char *truth, *truth_arg = truth_option (f, &truth);
  char *csv = g_build_filename (f->dir, "poses.csv", NULL);
  char *log_path = g_build_filename (f->dir, "aravis.log", NULL);
  const char *args[] = { truth_arg, "--pose=" BASE_POSE, "--staircase=y,0.01,3,2",
    "--lost-packet-ratio=0.01", "--render-ahead=7", NULL };
  RunState st = { .stop_frame = N_FRAMES - 1 };
  AravisAccount acc = { 0 };
  GArray *meas, *truth_rows;
  guint64 missing, last, n_failed = 0;
  char *log = NULL;

  skip_without_netns ();
  fakecam_start (&f->fc, args);
  f->pipe = measuring_pipeline ("video/x-raw,format=GRAY8,framerate=5/1", "packet-size=65000",
      csv);
  connect_rows (f->pipe, &st);
  redirect_stderr (f, log_path);
  run_pipeline (f->pipe, &st.done);
  missing = frames_missing (f->pipe);
  stop_pipeline (f);   /* the stream prints its statistics when it goes */
  restore_stderr (f);
  g_free (fakecam_stop (&f->fc));

  assert_true (g_file_get_contents (log_path, &log, NULL, NULL));
  parse_aravis_log (log, &acc);
  meas = load_rows (csv);
  truth_rows = load_rows (truth);
  assert_int_equal (g_array_index (meas, TpPoseRow, 0).frame, 0);
  last = g_array_index (meas, TpPoseRow, meas->len - 1).frame;
  assert_true (last >= N_FRAMES - 1);

  /* Frame i is GigE block id i + 1. Up to the last row, every frame the camera sent was
   * either completed by Aravis and written by posesink, or failed in Aravis and counted
   * missing by posesink. */
  for (guint64 frame = 0; frame <= last; frame++) {
    gboolean completed = g_hash_table_contains (acc.completed, GSIZE_TO_POINTER (frame + 1));
    gboolean failed = g_hash_table_contains (acc.failed, GSIZE_TO_POINTER (frame + 1));
    gboolean written = find_frame (meas, frame) != NULL;
    assert_non_null (find_frame (truth_rows, frame));
    if (completed == failed || completed != written)
      fail_msg ("frame %" G_GUINT64_FORMAT ": Aravis completed %d, failed %d; posesink row %d",
          frame, completed, failed, written);
    n_failed += failed;
  }
  assert_int_equal (meas->len + missing, last + 1);
  assert_int_equal (missing, n_failed);
  assert_true (missing > 0);
  /* Aravis' totals also count the frames after the last row, until the stream stopped. */
  assert_true (acc.n_failures + acc.n_missing_frames >= missing);
  assert_true (acc.n_completed >= meas->len);
  print_message ("1%% packet loss: %u rows and %" G_GUINT64_FORMAT " frames missing up to "
      "frame %" G_GUINT64_FORMAT "; Aravis: %" G_GUINT64_FORMAT " frames failed in that "
      "range; its totals: n_completed_buffers %" G_GUINT64_FORMAT ", n_failures %"
      G_GUINT64_FORMAT ", n_missing_frames %" G_GUINT64_FORMAT "\n", meas->len, missing, last,
      n_failed, acc.n_completed, acc.n_failures, acc.n_missing_frames);
  score_rows (meas, truth_rows, MAX_ERR_CLEAN);

  g_hash_table_destroy (acc.completed);
  g_hash_table_destroy (acc.failed);
  g_array_unref (meas);
  g_array_unref (truth_rows);
  g_free (log);
  g_free (truth_arg);
  g_free (log_path);
  g_free (csv);
  g_free (truth);
}

/* What test_camera_killed counts, from the streaming thread. */
typedef struct {
  guint kill_after;      /* rows */
  GPid camera;
  gint n_arrived;        /* buffers out of aravissrc */
  gint n_rows;           /* rows posesink wrote (its pose signal) */
  gint n_rows_at_kill;
} KillState;

static GstPadProbeReturn
count_arrived (GstPad *pad, GstPadProbeInfo *info, gpointer data)
{
  KillState *ks = data;
  g_atomic_int_inc (&ks->n_arrived);
  return GST_PAD_PROBE_OK;
}

/* SIGKILLs the camera once @kill_after rows are written: the event, not a clock. */
static void
on_pose_kill (GstElement *sink, const GstStructure *s, gpointer data)
{
  KillState *ks = data;
  gint n = g_atomic_int_add (&ks->n_rows, 1) + 1;

  if (n == (gint) ks->kill_after) {
    g_atomic_int_set (&ks->n_rows_at_kill, n);
    kill (ks->camera, SIGKILL);
  }
}

/* The camera process killed mid-stream: the pipeline ends by itself (no hang) with an error
 * from aravissrc, which stops streaming when no frame comes within its frame timeout (2 s),
 * and the pose file holds one whole row for every frame that came out of aravissrc, each a
 * frame the camera sent. aravissrc 0.8.26 gives no message of its own: the error is
 * GstBaseSrc's "Internal data stream error" (STREAM FAILED, "streaming stopped, reason error"),
 * posted by the aravissrc element, and EOS follows it down to posesink, which writes out its
 * rows. */
static void
test_camera_killed (void **state)
{
  enum { KILL_AFTER = 4 };
  Fixture *f = *state;
  char *truth, *truth_arg = truth_option (f, &truth);
  char *csv = g_build_filename (f->dir, "poses.csv", NULL);
  const char *args[] = { truth_arg, "--pose=" BASE_POSE, NULL };
  /* Static: the callbacks may still run in the teardown after a failed assertion. */
  static KillState ks;
  gint64 deadline = g_get_monotonic_time () + HANG_GUARD_S * G_USEC_PER_SEC;
  GstElement *src, *sink;
  GstPad *src_pad;
  GstBus *bus;
  GstMessage *msg = NULL;
  GError *error = NULL;
  gchar *debug = NULL, *text = NULL, **lines;
  const GstStructure *details = NULL;
  gint flow = 0;
  GArray *meas, *truth_rows;
  guint n_lines = 0;

  skip_without_netns ();
  fakecam_start (&f->fc, args);
  ks = (KillState) { .kill_after = KILL_AFTER, .camera = f->fc.pid };
  f->pipe = measuring_pipeline ("video/x-raw,format=GRAY8,framerate=5/1", "packet-size=65000",
      csv);
  /* Looked up before playing: aravissrc holds its object lock while it waits for a frame. */
  src = gst_bin_get_by_name (GST_BIN (f->pipe), "src");
  sink = gst_bin_get_by_name (GST_BIN (f->pipe), "sink");
  src_pad = gst_element_get_static_pad (src, "src");
  gst_pad_add_probe (src_pad, GST_PAD_PROBE_TYPE_BUFFER, count_arrived, &ks, NULL);
  g_signal_connect (sink, "pose", G_CALLBACK (on_pose_kill), &ks);
  gst_object_unref (src_pad);
  gst_object_unref (sink);

  bus = gst_element_get_bus (f->pipe);
  assert_int_not_equal (gst_element_set_state (f->pipe, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
  while (msg == NULL) {
    msg = gst_bus_timed_pop_filtered (bus, 100 * GST_MSECOND,
        GST_MESSAGE_EOS | GST_MESSAGE_ERROR);
    if (msg == NULL && g_get_monotonic_time () > deadline)
      fail_msg ("pipeline hung: no error or EOS %d s after the camera was killed at row %d",
          HANG_GUARD_S, g_atomic_int_get (&ks.n_rows_at_kill));
  }
  gst_object_unref (bus);
  if (GST_MESSAGE_TYPE (msg) != GST_MESSAGE_ERROR)
    fail_msg ("the pipeline ended with %s, not an error, after the camera was killed",
        GST_MESSAGE_TYPE_NAME (msg));
  assert_int_equal (g_atomic_int_get (&ks.n_rows_at_kill), KILL_AFTER);
  gst_message_parse_error (msg, &error, &debug);
  gst_message_parse_error_details (msg, &details);
  print_message ("camera killed at row %d; error from %s: %s (%s)\n", KILL_AFTER,
      GST_OBJECT_NAME (GST_MESSAGE_SRC (msg)), error->message, debug);
  assert_ptr_equal (GST_MESSAGE_SRC (msg), src);
  assert_true (g_error_matches (error, GST_STREAM_ERROR, GST_STREAM_ERROR_FAILED));
  assert_non_null (strstr (debug, "streaming stopped"));
  assert_true (details != NULL && gst_structure_get_int (details, "flow-return", &flow));
  assert_int_equal (flow, GST_FLOW_ERROR);
  gst_message_unref (msg);
  g_clear_error (&error);
  g_free (debug);
  gst_object_unref (src);
  /* aravissrc's stop() writes AcquisitionStop to the dead camera and waits out its retries. */
  stop_pipeline (f);
  fakecam_kill (&f->fc);

  /* One whole row per frame that came out of aravissrc, each a frame the camera sent, in
   * order. */
  assert_true (g_file_get_contents (csv, &text, NULL, NULL));
  assert_true (text[0] != '\0' && g_str_has_suffix (text, "\n"));
  lines = g_strsplit (text, "\n", -1);
  n_lines = g_strv_length (lines) - 1;   /* the empty string after the last newline */
  g_strfreev (lines);
  g_free (text);
  meas = load_rows (csv);
  truth_rows = load_rows (truth);
  print_message ("%d frames out of aravissrc, %u rows, %u frames sent by the camera\n",
      g_atomic_int_get (&ks.n_arrived), meas->len, truth_rows->len);
  assert_true (meas->len >= KILL_AFTER);
  assert_int_equal (meas->len, g_atomic_int_get (&ks.n_arrived));
  assert_int_equal (meas->len, g_atomic_int_get (&ks.n_rows));
  assert_int_equal (n_lines, meas->len + 1);   /* and the header */
  /* Whole rows with a pose (the accuracy is test_packet_loss's). */
  for (guint i = 0; i < meas->len; i++) {
    const TpPoseRow *m = &g_array_index (meas, TpPoseRow, i);
    assert_non_null (find_frame (truth_rows, m->frame));
    assert_true (m->valid && m->tags_used > 0);
    if (i > 0)
      assert_true (m->frame > g_array_index (meas, TpPoseRow, i - 1).frame);
  }

  g_array_unref (meas);
  g_array_unref (truth_rows);
  g_free (truth_arg);
  g_free (csv);
  g_free (truth);
}

static void
on_handoff (GstElement *sink, GstBuffer *buffer, GstPad *pad, gpointer data)
{
  Grabbed *g = data;
  GstMapInfo map;

  if (!gst_buffer_map (buffer, &map, GST_MAP_READ))
    return;
  g_mutex_lock (&g->lock);
  g_ptr_array_add (g->frames, g_bytes_new (map.data, map.size));
  g_cond_broadcast (&g->grabbed);
  g_mutex_unlock (&g->lock);
  gst_buffer_unmap (buffer, &map);
}

static guint
n_grabbed (Grabbed *g)
{
  guint n;
  g_mutex_lock (&g->lock);
  n = g->frames->len;
  g_mutex_unlock (&g->lock);
  return n;
}

/* Waits for the @n-th frame; FALSE only when none came within the hang guard. */
static gboolean
wait_frames (Grabbed *g, guint n)
{
  gint64 deadline = g_get_monotonic_time () + HANG_GUARD_S * G_USEC_PER_SEC;
  gboolean arrived;

  g_mutex_lock (&g->lock);
  while (g->frames->len < n && g_cond_wait_until (&g->grabbed, &g->lock, deadline))
    ;
  arrived = g->frames->len >= n;
  g_mutex_unlock (&g->lock);
  return arrived;
}

/* aravissrc (name "src") with @src_props and @caps into a fakesink whose frames land in
 * @f->grab; playing. */
static void
start_grabbing (Fixture *f, const char *src_props, const char *caps)
{
  char *desc = g_strdup_printf ("aravissrc name=src camera-name=" CAMERA_NAME " %s ! %s "
      "! fakesink name=grab signal-handoffs=true sync=false", src_props, caps);
  GError *error = NULL;
  GstElement *sink;

  f->pipe = gst_parse_launch (desc, &error);
  g_assert_no_error (error);
  g_free (desc);
  sink = gst_bin_get_by_name (GST_BIN (f->pipe), "grab");
  g_signal_connect (sink, "handoff", G_CALLBACK (on_handoff), &f->grab);
  gst_object_unref (sink);
  /* Found before it plays: aravissrc holds its object lock while it waits for a frame, and
   * gst_bin_get_by_name() takes each child's lock to read its name. */
  f->src = gst_bin_get_by_name (GST_BIN (f->pipe), "src");
  assert_int_not_equal (gst_element_set_state (f->pipe, GST_STATE_PLAYING),
      GST_STATE_CHANGE_FAILURE);
}

static void
grabbed_init (Grabbed *g)
{
  g_mutex_init (&g->lock);
  g_cond_init (&g->grabbed);
  g->frames = g_ptr_array_new_with_free_func ((GDestroyNotify) g_bytes_unref);
}

static void
grabbed_clear (Grabbed *g)
{
  g_ptr_array_unref (g->frames);
  g_cond_clear (&g->grabbed);
  g_mutex_clear (&g->lock);
}

/* Width, Height, OffsetX, OffsetY, ExposureTime, Gain and Gamma as aravissrc sets them: the
 * frame is tp_render's image of the region, with brightness ExposureTime / 10000 µs ·
 * 10^(Gain / 20) and the encoding exponent Gamma. */
static void
test_region_exposure_gain (void **state)
{
  enum { W = 640, H = 480, OX = 1000, OY = 700 };
  Fixture *f = *state;
  const char *args[] = { "--pose=" BASE_POSE, NULL };
  GError *error = NULL;
  char *lut_path = tp_test_data_path ("h811.lut");
  char *cam_path = tp_test_data_path ("h811-camera.yml");
  double pose_params[TP_N_AXES];
  TpRenderParams params;
  TpCamera cam;
  TpLut *lut;
  TpPose pose;
  Grabbed *g = &f->grab;
  guint8 *expected;
  const guint8 *got;
  gsize size;

  skip_without_netns ();
  fakecam_start (&f->fc, args);
  start_grabbing (f, "offset-x=1000 offset-y=700 exposure=5000 gain=3 features=Gamma=0.45",
      "video/x-raw,format=GRAY8,width=640,height=480");
  assert_true (wait_frames (g, 2));
  stop_pipeline (f);
  g_free (fakecam_stop (&f->fc));
  got = g_bytes_get_data (g_ptr_array_index (g->frames, 1), &size);
  assert_int_equal (size, W * H);

  lut = tp_lut_load (lut_path, &error);
  g_assert_no_error (error);
  assert_true (tp_camera_load (cam_path, &cam, &error));
  assert_true (tp_pose_params_parse (BASE_POSE, lut->unit_in_mm, pose_params, &error));
  tp_pose_from_xyz_euler_deg (pose_params[0], pose_params[1], pose_params[2], pose_params[3],
      pose_params[4], pose_params[5], &pose);
  cam.width = W;
  cam.height = H;
  cam.K[2] -= OX;
  cam.K[5] -= OY;
  tp_render_params_init (&params);
  params.exposure = 5000 / 10000.0 * pow (10.0, 300 / 2000.0);
  params.gamma = 0.45;
  expected = g_malloc (W * H);
  assert_true (tp_render (lut, &cam, &pose, &params, expected, W, &error));
  assert_memory_equal (got, expected, W * H);

  g_free (expected);
  tp_lut_free (lut);
  g_free (lut_path);
  g_free (cam_path);
}

/* A 32-bit register of the camera, read over GVCP. */
static guint32
camera_register (ArvCamera *camera, guint64 address)
{
  GError *error = NULL;
  guint32 value = 0;

  arv_device_read_register (arv_camera_get_device (camera), address, &value, &error);
  g_assert_no_error (error);
  return value;
}

#define REG_TRIGGER_SOFTWARE 0x30c   /* 1 from TriggerSoftware until the camera takes it */
#define REG_FRAMES_SENT 0x400        /* TagposeFramesSent: frames sent this acquisition */

/* A software-triggered camera: one frame per TriggerSoftware, none in between, each sent
 * because of its trigger. All of it is what the camera reports, so no step waits on a clock
 * and a slow machine can delay the test but not fail it: its count of the frames sent equals
 * the triggers given (after those it sent free running) when each frame arrives and before the
 * next trigger, and its TriggerSoftware register is back at 0 when the frame arrives (the
 * camera clears it when it takes the trigger, just before it sends; free running, it never
 * does).
 *
 * aravissrc 0.8.26 holds its object lock while it waits for a frame, and the state change to
 * PLAYING posts aravissrc's state-changed message, which takes that lock: a camera that waits
 * for a trigger from the start would hold set_state() until aravissrc gives up. So the camera
 * starts free running at 10 fps (AcquisitionFrameRate in the features, applied after the
 * caps) and is switched to its trigger once frames flow. framerate=1/60 in the caps sets
 * aravissrc's frame timeout to three periods (3 min). */
static void
test_software_trigger (void **state)
{
  Fixture *f = *state;
  const char *args[] = { "--pose=" BASE_POSE, NULL };
  GError *error = NULL;
  ArvCamera *camera;
  Grabbed *g = &f->grab;
  guint free_running;
  char *out;

  skip_without_netns ();
  fakecam_start (&f->fc, args);
  start_grabbing (f, "features=\"AcquisitionFrameRate=10\"",
      "video/x-raw,format=GRAY8,width=256,height=256,framerate=1/60");
  g_object_get (f->src, "camera", &f->triggered, NULL);
  camera = f->triggered;
  assert_non_null (camera);
  if (!wait_frames (g, 1))
    fail_msg ("no free-running frame in %d s", HANG_GUARD_S);

  /* From here the camera sends only on a trigger; the frames it sent before all arrive. */
  arv_device_set_features_from_string (arv_camera_get_device (camera),
      "TriggerMode=On TriggerSource=Software", &error);
  g_assert_no_error (error);
  free_running = camera_register (camera, REG_FRAMES_SENT);
  if (!wait_frames (g, free_running))
    fail_msg ("%u free-running frames sent, %u arrived", free_running, n_grabbed (g));

  for (guint n = 1; n <= 3; n++) {
    assert_int_equal (camera_register (camera, REG_FRAMES_SENT), free_running + n - 1);
    assert_int_equal (n_grabbed (g), free_running + n - 1);
    arv_camera_software_trigger (camera, &error);
    g_assert_no_error (error);
    if (!wait_frames (g, free_running + n))
      fail_msg ("no frame in %d s after trigger %u", HANG_GUARD_S, n);
    assert_int_equal (camera_register (camera, REG_TRIGGER_SOFTWARE), 0);
    assert_int_equal (camera_register (camera, REG_FRAMES_SENT), free_running + n);
  }
  stop_pipeline (f);
  out = fakecam_stop (&f->fc);
  assert_non_null (strstr (out, "frames sent"));
  g_free (out);
}

/* Runs tagpose-fakecam with @args to completion; returns its exit status, stderr in *@err. */
static int
run_fakecam (const char *const *args, char **err)
{
  GPtrArray *argv = g_ptr_array_new_with_free_func (g_free);
  GError *error = NULL;
  int status = -1;

  g_ptr_array_add (argv, tool_path ("tagpose-fakecam"));
  for (int i = 0; args[i] != NULL; i++)
    g_ptr_array_add (argv, g_strdup (args[i]));
  g_ptr_array_add (argv, NULL);
  assert_true (g_spawn_sync (NULL, (char **) argv->pdata, NULL, G_SPAWN_DEFAULT, NULL, NULL,
          NULL, err, &status, &error));
  g_assert_no_error (error);
  g_ptr_array_free (argv, TRUE);
  return WIFEXITED (status) ? WEXITSTATUS (status) : -1;
}

/* Bad options exit 2 naming the option, before any network is touched. */
static void
test_bad_options (void **state)
{
  const char *const not_loopback[] = { "--interface=192.168.1.10", NULL };
  const char *const ratio[] = { "--lost-packet-ratio=1.5", NULL };
  const char *const rate[] = { "--frame-rate=0", NULL };
  const char *const stair[] = { "--staircase=w,1,2,3", NULL };
  const char *const both[] = { "--staircase=x,1,2,3", "--sine=x,1,10", NULL };
  const char *const lut[] = { "--lut=/nonexistent/array.lut", NULL };
  const struct {
    const char *const *args;
    const char *option;
  } cases[] = {
    { not_loopback, "--interface" }, { ratio, "--lost-packet-ratio" },
    { rate, "--frame-rate" }, { stair, "--staircase" }, { both, "--sine" }, { lut, "--lut" },
  };

  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    char *err = NULL;
    assert_int_equal (run_fakecam (cases[i].args, &err), 2);
    if (strstr (err, cases[i].option) == NULL)
      fail_msg ("'%s' does not name %s", err, cases[i].option);
    g_free (err);
  }
}

/* With another interface up, the camera refuses to start: a veth pair inside the test's own
 * namespace (it leads nowhere) stands for a network. */
static void
test_refuses_other_interfaces (void **state)
{
  const char *const args[] = { NULL };
  char *err = NULL;
  int status = -1;

  skip_without_netns ();
  if (!g_spawn_command_line_sync ("ip link add tpveth0 type veth peer name tpveth1", NULL,
          &err, &status, NULL) || !g_spawn_check_wait_status (status, NULL)
      || !g_spawn_command_line_sync ("ip link set tpveth0 up", NULL, NULL, &status, NULL)
      || !g_spawn_check_wait_status (status, NULL)) {
    print_message ("skipped: cannot make a veth pair: %s\n", err ? err : "");
    g_free (err);
    skip ();
  }
  g_clear_pointer (&err, g_free);
  status = run_fakecam (args, &err);
  /* Gone before any assertion, so that the other tests' cameras start. */
  assert_true (g_spawn_command_line_sync ("ip link del tpveth0", NULL, NULL, NULL, NULL));
  assert_int_equal (status, 1);
  if (strstr (err, "tpveth0 is up") == NULL)
    fail_msg ("'%s' does not name tpveth0", err);
  g_free (err);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_bad_options),
    cmocka_unit_test (test_refuses_other_interfaces),
    cmocka_unit_test_setup_teardown (test_pipeline_accuracy, setup, teardown),
    cmocka_unit_test_setup_teardown (test_packet_loss, setup, teardown),
    cmocka_unit_test_setup_teardown (test_camera_killed, setup, teardown),
    cmocka_unit_test_setup_teardown (test_region_exposure_gain, setup, teardown),
    cmocka_unit_test_setup_teardown (test_software_trigger, setup, teardown),
  };
  int failed;

  /* Before any thread exists: a namespace belongs to the thread that makes it. */
  enter_private_netns ();
  /* Aravis' per-frame account and its stream statistics, for test_packet_loss. */
  arv_debug_enable ("stream:2,stream-thread:3");
  gst_init (NULL, NULL);
  failed = cmocka_run_group_tests (tests, NULL, NULL);
  if (failed == 0 && netns_error != NULL) {
    printf ("SKIP: %s: the camera tests need a private network namespace\n", netns_error);
    return 77;
  }
  return failed;
}
