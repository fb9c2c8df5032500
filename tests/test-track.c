/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-track.c — tracking from frame to frame (TpDetectorParams.tracking): the same corners and
 * poses as a full detection on a moving sequence, recovery after a jump and after frames
 * without tags, a tag entering the view found within redetect_interval frames, and the paper's
 * 0.1 mm per frame tracked. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include <tagpose/tagpose.h>
#include <tagpose/tp-h811.h>
#include "tp-test-util.h"
#include <tagpose/tagpose-sim.h>

/* A scene: an array seen by a camera, rendered at poses given as x y z (mm) rx ry rz (deg). */
typedef struct {
  TpLut *lut;
  TpCamera cam;
  TpRenderParams rp;
  guint8 *img;
} Scene;

/* The small scene: a 2×2 grid of 10 mm tag36h11 tags (4 mm gaps) at 100 mm through f = 600 px,
 * 320×240 px: tags ~60 px, modules 7.5 px. Noise 1 DN, blur 0.8 px, gamma 0.5 (as many UVC
 * cameras deliver). */
static void
scene_small (Scene *s, int cols)
{
  GError *error = NULL;

  s->lut = tp_lut_new_grid ("tag36h11", "mm", cols == 1 ? 1 : 2, cols, 10, 4, 3, &error);
  g_assert_no_error (error);
  tp_camera_init_pinhole (&s->cam, 320, 240, 600, 600, 159.5, 119.5);
  tp_render_params_init (&s->rp);
  s->rp.noise_sigma = 1.0;
  s->rp.gamma = 0.5;
  s->img = g_malloc ((gsize) s->cam.width * s->cam.height);
}

/* The paper's geometry (h811.lut, its camera's fx at the home distance) in a @w × @h window
 * of the sensor's middle: the 2.4 mm tags are ~450 px, 56 px modules. Noise 2 DN, exposure
 * 1.3 (the white ring clips). */
static void
scene_paper (Scene *s, int w, int h)
{
  char *path = tp_test_data_path ("h811.lut");
  GError *error = NULL;

  s->lut = tp_lut_load (path, &error);
  g_assert_no_error (error);
  g_free (path);
  tp_camera_init_pinhole (&s->cam, w, h, TP_H811_FX_PX, TP_H811_FX_PX, (w - 1) / 2.0,
      (h - 1) / 2.0);
  tp_render_params_init (&s->rp);
  s->rp.noise_sigma = 2.0;
  s->rp.exposure = 1.3;
  s->img = g_malloc ((gsize) w * h);
}

static void
scene_free (Scene *s)
{
  tp_lut_free (s->lut);
  g_free (s->img);
}

/* Renders @s at @pose (frame @seed's noise) into s->img. */
static void
scene_render (Scene *s, const TpLut *lut, const TpPose *pose, guint64 seed)
{
  GError *error = NULL;

  s->rp.seed = seed;
  assert_true (tp_render (lut != NULL ? lut : s->lut, &s->cam, pose, &s->rp, s->img,
          s->cam.width, &error));
  g_assert_no_error (error);
}

/* A detector with the defaults but @tracking and @redetect_interval, and the lens model
 * @camera (may be NULL, borrowed). */
static TpDetector *
new_detector_with (gboolean tracking, int redetect_interval, const TpCamera *camera)
{
  TpDetectorParams p;
  GError *error = NULL;
  TpDetector *det;

  tp_detector_params_init (&p);
  p.tracking = tracking;
  p.redetect_interval = redetect_interval;
  p.camera = camera;
  det = tp_detector_new (&p, &error);
  g_assert_no_error (error);
  return det;
}

static TpDetector *
new_detector (gboolean tracking, int redetect_interval)
{
  return new_detector_with (tracking, redetect_interval, NULL);
}

static void
detect (TpDetector *det, const Scene *s, GArray *out)
{
  GError *error = NULL;

  assert_true (tp_detector_detect (det, s->img, s->cam.width, s->cam.height, s->cam.width, out,
          NULL, &error));
  g_assert_no_error (error);
}

/* The detection of tag @id in @dets, or NULL. */
static const TpDetection *
find_tag (const GArray *dets, int id)
{
  for (guint i = 0; i < dets->len; i++)
    if (g_array_index (dets, TpDetection, i).id == id)
      return &g_array_index (dets, TpDetection, i);
  return NULL;
}

