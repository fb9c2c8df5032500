/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-bench — speed, stage times, latency and memory of tagpose's detection and poses.
 *
 * Renders two sequences through the camera (default: the paper's 5 MP camera and H-811 array):
 * "static", random poses about home (every frame a new pose: nothing to track), and "moving",
 * one period of a sine along x (tagpose-render --sine) whose fastest frame-to-frame motion is
 * --speed mm. On each, for full detection at every --qd (tracking off), for auto decimation
 * (tracking off), for apriltagdetect's defaults (auto decimation and tracking) and for the
 * former defaults (QD 2, one thread, no tracking) it measures
 *   - the library alone (tp_detector_detect, tp_pnp, tp_fuse on the frames in memory): frames
 *     per second, CPU ms per frame (all threads, getrusage), the time per stage (libapriltag's
 *     search, the per-tag edge fits and id checks, the pose solve, the fusion) and the poses'
 *     error against the rendered truth;
 *   - the GStreamer pipeline appsrc ! apriltagdetect ! pnp ! madfuse ! posesink on the same
 *     frames (buffers wrap them: no decode, no copy), in steady state (first buffer at the sink
 *     to the last): frames per second, CPU ms per frame, and the latency from a buffer's
 *     arrival at apriltagdetect to its pose at posesink (median, largest);
 * and bare libapriltag (apriltag_detector_detect) at QD 2 beside them. Then a soak: the
 * defaults' pipeline on the moving sequence, cycled for --soak-frames frames, with the
 * process's RSS at the start, after the first frame and at the end.
 * Run it through `meson devenv` (or `meson test --benchmark`) so the uninstalled plugin is found.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <gst/gst.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>

#include "tagpose-tool.h"

static int n_static = 10, n_moving = 40, nthreads = 0, soak_frames = 10000;
static double speed_mm = 0.1;
static char *lut_path = NULL, *camera_path = NULL;
static char *qd_list = NULL;
static char *solver = NULL, *mode = NULL;
static int seed = 1;
static double min_seconds = 2.0;

static GOptionEntry entries[] = {
  { "frames", 'n', 0, G_OPTION_ARG_INT, &n_static, "Frames of the static sequence (random poses), >= 2 (default 10)", "N" },
  { "moving-frames", 0, 0, G_OPTION_ARG_INT, &n_moving, "Frames of the moving sequence (one sine period along x), >= 2 (default 40)", "N" },
  { "speed", 0, 0, G_OPTION_ARG_DOUBLE, &speed_mm, "Fastest motion of the moving sequence, mm per frame, > 0 (default 0.1: the paper's 10 mm/s at 100 fps)", "MM" },
  { "lut", 0, 0, G_OPTION_ARG_FILENAME, &lut_path, "Tag LUT (default $TAGPOSE_DATA_DIR/h811.lut, else "
    TP_TOOL_DATA_DIR "/h811.lut)", "FILE" },
  { "camera", 0, 0, G_OPTION_ARG_FILENAME, &camera_path, "Camera file (default "
    "$TAGPOSE_DATA_DIR/h811-camera.yml, else " TP_TOOL_DATA_DIR "/h811-camera.yml)", "FILE" },
  { "qd", 0, 0, G_OPTION_ARG_STRING, &qd_list, "Quad-decimate values of full detection, each 1.5 or a whole number (default 1,2,4,8,16)", "LIST" },
  { "nt", 0, 0, G_OPTION_ARG_INT, &nthreads, "nthreads of every configuration but the former defaults, 0 = one per core (default 0)", "N" },
  { "soak-frames", 0, 0, G_OPTION_ARG_INT, &soak_frames, "Frames of the soak (RSS), 0 = none (default 10000)", "N" },
  { "solver", 0, 0, G_OPTION_ARG_STRING, &solver, "pnp solver (default sqpnp)", "NAME" },
  { "mode", 0, 0, G_OPTION_ARG_STRING, &mode, "pnp mode: joint or per-tag (default joint)", "MODE" },
  { "seed", 0, 0, G_OPTION_ARG_INT, &seed, "Pose and noise seed (default 1)", "N" },
  { "min-seconds", 0, 0, G_OPTION_ARG_DOUBLE, &min_seconds, "Each configuration runs whole passes over a sequence for at least this long, the pipeline as many; >= 0 (default 2)", "S" },
  { NULL }
};

/* Parses the --qd list: each 1.5 or a whole number 1..256. FALSE with a message naming it. */
static GArray *
parse_qd_list (const char *s)
{
  GArray *a = g_array_new (FALSE, FALSE, sizeof (double));
  char **parts = g_strsplit (s, ",", -1);

  for (char **p = parts; *p; p++) {
    char *end;
    double v = g_ascii_strtod (*p, &end);
    if (end == *p || *end != '\0' || !(v == 1.5 || (v >= 1 && v <= 256 && v == floor (v)))) {
      g_printerr ("tagpose-bench: --qd: '%s' is not 1.5 or a whole number 1..256\n", *p);
      exit (2);
    }
    g_array_append_val (a, v);
  }
  g_strfreev (parts);
  return a;
}

static double
now_s (void)
{
  return g_get_monotonic_time () / 1e6;
}

/* CPU time of the process, all threads, s. */
static double
cpu_s (void)
{
  struct rusage ru;

  getrusage (RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec / 1e6 + ru.ru_stime.tv_sec
      + ru.ru_stime.tv_usec / 1e6;
}

/* The process's resident set, MB (VmRSS), or NaN. */
static double
rss_mb (void)
{
  char *text = NULL, *line;
  double mb = NAN;

  if (!g_file_get_contents ("/proc/self/status", &text, NULL, NULL))
    return NAN;
  line = strstr (text, "VmRSS:");
  if (line != NULL)
    mb = g_ascii_strtod (line + 6, NULL) / 1024.0;
  g_free (text);
  return mb;
}

/* A rendered sequence: frames and the poses they show. */
typedef struct {
  const char *name;
  int n;
  guint8 **frames;
  TpPose *truth;
} Sequence;

/* One configuration of the detector. */
typedef struct {
  char name[32];
  double qd;
  int nt;
  gboolean tracking;
} Config;

/* What one configuration measured. NaN: not measured. */
typedef struct {
  int passes;               /* over the sequence, by the library loop (the pipeline the same) */
  double tags_per_frame;
  double lib_fps, lib_cpu_ms, detect_ms, fit_ms, solve_ms, fuse_ms, err_xy_um, err_z_um;
  double tracked_share;     /* frames the library loop measured by tracking alone */
  double pipe_fps, pipe_cpu_ms, latency_ms, latency_max_ms;
} Result;

static void
result_init (Result *r)
{
  r->tags_per_frame = r->lib_fps = r->lib_cpu_ms = r->detect_ms = r->fit_ms = r->solve_ms
      = r->fuse_ms = r->err_xy_um = r->err_z_um = r->tracked_share = r->pipe_fps
      = r->pipe_cpu_ms = r->latency_ms = r->latency_max_ms = NAN;
}

/* Bare libapriltag at @qd on @seq, on @nt threads (0: one, as the detector's search: libapriltag
 * 3.3's parallel union-find races, AprilRobotics/apriltag#387, and crashed runs here). */
static void
bench_apriltag (const Sequence *seq, const TpCamera *cam, double qd, int nt, Result *r)
{
  apriltag_family_t *tf = tag36h11_create ();
  apriltag_detector_t *td = apriltag_detector_create ();
  int n_tags = 0;
  double t0, c0, dt;

  apriltag_detector_add_family_bits (td, tf, 2);
  td->quad_decimate = qd;
  td->nthreads = nt > 0 ? nt : 1;
  t0 = now_s ();
  c0 = cpu_s ();
  for (int i = 0; i < seq->n; i++) {
    image_u8_t im = { .width = cam->width, .height = cam->height, .stride = cam->width,
      .buf = seq->frames[i] };
    zarray_t *dets = apriltag_detector_detect (td, &im);
    n_tags += zarray_size (dets);
    apriltag_detections_destroy (dets);
  }
  dt = now_s () - t0;
  r->lib_cpu_ms = 1e3 * (cpu_s () - c0) / seq->n;
  apriltag_detector_destroy (td);
  tag36h11_destroy (tf);
  r->tags_per_frame = (double) n_tags / seq->n;
  r->lib_fps = seq->n / dt;
  r->detect_ms = 1e3 * dt / seq->n;
}

/* The library alone: detection, the pose (joint, or per tag then fused), its error, over whole
 * passes of @seq until min_seconds have gone by (at least one). The speed is the steady state's:
 * the first frame (the detector's threads made, a search from scratch) is timed apart, as the
 * pipeline's is. FALSE when the detector cannot be made. */
static gboolean
bench_library (const Sequence *seq, const TpCamera *cam, const TpLut *lut, TpSolver solve_with,
    gboolean joint, const Config *cfg, Result *r)
{
  TpDetectorParams p;
  TpDetector *det;
  GArray *dets = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpTagPose *tag_poses = NULL;
  guint tag_poses_size = 0;
  TpJointParams jp;
  TpFusionParams fp;
  GError *error = NULL;
  double search = 0, fit = 0, solve = 0, fuse = 0, t_all, c_all, sq_xy = 0, sq_z = 0;
  int n_tags = 0, n_posed = 0, n_tracked = 0;

  tp_detector_params_init (&p);
  p.quad_decimate = cfg->qd;
  p.nthreads = cfg->nt;
  p.tracking = cfg->tracking;
  p.camera = cam;
  det = tp_detector_new (&p, &error);
  if (det == NULL) {
    g_printerr ("tagpose-bench: %s\n", error->message);
    g_error_free (error);
    g_array_unref (dets);
    return FALSE;
  }
  tp_joint_params_init (&jp);
  tp_fusion_params_init (&fp);
  fp.cx = cam->K[2];
  fp.cy = cam->K[5];

  double t_start = now_s ();
  int n_frames = 0;
  t_all = c_all = NAN;
  for (int i = 0; i < seq->n || i % seq->n != 0 || now_s () - t_start < min_seconds; i++) {
    TpDetectorStats st;
    TpPose pose;
    gboolean posed = FALSE;
    double t1, t2;
    const int f = i % seq->n;

    if (i == 1) {
      /* The steady state from here; the first frame's figures are dropped. */
      t_all = now_s ();
      c_all = cpu_s ();
      search = fit = solve = fuse = sq_xy = sq_z = 0.0;
      n_tags = n_posed = n_tracked = 0;
    }
    n_frames = i;
    if (!tp_detector_detect (det, seq->frames[f], cam->width, cam->height, cam->width, dets,
            NULL, &error)) {
      g_printerr ("tagpose-bench: %s\n", error->message);
      g_clear_error (&error);
      continue;
    }
    tp_detector_get_stats (det, &st);
    search += st.search_s;
    fit += st.fit_s;
    n_tags += dets->len;
    n_tracked += !st.searched;
    t1 = now_s ();
    if (joint) {
      TpJointPose out;
      posed = tp_pnp_solve_joint (solve_with, cam, lut, &jp, (const TpDetection *) dets->data,
          (int) dets->len, &out, NULL, NULL);
      pose = out.array_in_camera;
      t2 = now_s ();
    } else {
      TpFusedPose fused;
      int n = 0;
      if (tag_poses_size < dets->len) {
        tag_poses_size = dets->len;
        tag_poses = g_renew (TpTagPose, tag_poses, tag_poses_size);
      }
      for (guint k = 0; k < dets->len; k++) {
        const TpDetection *d = &g_array_index (dets, TpDetection, k);
        const TpLutTag *tag = tp_lut_find (lut, d->id);
        if (tag != NULL && tp_pnp_solve_tag (solve_with, cam, tag,
                (const double (*)[2]) d->corners, &tag_poses[n], NULL)) {
          tag_poses[n].center_px[0] = d->center[0];
          tag_poses[n].center_px[1] = d->center[1];
          n++;
        }
      }
      t2 = now_s ();
      tp_fuse (&fp, tag_poses, n, &fused, NULL);
      posed = fused.valid;
      pose = fused.array_in_camera;
    }
    solve += t2 - t1;
    fuse += now_s () - t2;
    if (posed) {
      const double *t = pose.t, *w = seq->truth[f].t;
      n_posed++;
      sq_xy += (t[0] - w[0]) * (t[0] - w[0]) + (t[1] - w[1]) * (t[1] - w[1]);
      sq_z += (t[2] - w[2]) * (t[2] - w[2]);
    }
  }
  /* n_frames: the frames after the first */
  r->passes = (n_frames + 1) / seq->n;
  t_all = now_s () - t_all;
  r->lib_cpu_ms = 1e3 * (cpu_s () - c_all) / n_frames;
  r->lib_fps = n_frames / t_all;
  r->tags_per_frame = (double) n_tags / n_frames;
  r->tracked_share = (double) n_tracked / n_frames;
  r->detect_ms = 1e3 * search / n_frames;
  r->fit_ms = 1e3 * fit / n_frames;
  r->solve_ms = 1e3 * solve / n_frames;
  r->fuse_ms = 1e3 * fuse / n_frames;
  /* LUT units are mm: µm. Per axis RMS (x and y pooled). */
  r->err_xy_um = n_posed > 0 ? 1e3 * sqrt (sq_xy / (2.0 * n_posed)) : NAN;
  r->err_z_um = n_posed > 0 ? 1e3 * sqrt (sq_z / n_posed) : NAN;
  if (n_posed < n_frames)
    g_printerr ("tagpose-bench: %s, %s: %d of %d frames without a pose\n", seq->name,
        cfg->name, n_frames - n_posed, n_frames);
  g_free (tag_poses);
  g_array_unref (dets);
  tp_detector_free (det);
  return TRUE;
}

/* ---- The pipeline ---- */

/* What the pads' probes record (the streaming thread writes, the main thread reads after
 * EOS). Frames are numbered by their PTS. */
typedef struct {
  int n_frames;             /* frames pushed */
  double *in_s;             /* per frame: arrival at apriltagdetect, s */
  double *latency_s;        /* per frame: from there to posesink, s */
  int n_out;                /* frames at posesink */
  double first_s, last_s;   /* their first and last arrival, s */
  double first_cpu, last_cpu;
  double rss_first_mb, rss_last_mb;
} Probes;

static int
frame_of (GstBuffer *buf)
{
  return (int) gst_util_uint64_scale_round (GST_BUFFER_PTS (buf), 30, GST_SECOND);
}

static GstPadProbeReturn
in_probe (GstPad *pad, GstPadProbeInfo *info, gpointer user_data)
{
  Probes *p = user_data;
  int f = frame_of (GST_PAD_PROBE_INFO_BUFFER (info));

  if (f >= 0 && f < p->n_frames)
    p->in_s[f] = now_s ();
  return GST_PAD_PROBE_OK;
}

static GstPadProbeReturn
out_probe (GstPad *pad, GstPadProbeInfo *info, gpointer user_data)
{
  Probes *p = user_data;
  int f = frame_of (GST_PAD_PROBE_INFO_BUFFER (info));
  double t = now_s ();

  if (f >= 0 && f < p->n_frames)
    p->latency_s[f] = t - p->in_s[f];
  p->last_s = t;
  p->last_cpu = cpu_s ();
  if (p->n_out++ == 0) {
    p->first_s = p->last_s;
    p->first_cpu = p->last_cpu;
    p->rss_first_mb = rss_mb ();
  }
  if (p->n_out == p->n_frames)
    p->rss_last_mb = rss_mb ();
  return GST_PAD_PROBE_OK;
}

static int
compare_doubles (gconstpointer a, gconstpointer b)
{
  double x = *(const double *) a, y = *(const double *) b;
  return (x > y) - (x < y);
}

/* The pipeline over @n_frames frames of @seq (cycled), in steady state, into @r (and the RSS
 * after the first and the last frame into @rss, may be NULL). FALSE on error. */
static gboolean
bench_pipeline (const Sequence *seq, int n_frames, const TpCamera *cam, const Config *cfg,
    const char *lut, const char *camfile, Result *r, double rss[2])
{
  GError *error = NULL;
  gsize size = (gsize) cam->width * cam->height;
  /* At most a few frames queued in appsrc: the soak's memory is the elements'. */
  char *desc = g_strdup_printf ("appsrc name=src format=time is-live=false block=true "
      "max-bytes=%" G_GSIZE_FORMAT " "
      "caps=video/x-raw,format=GRAY8,width=%d,height=%d,framerate=30/1 "
      "! apriltagdetect name=detect quad-decimate=%g nthreads=%d tracking=%s "
      "! pnp tag-lut=\"%s\" camera=\"%s\" solver=%s mode=%s ! madfuse "
      "! posesink name=sink location=/dev/null",
      3 * size, cam->width, cam->height, cfg->qd, cfg->nt, cfg->tracking ? "true" : "false",
      lut, camfile, solver, mode);
  GstElement *pipe = gst_parse_launch (desc, &error);
  Probes probes = { 0 };
  GstMessage *error_msg = NULL;
  gboolean ok = TRUE;

  g_free (desc);
  /* A missing element gives a partial pipeline *and* an error. */
  if (pipe == NULL || error != NULL) {
    g_printerr ("tagpose-bench: %s (is the tagpose plugin on GST_PLUGIN_PATH? meson devenv)\n",
        error->message);
    g_clear_error (&error);
    g_clear_object (&pipe);
    return FALSE;
  }
  probes.n_frames = n_frames;
  probes.in_s = g_new0 (double, n_frames);
  probes.latency_s = g_new0 (double, n_frames);
  probes.rss_first_mb = probes.rss_last_mb = NAN;
  {
    GstElement *detect = gst_bin_get_by_name (GST_BIN (pipe), "detect");
    GstElement *sink = gst_bin_get_by_name (GST_BIN (pipe), "sink");
    GstPad *in = gst_element_get_static_pad (detect, "sink");
    GstPad *out = gst_element_get_static_pad (sink, "sink");
    gst_pad_add_probe (in, GST_PAD_PROBE_TYPE_BUFFER, in_probe, &probes, NULL);
    gst_pad_add_probe (out, GST_PAD_PROBE_TYPE_BUFFER, out_probe, &probes, NULL);
    gst_object_unref (in);
    gst_object_unref (out);
    gst_object_unref (detect);
    gst_object_unref (sink);
  }

  gst_element_set_state (pipe, GST_STATE_PLAYING);
  {
    GstElement *src = gst_bin_get_by_name (GST_BIN (pipe), "src");
    GstBus *bus = gst_element_get_bus (pipe);
    GstFlowReturn ret = GST_FLOW_OK;
    for (int i = 0; i < n_frames && ret == GST_FLOW_OK; i++) {
      /* An error stops the stream: a blocked push would wait for ever. */
      if (error_msg == NULL)
        error_msg = gst_bus_pop_filtered (bus, GST_MESSAGE_ERROR);
      if (error_msg != NULL)
        break;
      guint8 *data = seq->frames[i % seq->n];
      GstBuffer *buf = gst_buffer_new_wrapped_full (GST_MEMORY_FLAG_READONLY, data, size, 0,
          size, NULL, NULL);
      GST_BUFFER_PTS (buf) = gst_util_uint64_scale (i, GST_SECOND, 30);
      GST_BUFFER_DURATION (buf) = gst_util_uint64_scale (1, GST_SECOND, 30);
      g_signal_emit_by_name (src, "push-buffer", buf, &ret);
      gst_buffer_unref (buf);
    }
    g_signal_emit_by_name (src, "end-of-stream", &ret);
    gst_object_unref (bus);
    gst_object_unref (src);
  }
  {
    GstBus *bus = gst_element_get_bus (pipe);
    GstMessage *msg = error_msg != NULL ? error_msg : gst_bus_timed_pop_filtered (bus,
        GST_CLOCK_TIME_NONE, GST_MESSAGE_EOS | GST_MESSAGE_ERROR);
    if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR) {
      gst_message_parse_error (msg, &error, NULL);
      g_printerr ("tagpose-bench: pipeline error: %s\n", error->message);
      g_clear_error (&error);
      ok = FALSE;
    }
    gst_message_unref (msg);
    gst_object_unref (bus);
  }
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (pipe);

  if (ok && probes.n_out == n_frames && n_frames > 1) {
    r->pipe_fps = (n_frames - 1) / (probes.last_s - probes.first_s);
    r->pipe_cpu_ms = 1e3 * (probes.last_cpu - probes.first_cpu) / (n_frames - 1);
    /* The first frame's latency includes the elements' start (the decode table). */
    qsort (probes.latency_s + 1, n_frames - 1, sizeof (double), compare_doubles);
    r->latency_ms = 1e3 * probes.latency_s[1 + (n_frames - 1) / 2];
    r->latency_max_ms = 1e3 * probes.latency_s[n_frames - 1];
  } else
    ok = FALSE;
  if (rss != NULL) {
    rss[0] = probes.rss_first_mb;
    rss[1] = probes.rss_last_mb;
  }
  g_free (probes.in_s);
  g_free (probes.latency_s);
  return ok;
}

/* ---- Output ---- */

static void
print_cell (double v, const char *format)
{
  if (isnan (v))
    g_print (" %9s", "-");
  else
    g_print (format, v);
}

static void
print_header (void)
{
  g_print ("%-8s %-12s %6s %8s %8s %7s %9s %9s %9s %9s %9s %9s %9s %9s %9s %9s\n", "sequence",
      "config", "tags", "tracked", "lib_fps", "lib_cpu", "detect_ms", "fit_ms", "solve_ms",
      "fuse_ms", "err_xy_um", "err_z_um", "pipe_fps", "pipe_cpu", "lat_ms", "lat_max");
}

static void
print_row (const Sequence *seq, const char *config, const Result *r)
{
  g_print ("%-8s %-12s %6.1f", seq->name, config, r->tags_per_frame);
  if (isnan (r->tracked_share))
    g_print (" %8s", "-");
  else
    g_print (" %7.0f%%", 100.0 * r->tracked_share);
  g_print (" %8.1f %7.1f", r->lib_fps, r->lib_cpu_ms);
  print_cell (r->detect_ms, " %9.2f");
  print_cell (r->fit_ms, " %9.2f");
  print_cell (r->solve_ms, " %9.3f");
  print_cell (r->fuse_ms, " %9.3f");
  print_cell (r->err_xy_um, " %9.4f");
  print_cell (r->err_z_um, " %9.4f");
  print_cell (r->pipe_fps, " %9.1f");
  print_cell (r->pipe_cpu_ms, " %9.1f");
  print_cell (r->latency_ms, " %9.2f");
  print_cell (r->latency_max_ms, " %9.2f");
  g_print ("\n");
}

/* Renders @seq's @n poses of @traj (frame i's noise: seed + i). */
static gboolean
render_sequence (Sequence *seq, const char *name, const TpTrajectory *traj, const TpLut *lut,
    const TpCamera *cam, int base_seed)
{
  TpRenderParams rp;
  GError *error = NULL;

  tp_render_params_init (&rp);
  rp.noise_sigma = 2.0;
  seq->name = name;
  seq->n = (int) tp_trajectory_get_length (traj);
  seq->frames = g_new (guint8 *, seq->n);
  seq->truth = g_new (TpPose, seq->n);
  for (int i = 0; i < seq->n; i++) {
    seq->truth[i] = *tp_trajectory_pose_at (traj, i);
    seq->frames[i] = g_malloc ((gsize) cam->width * cam->height);
    rp.seed = base_seed + i;
    if (!tp_render (lut, cam, &seq->truth[i], &rp, seq->frames[i], cam->width, &error)) {
      g_printerr ("tagpose-bench: %s\n", error->message);
      g_error_free (error);
      return FALSE;
    }
  }
  return TRUE;
}

static void
sequence_free (Sequence *seq)
{
  for (int i = 0; i < seq->n; i++)
    g_free (seq->frames[i]);
  g_free (seq->frames);
  g_free (seq->truth);
}

int
main (int argc, char **argv)
{
  GError *error = NULL;
  GOptionContext *ctx = g_option_context_new ("");
  g_option_context_set_summary (ctx, "Speed, stage times, latency and memory of apriltagdetect "
      "! pnp ! madfuse ! posesink and of the library, beside bare libapriltag.");
  g_option_context_add_main_entries (ctx, entries, NULL);
  g_option_context_add_group (ctx, gst_init_get_option_group ());
  if (!g_option_context_parse (ctx, &argc, &argv, &error)) {
    g_printerr ("tagpose-bench: %s\n", error->message);
    g_error_free (error);
    g_option_context_free (ctx);
    return 2;
  }
  g_option_context_free (ctx);
  if (n_static < 2 || n_moving < 2) {
    g_printerr ("tagpose-bench: --frames and --moving-frames must be >= 2\n");
    return 2;
  }
  if (!(speed_mm > 0.0 && isfinite (speed_mm))) {
    g_printerr ("tagpose-bench: --speed must be a finite number > 0 (mm per frame)\n");
    return 2;
  }
  if (nthreads < 0 || nthreads > TP_DETECT_MAX_THREADS) {
    g_printerr ("tagpose-bench: --nt must be 0..%d\n", TP_DETECT_MAX_THREADS);
    return 2;
  }
  if (!(min_seconds >= 0.0 && min_seconds <= 3600.0)) {
    g_printerr ("tagpose-bench: --min-seconds must be 0 .. 3600\n");
    return 2;
  }
  if (soak_frames < 0 || soak_frames == 1) {
    g_printerr ("tagpose-bench: --soak-frames must be 0 or >= 2\n");
    return 2;
  }
  if (lut_path == NULL)
    lut_path = tp_tool_data_file ("h811.lut");
  if (camera_path == NULL)
    camera_path = tp_tool_data_file ("h811-camera.yml");
  if (solver == NULL)
    solver = g_strdup ("sqpnp");
  if (mode == NULL)
    mode = g_strdup ("joint");
  TpSolver solve_with;
  if (!tp_solver_from_name (solver, &solve_with)) {
    g_printerr ("tagpose-bench: --solver: unknown solver '%s'\n", solver);
    return 2;
  }
  if (strcmp (mode, "joint") != 0 && strcmp (mode, "per-tag") != 0) {
    g_printerr ("tagpose-bench: --mode: '%s' is not joint or per-tag\n", mode);
    return 2;
  }
  const gboolean joint = strcmp (mode, "joint") == 0;
  GArray *qds = parse_qd_list (qd_list ? qd_list : "1,2,4,8,16");

  double rss_start = rss_mb ();
  TpCamera cam;
  TpLut *lut = tp_lut_load (lut_path, &error);
  if (lut == NULL || !tp_camera_load (camera_path, &cam, &error)) {
    g_printerr ("tagpose-bench: %s\n", error->message);
    g_error_free (error);
    tp_lut_free (lut);
    g_array_unref (qds);
    return 2;
  }

  /* The paper's home, scaled to this camera's field of view (73.173 mm for the paper's). */
  const double home_z = TP_H811_HOME_DISTANCE_MM * (cam.K[0] / cam.width)
      / (TP_H811_FX_PX / TP_H811_RES_X);
  const double base[TP_N_AXES] = { 0, 0, home_z, 0, 0, 0 };
  const double half[TP_N_AXES] = { 5, 5, 2, 5, 5, 20 };
  /* A sine of amplitude A over P frames moves at most 2πA/P per frame. */
  const double amplitude = speed_mm * n_moving / (2.0 * G_PI);
  TpTrajectory *random = tp_trajectory_new_random (base, half, n_static, seed, &error);
  TpTrajectory *sine = random != NULL
      ? tp_trajectory_new_sine (base, TP_AXIS_X, amplitude, n_moving, &error) : NULL;
  if (sine == NULL) {
    g_printerr ("tagpose-bench: %s\n", error->message);
    g_error_free (error);
    tp_trajectory_free (random);
    tp_lut_free (lut);
    g_array_unref (qds);
    return 2;
  }
  Sequence seqs[2];
  g_print ("rendering %d static and %d moving frames %dx%d ...\n", n_static, n_moving,
      cam.width, cam.height);
  if (!render_sequence (&seqs[0], "static", random, lut, &cam, seed)
      || !render_sequence (&seqs[1], "moving", sine, lut, &cam, seed + n_static))
    return 2;
  tp_trajectory_free (random);
  tp_trajectory_free (sine);

  {
    double load[3] = { NAN, NAN, NAN };
    if (getloadavg (load, 3) < 0)
      load[0] = load[1] = load[2] = NAN;
    g_print ("static: random poses about home (x, y +-5 mm, z +-2 mm, rx, ry +-5 deg, rz +-20 deg); "
        "moving: a sine along x, %.3f mm amplitude, %d frames, at most %.3f mm/frame; "
        "noise 2 DN\n", amplitude, n_moving, speed_mm);
    g_print ("pnp solver=%s mode=%s; nthreads %d (%u cores); load average %.2f %.2f %.2f\n",
        solver, mode, nthreads, g_get_num_processors (), load[0], load[1], load[2]);
    g_print ("library and pipeline: steady state (the first frame left out) over whole passes "
        "of each sequence for at least %g s (the moving one is a sine period: its passes "
        "join up); bare libapriltag: one pass\n", min_seconds);
  }

  /* The configurations: full detection at each QD, auto, the defaults, the former defaults. */
  GArray *configs = g_array_new (FALSE, FALSE, sizeof (Config));
  for (guint a = 0; a < qds->len; a++) {
    Config c = { "", g_array_index (qds, double, a), nthreads, FALSE };
    g_snprintf (c.name, sizeof c.name, "qd%g", c.qd);
    g_array_append_val (configs, c);
  }
  {
    Config c_auto = { "auto", 0, nthreads, FALSE };
    Config c_def = { "defaults", 0, nthreads, TRUE };
    Config c_old = { "qd2-nt1", 2, 1, FALSE };
    g_array_append_val (configs, c_auto);
    g_array_append_val (configs, c_def);
    g_array_append_val (configs, c_old);
  }

  int status = 0;
  print_header ();
  for (int s = 0; s < 2; s++) {
    Result r;
    result_init (&r);
    bench_apriltag (&seqs[s], &cam, 2, nthreads, &r);
    print_row (&seqs[s], "apriltag-qd2", &r);
    for (guint c = 0; c < configs->len; c++) {
      const Config *cfg = &g_array_index (configs, Config, c);
      result_init (&r);
      if (!bench_library (&seqs[s], &cam, lut, solve_with, joint, cfg, &r)
          || !bench_pipeline (&seqs[s], r.passes * seqs[s].n, &cam, cfg, lut_path,
              camera_path, &r, NULL))
        status = 1;
      print_row (&seqs[s], cfg->name, &r);
    }
  }

  if (soak_frames > 0) {
    const Config def = { "defaults", 0, nthreads, TRUE };
    double rss[2] = { NAN, NAN };
    Result r;
    result_init (&r);
    if (!bench_pipeline (&seqs[1], soak_frames, &cam, &def, lut_path, camera_path, &r, rss))
      status = 1;
    g_print ("soak: defaults, moving sequence cycled, %d frames: %.1f fps, %.1f CPU ms/frame, "
        "latency %.2f ms (largest %.2f); RSS %.1f MB at the start, %.1f MB after the first "
        "frame, %.1f MB after %d frames\n", soak_frames, r.pipe_fps, r.pipe_cpu_ms,
        r.latency_ms, r.latency_max_ms, rss_start, rss[0], rss[1], soak_frames);
  }

  for (int s = 0; s < 2; s++)
    sequence_free (&seqs[s]);
  g_array_unref (configs);
  g_array_unref (qds);
  tp_lut_free (lut);
  return status;
}