/* Every tag of @tracked is in @full and no other; the largest corner difference, px. Checks
 * that each tag of @tracked was measured as @want_tracked says. */
static double
corner_difference (const GArray *tracked, const GArray *full, gboolean want_tracked)
{
  double worst = 0.0;

  assert_int_equal (tracked->len, full->len);
  for (guint i = 0; i < tracked->len; i++) {
    const TpDetection *a = &g_array_index (tracked, TpDetection, i);
    const TpDetection *b = find_tag (full, a->id);
    assert_non_null (b);
    assert_int_equal (a->tracked, want_tracked);
    assert_false (b->tracked);
    assert_true (a->refined && b->refined);
    for (int c = 0; c < 4; c++)
      for (int k = 0; k < 2; k++)
        worst = MAX (worst, fabs (a->corners[c][k] - b->corners[c][k]));
  }
  return worst;
}

/* The joint SQPnP pose of @dets in @s. */
static void
joint_pose (const Scene *s, const GArray *dets, TpPose *pose)
{
  TpJointParams jp;
  TpJointPose out;
  GError *error = NULL;

  tp_joint_params_init (&jp);
  assert_true (tp_pnp_solve_joint (TP_SOLVER_SQPNP, &s->cam, s->lut, &jp,
          (const TpDetection *) dets->data, (int) dets->len, &out, NULL, &error));
  g_assert_no_error (error);
  *pose = out.array_in_camera;
}

/* Translation (µm) and rotation (degrees) between two poses. */
static void
pose_difference (const TpPose *a, const TpPose *b, double *dt_um, double *dr_deg)
{
  double trace = 0.0;

  *dt_um = 1000.0 * sqrt ((a->t[0] - b->t[0]) * (a->t[0] - b->t[0])
      + (a->t[1] - b->t[1]) * (a->t[1] - b->t[1]) + (a->t[2] - b->t[2]) * (a->t[2] - b->t[2]));
  /* trace (Aᵀ B) = 1 + 2 cos θ */
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      trace += a->R[3 * j + i] * b->R[3 * j + i];
  *dr_deg = acos (CLAMP ((trace - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / G_PI;
}

/* ---- The same measurement ---------------------------------------------------------------- */

/* Tracked corners are the full detection's: the same edge fit, seeded by the prediction instead
 * of libapriltag's quad (snapped to the edges), run until converged (no corner moves, or would
 * move on the next pass, by 1e-5 px). Measured 2026-12 over a 12-frame sequence moving
 * 0.25 mm/frame and 0.4°/frame (noise 1 DN, gamma 0.5): corners within 1.2e-5 px, joint poses
 * within 3.7e-3 µm and 1.4e-5°, and the corners' RMS error against the truth the same to 3e-5
 * (0.0118 px). (Before the fit's stop on the next pass's move and the edge search on
 * libapriltag's unrefined quad: 4.8e-3 px, 0.17 µm, one tag's fit going to another nearby
 * fixed point where an edge sample sat at the rejection limit.) */
#define TRACK_SAME_CORNER_PX 3.6e-5
#define TRACK_SAME_POSE_UM 0.011
#define TRACK_SAME_POSE_DEG 4.2e-5
#define TRACK_SAME_RMS_RATIO 1.0001
#define N_MOVING 12

/* The sequence through @lens (TRUE: k1 = −0.3 and decentring, the edges bowed; the detectors
 * get the lens model), with the limits @corner_px, @pose_um, @pose_deg and @rms_ratio. */
static void
same_as_detection (gboolean lens, double corner_px, double pose_um, double pose_deg,
    double rms_ratio)
{
  Scene s;
  TpDetector *tracker, *full;
  GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  GArray *b = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  double worst_px = 0.0, worst_um = 0.0, worst_deg = 0.0;
  int n_tracked_frames = 0;
  CornerStats err_tracked = { 0 }, err_full = { 0 };

  scene_small (&s, 2);
  if (lens) {
    const double k[5] = { -0.3, 0.1, 0.0015, -0.001, 0.0 };
    memcpy (s.cam.dist, k, sizeof k);
    s.cam.n_dist = 5;
  }
  tracker = new_detector_with (TRUE, TP_DETECT_DEFAULT_REDETECT_INTERVAL, lens ? &s.cam : NULL);
  full = new_detector_with (FALSE, TP_DETECT_DEFAULT_REDETECT_INTERVAL, lens ? &s.cam : NULL);
  for (int f = 0; f < N_MOVING; f++) {
    TpPose pose, pa, pb;
    TpDetectorStats st;
    double dt, dr;
    tp_pose_from_xyz_euler_deg (-1.5 + 0.25 * f, 0.8 - 0.1 * f, 100 + 0.2 * f, 3 + 0.4 * f, -4,
        7 - 0.4 * f, &pose);
    scene_render (&s, NULL, &pose, f + 1);
    detect (tracker, &s, a);
    tp_detector_get_stats (tracker, &st);
    detect (full, &s, b);
    assert_int_equal (b->len, 4);
    /* The first frame is searched; the others, up to the next due search, tracked. */
    assert_int_equal (st.searched, f % TP_DETECT_DEFAULT_REDETECT_INTERVAL == 0);
    assert_int_equal (st.n_tracked, st.searched ? 0 : 4);
    n_tracked_frames += !st.searched;
    worst_px = MAX (worst_px, corner_difference (a, b, !st.searched));
    for (guint i = 0; i < a->len; i++) {
      const TpDetection *da = &g_array_index (a, TpDetection, i), *db = find_tag (b, da->id);
      double truth[4][2];
      tp_camera_project (&s.cam, &pose, tp_lut_find (s.lut, da->id)->corners[0], 4, truth[0]);
      tp_test_corner_stats_add (&err_tracked, da->corners, (const double (*)[2]) truth);
      tp_test_corner_stats_add (&err_full, db->corners, (const double (*)[2]) truth);
    }
    joint_pose (&s, a, &pa);
    joint_pose (&s, b, &pb);
    pose_difference (&pa, &pb, &dt, &dr);
    worst_um = MAX (worst_um, dt);
    worst_deg = MAX (worst_deg, dr);
  }
  print_message ("%s: %d of %d frames tracked; tracked against detected: corners %.2g px, "
      "poses %.2g um %.2g deg\n", lens ? "through a lens" : "pinhole", n_tracked_frames,
      N_MOVING, worst_px, worst_um, worst_deg);
  tp_test_corner_stats_print ("tracking, against the truth", &err_tracked);
  tp_test_corner_stats_print ("full detection, against the truth", &err_full);
  print_message ("RMS error tracked / detected %.5f\n", tp_test_corner_stats_rms (&err_tracked)
      / tp_test_corner_stats_rms (&err_full));
  assert_int_equal (n_tracked_frames, N_MOVING - 2);
  /* The same accuracy. */
  assert_true (tp_test_corner_stats_rms (&err_tracked)
      <= rms_ratio * tp_test_corner_stats_rms (&err_full));
  assert_true (worst_px <= corner_px);
  assert_true (worst_um <= pose_um);
  assert_true (worst_deg <= pose_deg);

  /* tracking off: every frame searched, nothing tracked. */
  {
    TpDetectorStats st;
    tp_detector_get_stats (full, &st);
    assert_true (st.searched);
    assert_int_equal (st.n_tracked, 0);
  }
  tp_detector_free (tracker);
  tp_detector_free (full);
  g_array_unref (a);
  g_array_unref (b);
  scene_free (&s);
}

static void
test_same_as_detection (void **state)
{
  same_as_detection (FALSE, TRACK_SAME_CORNER_PX, TRACK_SAME_POSE_UM, TRACK_SAME_POSE_DEG,
      TRACK_SAME_RMS_RATIO);
}

/* Through a lens the prediction, the edge search and the id check work in undistorted pixels.
 * Measured 2026-12: corners within 2.0e-5 px, poses 2.1e-3 µm and 1.3e-5°, the RMS error against
 * the truth the same to 1e-5 (0.0118 px). */
#define LENS_SAME_CORNER_PX 6e-5
#define LENS_SAME_POSE_UM 6e-3
#define LENS_SAME_POSE_DEG 3.9e-5
#define LENS_SAME_RMS_RATIO 1.0001

static void
test_same_through_lens (void **state)
{
  same_as_detection (TRUE, LENS_SAME_CORNER_PX, LENS_SAME_POSE_UM, LENS_SAME_POSE_DEG,
      LENS_SAME_RMS_RATIO);
}

/* ---- The paper's motion, a jump, frames without tags -------------------------------------- */

/* At the paper's geometry in a 1224 × 1024 window (a quarter of the sensor): tag 40 moving
 * 0.1 mm per frame in x (19 px) and 0.05 mm in y is tracked on every frame (redetect_interval
 * 0: no search while it is held) with the full detection's corners. Then a 3 mm jump: the
 * frame is searched and gives the full detection's tags; two frames without tags (a covered
 * lens); the tags are found again on the first frame that shows them. */
#define PAPER_W 1224
#define PAPER_H 1024
/* Measured 2026-12: 7e-5 px between tracked and detected corners, 0.6 % of their noise (each fit
 * stops when its next pass would move less than 1e-5 px; where the samples sit moves with the
 * quad, so the fits seeded apart settle this far apart). */
#define PAPER_SAME_CORNER_PX 2.1e-4

static void
test_paper_motion_jump_and_gap (void **state)
{
  Scene s;
  TpDetector *tracker = new_detector (TRUE, 0);
  TpDetector *full = new_detector (FALSE, 0);
  GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  GArray *b = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpLut *empty;
  TpDetectorStats st;
  TpPose pose;
  double worst_px = 0.0, jump_px;
  const double home = TP_H811_HOME_DISTANCE_MM;
  GError *error = NULL;
  int f;

  scene_paper (&s, PAPER_W, PAPER_H);
  /* Tag 40, the middle one, starts 0.4 mm left of the window's middle: only it is whole. */
  for (f = 0; f < 8; f++) {
    tp_pose_from_xyz_euler_deg (-0.4 + 0.1 * f, -0.2 + 0.05 * f, home, 0.5, -0.5, 1.0, &pose);
    scene_render (&s, NULL, &pose, f + 1);
    detect (tracker, &s, a);
    tp_detector_get_stats (tracker, &st);
    detect (full, &s, b);
    assert_int_equal (b->len, 1);
    assert_int_equal (g_array_index (b, TpDetection, 0).id, 40);
    assert_int_equal (st.searched, f == 0);
    worst_px = MAX (worst_px, corner_difference (a, b, f > 0));
  }
  print_message ("paper geometry, 0.1 mm/frame: every frame after the first tracked, corners "
      "within %.2g px of the full detection's\n", worst_px);
  assert_true (worst_px <= PAPER_SAME_CORNER_PX);

  /* A 3 mm jump in x (560 px, 10 modules): the track is lost, the frame searched, the tag
   * found where it is. */
  tp_pose_from_xyz_euler_deg (-0.4 + 0.1 * (f - 1) - 3.0, 0.15, home, 0.5, -0.5, 1.0, &pose);
  scene_render (&s, NULL, &pose, 100);
  detect (tracker, &s, a);
  tp_detector_get_stats (tracker, &st);
  detect (full, &s, b);
  assert_true (st.track_lost && st.searched);
  assert_int_equal (b->len, 1);
  jump_px = corner_difference (a, b, FALSE);
  assert_true (jump_px == 0.0);   /* both searched the same frame in the same way */

  /* Two frames without tags: nothing, each searched (nothing to track). */
  empty = tp_lut_new ("tag36h11", "mm", &error);
  g_assert_no_error (error);
  for (int k = 0; k < 2; k++) {
    scene_render (&s, empty, &pose, 200 + k);
    detect (tracker, &s, a);
    tp_detector_get_stats (tracker, &st);
    assert_int_equal (a->len, 0);
    assert_true (st.searched);
    assert_int_equal (st.n_tracked, 0);
  }
  /* Back: found at once, then tracked again. */
  for (int k = 0; k < 2; k++) {
    scene_render (&s, NULL, &pose, 300 + k);
    detect (tracker, &s, a);
    tp_detector_get_stats (tracker, &st);
    detect (full, &s, b);
    assert_int_equal (b->len, 1);
    assert_int_equal (st.searched, k == 0);
    assert_true (corner_difference (a, b, k > 0) <= PAPER_SAME_CORNER_PX);
  }

  /* A cut in the stream (tp_detector_reset_tracking): the next frame is searched. */
  tp_detector_reset_tracking (tracker);
  detect (tracker, &s, a);
  tp_detector_get_stats (tracker, &st);
  assert_true (st.searched && !st.track_lost);
  assert_int_equal (a->len, 1);

  tp_lut_free (empty);
  tp_detector_free (tracker);
  tp_detector_free (full);
  g_array_unref (a);
  g_array_unref (b);
  scene_free (&s);
}

/* ---- A tag entering the view ------------------------------------------------------------- */

/* One tag held still and tracked; from frame APPEAR a second one is in view too (uncovered).
 * It is found at the next due search, within redetect_interval frames of appearing, and not
 * before the search (the tracked frames do not look for new tags). */
#define APPEAR 2

static void
test_new_tag_found (void **state)
{
  const int intervals[] = { 1, 4, TP_DETECT_DEFAULT_REDETECT_INTERVAL };
  Scene s;
  TpLut *one;
  GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  GError *error = NULL;
  TpPose pose;

  scene_small (&s, 2);
  /* The LUT's first tag alone (id 3), where the 2×2 grid has it. */
  one = tp_lut_new ("tag36h11", "mm", &error);
  g_assert_no_error (error);
  {
    const TpLutTag *t = tp_lut_get (s.lut, 0);
    assert_true (tp_lut_add_tag (one, t->id, t->size, &t->tag_in_array, 1.0, &error));
    g_assert_no_error (error);
  }
  tp_pose_from_xyz_euler_deg (0.5, -0.3, 100, 3, -4, 7, &pose);
  for (guint k = 0; k < G_N_ELEMENTS (intervals); k++) {
    const int interval = intervals[k];
    TpDetector *det = new_detector (TRUE, interval);
    int found_at = -1;
    for (int f = 0; f < APPEAR + interval + 1 && found_at < 0; f++) {
      TpDetectorStats st;
      scene_render (&s, f < APPEAR ? one : NULL, &pose, f + 1);
      detect (det, &s, a);
      tp_detector_get_stats (det, &st);
      if (a->len == 4)
        found_at = f;
      else {
        assert_int_equal (a->len, 1);
        assert_int_equal (g_array_index (a, TpDetection, 0).id, 3);
        /* Missed only on tracked frames. */
        if (f >= APPEAR)
          assert_false (st.searched);
      }
    }
    print_message ("redetect-interval %d: the new tags found %d frames after they appeared\n",
        interval, found_at - APPEAR);
    assert_true (found_at >= APPEAR);
    assert_true (found_at - APPEAR < interval);
    tp_detector_free (det);
  }
  tp_lut_free (one);
  g_array_unref (a);
  scene_free (&s);
}

/* ---- 16-bit frames ----------------------------------------------------------------------- */

/* 12-bit frames (low contrast: 20 DN on the 8-bit scale) are tracked on their 16-bit samples,
 * with the corners of a full detection of the same frames. Measured 2026-12: within 2.3e-5 px. */
#define U16_SAME_CORNER_PX 6.9e-5

static void
test_u16_tracked (void **state)
{
  Scene s;
  TpDetector *tracker = new_detector (TRUE, 0), *full = new_detector (FALSE, 0);
  GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  GArray *b = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  guint16 *img16;
  GError *error = NULL;
  double worst = 0.0;

  scene_small (&s, 2);
  s.rp.white = 130.0;
  s.rp.black = 110.0;
  s.rp.background = 125.0;
  s.rp.gamma = 1.0;
  img16 = g_new (guint16, (gsize) s.cam.width * s.cam.height);
  for (int f = 0; f < 4; f++) {
    TpPose pose;
    TpDetectorStats st;
    tp_pose_from_xyz_euler_deg (-1.0 + 0.3 * f, 0.2, 100, 3, -4, 7 + 0.3 * f, &pose);
    s.rp.seed = f + 1;
    assert_true (tp_render_u16 (s.lut, &s.cam, &pose, &s.rp, 12, img16, 2 * s.cam.width,
            &error));
    g_assert_no_error (error);
    assert_true (tp_detector_detect_u16 (tracker, img16, s.cam.width, s.cam.height,
            2 * s.cam.width, 12, a, NULL, &error));
    tp_detector_get_stats (tracker, &st);
    assert_true (tp_detector_detect_u16 (full, img16, s.cam.width, s.cam.height,
            2 * s.cam.width, 12, b, NULL, &error));
    g_assert_no_error (error);
    assert_int_equal (b->len, 4);
    assert_int_equal (st.searched, f == 0);
    worst = MAX (worst, corner_difference (a, b, f > 0));
  }
  print_message ("12 bits, 20 DN of contrast: tracked corners within %.2g px of detected\n",
      worst);
  assert_true (worst <= U16_SAME_CORNER_PX);
  g_free (img16);
  tp_detector_free (tracker);
  tp_detector_free (full);
  g_array_unref (a);
  g_array_unref (b);
  scene_free (&s);
}

/* ---- Families ---------------------------------------------------------------------------- */

/* Every family tracking reads (a plain black border, the white ring around it): the second and
 * third frames of a slow motion are tracked, ids checked with no bit error, with the corners of
 * a full detection. Measured 2026-12: within 9.8e-6 (tag36h10) .. 5.0e-5 px (tag16h5). */
#define FAMILY_SAME_CORNER_PX 1.5e-4
static void
test_families (void **state)
{
  const char *families[] = { "tag16h5", "tag25h9", "tag36h10", "tag36h11" };

  for (guint k = 0; k < G_N_ELEMENTS (families); k++) {
    Scene s;
    TpDetectorParams p;
    TpDetector *tracker, *full;
    GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
    GArray *b = g_array_new (FALSE, FALSE, sizeof (TpDetection));
    GError *error = NULL;
    double worst = 0.0;

    scene_small (&s, 2);
    tp_lut_free (s.lut);
    s.lut = tp_lut_new_grid (families[k], "mm", 2, 2, 10, 4, 3, &error);
    g_assert_no_error (error);
    tp_detector_params_init (&p);
    p.family = families[k];
    tracker = tp_detector_new (&p, &error);
    p.tracking = FALSE;
    full = tp_detector_new (&p, &error);
    g_assert_no_error (error);
    for (int f = 0; f < 3; f++) {
      TpPose pose;
      TpDetectorStats st;
      tp_pose_from_xyz_euler_deg (-0.5 + 0.2 * f, 0.3, 100, 3, -4, 7 + 0.5 * f, &pose);
      scene_render (&s, NULL, &pose, f + 1);
      detect (tracker, &s, a);
      tp_detector_get_stats (tracker, &st);
      detect (full, &s, b);
      assert_int_equal (b->len, 4);
      if (st.searched != (f == 0))
        fail_msg ("%s, frame %d: %s", families[k], f, st.searched ? "searched" : "tracked");
      worst = MAX (worst, corner_difference (a, b, f > 0));
      for (guint i = 0; i < a->len && f > 0; i++)
        assert_int_equal (g_array_index (a, TpDetection, i).hamming, 0);
    }
    print_message ("%s: tracked, corners within %.2g px of detected\n", families[k], worst);
    assert_true (worst <= FAMILY_SAME_CORNER_PX);
    tp_detector_free (tracker);
    tp_detector_free (full);
    g_array_unref (a);
    g_array_unref (b);
    scene_free (&s);
  }
}

/* ---- Settings ----------------------------------------------------------------------------- */

/* The defaults track; a negative interval is refused naming the setting; families whose id the
 * check cannot read are searched every frame. */
static void
test_settings (void **state)
{
  TpDetectorParams p;
  GError *error = NULL;
  Scene s;
  TpPose pose;
  GArray *a = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  TpDetector *det;

  tp_detector_params_init (&p);
  assert_true (p.tracking);
  assert_int_equal (p.redetect_interval, TP_DETECT_DEFAULT_REDETECT_INTERVAL);
  p.redetect_interval = -1;
  assert_null (tp_detector_new (&p, &error));
  assert_non_null (error);
  assert_non_null (strstr (error->message, "redetect-interval"));
  g_clear_error (&error);

  /* Without the corner fit there is no tracking. */
  scene_small (&s, 2);
  tp_pose_from_xyz_euler_deg (0, 0, 100, 3, -4, 7, &pose);
  scene_render (&s, NULL, &pose, 1);
  tp_detector_params_init (&p);
  p.refine_corners = FALSE;
  det = tp_detector_new (&p, &error);
  g_assert_no_error (error);
  for (int f = 0; f < 3; f++) {
    TpDetectorStats st;
    detect (det, &s, a);
    tp_detector_get_stats (det, &st);
    assert_int_equal (a->len, 4);
    assert_true (st.searched);
    assert_false (g_array_index (a, TpDetection, 0).tracked);
  }
  tp_detector_free (det);
  g_array_unref (a);
  scene_free (&s);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_same_as_detection),
    cmocka_unit_test (test_same_through_lens),
    cmocka_unit_test (test_paper_motion_jump_and_gap),
    cmocka_unit_test (test_new_tag_found),
    cmocka_unit_test (test_u16_tracked),
    cmocka_unit_test (test_families),
    cmocka_unit_test (test_settings),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
